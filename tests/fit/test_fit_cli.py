"""`lsgsfw fit` in-process on a tiny COLMAP capture without a map: outputs, resume, and one-line errors."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from lsgsfw.cli import main
from lsgsfw.io.ply import read_ply

from fit_scenes import write_colmap_capture
from test_fit_trainer import NaNAfter

QUICK = ["progress=false", "fit.iterations=12", "fit.checkpoint_every=5", "fit.sh_degree=1", "fit.densify.strategy=none"]


@pytest.fixture(autouse=True)
def _isolated(tmp_path, monkeypatch):
    monkeypatch.setenv("LSGSFW_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("LSGSFW_DEBUG", raising=False)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    monkeypatch.setattr(sys, "argv", list(sys.argv))
    monkeypatch.chdir(tmp_path)


def fit(capture: Path, out: Path, *overrides: str) -> int:
    return main(["fit", "dataset=colmap", f"dataset.root={capture}", f"hydra.run.dir={out}", *QUICK, *overrides])


def error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.slow  # three / one whole fits through Hydra: 10-20 s of CPU
def test_fits_a_capture_without_a_map_and_resumes(tmp_path, capsys):
    capture = write_colmap_capture(tmp_path / "capture")
    out = tmp_path / "out"
    assert fit(capture, out) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == str(out / "map.ply")
    summary = json.loads((out / "fit_summary.json").read_text())
    assert summary["iterations"] == 12 and summary["init"] == "points"
    assert summary["num_database_views"] == 5 and summary["queries"]["count"] == 3  # every third frame is held out
    assert len(read_ply(out / "map.ply")) == summary["num_gaussians"]
    assert (out / "plots" / "fit_curves.png").is_file() and (out / "checkpoints" / "checkpoint.pt").is_file()
    assert not (capture / "map.ply").exists()

    assert fit(capture, out, "fit.iterations=15") == 2  # other settings: refused, not mixed
    assert "other settings (fit)" in error_line(capsys)
    assert fit(capture, out) == 0  # the finished run resumes at its end: nothing more to train
    assert json.loads((out / "fit_summary.json").read_text())["iterations"] == 12


@pytest.mark.slow  # three / one whole fits through Hydra: 10-20 s of CPU
def test_capture_without_points_uses_random_frustum_points(tmp_path, capsys):
    capture = write_colmap_capture(tmp_path / "capture", with_points=False)
    assert fit(capture, tmp_path / "out", "fit.init.num_random=200") == 0
    summary = json.loads((tmp_path / "out" / "fit_summary.json").read_text())
    assert summary["init"] == "random" and summary["num_gaussians"] == 200


def test_missing_images_are_one_line(tmp_path, capsys):
    capture = write_colmap_capture(tmp_path / "capture")
    for image in (capture / "images").iterdir():
        image.unlink()
    assert fit(capture, tmp_path / "out") == 2
    assert "image file(s) missing" in error_line(capsys)


def test_camera_model_that_cannot_be_undistorted_is_one_line(tmp_path, capsys):
    capture = write_colmap_capture(tmp_path / "capture", camera_model="FOV")
    assert fit(capture, tmp_path / "out") == 2
    line = error_line(capsys)
    assert "FOV" in line and "not supported" in line and "cameras.txt" in line


def test_nan_stops_with_the_iteration_and_keeps_the_last_good_checkpoint(tmp_path, capsys, monkeypatch):
    import lsgsfw.fit.run as run

    monkeypatch.setattr(run, "build_renderer", lambda cfg: NaNAfter(8))
    capture = write_colmap_capture(tmp_path / "capture")
    out = tmp_path / "out"
    assert fit(capture, out) == 2
    line = error_line(capsys)
    assert "non-finite loss at iteration 8" in line and "(iteration 5)" in line and str(out / "checkpoints" / "checkpoint.pt") in line
    import torch

    assert torch.load(out / "checkpoints" / "checkpoint.pt", weights_only=False)["trainer"]["iteration"] == 5
    assert not (out / "map.ply").exists()


def test_cfg_job_prints_the_fit_config(capsys):
    assert main(["fit", "dataset=colmap", "dataset.root=/nowhere", "--cfg", "job"]) == 0
    out = capsys.readouterr().out
    assert "map_required: false" in out and "densify:" in out and "strategy: adc" in out


def test_the_photo_world_fits_with_the_fit_commands_default_renderer(capsys):
    """The photo world's cached map is fitted as `lsgsfw fit` would fit it: the same renderer."""
    from omegaconf import OmegaConf

    from lsgsfw.data.photo_world.map_source import FIT_RENDERER

    assert main(["fit", "dataset=colmap", "dataset.root=/nowhere", "--cfg", "job"]) == 0
    assert OmegaConf.create(capsys.readouterr().out).renderer.name == FIT_RENDERER == "compiled"


