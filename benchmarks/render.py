"""Benchmark of a registered renderer: median ms per frame, forward and forward+backward.

Default: a table over image sizes (160x120, 320x240, 640x480) and map sizes (10k, 100k, 1M
Gaussians) on a procedural aerial scene (a ground slab of Gaussians with 3D clutter, SH degree 3,
seen from above so that the whole map is in view), then a map-size check: maps of 100k and 1M
Gaussians with the same density, both wider than the camera's footprint (the 100k map 1.5x), so
that the camera sees the same patch (the same ~48k Gaussians) in both; each map is generated in random
order (as a trainer leaves its Gaussians), then timed against itself along a Morton curve
(``pipeline.map_order``).

    python benchmarks/render.py [--sizes 160x120 320x240] [--counts 10000 100000] [--repeat 5]

One given view of a given map, ending with one line ``visible=… fwd_ms=… fwdbwd_ms=…`` (medians):

    python benchmarks/render.py --ply MAP.ply --pose qw qx qy qz tx ty tz --intrinsics fx fy cx cy --size W H [--repeat N]

Forward+backward renders ``cam_from_world = exp(xi) cam_from_world`` and back-propagates an L1 loss
to the 6-vector ``xi`` only (what the refiner does; ``--gradient pose``), or to the Gaussian
parameters (means, quats, scales, opacities, SH: what a trainer does; ``--gradient gaussians``).
Peak memory is the peak resident set size above the level before the configuration ran.

The renderer is any registered one, built through the registry from its schema defaults
(``--renderer NAME``, default ``torch``, ``--renderer-option KEY=VALUE``). ``--compare A B ...``
times several renderers on the same views in the same run, their runs interleaved (A, B, A, B, ...)
so that a change in the machine's load hits all of them alike, with each one's speed-up over A:

    python benchmarks/render.py --threads 1 --compare torch compiled --sizes 160x120 320x240 --counts 10000 300000 --no-scaling
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import threading
import time

import dataclasses

import torch

from lsgsfw.geometry import apply_increment, look_at, pose_from_qvec_tvec
from lsgsfw.interfaces import Renderer
from lsgsfw.map_order import map_in_order
from lsgsfw.runtime import configure_process, release_free_memory
from lsgsfw.types import Camera, GaussianScene

GAUSSIAN_FIELDS = ("means", "quats", "scales", "opacities", "sh")

FOV_DEG = 60.0
SIDE = 10.0  # the camera's footprint on the ground, scene units
MAP_SIZE_CHECK_SIDE = 1.5 * SIDE  # the 100k map of the map-size check: it fills the whole view


def aerial_scene(num: int, side: float, seed: int = 0, sh_degree: int = 3) -> GaussianScene:
    """``num`` Gaussians over a ``side x side`` ground: 80 % flat on the ground, 20 % clutter up to 1 unit high."""
    g = torch.Generator().manual_seed(seed)
    xy = (torch.rand(num, 2, generator=g) - 0.5) * side
    clutter = torch.rand(num, generator=g) < 0.2
    z = torch.where(clutter, torch.rand(num, generator=g), 0.02 * torch.randn(num, generator=g))
    spacing = side / math.sqrt(num)
    scales = spacing * 0.7 * torch.exp(0.4 * torch.randn(num, 3, generator=g))
    scales[:, 2] = torch.where(clutter, scales[:, 2], 0.15 * scales[:, 2])
    quats = torch.randn(num, 4, generator=g)
    quats = quats / quats.norm(dim=-1, keepdim=True)
    quats[~clutter] = torch.tensor([1.0, 0.0, 0.0, 0.0]) + 0.1 * quats[~clutter]
    quats = quats / quats.norm(dim=-1, keepdim=True)
    opacities = 0.2 + 0.8 * torch.rand(num, generator=g)
    sh = 0.3 * torch.randn(num, (sh_degree + 1) ** 2, 3, generator=g)
    sh[:, 1:] *= 0.2
    return GaussianScene(torch.stack([xy[:, 0], xy[:, 1], z], -1), quats, scales, opacities, sh)


def aerial_view(width: int, height: int) -> tuple[Camera, torch.Tensor]:
    """A camera 20 deg off nadir whose footprint is about ``SIDE`` wide, and its cam_from_world."""
    f = 0.5 * width / math.tan(math.radians(FOV_DEG) / 2)
    camera = Camera.from_fxfycxcy(width, height, f, f, width / 2, height / 2)
    altitude = 0.5 * SIDE / math.tan(math.radians(FOV_DEG) / 2) + 0.5
    centre = torch.tensor([0.0, -altitude * math.tan(math.radians(20)), altitude])
    return camera, look_at(centre, torch.tensor([0.0, 0.0, 0.0]), up=torch.tensor([0.0, 1.0, 0.0]))


class PeakRSS:
    """Samples this process's resident set size in a thread; ``peak_mb`` above the level at start."""

    def __init__(self, interval: float = 0.002) -> None:
        self.interval = interval

    @staticmethod
    def rss() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    def __enter__(self) -> "PeakRSS":
        self.base = self.peak = self.rss()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self.rss())
            time.sleep(self.interval)

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self.rss())

    @property
    def peak_mb(self) -> float:
        return (self.peak - self.base) / 2**20


