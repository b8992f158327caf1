"""The cases on which our DINOv2 port is checked against the official DINOv2 code.

* ``vits``: the released ViT-S/14 (patch 14, 518-px position table, layer scale), loaded
  through ``load_dinov2_checkpoint`` and run through ``DinoV2Backbone`` at AnyLoc's layer 10;
* ``swiglu``: a 2-block, 96-wide ViT with ViT-G's SwiGLU FFN (the plugin's default ``vitg``
  is too large for a test), loaded with ``load_state_dict(strict=True)``.

Weights come from :func:`lsgsfw.testing.seeded_weights.seeded_state_dict`, two images (a
landscape and a portrait one, both resized position grids) are stored as uint8 at 1/4 size.
Compared: the AnyLoc value facet (third of ``attn.qkv``'s output, CLS dropped) of the chosen
block, the backbone's L2-normalised descriptors (``vits``), the final normalised CLS token and
patch tokens; stored are every 16th token's rows and the mean over all tokens.
``benchmarks/port_check/dinov2_port.py`` writes ``fixtures/dinov2_reference.{json,npz}``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from lsgsfw_plugins.retrieval_anyloc.dinov2_backbone import DinoV2Backbone, extract_facet
from lsgsfw_plugins.retrieval_anyloc.dinov2_vit import ARCHS, DinoVisionTransformer, VitArch

CASES = ("vits", "swiglu")
SWIGLU_ARCH = VitArch(embed_dim=96, depth=2, num_heads=4, swiglu=True, anyloc_layer=1)
LAYERS = {"vits": ARCHS["vits"].anyloc_layer, "swiglu": SWIGLU_ARCH.anyloc_layer}
WEIGHT_SEEDS = {"vits": 14, "swiglu": 15}
IMAGE_SEED = 1014
IMAGE_SIZES = ((112, 196), (168, 112))  # (H, W), multiples of 14: 8 x 14 and 12 x 8 patch grids
UPSAMPLE = 4
ROW_STRIDE = 16
TOLERANCE = 1e-4
FIXTURE = Path(__file__).parent / "fixtures" / "dinov2_reference"


def seeded_images(seed: int = IMAGE_SEED) -> list[np.ndarray]:
    """uint8 ``[H / 4, W / 4, 3]`` random images of :data:`IMAGE_SIZES`."""
    generator = torch.Generator().manual_seed(seed)
    return [
        torch.randint(0, 256, (h // UPSAMPLE, w // UPSAMPLE, 3), generator=generator, dtype=torch.uint8).numpy()
        for h, w in IMAGE_SIZES
    ]


def rgb_image(image: np.ndarray) -> torch.Tensor:
    """uint8 ``[h, w, 3]`` -> float ``[4h, 4w, 3]`` in [0, 1] (bilinear upsampling)."""
    chw = torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255.0
    return F.interpolate(chw, scale_factor=UPSAMPLE, mode="bilinear", align_corners=False).clamp(0, 1)[0].permute(1, 2, 0)


def token_rows(count: int) -> torch.Tensor:
    """Stored patch-token rows: every 16th and the last."""
    return torch.unique(torch.cat([torch.arange(0, count, ROW_STRIDE), torch.tensor([count - 1])]))


def summarise(value: torch.Tensor, cls_token: torch.Tensor, patch_tokens: torch.Tensor, descriptors: torch.Tensor | None = None) -> dict[str, np.ndarray]:
    """What is compared for one image: value facet ``[N, D]``, CLS ``[D]``, patch tokens ``[N, D]``
    as stored rows and mean; (``vits``) the backbone's unit descriptors ``[N, D]`` as mean and norms."""
    rows = token_rows(value.shape[0])
    summary = {"rows": rows.numpy(), "cls_token": cls_token.float().numpy()}
    for name, tensor in (("value", value), ("patch_tokens", patch_tokens)):
        summary[f"{name}_rows"] = tensor[rows].float().numpy()
        summary[f"{name}_mean"] = tensor.mean(dim=0).float().numpy()
    if descriptors is not None:  # unit rows of the value facet: their mean and norms suffice
        summary["descriptors_mean"] = descriptors.mean(dim=0).float().numpy()
        summary["descriptors_norms"] = descriptors.norm(dim=-1).float().numpy()
    return summary


def build_port(name: str, state: dict[str, torch.Tensor], folder: Path) -> DinoV2Backbone:
    """Our backbone for case ``name`` with ``state`` (``vits``: through the checkpoint loader)."""
    if name == "vits":
        path = folder / "dinov2_vits14_pretrain.pth"
        torch.save(state, path)
        return DinoV2Backbone(model="vits", checkpoint=path, image_size=0)
    network = DinoVisionTransformer(SWIGLU_ARCH)
    network.load_state_dict(state, strict=True)
    return DinoV2Backbone(model="vitg", layer=SWIGLU_ARCH.anyloc_layer, image_size=0, network=network)


@torch.no_grad()
def port_outputs(name: str, backbone: DinoV2Backbone, images: list[np.ndarray]) -> list[dict[str, np.ndarray]]:
    """:func:`summarise` of our backbone on every image."""
    results = []
    for image in images:
        rgb = rgb_image(image)
        net_input = backbone.preprocess(rgb)
        value = extract_facet(backbone.network, net_input, LAYERS[name], "value")[0]
        tokens = backbone.network(net_input)[0]
        descriptors = backbone.describe(rgb) if name == "vits" else None
        results.append(summarise(value, tokens[0], tokens[1:], descriptors))
    return results


def max_differences(reference: list[dict[str, np.ndarray]], port: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """Largest absolute difference per compared quantity over the images (rows must be equal)."""
    worst: dict[str, float] = {}
    for ref, ours in zip(reference, port, strict=True):
        if not np.array_equal(ref["rows"], ours["rows"]) or set(ref) != set(ours):
            raise AssertionError("the stored rows or quantities differ from the port's: the case changed, regenerate the fixture")
        for key in ref:
            if key != "rows":
                worst[key] = max(worst.get(key, 0.0), float(np.abs(np.asarray(ref[key], np.float64) - ours[key]).max()))
    return worst


def save_fixture(path: Path, images: list[np.ndarray], reference: dict[str, list[dict[str, np.ndarray]]], meta: dict) -> None:
    """``path``.npz (images, reference arrays per case and image) and ``path``.json (``meta``)."""
    arrays = {f"image{i}": image for i, image in enumerate(images)}
    for name, summaries in reference.items():
        for i, summary in enumerate(summaries):
            arrays.update({f"{name}/image{i}/{key}": value for key, value in summary.items()})
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path.with_suffix(".npz"), **arrays)
    path.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")


def load_fixture(path: Path = FIXTURE) -> tuple[list[np.ndarray], dict[str, list[dict[str, np.ndarray]]], dict]:
    """Images, reference summaries per case and meta written by :func:`save_fixture`."""
    meta = json.loads(path.with_suffix(".json").read_text())
    with np.load(path.with_suffix(".npz")) as arrays:
        images = [arrays[f"image{i}"] for i in range(len(IMAGE_SIZES))]
        reference = {
            name: [
                {key.rsplit("/", 1)[1]: arrays[key] for key in arrays.files if key.startswith(f"{name}/image{i}/")}
                for i in range(len(images))
            ]
            for name in CASES
        }
    return images, reference, meta
