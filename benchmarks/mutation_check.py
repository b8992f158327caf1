"""Do the tests catch what they should? Apply deliberate breaks to a copy of the source, one at a time.

Each break below is a plausible bug that once passed the fast tests (issue 17). For each one the
script edits a temporary copy of the repository (never the checkout itself), runs the tests meant
to catch it with pytest, and reports ``caught`` (the tests failed) or ``NOT caught``. Before any
break it runs the same tests on the unmodified copy: they must pass, or a "caught" means nothing.
Exit code 0 only when the unmodified tests pass and every break is caught.

The copy holds the checkout's tracked and untracked-but-not-ignored files as they are on disk
(``--ref REV``: the files of a commit instead). An editable install maps ``lsgsfw_plugins`` to
``<checkout>/plugins``, so the copy's packages are put first on ``PYTHONPATH`` under their import
names; the script checks that the tests import the copy.

    python benchmarks/mutation_check.py [--ref REV] [--only NAME ...] [--keep]
"""

from __future__ import annotations

import argparse
import io
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# import name -> folder in the repository (pyproject's package-dir)
PACKAGE_DIRS = {"lsgsfw": "lsgsfw", "lsgsfw_plugins": "plugins", "lsgsfw_conf": "conf"}


@dataclass(frozen=True)
class Break:
    """One deliberate bug: text replacements (each ``old`` must occur exactly once in its file) and
    the pytest node ids that must fail with it."""

    name: str
    description: str
    edits: tuple[tuple[str, str, str], ...]  # (path, old, new)
    tests: tuple[str, ...]


REFINE_TEST = "tests/plugins/refine_laplacian/test_refine_laplacian.py::test_trajectory_does_not_depend_on_the_world_frame"
PIXEL_CENTRE_TEST = "tests/plugins/renderer_torch/test_renderer_torch_pixel_centres.py"
REPROJECTION_TEST = "tests/eval/test_eval_reprojection.py"