def build_renderer(name: str, options: list[str] = ()) -> Renderer:
    """The registered renderer ``name`` from its schema defaults and ``KEY=VALUE`` overrides."""
    from omegaconf import OmegaConf

    from lsgsfw.plugin import UnknownComponentError, get_registry

    registry = get_registry()
    try:
        defaults = OmegaConf.structured(registry.default_config("renderer", name))
    except UnknownComponentError as exc:
        raise SystemExit(f"benchmarks/render.py: {exc}") from None
    return registry.create("renderer", OmegaConf.merge(defaults, OmegaConf.from_dotlist(list(options))))


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}  # cpu: this process's CPU time (one thread: the
# time it ran, not the time it waited for a core on a shared machine)
clock = CLOCKS["wall"]


def run_times(fns: list, repeat: int) -> list[list[float]]:
    """Times in ms (``clock``) of each of ``fns``, ``repeat`` runs each after one warm-up (which also
    pays any compilation), interleaved: A, B, A, B, ..."""
    for fn in fns:
        fn()
    times = [[] for _ in fns]
    for _ in range(repeat):
        for fn, out in zip(fns, times):
            start = clock()
            fn()
            out.append(1000 * (clock() - start))
    return times


def view_workload(renderer: Renderer, scene: GaussianScene, camera: Camera, pose: torch.Tensor, gradient: str):
    """(forward, forward_backward, visible) closures rendering ``pose`` ``[4, 4]``; ``gradient``: pose | gaussians."""
    pose = pose.to(scene.dtype)
    with torch.no_grad():
        first = renderer.render(scene, camera, pose)
    target = (first.rgb * 0.9).detach()

    def forward() -> None:
        with torch.no_grad():
            renderer.render(scene, camera, pose)

    def forward_backward() -> None:
        if gradient == "pose":
            xi = torch.zeros(6, dtype=scene.dtype, requires_grad=True)
            out = renderer.render(scene, camera, apply_increment(xi, pose))
        else:
            leaves = {f: getattr(scene, f).detach().requires_grad_(True) for f in GAUSSIAN_FIELDS}
            out = renderer.render(dataclasses.replace(scene, **leaves), camera, pose)
        (out.rgb - target).abs().mean().backward()

    return forward, forward_backward, first.num_visible


