"""Timing of ``renderer=gsplat``: median ms per frame, forward and forward+backward (pose gradient).

The views of ``benchmarks/render.py`` (procedural aerial map, SH 3, whole map in view). On a CUDA
machine the scene lives on the GPU and gsplat's kernels render it (timings synchronise the device);
with ``--device cpu`` the CPU check path (gsplat's PyTorch twins) renders it, beside ``renderer=torch``
on the same view for the ratio. Writes one JSON line per configuration to ``--out`` when given.

    python benchmarks/gsplat_timing.py [--device cuda|cpu] [--sizes 320x240 640x480] [--counts 10000 100000] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from render import aerial_scene, aerial_view, view_workload  # noqa: E402 (the views and workload of benchmarks/render.py)


def median_ms(fn, repeat: int, device: torch.device) -> float:
    """Median wall time of ``fn`` in ms after one warm-up, the device synchronised around each run."""
    def timed() -> float:
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        start = time.perf_counter()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        return 1000 * (time.perf_counter() - start)

    timed()
    return statistics.median(timed() for _ in range(repeat))


def time_renderer(renderer, scene, camera, pose: torch.Tensor, repeat: int) -> dict:
    """Median forward and forward+backward (L1 to a target, gradient to a pose increment) ms, with
    the workload of ``benchmarks/render.py``."""
    forward, forward_backward, visible = view_workload(renderer, scene, camera, pose, "pose")
    return {"visible": visible, "fwd_ms": median_ms(forward, repeat, scene.device),
            "fwdbwd_ms": median_ms(forward_backward, repeat, scene.device)}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", choices=("cuda", "cpu"), default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--sizes", nargs="+", default=["320x240", "640x480"])
    parser.add_argument("--counts", nargs="+", type=int, default=[10_000, 100_000])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--out", type=Path, help="append one JSON line per configuration here")
    args = parser.parse_args(argv)
    if args.device == "cuda" and not torch.cuda.is_available():
        print("gsplat_timing.py: --device cuda: CUDA is not available on this machine", file=sys.stderr)
        return 2
    from lsgsfw_plugins.renderer_gsplat import GsplatRenderer
    from lsgsfw_plugins.renderer_torch import TorchRenderer

    device = torch.device(args.device)
    if device.type == "cpu":
        torch.set_num_threads(1)  # as the pipeline runs (pipeline.num_threads=1)
    renderers = {"gsplat": GsplatRenderer()}
    if device.type == "cpu":
        renderers["torch"] = TorchRenderer()  # the ratio on the same view, in the same run
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu, 1 thread"
    print(f"device: {name}; torch {torch.__version__}; median of {args.repeat} runs")
    print(f"{'renderer':>8} {'map':>7} {'size':>8} {'visible':>8} {'fwd ms':>9} {'fwd+bwd ms':>11}")
    for count in args.counts:
        scene = aerial_scene(count, side=10.0).to(device=device)
        for size in args.sizes:
            width, height = (int(v) for v in size.lower().split("x"))
            camera, pose = aerial_view(width, height)
            for label, renderer in renderers.items():
                row = {"renderer": label, "device": name, "gaussians": count, "size": size, **time_renderer(renderer, scene, camera, pose, args.repeat)}
                print(f"{label:>8} {count:>7} {size:>8} {row['visible']:>8} {row['fwd_ms']:>9.2f} {row['fwdbwd_ms']:>11.2f}")
                if args.out is not None:
                    with args.out.open("a") as f:
                        f.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
