"""`lsgsfw report` on sweep folders: labels from differing overrides, shard merge, config diffs."""

import json

import pytest

from lsgsfw.commands.report import main as report_main
from lsgsfw.eval.compare import collect_runs, parse_overrides
from lsgsfw.eval.records import append_record


def record(name, rot, center, phases=3, status="ok", challenging=False):
    """A record with the same errors in phases 1..``phases`` (a failed one keeps its completed phases)."""
    return {
        "name": name,
        "status": status,
        "error": None if status == "ok" else "boom",
        "failed_stage": None if status == "ok" else "search",
        "phases": {str(p): {"qvec": [1, 0, 0, 0], "tvec": [0, 0, 0], "rotation_error_deg": rot, "center_error": center}
                   for p in range(1, phases + 1)},
        "gt": {"qvec": [1, 0, 0, 0], "tvec": [0, 0, 0]},
        "timings": {"total": 1.0},
        "refine_history": None,
        "metadata": {"challenging": challenging},
        "diagnostics": {},
    }


def make_job(sweep, num, overrides, records, config=None):
    job = sweep / f"{num}_{','.join(overrides)}"
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    if config is not None:
        (job / "config.yaml").write_text(config)
    for r in records:
        append_record(job / "results.jsonl", r)
    return job


@pytest.fixture
def sweep(tmp_path):
    root = tmp_path / "multirun" / "2025-01-01_00-00-00"
    root.mkdir(parents=True)
    (root / "multirun.yaml").write_text("hydra:\n  mode: MULTIRUN\n")
    # sweep: -m experiment=paper,no_mask dataset.preset=tiny progress=false
    make_job(root, 0, ["experiment=paper", "dataset.preset=tiny", "progress=false"],
             [record("a", 0.05, 0.1), record("b", 0.05, 0.1), record("c", 0.5, 5.0, challenging=True)])
    make_job(root, 1, ["experiment=no_mask", "dataset.preset=tiny", "progress=false"],
             [record("a", 0.5, 0.5), record("b", 0.5, 5.0), record("c", 3.0, 30.0, challenging=True)])
    make_job(root, 2, ["experiment=phase1_only", "dataset.preset=tiny", "progress=false"],
             [record("a", 1.5, 15.0, phases=1), record("b", 0.0, 0.0, phases=0, status="failed"),
              record("c", 1.5, 15.0, phases=1, challenging=True)])
    return root


def test_parse_overrides():
    assert parse_overrides(["+a.b=1", "c=x,y", "~d", "++e=[1,2]"]) == {"a.b": "1", "c": "x,y", "d": "~", "e": "[1,2]"}
    with pytest.raises(ValueError, match="key=value"):
        parse_overrides(["nonsense"])


def test_labels_are_the_differing_overrides(sweep):
    groups = collect_runs([sweep])
    assert [g.method for g in groups] == ["experiment=paper", "experiment=no_mask", "experiment=phase1_only"]
    assert len({g.scene for g in groups}) == 1


def test_sweep_report_table(sweep, capsys):
    assert report_main([str(sweep)]) == 0
    printed = capsys.readouterr().out
    text = (sweep / "report.md").read_text()
    assert "| Method | 2°/20m | 1°/10m | 0.1°/0.2m |" in text
    assert "| experiment=paper | 100.00 | 100.00 | 66.67 |" in text
    assert "| experiment=no_mask | 66.67 | 66.67 | 0.00 |" in text
    assert "| experiment=phase1_only | 66.67 | 0.00 | 0.00 |" in text  # the failed query is a miss
    assert "| experiment=paper | 0.0500° / 0.1000m |" in text
    # challenging subset in the mask-table layout: Scene (N) | Method | Rot | Trans
    assert "| dataset.preset=tiny (1) | experiment=paper | 0.5000 | 5.0000 |" in text
    assert "| experiment=no_mask | 3.0000 | 30.0000 |" in text
    # stdout: one overview table, one row per run
    printed_rows = [line for line in printed.splitlines() if line.startswith("| experiment=")]
    assert printed_rows == [
        "| experiment=paper | 100.00 | 100.00 | 66.67 | 0.0500 | 0.1000 | 3 | 0 |",
        "| experiment=no_mask | 66.67 | 66.67 | 0.00 | 0.5000 | 5.0000 | 3 | 0 |",
        "| experiment=phase1_only | 66.67 | 0.00 | 0.00 | 1.5000 | 15.0000 | 3 | 1 |",
    ]
    assert "## Overview (final phase)" in text and printed_rows[0] in text
    assert "pass rate vs iteration" not in text  # no refine_history in these records
    data = json.loads((sweep / "comparison.json").read_text())
    assert [row["method"] for row in data["rows"]] == ["experiment=paper", "experiment=no_mask", "experiment=phase1_only"]
    assert data["rows"][2]["summary"]["counts"]["failed"] == 1