BREAKS = (
    Break(
        "refiner_increment_side",
        "refine_laplacian applies the increment on the world side, cam_from_world @ exp(xi), both pivots",
        (
            ("plugins/refine_laplacian/pose_parameters.py", "return make_pose(rotation, pivot - rotation @ pivot + rho) @ self.init",
             "return self.init @ make_pose(rotation, pivot - rotation @ pivot + rho)"),
            ("plugins/refine_laplacian/pose_parameters.py", "return apply_increment(torch.cat([rho, phi]), self.init)",
             "return self.init @ apply_increment(torch.cat([rho, phi]), torch.eye(4, dtype=self.init.dtype))"),
        ),
        (REFINE_TEST,),
    ),
    Break(
        "colmap_text_quaternion_order",
        "images.txt read and written as QX QY QZ QW (xyzw) instead of QW QX QY QZ",
        (
            ("lsgsfw/io/colmap.py", "qvec=np.array(fields[1:5], dtype=np.float64),",
             "qvec=np.array([fields[4], *fields[1:4]], dtype=np.float64),"),
            ("lsgsfw/io/colmap.py", "(*im.qvec, *im.tvec)", "(*im.qvec[1:], im.qvec[0], *im.tvec)"),
        ),
        (
            "tests/io/test_io_colmap.py::test_images_text_hand_written_line_reads_as_wxyz",
            "tests/io/test_io_colmap.py::test_images_text_writer_produces_the_hand_written_lines",
        ),
    ),
    Break(
        "recall_rotation_threshold",
        "recall counts a rotation error equal to the threshold as a hit (<= instead of <)",
        (("lsgsfw/eval/metrics.py", "rot_deg < rot_thr_deg", "rot_deg <= rot_thr_deg"),),
        ("tests/eval/test_eval_metrics.py::test_recall_rotation_threshold_is_strict",),
    ),
    Break(
        "alpha_clamp",
        "the fast renderer clamps alpha at 0.999 instead of 0.99 (the reference keeps 0.99)",
        (("plugins/renderer_torch/composite.py", "ALPHA_MAX = 0.99\n", "ALPHA_MAX = 0.999\n"),),
        ("tests/plugins/renderer_torch/test_renderer_torch_vs_reference.py::test_saturated_edge_cases_match_reference",),
    ),
    Break(
        "relpose_opencv_inverted",
        "relpose_opencv returns ref_from_query instead of query_from_ref",
        (("plugins/relpose_opencv/relpose.py", "query_from_ref=self._pose(model.rotation, model.translation),",
          "query_from_ref=torch.linalg.inv(self._pose(model.rotation, model.translation)),"),),
        ("tests/plugins/relpose_opencv/test_relpose_opencv.py::test_estimate_returns_query_from_ref_with_its_translation",),
    ),
    Break(
        "relpose_opencv_translation_sign",
        "relpose_opencv returns the right rotation with the opposite translation",
        (("plugins/relpose_opencv/relpose.py", "query_from_ref=self._pose(model.rotation, model.translation),",
          "query_from_ref=self._pose(model.rotation, -model.translation),"),),
        ("tests/plugins/relpose_opencv/test_relpose_opencv.py::test_estimate_returns_query_from_ref_with_its_translation",),
    ),
    Break(
        "pixel_centres_at_integers",
        "pixel centres at integer coordinates in the fast renderer, its projection twin and reference.py (so all still agree)",
        (
            # a mean half a pixel further on is the same as sampling at integer pixel coordinates
            ("plugins/renderer_torch/ewa.py", "means2d = torch.stack([fx * ux_raw + cx, fy * uy_raw + cy])",
             "means2d = torch.stack([fx * ux_raw + cx + 0.5, fy * uy_raw + cy + 0.5])"),
            ("plugins/renderer_torch/ewa.py", "return torch.stack([fx * x / z + cx, fy * y / z + cy]), conics",
             "return torch.stack([fx * x / z + cx + 0.5, fy * y / z + cy + 0.5]), conics"),
            ("plugins/renderer_torch/reference.py",
             "torch.arange(H, dtype=dtype) + 0.5, torch.arange(W, dtype=dtype) + 0.5",
             "torch.arange(H, dtype=dtype), torch.arange(W, dtype=dtype)"),
        ),
        (PIXEL_CENTRE_TEST,),
    ),
    Break(
        "pixel_ray_focal_swap",
        "pixel_ray_world divides x by fy and y by fx (invisible at the centre of a camera with fx = fy)",
        (("plugins/search_photometric/paper_search.py", "K_inv = torch.linalg.inv(camera.K)\n",
          "K_inv = torch.linalg.inv(camera.K)\n    K_inv[0, 0], K_inv[1, 1] = K_inv[1, 1].clone(), K_inv[0, 0].clone()\n"),),
        ("tests/plugins/search_photometric/test_search_photometric_rays.py",),
    ),
    Break(
        "reprojection_pixel_corners",
        "the reprojection-equivalent error lifts the true view's surface at pixel corners, not centres",
        (("lsgsfw/eval/reprojection.py", "pixels = torch.stack([cols.double() + 0.5, rows.double() + 0.5], -1)",
          "pixels = torch.stack([cols.double(), rows.double()], -1)"),),
        (REPROJECTION_TEST,),
    ),
    Break(
        "reprojection_depth_as_range",
        "the reprojection-equivalent error takes the expected depth (z) for the distance along the ray",
        (("lsgsfw/eval/reprojection.py", "return pixels, pixel_ray_camera(pixels, camera) * depth[rows, cols][:, None]",
          "rays = pixel_ray_camera(pixels, camera)\n    return pixels, rays / rays.norm(dim=-1, keepdim=True) * depth[rows, cols][:, None]"),),
        (REPROJECTION_TEST,),
    ),
    Break(
        "compositing_stop_when_used",
        "the compiled forward records a pixel's stop at every fragment it uses, not at the one that ends it",
        (("plugins/renderer_compiled/raster_kernels.py", "st[F_STOP + j] = stop - (stop - k_real) * (one if ends else zero)",
          "st[F_STOP + j] = stop - (stop - k_real) * (one if use else zero)"),),
        ("tests/plugins/renderer_compiled/test_renderer_compiled_vs_reference.py",),
    ),
    Break(
        "reference_visibility_inverted",
        "the reference mask counts as seen the points behind the map's surface in the photo's view",
        (("plugins/refine_laplacian/reference_photos.py", "inside = inside & (z <= surface * (1.0 + tolerance))",
          "inside = inside & (z >= surface * (1.0 + tolerance))"),),
        ("tests/plugins/refine_laplacian/test_refine_laplacian_reference_photos.py",),
    ),
    Break(
        "wanted_tiles_shifted",
        "render(pixels=) composites the tiles one to the right of those holding a wanted pixel",
        (("plugins/renderer_compiled/raster_kernels.py", "if needed_tiles[tile] and _touches(",
          "if needed_tiles[tile - 1 if tile > 0 else 0] and _touches("),),
        ("tests/plugins/renderer_compiled/test_renderer_compiled_contract.py",),
    ),
    Break(
        "refiner_mask_pixels_shrunk",
        "the refiner hands the renderer the mask's pixels of every second column only, not all it reads",
        (("plugins/refine_laplacian/refiner.py", "start.wanted = start.weights.weights > 0",
          "start.wanted = (start.weights.weights > 0) & (torch.arange(start.weights.weights.shape[-1]) % 2 == 0)"),),
        ("tests/plugins/refine_laplacian/test_refine_laplacian.py",),
    ),
    Break(
        "map_adaptation_opacity_frozen",
        "the map adaptation steps the colours only: the opacity logits' group gets a learning rate of zero",
        (("plugins/refine_laplacian/map_adaptation.py", '{"params": [opacity_logits], "lr": opacity_lr}',
          '{"params": [opacity_logits], "lr": 0.0 * opacity_lr}'),),
        ("tests/plugins/refine_laplacian/test_refine_laplacian_map_adaptation.py",),
    ),
    Break(
        "map_adaptation_photo_rotation_stuck",
        "with adapt_map_photos_per_step, every step renders the same first photos instead of taking them in turn",
        (("plugins/refine_laplacian/map_adaptation.py", "chosen = [(step * per_step + i) % len(photos) for i in range(per_step)]",
          "chosen = [i % len(photos) for i in range(per_step)]"),),
        ("tests/plugins/refine_laplacian/test_refine_laplacian_map_adaptation.py",),
    ),
    Break(
        "map_adaptation_check_on_the_steps_photos",
        "the adaptation's check compares the current step's photos' loss with the first step's, other photos than its own",
        (("plugins/refine_laplacian/map_adaptation.py", 'value = info["last_loss"] = sum(latest.values()) / len(latest)',
          'value = info["last_loss"] = float(loss.detach())'),),
        ("tests/plugins/refine_laplacian/test_refine_laplacian_map_adaptation.py",),
    ),
    Break(
        "query_limit_negative_accepted",
        "a negative query.limit is taken as a slice from the end instead of being refused",
        (("lsgsfw/pipeline.py", "    if limit is not None and limit < 0:", "    if False:"),),
        ("tests/test_cli_errors.py",),
    ),
    Break(
        "colmap_pose_not_checked",
        "a COLMAP image with a NaN or zero-quaternion pose is read as it is (a NaN pose downstream)",
        (("lsgsfw/io/colmap.py", "if not (np.isfinite(image.qvec).all() and np.isfinite(image.tvec).all() and np.linalg.norm(image.qvec) > 1e-12):",
          "if False:"),),
        ("tests/io/test_io_colmap.py",),
    ),
    Break(
        "query_list_duplicates_accepted",
        "an hloc query list that names a query twice is read as it is (the second result overwrites the first)",
        (("lsgsfw/io/query_list.py", "            if name in first_line:", "            if False:"),),
        ("tests/io/test_io_query_list.py",),
    ),
    Break(
        "view_culling_reach_too_short",
        "the view test takes a Gaussian's reach as 2 standard deviations, where alpha is still above 1/255",
        (("lsgsfw/view_culling.py", "REACH_SIGMAS = 3.5 ", "REACH_SIGMAS = 2.0 "),),
        ("tests/test_view_culling.py",),
    ),
    Break(
        "view_neighbourhood_ignores_the_apex",
        "a view counts as inside the neighbourhood whenever its frustum's directions are, wherever its camera is",
        (("lsgsfw/view_culling.py", "if bool((self.normals @ apex < 0).any()) or bool(", "if bool("),),
        ("tests/test_view_culling.py", "tests/plugins/refine_laplacian/test_refine_laplacian.py"),
    ),
)