def test_misspelt_choice_is_one_line(tmp_path, capsys):
    capture = write_colmap_capture(tmp_path / "capture")
    assert fit(capture, tmp_path / "out", "fit.densify.strategy=mcmcc") == 2
    assert "fit.densify.strategy=mcmcc" in error_line(capsys)


@pytest.mark.parametrize("override, expected", [
    ("fit.depth_weight=-1", "fit.depth_weight=-1"),
    ("fit.lr.means=nan", "fit.lr.means=nan: must be finite"),
    ("fit.lr.opacities=-0.1", "fit.lr.opacities=-0.1"),
    ("fit.ssim_weight=2", "fit.ssim_weight=2.0: must be in [0, 1]"),
    ("fit.densify.every=0", "fit.densify.every=0: must be at least 1"),
])
def test_a_bad_number_is_one_line(tmp_path, capsys, override, expected):
    capture = write_colmap_capture(tmp_path / "capture")
    assert fit(capture, tmp_path / "out", override) == 2
    assert expected in error_line(capsys)


@pytest.mark.slow  # three / one whole fits through Hydra: 10-20 s of CPU
def test_fits_a_transforms_json_capture_from_random_points(tmp_path, capsys):
    from lsgsfw.io.images import write_image
    from lsgsfw.io.transforms_json import write_transforms_json

    from fit_scenes import HELD_OUT_XY, TRAIN_XY, rendered_views

    views = rendered_views(TRAIN_XY + HELD_OUT_XY, "frame")
    capture = tmp_path / "nerf"
    for view in views:
        write_image(capture / view.name, view.image)
    write_transforms_json(capture / "transforms.json", views)
    out = tmp_path / "out"
    assert main(["fit", "dataset=transforms_json", f"dataset.root={capture}", f"hydra.run.dir={out}", *QUICK, "fit.init.num_random=100"]) == 0
    summary = json.loads((out / "fit_summary.json").read_text())
    assert summary["init"] == "random" and summary["queries"]["count"] == 3 and (out / "map.ply").is_file()


@pytest.mark.slow  # a whole (2-iteration) fit through Hydra with the triangulation: ~9 s
@pytest.mark.ci  # the only check that the command hands the photos to the initialisation
def test_a_textured_capture_without_points_starts_from_triangulated_points(tmp_path, capsys):
    import torch

    from lsgsfw.geometry import look_at
    from lsgsfw.io.images import write_image
    from lsgsfw.io.transforms_json import write_transforms_json
    from lsgsfw.testing import MockRenderer, tiny_camera
    from lsgsfw.types import View

    renderer, camera = MockRenderer(detail=True), tiny_camera(160, 120, fov_deg=60)  # a plane with corners for SIFT
    views = []
    for index in range(6):
        pose = look_at(torch.tensor([0.35 * index - 0.9, -1.2, 2.8]), torch.tensor([0.35 * index - 0.8, 0.6, 0.0]))
        views.append(View(f"frame_{index:02d}.png", camera, pose, image=renderer.render(None, camera, pose).rgb.float()))
    capture = tmp_path / "nerf"
    for view in views:
        write_image(capture / view.name, view.image)
    write_transforms_json(capture / "transforms.json", views)
    out = tmp_path / "out"
    assert main(["fit", "dataset=transforms_json", f"dataset.root={capture}", f"hydra.run.dir={out}", *QUICK,
                 "fit.iterations=2", "fit.init.min_triangulated=50"]) == 0
    summary = json.loads((out / "fit_summary.json").read_text())
    assert summary["init"] == "triangulated" and summary["num_gaussians"] >= 50