def test_sweep_report_plots_pass_rate_curves(tmp_path):
    root = tmp_path / "sweep"
    for num, mask in enumerate(("laplacian", "none")):
        r = record("a", 0.05, 0.1)
        r["refine_history"] = {"rotation_error_deg": [1.0, 0.05], "center_error": [1.0, 0.1 if mask == "laplacian" else 1.0]}
        make_job(root, num, [f"refiner.mask={mask}"], [r])
    assert report_main([str(root)]) == 0
    assert (root / "plots" / "pass_rate.png").is_file()
    assert "(plots/pass_rate.png)" in (root / "report.md").read_text()


def test_two_factor_sweep_labels(tmp_path):
    root = tmp_path / "sweep"
    combos = [("laplacian", "true"), ("laplacian", "false"), ("none", "true"), ("none", "false")]
    for num, (mask, aug) in enumerate(combos):
        make_job(root, num, [f"refiner.mask={mask}", f"retriever.db_augmentation={aug}", "dataset.preset=tiny"],
                 [record("a", 0.01 * (num + 1), 0.01)])
    groups = collect_runs([root])
    assert [g.method for g in groups] == [
        "refiner.mask=laplacian, retriever.db_augmentation=true",
        "refiner.mask=laplacian, retriever.db_augmentation=false",
        "refiner.mask=none, retriever.db_augmentation=true",
        "refiner.mask=none, retriever.db_augmentation=false",
    ]


def test_dataset_overrides_become_scene_columns(tmp_path):
    root = tmp_path / "sweep"
    num = 0
    for preset in ("tiny", "small"):
        for experiment, rot in (("paper", 0.05), ("no_mask", 0.5)):
            make_job(root, num, [f"experiment={experiment}", f"dataset.preset={preset}"], [record("a", rot, 0.1)])
            num += 1
    assert report_main([str(root)]) == 0
    text = (root / "report.md").read_text()
    assert "| Method | dataset.preset=tiny 2°/20m |" in text
    assert "| experiment=paper | 100.00 | 100.00 | 100.00 | 100.00 | 100.00 | 100.00 |" in text
    assert "| experiment=no_mask | 100.00 | 100.00 | 0.00 | 100.00 | 100.00 | 0.00 |" in text


def test_shards_are_merged_into_one_row(tmp_path):
    root = tmp_path / "sweep"
    for experiment_num, experiment in enumerate(("paper", "no_mask")):
        for shard in range(2):
            names = ["a", "c"] if shard == 0 else ["b", "d"]
            make_job(root, 2 * experiment_num + shard,
                     [f"experiment={experiment}", f"query.shard={shard}", "query.num_shards=2"],
                     [record(n, 0.05 if experiment == "paper" else 0.5, 0.1) for n in names])
    groups = collect_runs([root])
    assert [g.method for g in groups] == ["experiment=paper", "experiment=no_mask"]
    assert [sorted(r["name"] for r in g.records) for g in groups] == [["a", "b", "c", "d"]] * 2
    assert [len(g.folders) for g in groups] == [2, 2]