def time_views(renderers: dict[str, Renderer], scene: GaussianScene, camera: Camera, pose: torch.Tensor, repeat: int,
               gradient: str = "pose") -> dict[str, dict]:
    """Per renderer: median forward and forward+backward ms, visible Gaussians and peak memory of one view.
    The renderers' runs are interleaved (see :func:`run_times`)."""
    work = {name: view_workload(r, scene, camera, pose, gradient) for name, r in renderers.items()}
    # peak memory from the first runs (later ones reuse the memory the allocator kept), timings
    # without the sampling thread, which would slow them down
    peaks = {}
    for name, (forward, forward_backward, _) in work.items():
        release_free_memory()  # the kept free memory of earlier configurations would hide this one's peak
        with PeakRSS() as mem:
            forward()
            forward_backward()
        peaks[name] = mem.peak_mb
    fwd = run_times([w[0] for w in work.values()], repeat)
    fwdbwd = run_times([w[1] for w in work.values()], repeat)
    return {
        name: {"visible": w[2], "fwd_ms": statistics.median(f), "fwdbwd_ms": statistics.median(fb), "peak_mb": peaks[name]}
        for (name, w), f, fb in zip(work.items(), fwd, fwdbwd)
    }


def time_view(renderer: Renderer, scene: GaussianScene, camera: Camera, pose: torch.Tensor, repeat: int,
              gradient: str = "pose") -> dict:
    """Median forward and forward+backward ms, visible Gaussians and peak memory of one view."""
    return time_views({"only": renderer}, scene, camera, pose, repeat, gradient)["only"]


def print_machine(argv: list[str]) -> None:
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"torch {torch.__version__} ({torch.get_num_threads()} threads), load average {load}")
    print(f"command: python benchmarks/render.py {' '.join(argv)}")


def build_renderers(args) -> dict[str, Renderer]:
    """``--compare`` names (options ``NAME.KEY=VALUE``) or the one ``--renderer`` (options ``KEY=VALUE``)."""
    if not args.compare:
        return {args.renderer: build_renderer(args.renderer, args.renderer_option)}
    options = {name: [] for name in args.compare}
    for option in args.renderer_option:
        name, _, rest = option.partition(".")
        if name not in options or not rest:
            raise SystemExit(f"benchmarks/render.py: with --compare, --renderer-option is NAME.KEY=VALUE with NAME in {args.compare}, got {option!r}")
        options[name].append(rest)
    return {name: build_renderer(name, options[name]) for name in args.compare}


def result_columns(results: dict[str, dict]) -> str:
    """``fwd  fwd+bwd`` per renderer, then each later renderer's forward+backward speed-up over the first."""
    cells = [f"{r['fwd_ms']:>9.1f} {r['fwdbwd_ms']:>11.1f}" for r in results.values()]
    first = next(iter(results.values()))["fwdbwd_ms"]
    cells += [f"{first / r['fwdbwd_ms']:>8.2f}x" for r in list(results.values())[1:]]
    return " ".join(cells)


def result_header(names: list[str]) -> str:
    cells = [f"{(name + ' fwd'):>9} {'fwd+bwd ms':>11}" for name in names]
    cells += [f"{('vs ' + names[0]):>9}" for _ in names[1:]]
    return " ".join(cells)


