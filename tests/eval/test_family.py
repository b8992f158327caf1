"""Family tables: pooling seeds into dev / report, recall with failures, the flag's precision / recall."""

from __future__ import annotations

import math

import pytest

from lsgsfw.eval.family import collect_family, family_table, flag_quality, medians, recall
from lsgsfw.eval.records import append_record


def _record(name: str, rotation: float, center: float, flagged: bool = False, status: str = "ok") -> dict:
    phases = {} if status != "ok" else {"3": {"qvec": [1, 0, 0, 0], "tvec": [0, 0, 0], "rotation_error_deg": rotation, "center_error": center}}
    return {"name": name, "status": status, "phases": phases, "diagnostics": {"believed_failed": flagged}, "timings": {"total": 1.0}}


def test_recall_counts_failed_queries_as_misses():
    records = [_record("a", 0.05, 0.1), _record("b", 0.5, 5.0), _record("c", 0, 0, status="failed")]
    assert recall(records, 1.0, 10.0) == 2 / 3
    assert recall(records, 0.1, 0.2) == 1 / 3
    assert medians(records) == (0.5, 5.0)
    assert medians([_record("c", 0, 0, status="failed")]) == (math.inf, math.inf)


def test_flag_quality_against_the_truth():
    records = [
        _record("right_and_trusted", 0.05, 0.1),
        _record("wrong_and_flagged", 5.0, 80.0, flagged=True),
        _record("wrong_not_flagged", 3.0, 40.0),
        _record("right_but_flagged", 0.1, 0.3, flagged=True),
        _record("crashed", 0, 0, status="failed"),  # a failed query is always flagged
    ]
    quality = flag_quality(records)
    assert quality["flagged"] == 3 and quality["failed"] == 3
    assert quality["precision"] == 2 / 3
    assert quality["recall"] == 2 / 3


def test_collect_family_splits_by_seed(tmp_path):
    for folder, records in {"hills-s0": [_record("a", 0.05, 0.1)], "hills-s1": [_record("a", 5.0, 80.0, True)],
                            "hills-s2": [_record("a", 0.05, 0.1)], "hills-s9": [_record("a", 1, 1)], "notes": []}.items():
        (tmp_path / folder).mkdir()
        for record in records:
            append_record(tmp_path / folder / "results.jsonl", record)
    family = collect_family(tmp_path, dev_seeds=(0,), report_seeds=(1, 2))
    assert list(family) == ["hills"]
    assert len(family["hills"]["dev"]) == 1 and len(family["hills"]["report"]) == 2
    table = family_table(family)
    row = next(line for line in table.splitlines() if line.startswith("| hills"))
    assert "| 100.0 | 100.0 | 100.0 |" in row  # dev
    assert "| 50.0 | 50.0 | 50.0 |" in row  # report: one of two
    assert "100% / 100%" in row


def test_summary_and_report_list_the_queries_believed_failed(tmp_path):
    from lsgsfw.eval.report import write_report
    from lsgsfw.eval.summary import summarize

    records = [_record("good", 0.05, 0.1), _record("lost", 5.0, 80.0, flagged=True)]
    for record in records:
        record["diagnostics"]["confidence"] = 0.05 if record["diagnostics"]["believed_failed"] else 0.8
    summary = summarize(records)
    assert summary["self_check"]["believed_failed"] == ["lost"]
    assert summary["self_check"]["flag"]["precision"] == 1.0 and summary["self_check"]["flag"]["recall"] == 1.0
    write_report(tmp_path, records, summary)
    text = (tmp_path / "report.md").read_text()
    assert "believes failed (1)" in text and "lost" in text and "precision 100 %" in text
    assert summarize([_record("old", 0.1, 0.1)])["self_check"] is None  # runs without a confidence


def test_report_command_prints_one_row_per_preset(tmp_path, capsys):
    from lsgsfw.commands.report import RunFolderError, main

    for folder in ("hills-s0", "hills-s1", "orbit-s0"):
        (tmp_path / folder).mkdir()
        append_record(tmp_path / folder / "results.jsonl", _record("a", 0.05, 0.1))
    assert main(["--family", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count("| hills |") == 2 and out.count("| orbit |") == 2  # the phase table and the final one
    assert (tmp_path / "family.md").is_file()
    with pytest.raises(RunFolderError, match="hills-s0: no <preset>-s<seed>"):  # a user error: the CLI prints one line
        main(["--family", str(tmp_path / "hills-s0")])
    with pytest.raises(RunFolderError, match="no such folder"):
        main(["--family", str(tmp_path / "missing")])


def test_phase_table_has_one_row_per_preset_and_the_pooled_row(tmp_path):
    from lsgsfw.eval.family import phase_table

    good = _record("a", 0.05, 0.1)
    good["phases"]["1"] = {"rotation_error_deg": 5.0, "center_error": 30.0}
    good["phases"]["2"] = {"rotation_error_deg": 0.3, "center_error": 0.5}
    family = {"hills": {"dev": [], "report": [good, _record("b", 0, 0, status="failed")]}}
    table = phase_table(family, "report")
    row = next(line for line in table.splitlines() if line.startswith("| hills"))
    assert row.startswith("| hills | 2 | 0.0 | 50.0 | 50.0 | 50.0 | 50.0 |")
    assert "100% / 100% (1 / 1)" in row and "| **all** | 2 |" in table