def machine() -> str:
    """One line: host, OS, CPU count, Python and torch versions."""
    try:
        import torch

        torch_version = torch.__version__
    except ImportError:
        torch_version = "not installed"
    return (f"{platform.node()} | {platform.platform()} | {os.cpu_count()} CPUs | Python {platform.python_version()}"
            f" | torch {torch_version}")


def export_working_tree(destination: Path) -> None:
    """Copy the checkout's tracked and untracked-but-not-ignored files, as they are on disk."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO, check=True, capture_output=True
    ).stdout.decode().split("\0")
    for relative in filter(None, listed):
        source = REPO / relative
        if source.is_file():  # deleted but still tracked files are skipped
            target = destination / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)


def export_commit(destination: Path, ref: str) -> None:
    """The files of commit ``ref`` (``git archive``; the checkout and its index are untouched)."""
    archive = subprocess.run(["git", "archive", "--format=tar", ref], cwd=REPO, check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(destination, filter="data")


def import_shim(copy: Path) -> Path:
    """A folder with the copy's packages under their import names, to put first on PYTHONPATH."""
    shim = copy / ".mutation_imports"
    shim.mkdir()
    for name, folder in PACKAGE_DIRS.items():
        (shim / name).symlink_to(copy / folder, target_is_directory=True)
    return shim


def test_environment(shim: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(shim), *filter(None, [env.get("PYTHONPATH")])])
    env["PYTHONDONTWRITEBYTECODE"] = "1"  # a restored file must never be shadowed by the break's bytecode
    return env


