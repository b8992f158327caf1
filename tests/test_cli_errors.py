"""Every command reports a user error as one line on stderr and exits with 2, before writing a run.

The cases are those a new user meets with a dataset of their own: a missing folder or map, a
malformed map or model, a corrupt image, a misspelt setting. The commands run in-process (as
`lsgsfw ...` would) on the tiny hand-made colmap folder; one subprocess checks the real exit status.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from lsgsfw.cli import main
from lsgsfw.errors import ConfigError, user_error_line
from lsgsfw.eval.records import load_records

sys.path.insert(0, str(Path(__file__).resolve().parent / "data"))
from colmap_layout import make_colmap_dataset  # noqa: E402 (the tiny hand-made colmap folder of tests/data)

FAST = ["pipeline.phases=1", "progress=false"]  # retrieval only: the runs that must succeed stay quick


@pytest.fixture(autouse=True)
def _isolated(tmp_path, monkeypatch):
    monkeypatch.setenv("LSGSFW_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("LSGSFW_DEBUG", raising=False)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    monkeypatch.setattr(sys, "argv", list(sys.argv))  # localize sets sys.argv for Hydra
    monkeypatch.chdir(tmp_path)


@pytest.fixture
def scene(tmp_path) -> Path:
    return make_colmap_dataset(tmp_path / "scene")


def localize(run_dir: Path, *overrides: str, fast: bool = True) -> int:
    return main(["localize", *(FAST if fast else ["progress=false"]), f"hydra.run.dir={run_dir}", *overrides])


def error_line(capsys) -> str:
    """The single line on stderr (the test fails when there are more, or a traceback)."""
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def assert_refused(run_dir: Path, code: int, capsys, *expected: str) -> str:
    line = error_line(capsys)
    assert code == 2, line
    for text in expected:
        assert text in line, line
    assert not (run_dir / "run_config.yaml").exists() and not (run_dir / "results.jsonl").exists()
    return line


class TestLocalizeDatasetErrors:
    def test_missing_dataset_root(self, tmp_path, capsys):
        missing = tmp_path / "nowhere"
        code = localize(tmp_path / "run", "dataset=colmap", f"dataset.root={missing}")
        line = assert_refused(tmp_path / "run", code, capsys, str(missing), "dataset.root")
        assert line.startswith("lsgsfw localize: ")

    def test_dataset_root_not_given(self, tmp_path, capsys):
        code = localize(tmp_path / "run", "dataset=colmap")
        assert_refused(tmp_path / "run", code, capsys, "dataset.root=DIR")

    def test_missing_map(self, tmp_path, capsys):
        root = make_colmap_dataset(tmp_path / "scene", write_map=False)
        code = localize(tmp_path / "run", "dataset=colmap", f"dataset.root={root}")
        assert_refused(tmp_path / "run", code, capsys, str(root / "map.ply"), "dataset.map")

    @pytest.mark.parametrize(
        "defect, expected",
        [
            (lambda text: "not a ply file\n", "not a valid PLY header"),
            (lambda text: text.replace("property float opacity\n", "property float opacity_renamed\n"), "missing 3DGS properties"),
            (lambda text: text[: len(text) * 2 // 3], "PLY"),
            (lambda text: text.replace(text.splitlines()[-1], " ".join(["nan"] * len(text.splitlines()[-1].split()))), "non-finite"),
        ],
        ids=["header", "missing-property", "truncated", "nan"],
    )
    def test_malformed_map(self, scene, tmp_path, capsys, defect, expected):
        from lsgsfw.io.ply import read_ply, write_ply

        write_ply(scene / "map.ply", read_ply(scene / "map.ply"), binary=False)
        text = (scene / "map.ply").read_text()
        (scene / "map.ply").write_text(defect(text))
        code = localize(tmp_path / "run", "dataset=colmap", f"dataset.root={scene}")
        assert_refused(tmp_path / "run", code, capsys, str(scene / "map.ply"), expected)

    def test_truncated_colmap_model(self, scene, tmp_path, capsys):
        images_bin = scene / "sparse" / "0" / "images.bin"
        images_bin.write_bytes(images_bin.read_bytes()[:-7])
        code = localize(tmp_path / "run", "dataset=colmap", f"dataset.root={scene}")
        assert_refused(tmp_path / "run", code, capsys, str(images_bin), "truncated")

    def test_malformed_text_model_names_the_line(self, tmp_path, capsys):
        root = make_colmap_dataset(tmp_path / "scene", ext=".txt")
        cameras = root / "sparse" / "0" / "cameras.txt"
        cameras.write_text(cameras.read_text().rstrip("\n").rsplit(" ", 2)[0] + "\n")  # parameters cut off
        code = localize(tmp_path / "run", "dataset=colmap", f"dataset.root={root}")
        assert_refused(tmp_path / "run", code, capsys, str(cameras), "line")


class TestCorruptDatabaseImage:
    def test_one_unreadable_view_is_skipped_with_a_warning(self, scene, tmp_path, capsys):
        # a database view (queries: 0, 3, 6), not the first of its camera (whose header gives the size)
        (scene / "images" / "frame_02.png").write_bytes(b"not an image")
        run_dir = tmp_path / "run"
        assert localize(run_dir, "dataset=colmap", f"dataset.root={scene}") == 0
        log = (run_dir / "lsgsfw.log").read_text()
        assert "database image skipped" in log and "frame_02.png" in log
        records = load_records(run_dir / "results.jsonl")
        assert len(records) == 3 and all(r["status"] == "ok" for r in records)
        hits = {hit["name"] for r in records for hit in r["diagnostics"]["retrieval"]}
        assert hits and "frame_02.png" not in hits

    def test_too_many_unreadable_views_refuse_the_run(self, scene, tmp_path, capsys):
        for name in ("frame_02.png", "frame_04.png"):
            (scene / "images" / name).write_bytes(b"\x89PNG broken")
        code = localize(tmp_path / "run", "dataset=colmap", f"dataset.root={scene}")
        assert_refused(tmp_path / "run", code, capsys, "2 of 4 database images", "frame_02.png", "frame_04.png")

    def test_the_image_that_gives_the_camera_size_is_named(self, scene, tmp_path, capsys):
        (scene / "images" / "frame_01.png").write_bytes(b"not an image")
        code = localize(tmp_path / "run", "dataset=colmap", f"dataset.root={scene}")
        assert_refused(tmp_path / "run", code, capsys, "frame_01.png", "unreadable image")


class TestSettings:
    """Choice-valued settings are refused with the valid values before the dataset is loaded:
    the dataset root given here does not exist, and the error is about the setting."""

    @pytest.mark.parametrize(
        "override, expected",
        [
            ("refiner.mask=lapalcian", ["refiner.mask", "laplacian, none, authors_variance"]),
            ("pipeline.allocator=fast", ["pipeline.allocator=fast", "valid: keep, default"]),
            ("pipeline.phases=4", ["pipeline.phases=4", "valid: 1, 2, 3"]),
            ("pipeline.device=tpu", ["pipeline.device=tpu", "valid: cpu, cuda"]),
            ("experiment=papper", ["experiment=papper", "paper", "no_mask"]),
            ("refiner=nope", ["refiner=nope", "available: laplacian"]),
            ("refiner.iters=3", ["refiner.iters", "did you mean iterations?"]),
            ("dataset.preset=huge", ["dataset.preset=huge", "tiny", "small"]),
            ("query.shard=3", ["query.shard=3", "query.num_shards=1"]),
            ("query.num_shards=0", ["query.num_shards=0", "must be >= 1"]),
            ("query.limit=-2", ["query.limit=-2", "must be >= 0"]),
            ("pipeline.refine_check_chi2=0", ["pipeline.refine_check_chi2=0.0", "must be > 0"]),
            ("pipeline.refine_check_at=phase2", ["pipeline.refine_check_at=phase2", "valid: refined, search"]),
        ],
    )
    def test_bad_value_is_refused_before_the_dataset_is_loaded(self, tmp_path, capsys, override, expected):
        dataset = [] if override.startswith("dataset.") else ["dataset=colmap", f"dataset.root={tmp_path / 'nowhere'}"]
        code = localize(tmp_path / "run", *dataset, override, fast=False)  # all three phases' stages are built
        line = assert_refused(tmp_path / "run", code, capsys, *expected)
        assert "_schema" not in line and "nowhere" not in line

    @pytest.mark.parametrize("variable", ["LSGSFW_DEBUG", "HYDRA_FULL_ERROR"])
    def test_debug_variable_shows_the_full_error(self, tmp_path, monkeypatch, variable):
        monkeypatch.setenv(variable, "1")
        with pytest.raises(ConfigError, match="refiner.mask"):
            localize(tmp_path / "run", "dataset=colmap", f"dataset.root={tmp_path}", "refiner.mask=lapalcian", fast=False)


def test_resume_retries_failed_queries_unless_told_not_to(scene, tmp_path, capsys):
    query = scene / "images" / "frame_03.png"
    good = query.read_bytes()
    query.write_bytes(b"corrupt")
    run_dir = tmp_path / "run"
    args = ["dataset=colmap", f"dataset.root={scene}"]
    assert localize(run_dir, *args) == 0
    assert {r["name"]: r["status"] for r in load_records(run_dir / "results.jsonl")}["frame_03.png"] == "failed"
    query.write_bytes(good)  # the user fixes the image and runs the same command again
    assert localize(run_dir, *args, "query.retry_failed=false") == 0
    assert {r["name"]: r["status"] for r in load_records(run_dir / "results.jsonl")}["frame_03.png"] == "failed"
    assert localize(run_dir, *args) == 0
    statuses = {r["name"]: r["status"] for r in load_records(run_dir / "results.jsonl")}
    assert statuses == {"frame_00.png": "ok", "frame_03.png": "ok", "frame_06.png": "ok"}


class TestOtherCommands:
    def test_render_on_a_bad_ply(self, tmp_path, capsys):
        bad = tmp_path / "map.ply"
        bad.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n2\n3\n")
        code = main(["render", str(bad), "--out", str(tmp_path / "r.png"), "--pose", "1", "0", "0", "0", "0", "0", "0",
                     "--intrinsics", "10", "10", "5", "5", "--size", "10", "10"])
        line = error_line(capsys)
        assert code == 2 and line.startswith("lsgsfw render: ") and str(bad) in line and "missing 3DGS properties" in line

    def test_render_usage_error_is_one_line(self, tmp_path, capsys):
        assert main(["render", str(tmp_path / "map.ply")]) == 2
        assert "--out" in error_line(capsys)

    def test_report_on_a_missing_folder(self, tmp_path, capsys):
        assert main(["report", str(tmp_path / "nowhere")]) == 2
        assert str(tmp_path / "nowhere") in error_line(capsys)

    def test_plugins_with_an_unknown_argument(self, capsys):
        assert main(["plugins", "--bogus"]) == 2
        assert "--bogus" in error_line(capsys)


class TestMissingExtras:
    def test_a_missing_package_gives_its_install_line(self):
        error = ModuleNotFoundError("No module named 'safetensors'", name="safetensors")
        assert "pip install 'lsgsfw[reloc3r]'" in user_error_line(error)

    def test_a_missing_launcher_gives_its_install_line(self):
        from hydra.errors import MissingConfigException

        error = MissingConfigException("Could not find 'hydra/launcher/joblib'", "hydra/launcher/joblib", ["basic"])
        assert "pip install 'lsgsfw[sweep]'" in user_error_line(error)

    def test_a_bug_is_not_a_user_error(self):
        assert user_error_line(KeyError("x")) is None
        assert user_error_line(ModuleNotFoundError("No module named 'numpyy'", name="numpyy")) is None


def test_the_command_line_exits_with_2_and_one_line(tmp_path):
    """The real process: exit status 2, one line, no traceback (LSGSFW_DEBUG=1: see TestSettings)."""
    missing = tmp_path / "nowhere"
    command = [sys.executable, "-m", "lsgsfw.cli", "localize", "dataset=colmap", f"dataset.root={missing}",
               f"hydra.run.dir={tmp_path / 'run'}"]
    env = {k: v for k, v in os.environ.items() if k not in ("LSGSFW_DEBUG", "HYDRA_FULL_ERROR")}
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == f"lsgsfw localize: {missing}: dataset folder not found (dataset.root)"


def test_the_pipeline_config_has_no_dead_image_size():
    from lsgsfw.config import PipelineConfig

    assert not hasattr(PipelineConfig(), "max_image_size")  # dead: dataset.max_image_size does it


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="checks the refusal on a machine without CUDA")
def test_cuda_on_a_machine_without_cuda_is_refused_at_start(tmp_path, capsys):
    code = localize(tmp_path / "run", "dataset=colmap", f"dataset.root={tmp_path / 'nowhere'}", "pipeline.device=cuda", "renderer=gsplat")
    assert_refused(tmp_path / "run", code, capsys, "pipeline.device=cuda: CUDA is not available on this machine", "pipeline.device=cpu")


def test_a_cpu_only_renderer_is_refused_on_cuda(tmp_path, capsys, monkeypatch):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)  # as on a GPU machine: the renderer is what is refused
    code = localize(tmp_path / "run", "dataset=colmap", f"dataset.root={tmp_path / 'nowhere'}", "pipeline.device=cuda")
    assert_refused(tmp_path / "run", code, capsys, "pipeline.device=cuda: renderer=compiled runs on cpu only", "renderer=gsplat")
