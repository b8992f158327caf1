"""Our Reloc3r port against the official Reloc3r code, with the same seeded random weights.

The official code is a reference only: extract it (with CroCo in its ``croco/`` submodule
folder) and pass its root. The official model is built from the case's constructor arguments,
filled with :func:`lsgsfw.testing.seeded_weights.seeded_state_dict` over its own parameter
names, and saved as its Hub checkpoint (``model.safetensors`` + ``config.json``); the port loads
that folder through ``checkpoint.load_network``. Both run the case's image pairs; the official
decoder cross-attention is read from its own softmax output (a hook on the captured block's
``cross_attn.attn_drop``, the second call of the block: branch 2, the query). Prints the largest
difference of every compared quantity, exits 1 if one exceeds 1e-4, and with
``--write-fixture`` stores the case's inputs and the official outputs for the CI test.

    git --git-dir=$(fetch github:ffrivera0/reloc3r) archive HEAD | tar x -C /tmp/ref_reloc3r
    git --git-dir=$(fetch github:naver/croco) archive HEAD models utils | tar x -C /tmp/ref_reloc3r/croco
    python benchmarks/port_check/reloc3r_port.py --reference /tmp/ref_reloc3r [--write-fixture | --full-size]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
import types
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "plugins" / "relpose_reloc3r"))

import reloc3r_reference_case as case  # noqa: E402

from lsgsfw.testing.seeded_weights import seeded_state_dict, state_dict_fingerprint  # noqa: E402
from lsgsfw_plugins.relpose_reloc3r.checkpoint import load_network  # noqa: E402
from lsgsfw_plugins.relpose_reloc3r.network import Reloc3rArchitecture, expected_state_dict_shapes  # noqa: E402


def import_official(root: Path):
    """The official ``Reloc3rRelpose`` class from an extracted repository at ``root``."""
    if not (root / "reloc3r" / "reloc3r_relpose.py").is_file() or not (root / "croco" / "models" / "blocks.py").is_file():
        raise SystemExit(f"{root} is not an extracted Reloc3r repository with CroCo in croco/ (see this script's doc)")
    if importlib.util.find_spec("huggingface_hub") is None:
        # only the Hub upload/download mixin comes from there; no numerics
        stub = types.ModuleType("huggingface_hub")
        stub.PyTorchModelHubMixin = type("PyTorchModelHubMixin", (), {})
        sys.modules["huggingface_hub"] = stub
    sys.path.insert(0, str(root))
    from reloc3r.reloc3r_relpose import Reloc3rRelpose

    return Reloc3rRelpose


@torch.no_grad()
def official_outputs(model, images) -> list[dict]:
    """``case.summarise_pair`` of the official model on every pair of ``case.PAIRS``."""
    captured: list[torch.Tensor] = []
    hook = model.dec_blocks[case.ATTENTION_LAYER].cross_attn.attn_drop.register_forward_hook(lambda _m, _i, out: captured.append(out))
    results = []
    try:
        for first, second in case.PAIRS:
            view1, view2 = case.network_input(images[first]), case.network_input(images[second])
            captured.clear()
            pose1, pose2 = model({"img": view1}, {"img": view2})
            if len(captured) != 2:
                raise RuntimeError(f"expected 2 cross-attention calls in decoder block {case.ATTENTION_LAYER}, got {len(captured)}")
            p = case.ARCH.patch_size
            grid1, grid2 = (view1.shape[-2] // p, view1.shape[-1] // p), (view2.shape[-2] // p, view2.shape[-1] // p)
            results.append(case.summarise_pair(pose1["pose"][0], pose2["pose"][0], captured[1][0], grid1, grid2))
    finally:
        hook.remove()
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", type=Path, required=True, help="root of the extracted official Reloc3r repository")
    parser.add_argument("--write-fixture", action="store_true", help=f"write {case.FIXTURE.relative_to(ROOT)}.{{json,npz}}")
    parser.add_argument("--full-size", action="store_true", help="the released architecture (ViT-L encoder, ViT-B decoder; ~7 GB, no fixture)")
    args = parser.parse_args()
    if args.full_size and args.write_fixture:
        raise SystemExit("--full-size checks the released architecture only; the fixture is the small case")
    torch.manual_seed(0)
    official_class = import_official(args.reference.resolve())

    arch = Reloc3rArchitecture() if args.full_size else case.ARCH
    config = case.official_config(arch)
    official = official_class(**config).eval()
    shapes = {name: tuple(t.shape) for name, t in official.state_dict().items()}
    ours_expected = expected_state_dict_shapes(arch)
    if shapes != ours_expected:
        only_official = sorted(set(shapes) - set(ours_expected))[:5]
        only_ours = sorted(set(ours_expected) - set(shapes))[:5]
        raise SystemExit(f"parameter layouts differ: only official {only_official}, only ours {only_ours} (or shapes)")
    state = seeded_state_dict(shapes, case.WEIGHT_SEED)
    official.load_state_dict(state, strict=True)

    images = case.seeded_images()
    start = time.perf_counter()
    reference = official_outputs(official, images)
    official_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        ours = load_network(case.write_hub_checkpoint(state, Path(tmp) / "reloc3r-case", config))
    start = time.perf_counter()
    port = case.port_outputs(ours, images)
    port_s = time.perf_counter() - start

    worst = case.max_differences(reference, port)
    print(f"official {official_s:.2f} s, port {port_s:.2f} s on {len(case.PAIRS)} pairs (torch {torch.__version__}, {torch.get_num_threads()} threads)")
    for key, value in worst.items():
        print(f"  {key:36s} max |official - port| = {value:.3e}")
    failed = [key for key, value in worst.items() if value > case.TOLERANCE]
    if failed:
        print(f"DISAGREE beyond {case.TOLERANCE:g}: {', '.join(failed)}")
        return 1
    print(f"agree within {case.TOLERANCE:g}")
    if args.write_fixture:
        meta = {
            "what": "official Reloc3r outputs on benchmarks/port_check/reloc3r_port.py's case (regenerate with that script)",
            "official_config": config, "weight_seed": case.WEIGHT_SEED, "image_seed": case.IMAGE_SEED,
            "weights_fingerprint": state_dict_fingerprint(state), "torch": torch.__version__,
            "attention_layer": case.ATTENTION_LAYER, "pairs": case.PAIRS, "image_sizes": case.IMAGE_SIZES,
            "parameter_shapes": {name: list(shape) for name, shape in sorted(shapes.items())},
            "max_differences_at_generation": worst,
        }
        case.save_fixture(case.FIXTURE, images, reference, meta)
        size = sum(case.FIXTURE.with_suffix(s).stat().st_size for s in (".json", ".npz"))
        print(f"wrote {case.FIXTURE.relative_to(ROOT)}.{{json,npz}} ({size / 1024:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