def check_imports_from_copy(copy: Path, env: dict[str, str]) -> None:
    code = "import lsgsfw, lsgsfw_plugins, lsgsfw_conf; print(lsgsfw.__file__, lsgsfw_plugins.__file__, lsgsfw_conf.__file__)"
    paths = subprocess.run([sys.executable, "-c", code], cwd=copy, env=env, check=True, capture_output=True, text=True).stdout.split()
    outside = [p for p in paths if not Path(p).resolve().is_relative_to(copy.resolve())]
    if outside:
        raise SystemExit(f"the tests would import the checkout, not the copy: {outside}")


@dataclass
class PytestRun:
    passed: bool
    seconds: float
    summary: str  # pytest's last line, e.g. "2 failed in 4.50s"
    failed: list[str]  # the "FAILED node - reason" lines


def run_tests(copy: Path, env: dict[str, str], tests: tuple[str, ...]) -> PytestRun:
    """pytest on ``tests`` in the copy (all of them: the report shows which ones catch the break)."""
    command = [sys.executable, "-m", "pytest", "-q", "-rf", "-p", "no:cacheprovider", *tests]
    start = time.perf_counter()
    result = subprocess.run(command, cwd=copy, env=env, capture_output=True, text=True)
    lines = (result.stdout + result.stderr).strip().splitlines()
    failed = [line[len("FAILED "):] for line in lines if line.startswith("FAILED ")]
    return PytestRun(result.returncode == 0, time.perf_counter() - start, lines[-1] if lines else "", failed)


def apply_edits(copy: Path, edits: tuple[tuple[str, str, str], ...]) -> dict[Path, str]:
    """Apply the replacements; return the original text of each edited file. A replacement whose
    ``old`` text does not occur exactly once means the code moved on: the break must be updated."""
    originals: dict[Path, str] = {}
    for relative, old, new in edits:
        path = copy / relative
        text = path.read_text(encoding="utf-8")
        originals.setdefault(path, text)
        count = text.count(old)
        if count != 1:
            restore(originals)
            raise LookupError(f"{relative}: {old!r} occurs {count} times (expected once); update this break")
        path.write_text(text.replace(old, new), encoding="utf-8")
    return originals


def restore(originals: dict[Path, str]) -> None:
    for path, text in originals.items():
        path.write_text(text, encoding="utf-8")


def check_break(copy: Path, env: dict[str, str], brk: Break) -> str:
    """``caught``, ``NOT caught`` or ``stale`` (the break no longer applies) for one break."""
    try:
        originals = apply_edits(copy, brk.edits)
    except LookupError as error:
        print(f"  stale: {error}")
        return "stale"
    try:
        run = run_tests(copy, env, brk.tests)
    finally:
        restore(originals)
    verdict = "NOT caught" if run.passed else "caught"
    print(f"  {verdict} ({run.seconds:.1f} s): {run.summary.strip('= ')}")
    for line in run.failed:
        print(f"    {line[:160]}")
    return verdict


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ref", help="check the files of this commit instead of the working tree")
    parser.add_argument("--only", nargs="+", choices=[b.name for b in BREAKS], help="check only these breaks")
    parser.add_argument("--keep", action="store_true", help="keep the temporary copy (its path is printed)")
    args = parser.parse_args(argv)
    breaks = [b for b in BREAKS if not args.only or b.name in args.only]

    print(f"machine: {machine()}")
    print(f"command: {shlex.join([sys.executable, *sys.argv])}")
    copy = Path(tempfile.mkdtemp(prefix="lsgsfw-mutation-"))
    try:
        if args.ref:
            export_commit(copy, args.ref)
        else:
            export_working_tree(copy)
        print(f"source: {'commit ' + args.ref if args.ref else 'working tree of ' + str(REPO)}, copied to {copy}")
        env = test_environment(import_shim(copy))
        check_imports_from_copy(copy, env)

        all_tests = tuple(dict.fromkeys(t for b in breaks for t in b.tests))
        run = run_tests(copy, env, all_tests)
        print(f"unmodified code: {run.summary.strip('= ')} ({'pass' if run.passed else 'FAIL'}, {run.seconds:.1f} s)")
        if not run.passed:
            print("\n".join(f"  {line}" for line in run.failed) or "  (no FAILED lines: see pytest's output)")
            return 1

        verdicts = {}
        for brk in breaks:
            print(f"{brk.name}: {brk.description}")
            verdicts[brk.name] = check_break(copy, env, brk)
        width = max(len(name) for name in verdicts)
        print("\nsummary:")
        for name, verdict in verdicts.items():
            print(f"  {name:<{width}}  {verdict}")
        missed = [name for name, verdict in verdicts.items() if verdict != "caught"]
        print(f"{len(verdicts) - len(missed)}/{len(verdicts)} breaks caught")
        return 1 if missed else 0
    finally:
        if args.keep:
            print(f"kept {copy}")
        else:
            shutil.rmtree(copy, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