def run_table(args) -> None:
    renderers = build_renderers(args)
    names = list(renderers)
    sizes = [tuple(int(v) for v in s.lower().split("x")) for s in args.sizes]
    print(f"\nscene: procedural aerial map, SH 3, whole map in view; renderers {', '.join(names)}; "
          f"{args.gradient} gradient; median of {args.repeat} runs")
    header = f"{'image':>9} {'gaussians':>10} {'visible':>9} {result_header(names)} {'peak MB':>8}"
    print(header)
    print("-" * len(header))
    for count in args.counts:
        scene = aerial_scene(count, SIDE)
        for width, height in sizes:
            camera, pose = aerial_view(width, height)
            repeat = args.repeat if count < 10**6 else max(1, args.repeat // 2)
            results = time_views(renderers, scene, camera, pose, repeat, args.gradient)
            first = next(iter(results.values()))
            peak = max(r["peak_mb"] for r in results.values())
            print(f"{width:>4}x{height:<4} {count:>10} {first['visible']:>9} {result_columns(results)} {peak:>8.0f}", flush=True)
        del scene
    if args.scaling:
        print("\nmap-size check: same density, the camera sees the same patch (320x240)")
        camera, pose = aerial_view(320, 240)
        for count in args.map_size_counts:
            side = MAP_SIZE_CHECK_SIDE * math.sqrt(count / 100_000)
            unordered = aerial_scene(count, side)  # generated in random order, like a trainer's map
            for name, r in time_views(renderers, unordered, camera, pose, args.repeat, args.gradient).items():
                print(f"  map {count:>8} Gaussians, {name}: visible={r['visible']} fwd_ms={r['fwd_ms']:.1f} "
                      f"fwdbwd_ms={r['fwdbwd_ms']:.1f} peak_mb={r['peak_mb']:.0f}", flush=True)
            ordered = map_in_order(unordered, "morton")
            for name, renderer in renderers.items():  # pipeline.map_order: file against morton, interleaved
                work = [view_workload(renderer, scene, camera, pose, args.gradient) for scene in (unordered, ordered)]
                file_ms, morton_ms = (statistics.median(t) for t in run_times([w[1] for w in work], args.repeat))
                print(f"    {name}, pipeline.map_order file / morton (interleaved): fwdbwd_ms={file_ms:.1f} / "
                      f"{morton_ms:.1f} ({file_ms / morton_ms:.2f}x)", flush=True)


def run_ply(args) -> None:
    from lsgsfw.io.ply import read_ply

    if args.intrinsics is None or args.size is None or args.pose is None:
        raise SystemExit("benchmarks/render.py: --ply needs --pose, --intrinsics and --size")
    scene = read_ply(args.ply)
    camera = Camera.from_fxfycxcy(args.size[0], args.size[1], *args.intrinsics)
    pose = pose_from_qvec_tvec(args.pose[:4], args.pose[4:])
    results = time_views(build_renderers(args), scene, camera, pose, args.repeat, args.gradient)
    print(f"map: {args.ply} ({len(scene)} Gaussians, SH {scene.sh_degree}), {camera.width}x{camera.height}, "
          f"{args.gradient} gradient, median of {args.repeat} runs")
    for name, r in results.items():
        print(f"{name}: visible={r['visible']} fwd_ms={r['fwd_ms']:.2f} fwdbwd_ms={r['fwdbwd_ms']:.2f} peak_mb={r['peak_mb']:.0f}")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", nargs="+", default=["160x120", "320x240", "640x480"])
    parser.add_argument("--counts", nargs="+", type=int, default=[10_000, 100_000, 1_000_000])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--map-size-counts", nargs="+", type=int, default=[100_000, 1_000_000],
                        help="map sizes of the map-size check")
    parser.add_argument("--no-scaling", dest="scaling", action="store_false", help="skip the map-size check")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: default)")
    parser.add_argument("--allocator", choices=["keep", "default"], default="keep",
                        help="keep: glibc keeps freed memory, as the pipeline does (pipeline.allocator); default: libc defaults")
    parser.add_argument("--renderer", default="torch", help="registered renderer to time (see `lsgsfw plugins`)")
    parser.add_argument("--compare", nargs="+", metavar="NAME", help="time these renderers in the same run (speed-ups over the first)")
    parser.add_argument("--renderer-option", action="append", default=[], metavar="KEY=VALUE",
                        help="renderer config override (repeatable; NAME.KEY=VALUE with --compare)")
    parser.add_argument("--gradient", choices=["pose", "gaussians"], default="pose",
                        help="what forward+backward differentiates: the pose increment (refiner) or the Gaussians (trainer)")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall",
                        help="wall: elapsed time; cpu: the process's CPU time (with --threads 1, robust to other jobs)")
    parser.add_argument("--ply")
    parser.add_argument("--pose", type=float, nargs=7)
    parser.add_argument("--intrinsics", type=float, nargs=4)
    parser.add_argument("--size", type=int, nargs=2)
    args = parser.parse_args(argv)
    configure_process(args.threads, args.allocator)
    global clock
    clock = CLOCKS[args.clock]
    print_machine(argv)
    print(f"allocator: {args.allocator}, clock: {args.clock}")
    if args.ply:
        run_ply(args)
    else:
        run_table(args)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
