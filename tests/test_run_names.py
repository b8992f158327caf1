"""Run folders: Hydra's override_dirname, except that a path value becomes its last part and a hash."""

import subprocess
import sys

from hydra import compose, initialize_config_module

from lsgsfw.cli import prepare_hydra
from lsgsfw.run_names import run_name, shorten_path_value


def composed_run_dir(overrides):
    prepare_hydra()
    with initialize_config_module("lsgsfw_conf", version_base="1.3"):
        cfg = compose("config", overrides=overrides, return_hydra_config=True)
        return cfg.hydra.run.dir, cfg.hydra.job.override_dirname


def test_a_path_value_becomes_its_last_part_and_a_hash():
    short = shorten_path_value("dataset.root=/data/scenes/garden/")
    assert short.startswith("dataset.root=garden-") and "/" not in short
    assert shorten_path_value("dataset.root=/other/garden") != short  # same last part, another scene
    assert shorten_path_value("dataset.root=/data/scenes/garden/") == short  # deterministic: resumes
    assert shorten_path_value(r"dataset.map=C:\maps\map.ply").startswith("dataset.map=map.ply-")


def test_without_paths_the_name_is_hydras_override_dirname():
    run_dir, dirname = composed_run_dir(["dataset.preset=tiny", "refiner.mask=none", "progress=false"])
    assert dirname == "dataset.preset=tiny,refiner.mask=none"
    assert run_dir == f"outputs/default_synthetic_uav/{dirname}"
    assert run_name(["b=2", "a=1", "progress=false", "+c=3"], ["progress"]) == "+c=3,a=1,b=2"


def test_run_folder_of_a_path_override_is_one_readable_folder(tmp_path):
    run_dir, _ = composed_run_dir(["dataset=colmap", "dataset.root=/data/scenes/garden", "progress=false"])
    assert run_dir == "outputs/default_colmap/" + run_name(["dataset.root=/data/scenes/garden", "dataset=colmap"])
    assert run_dir.count("/") == 2 and "garden-" in run_dir
    # the command line and a sweep name their folders the same way (the resolver is registered there too)
    command = [sys.executable, "-m", "lsgsfw", "localize", "-m", "dataset=colmap", "dataset.root=/missing/a/garden,/missing/b/garden"]
    subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    jobs = sorted(p.name for p in (tmp_path / "multirun" / "colmap").iterdir() if p.is_dir())
    assert jobs == [f"0_{run_name(['dataset=colmap', 'dataset.root=/missing/a/garden'])}",
                    f"1_{run_name(['dataset=colmap', 'dataset.root=/missing/b/garden'])}"]