def test_shards_of_a_single_run_give_one_report(tmp_path, capsys):
    root = tmp_path / "sweep"
    for shard in range(3):
        make_job(root, shard, [f"query.shard={shard}", "query.num_shards=3"], [record(f"q{shard}", 0.05, 0.1)])
    assert report_main([str(root)]) == 0
    summary = json.loads((root / "summary.json").read_text())
    assert summary["counts"]["total"] == 3
    assert "| Phase 1+2+3 | 100.00 | 100.00 | 100.00 |" in (root / "report.md").read_text()


def test_labels_from_config_diff_without_overrides(tmp_path):
    runs = []
    for mask, shard in (("laplacian", 0), ("laplacian", 1), ("none", 0)):
        run = tmp_path / f"run_{mask}_{shard}"
        run.mkdir()
        (run / "config.yaml").write_text(
            f"refiner:\n  name: laplacian\n  mask: {mask}\nquery:\n  shard: {shard}\n  num_shards: 2\n"
            f"output_dir: {run}\ndataset:\n  name: synthetic_uav\n  preset: tiny\n"
        )
        append_record(run / "results.jsonl", record(f"q{shard}", 0.05, 0.1))
        runs.append(str(run))
    groups = collect_runs(runs)
    assert [g.method for g in groups] == ["refiner.mask=laplacian", "refiner.mask=none"]
    assert [g.scene for g in groups] == ["synthetic_uav/tiny"] * 2
    assert [len(g.records) for g in groups] == [2, 1]
    out = tmp_path / "cmp"
    assert report_main([*runs, "--out", str(out)]) == 0
    assert "| refiner.mask=none |" in (out / "report.md").read_text()


def test_failed_job_without_results_is_a_row(sweep):
    job = sweep / "3_experiment=broken,dataset.preset=tiny,progress=false"
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text("- experiment=broken\n- dataset.preset=tiny\n- progress=false\n")
    assert report_main([str(sweep)]) == 0
    text = (sweep / "report.md").read_text()
    assert "| experiment=broken | – | – | – |" in text
    assert "job failed before its first query" in text


def test_single_run_report_rewrites_summary_and_report(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    for r in (record("a", 0.05, 0.1), record("b", 1.5, 15.0)):
        append_record(run / "results.jsonl", r)
    (run / "config.yaml").write_text("eval:\n  thresholds: [[2, 20], [0.1, 0.2]]\n  pass_threshold: [0.1, 0.2]\n")
    assert report_main([str(run)]) == 0
    summary = json.loads((run / "summary.json").read_text())
    assert summary["thresholds"] == [[2.0, 20.0], [0.1, 0.2]]
    text = (run / "report.md").read_text()
    assert "| Method | 2°/20m | 0.1°/0.2m |" in text
    assert "| Phase 1+2+3 | 100.00 | 50.00 |" in text
    assert "| Phase 1 | 100.00 | 50.00 |" in capsys.readouterr().out


def test_report_on_a_folder_without_runs_fails_clearly(tmp_path, capsys):
    assert report_main([str(tmp_path)]) == 2
    assert "no run folder" in capsys.readouterr().err


def test_thresholds_from_hydra_config_when_run_config_has_no_eval(tmp_path):
    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    (run / "run_config.yaml").write_text("seed: 0\n")
    (run / ".hydra" / "config.yaml").write_text("eval:\n  thresholds: [[5, 50]]\n  pass_threshold: [1, 1]\n")
    append_record(run / "results.jsonl", record("a", 0.05, 0.1))
    assert report_main([str(run)]) == 0
    assert json.loads((run / "summary.json").read_text())["thresholds"] == [[5.0, 50.0]]


def test_bad_overrides_file_is_named(tmp_path, capsys):
    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "overrides.yaml").write_text("a: [\n")
    assert report_main([str(run)]) == 2
    assert "overrides.yaml" in capsys.readouterr().err
