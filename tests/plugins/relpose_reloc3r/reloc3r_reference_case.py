"""The case on which our Reloc3r port is checked against the official Reloc3r code.

One small architecture with the real parts (16-pixel patches, 2D RoPE with frequency 100, the
released pose head of width 4 * 16^2 with two residual 1x1-convolution blocks, six decoder
blocks so the default ``attention_layer=5`` exists), weights from
:func:`lsgsfw.testing.seeded_weights.seeded_state_dict`, three image pairs (square, landscape,
and one of different sizes). ``benchmarks/port_check/reloc3r_port.py`` runs the official model
on it and writes ``fixtures/reloc3r_reference.{json,npz}``; ``test_reloc3r_port_reference.py``
checks the port against those files. Both sides summarise a pair with :func:`summarise_pair`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from lsgsfw_plugins.relpose_reloc3r.attention_match import central_tokens, match_center
from lsgsfw_plugins.relpose_reloc3r.network import Reloc3rArchitecture, Reloc3rNet

ARCH = Reloc3rArchitecture(enc_embed_dim=64, enc_depth=2, enc_num_heads=4, dec_embed_dim=48, dec_depth=6, dec_num_heads=4)
WEIGHT_SEED = 13
IMAGE_SEED = 1013
ATTENTION_LAYER = 5  # the plugin's default decoder block
IMAGE_SIZES = ((224, 224), (224, 224), (160, 224), (160, 224))  # (H, W) network inputs
PAIRS = ((0, 1), (2, 3), (0, 3))  # (view1 = reference, view2 = query) image indices
UPSAMPLE = 4  # images are stored at 1/4 size as uint8 and upsampled bilinearly
TOLERANCE = 1e-4
FIXTURE = Path(__file__).parent / "fixtures" / "reloc3r_reference"


def official_config(arch: Reloc3rArchitecture = ARCH) -> dict:
    """Constructor arguments of the official ``Reloc3rRelpose`` (what its Hub ``config.json`` holds)."""
    return {
        "img_size": 224, "patch_size": arch.patch_size, "enc_embed_dim": arch.enc_embed_dim, "enc_depth": arch.enc_depth,
        "enc_num_heads": arch.enc_num_heads, "dec_embed_dim": arch.dec_embed_dim, "dec_depth": arch.dec_depth,
        "dec_num_heads": arch.dec_num_heads, "mlp_ratio": arch.mlp_ratio, "norm_im2_in_dec": True,
        "pos_embed": f"RoPE{arch.rope_freq:g}",
    }


def seeded_images(seed: int = IMAGE_SEED) -> list[np.ndarray]:
    """uint8 ``[H / 4, W / 4, 3]`` random images of :data:`IMAGE_SIZES`."""
    generator = torch.Generator().manual_seed(seed)
    return [
        torch.randint(0, 256, (h // UPSAMPLE, w // UPSAMPLE, 3), generator=generator, dtype=torch.uint8).numpy()
        for h, w in IMAGE_SIZES
    ]


def network_input(image: np.ndarray) -> torch.Tensor:
    """uint8 ``[h, w, 3]`` -> ``[1, 3, 4h, 4w]`` in [-1, 1] (the authors' ``Normalize(0.5, 0.5)``)."""
    chw = torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255.0
    chw = F.interpolate(chw, scale_factor=UPSAMPLE, mode="bilinear", align_corners=False)
    return (chw - 0.5) / 0.5


def attention_rows(grid: tuple[int, int]) -> torch.Tensor:
    """Query tokens whose cross-attention is stored: the 4 central ones (the match's) and every 25th."""
    tokens = torch.cat([central_tokens(grid, ARCH.patch_size, 4), torch.arange(0, grid[0] * grid[1], 25)])
    return torch.unique(tokens)


def summarise_pair(pose1to2: torch.Tensor, pose2to1: torch.Tensor, attention: torch.Tensor, grid1: tuple[int, int], grid2: tuple[int, int]) -> dict[str, np.ndarray]:
    """What is compared for one pair, from ``[4, 4]`` poses and the ``[heads, N2, N1]`` cross-attention
    of the query (view 2) to the reference (view 1) in :data:`ATTENTION_LAYER`."""
    summary = {}
    for name, pose in (("pose1to2", pose1to2), ("pose2to1", pose2to1)):
        pose = pose.double()
        summary[f"{name}_rotation"] = pose[:3, :3].numpy()
        summary[f"{name}_translation_direction"] = F.normalize(pose[:3, 3], dim=0).numpy()
    rows = attention_rows(grid2)
    summary["attention_rows"] = rows.numpy()
    summary["attention"] = attention[:, rows].float().numpy()  # [heads, R, N1]
    match = match_center(attention, grid2, grid1, ARCH.patch_size)  # the plugin's defaults
    summary["match_ref_pixel"] = match.ref_pixel.numpy()
    return summary


@torch.no_grad()
def port_outputs(net: Reloc3rNet, images: list[np.ndarray]) -> list[dict[str, np.ndarray]]:
    """:func:`summarise_pair` of our network on every pair of :data:`PAIRS`."""
    results = []
    for first, second in PAIRS:
        out = net(network_input(images[first]), network_input(images[second]), attention_layer=ATTENTION_LAYER)
        results.append(summarise_pair(out.pose1to2[0], out.pose2to1[0], out.cross_attention[0], out.grid1, out.grid2))
    return results


def write_hub_checkpoint(state: dict[str, torch.Tensor], folder: Path, config: dict) -> Path:
    """``state`` as the official model's Hub save: ``model.safetensors`` + ``config.json`` (its constructor arguments)."""
    from safetensors.torch import save_file

    folder.mkdir(parents=True, exist_ok=True)
    save_file({k: v.contiguous() for k, v in state.items()}, str(folder / "model.safetensors"))
    (folder / "config.json").write_text(json.dumps(config, indent=2))
    return folder


def max_differences(reference: list[dict[str, np.ndarray]], port: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """Largest absolute difference per compared quantity over all pairs (row indices must be equal)."""
    worst: dict[str, float] = {}
    for ref, ours in zip(reference, port, strict=True):
        if not np.array_equal(ref["attention_rows"], ours["attention_rows"]):
            raise AssertionError("the stored attention rows differ from the port's: the case changed, regenerate the fixture")
        for key in ref:
            if key != "attention_rows":
                worst[key] = max(worst.get(key, 0.0), float(np.abs(np.asarray(ref[key], np.float64) - ours[key]).max()))
    return worst


def save_fixture(path: Path, images: list[np.ndarray], reference: list[dict[str, np.ndarray]], meta: dict) -> None:
    """``path``.npz (images, per-pair reference arrays) and ``path``.json (``meta``)."""
    arrays = {f"image{i}": image for i, image in enumerate(images)}
    for p, summary in enumerate(reference):
        arrays.update({f"pair{p}/{key}": value for key, value in summary.items()})
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path.with_suffix(".npz"), **arrays)
    path.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")


def load_fixture(path: Path = FIXTURE) -> tuple[list[np.ndarray], list[dict[str, np.ndarray]], dict]:
    """Images, per-pair reference summaries and meta written by :func:`save_fixture`."""
    meta = json.loads(path.with_suffix(".json").read_text())
    with np.load(path.with_suffix(".npz")) as arrays:
        images = [arrays[f"image{i}"] for i in range(len(IMAGE_SIZES))]
        reference = [
            {key.split("/", 1)[1]: arrays[key] for key in arrays.files if key.startswith(f"pair{p}/")} for p in range(len(PAIRS))
        ]
    return images, reference, meta
