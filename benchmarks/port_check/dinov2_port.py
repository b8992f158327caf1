"""Our DINOv2 port (AnyLoc's value facet) against the official DINOv2 code, same seeded weights.

The official code is a reference only: extract its ``dinov2/`` package and pass the folder that
holds it. Case ``vits`` is the hub's ``dinov2_vits14(pretrained=False)`` (what AnyLoc loads
with ``torch.hub``); case ``swiglu`` a 2-block ``DinoVisionTransformer`` with ViT-G's
``swiglufused`` FFN. Each is filled with :func:`lsgsfw.testing.seeded_weights.seeded_state_dict`
over its own parameter names; the port gets the same state dict (``vits`` saved as the released
flat ``.pth`` and read by ``load_dinov2_checkpoint``). The official value facet is AnyLoc's: a
forward hook on ``blocks[layer].attn.qkv``, last third of the channels, CLS dropped; the
official input is the image normalised with the ImageNet mean and std written here. Prints the
largest difference of every compared quantity, exits 1 beyond 1e-4, and with
``--write-fixture`` stores the inputs and official outputs for the CI test.

    mkdir -p /tmp/ref_dinov2 && git --git-dir=$(fetch github:facebookresearch/dinov2) archive HEAD dinov2 | tar x -C /tmp/ref_dinov2
    python benchmarks/port_check/dinov2_port.py --reference /tmp/ref_dinov2 [--write-fixture]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import torch
import torch.nn.functional as F

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "plugins" / "retrieval_anyloc"))

import dinov2_reference_case as case  # noqa: E402

from lsgsfw.testing.seeded_weights import seeded_state_dict, state_dict_fingerprint  # noqa: E402

IMAGENET_MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
IMAGENET_STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)


def official_models(root: Path) -> dict[str, torch.nn.Module]:
    """The official networks of both cases, from the ``dinov2`` package under ``root``."""
    if not (root / "dinov2" / "models" / "vision_transformer.py").is_file():
        raise SystemExit(f"{root} does not hold the official dinov2 package (see this script's doc)")
    os.environ.setdefault("XFORMERS_DISABLED", "1")  # the plain PyTorch attention and FFN (as on CPU)
    sys.path.insert(0, str(root))
    from dinov2.hub.backbones import dinov2_vits14
    from dinov2.layers import MemEffAttention, NestedTensorBlock
    from dinov2.models.vision_transformer import DinoVisionTransformer

    arch = case.SWIGLU_ARCH
    swiglu = DinoVisionTransformer(
        img_size=518, patch_size=14, embed_dim=arch.embed_dim, depth=arch.depth, num_heads=arch.num_heads, mlp_ratio=4,
        block_fn=partial(NestedTensorBlock, attn_class=MemEffAttention), ffn_layer="swiglufused", init_values=1.0,
        block_chunks=0, num_register_tokens=0, interpolate_antialias=False, interpolate_offset=0.1,
    )
    return {"vits": dinov2_vits14(pretrained=False), "swiglu": swiglu}


@torch.no_grad()
def official_outputs(name: str, model: torch.nn.Module, images) -> list[dict]:
    """``case.summarise`` of the official model on every image."""
    captured: list[torch.Tensor] = []
    hook = model.blocks[case.LAYERS[name]].attn.qkv.register_forward_hook(lambda _m, _i, out: captured.append(out))
    results = []
    try:
        for image in images:
            net_input = (case.rgb_image(image).permute(2, 0, 1)[None] - IMAGENET_MEAN) / IMAGENET_STD
            captured.clear()
            features = model.forward_features(net_input)
            dim = captured[0].shape[-1] // 3
            value = captured[0][0, 1:, 2 * dim :]  # AnyLoc's "value" facet, CLS dropped
            descriptors = F.normalize(value, dim=-1) if name == "vits" else None
            results.append(case.summarise(value, features["x_norm_clstoken"][0], features["x_norm_patchtokens"][0], descriptors))
    finally:
        hook.remove()
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", type=Path, required=True, help="folder holding the official dinov2 package")
    parser.add_argument("--write-fixture", action="store_true", help=f"write {case.FIXTURE.relative_to(ROOT)}.{{json,npz}}")
    args = parser.parse_args()
    models = official_models(args.reference.resolve())
    images = case.seeded_images()
    reference, worst, meta_cases = {}, {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in case.CASES:
            model = models[name].eval()
            shapes = {key: tuple(t.shape) for key, t in model.state_dict().items()}
            state = seeded_state_dict(shapes, case.WEIGHT_SEEDS[name])
            model.load_state_dict(state, strict=True)
            start = time.perf_counter()
            reference[name] = official_outputs(name, model, images)
            official_s = time.perf_counter() - start
            backbone = case.build_port(name, state, Path(tmp))
            start = time.perf_counter()
            port = case.port_outputs(name, backbone, images)
            port_s = time.perf_counter() - start
            worst[name] = case.max_differences(reference[name], port)
            meta_cases[name] = {
                "weight_seed": case.WEIGHT_SEEDS[name], "layer": case.LAYERS[name],
                "weights_fingerprint": state_dict_fingerprint(state),
                "parameter_shapes": {key: list(shape) for key, shape in sorted(shapes.items())},
            }
            print(f"{name}: official {official_s:.2f} s, port {port_s:.2f} s on {len(images)} images, layer {case.LAYERS[name]}")
            for key, value in worst[name].items():
                print(f"  {key:22s} max |official - port| = {value:.3e}")
    failed = [f"{name}.{key}" for name, per in worst.items() for key, value in per.items() if value > case.TOLERANCE]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    if failed:
        print(f"DISAGREE beyond {case.TOLERANCE:g}: {', '.join(failed)}")
        return 1
    print(f"agree within {case.TOLERANCE:g}")
    if args.write_fixture:
        meta = {
            "what": "official DINOv2 outputs on benchmarks/port_check/dinov2_port.py's cases (regenerate with that script)",
            "image_seed": case.IMAGE_SEED, "image_sizes": case.IMAGE_SIZES, "torch": torch.__version__,
            "cases": meta_cases, "max_differences_at_generation": worst,
        }
        case.save_fixture(case.FIXTURE, images, reference, meta)
        size = sum(case.FIXTURE.with_suffix(s).stat().st_size for s in (".json", ".npz"))
        print(f"wrote {case.FIXTURE.relative_to(ROOT)}.{{json,npz}} ({size / 1024:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
