"""`lsgsfw report` on the folder layout a real Hydra multirun writes (multirun.yaml, <n>_<overrides>/.hydra)."""

import subprocess
import sys
import textwrap

from lsgsfw.commands.report import main as report_main

APP = textwrap.dedent(
    """
    from pathlib import Path
    import hydra
    from omegaconf import DictConfig
    from lsgsfw.eval.records import append_record

    @hydra.main(config_path=None, config_name=None, version_base="1.3")
    def app(cfg: DictConfig) -> None:
        out = Path(hydra.core.hydra_config.HydraConfig.get().runtime.output_dir)
        error = {"laplacian": 0.05, "none": 0.5}[cfg.mask]
        for index in range(4):
            if index % cfg.query.num_shards != cfg.query.shard:
                continue
            append_record(out / "results.jsonl", {
                "name": f"q{index}", "status": "ok", "error": None, "failed_stage": None,
                "phases": {"3": {"qvec": [1, 0, 0, 0], "tvec": [0, 0, 0],
                                 "rotation_error_deg": error * (1 + index % 2), "center_error": error}},
                "gt": {"qvec": [1, 0, 0, 0], "tvec": [0, 0, 0]}, "timings": {"total": 1.0},
                "refine_history": None, "metadata": {}, "diagnostics": {}})

    if __name__ == "__main__":
        app()
    """
)


def test_report_of_a_real_hydra_sweep_with_shards(tmp_path):
    script = tmp_path / "app.py"
    script.write_text(APP)
    sweep = tmp_path / "sweep"
    command = [sys.executable, str(script), "-m", "+mask=laplacian,none", "+query.shard=0,1", "+query.num_shards=2",
               f"hydra.sweep.dir={sweep}", "hydra.sweep.subdir=${hydra.job.num}_${hydra.job.override_dirname}"]
    completed = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr
    assert (sweep / "multirun.yaml").is_file()
    assert len(list(sweep.glob("*/results.jsonl"))) == 4
    assert report_main([str(sweep)]) == 0
    text = (sweep / "report.md").read_text()
    assert "| mask=laplacian | 100.00 | 100.00 | 50.00 |" in text  # q0, q2 at 0.05°, q1, q3 at 0.1° (not < 0.1)
    assert "| mask=none | 100.00 | 50.00 | 0.00 |" in text  # q1, q3 at exactly 1°: misses at (1°, 10m)
    assert text.count("| mask=") == 2 * 4  # one row per run in the overview, recall, median and runs tables
