"""Our Reloc3r input preparation (plugins/relpose_reloc3r/preprocess.py) against the official loader.

For each image size and variant (224, 512) the official ``reloc3r.utils.image.load_images``
reads a smooth test image written as PNG; ours plans the transform and prepares the tensor.
Reported per case: the two input sizes (must be equal), the mean absolute difference of the
[-1, 1] inputs (the resampling filters differ: PIL's LANCZOS / BICUBIC on uint8 against torch's
antialiased bicubic on floats) and the integer shift of ours, within +-1 pixel, that best fits
the official input (must be (0, 0): the crop offsets agree). Exits 1 on a size or shift mismatch.
``--write-fixture`` stores the official sizes for the CI test of ``plan_transform``.

The official loader imports ``torchvision.transforms`` for ``ToTensor`` and ``Normalize(0.5,
0.5)`` only; without torchvision those two are provided here (the same arithmetic).

    python benchmarks/port_check/reloc3r_preprocess.py --reference /tmp/ref_reloc3r [--write-fixture]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import random
import sys
import tempfile
import types
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from lsgsfw_plugins.relpose_reloc3r.preprocess import plan_transform, prepare_input

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "plugins" / "relpose_reloc3r" / "fixtures" / "reloc3r_input_sizes.json"
NAMED_SIZES = ((640, 480), (480, 640), (500, 500), (1024, 768), (333, 250), (250, 333), (1920, 1080), (1080, 1920), (100, 75), (517, 389))
_sizes = random.Random(0)
SIZES = NAMED_SIZES + tuple((_sizes.randint(60, 900), _sizes.randint(60, 900)) for _ in range(30))  # odd sizes and ratios
VARIANTS = (224, 512)


def provide_torchvision_transforms() -> None:
    """``torchvision.transforms`` with ``Compose``, ``ToTensor``, ``Normalize`` when torchvision is absent."""
    if importlib.util.find_spec("torchvision") is not None:
        return
    transforms = types.ModuleType("torchvision.transforms")

    class Compose:
        def __init__(self, steps):
            self.steps = steps

        def __call__(self, x):
            for step in self.steps:
                x = step(x)
            return x

    class ToTensor:  # PIL RGB -> [3, H, W] float in [0, 1]
        def __call__(self, image):
            return torch.from_numpy(np.asarray(image, dtype=np.uint8).copy()).permute(2, 0, 1).float() / 255.0

    class Normalize:
        def __init__(self, mean, std):
            self.mean, self.std = torch.tensor(mean).view(-1, 1, 1), torch.tensor(std).view(-1, 1, 1)

        def __call__(self, x):
            return (x - self.mean) / self.std

    transforms.Compose, transforms.ToTensor, transforms.Normalize = Compose, ToTensor, Normalize
    package = types.ModuleType("torchvision")
    package.transforms = transforms
    sys.modules["torchvision"], sys.modules["torchvision.transforms"] = package, transforms


def smooth_image(width: int, height: int) -> np.ndarray:
    """uint8 ``[H, W, 3]``: slow sinusoids (periods of ~1/5 of the image) that a 1-pixel shift changes."""
    y, x = np.mgrid[0:height, 0:width].astype(np.float64)
    channels = [
        0.5 + 0.4 * np.sin(2 * math.pi * (x / (width / 5.3) + y / (height / 3.1))),
        0.5 + 0.4 * np.cos(2 * math.pi * (x / (width / 4.1) - y / (height / 5.7))),
        0.5 + 0.4 * np.sin(2 * math.pi * (x * y) / (width * height / 9.0)),
    ]
    return np.round(np.stack(channels, axis=-1) * 255).astype(np.uint8)


def best_shift(official: torch.Tensor, ours: torch.Tensor) -> tuple[tuple[int, int], float]:
    """The ``(dx, dy)`` in {-1, 0, 1}^2 minimising the mean |difference| on the common interior, and that minimum."""
    scores = {}
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            shifted = torch.roll(ours, shifts=(dy, dx), dims=(-2, -1))
            scores[(dx, dy)] = float((official - shifted)[..., 2:-2, 2:-2].abs().mean())
    shift = min(scores, key=scores.get)
    return shift, scores[shift]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", type=Path, required=True, help="root of the extracted official Reloc3r repository")
    parser.add_argument("--write-fixture", action="store_true", help=f"write {FIXTURE.relative_to(ROOT)}")
    args = parser.parse_args()
    provide_torchvision_transforms()
    sys.path.insert(0, str(args.reference.resolve()))
    from reloc3r.utils.image import load_images

    rows, failures = [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for width, height in SIZES:
            image = smooth_image(width, height)
            path = Path(tmp) / f"{width}x{height}.png"
            Image.fromarray(image).save(path)
            for variant in VARIANTS:
                official = load_images([str(path)], size=variant, verbose=False)[0]["img"][0]  # [3, h, w]
                transform = plan_transform(width, height, variant)
                ours = prepare_input(torch.from_numpy(image).float() / 255.0, transform)[0]
                official_size = (official.shape[-1], official.shape[-2])
                same_size = official_size == transform.input_size
                shift, difference = best_shift(official, ours) if same_size else ((None, None), float("nan"))
                failures += (not same_size) or shift != (0, 0)
                rows.append({"image_size": [width, height], "variant": variant, "official_input_size": list(official_size)})
                print(
                    f"{width:5d}x{height:<5d} {variant}: official {official_size[0]}x{official_size[1]}, ours "
                    f"{transform.input_size[0]}x{transform.input_size[1]}, best shift {shift}, mean |diff| {difference:.4f}"
                )
    if failures:
        print(f"DISAGREE: {failures} cases with a different size or crop offset")
        return 1
    print("sizes and crop offsets agree")
    if args.write_fixture:
        FIXTURE.write_text(json.dumps({"what": "input sizes of the official reloc3r.utils.image.load_images (benchmarks/port_check/reloc3r_preprocess.py)", "cases": rows}, indent=1) + "\n")
        print(f"wrote {FIXTURE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
