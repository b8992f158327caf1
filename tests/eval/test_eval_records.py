"""results.jsonl: atomic appends, truncated lines, deduplication, load_run."""

import json
import subprocess
import sys

import numpy as np
import pytest

from lsgsfw.eval.records import append_record, load_run, read_records, write_records


def rec(name, value=0.0):
    return {"name": name, "status": "ok", "phases": {"1": {"rotation_error_deg": value, "center_error": value}}}


def test_append_and_read_round_trip(tmp_path):
    path = tmp_path / "results.jsonl"
    append_record(path, rec("a", 1.0))
    append_record(path, {"name": "b", "value": np.float32(2.5), "array": np.arange(3), "nan": float("nan")})
    records = read_records(path)
    assert [r["name"] for r in records] == ["a", "b"]
    assert records[1]["value"] == 2.5 and records[1]["array"] == [0, 1, 2] and records[1]["nan"] is None
    lines = path.read_text().splitlines()
    assert len(lines) == 2 and all(json.loads(line) for line in lines)


def test_truncated_last_line_is_skipped_with_a_warning(tmp_path):
    path = tmp_path / "results.jsonl"
    append_record(path, rec("a"))
    with open(path, "a") as handle:
        handle.write('{"name": "b", "status": "o')  # killed mid-write
    with pytest.warns(RuntimeWarning, match=r"results.jsonl:2: skipping truncated last line"):
        records = read_records(path)
    assert [r["name"] for r in records] == ["a"]


def test_append_after_a_truncated_line_keeps_the_new_record(tmp_path):
    path = tmp_path / "results.jsonl"
    append_record(path, rec("a"))
    with open(path, "a") as handle:
        handle.write('{"name": "b", "sta')
    append_record(path, rec("b", 3.0))  # the resumed run redoes b
    with pytest.warns(RuntimeWarning, match="corrupt line"):
        records = read_records(path)
    assert [r["name"] for r in records] == ["a", "b"]
    assert records[1]["phases"]["1"]["rotation_error_deg"] == 3.0


def test_duplicates_keep_the_last_record(tmp_path):
    path = tmp_path / "results.jsonl"
    for name, value in [("a", 1.0), ("b", 2.0), ("a", 5.0)]:
        append_record(path, rec(name, value))
    records = read_records(path)
    assert [r["name"] for r in records] == ["a", "b"]
    assert records[0]["phases"]["1"]["rotation_error_deg"] == 5.0


def test_record_without_name_is_refused(tmp_path):
    with pytest.raises(ValueError, match="name"):
        append_record(tmp_path / "results.jsonl", {"status": "ok"})


def test_write_records_replaces_the_file(tmp_path):
    path = tmp_path / "results.jsonl"
    append_record(path, rec("old"))
    write_records(path, [rec("x"), rec("y")])
    assert [r["name"] for r in read_records(path)] == ["x", "y"]
    assert not (tmp_path / "results.jsonl.tmp").exists()


def test_concurrent_appenders_do_not_interleave_lines(tmp_path):
    path = tmp_path / "results.jsonl"
    script = (
        "import sys; from lsgsfw.eval.records import append_record\n"
        "for i in range(40): append_record(sys.argv[1], {'name': sys.argv[2] + str(i), 'pad': 'x' * 2000})\n"
    )
    procs = [subprocess.Popen([sys.executable, "-c", script, str(path), tag]) for tag in ("p", "q")]
    assert all(p.wait(timeout=60) == 0 for p in procs)
    records = read_records(path)
    assert len(records) == 80


def test_load_run_reads_records_and_config(tmp_path):
    append_record(tmp_path / "results.jsonl", rec("a"))
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "config.yaml").write_text("eval:\n  thresholds: [[2, 20]]\noutput_dir: ${hydra:runtime.output_dir}\n")
    records, config = load_run(tmp_path)
    assert [r["name"] for r in records] == ["a"]
    assert config["eval"]["thresholds"] == [[2, 20]]
    assert config["output_dir"] == "${hydra:runtime.output_dir}"  # not resolved outside Hydra
    (tmp_path / "config.yaml").write_text("seed: 7\n")  # the pipeline's own copy wins
    assert load_run(tmp_path)[1] == {"seed": 7}


def test_load_run_without_config_and_missing_results(tmp_path):
    append_record(tmp_path / "results.jsonl", rec("a"))
    assert load_run(tmp_path)[1] is None
    with pytest.raises(FileNotFoundError, match="results.jsonl"):
        load_run(tmp_path / "nowhere")


def test_pipeline_run_config_wins_and_load_records_of_a_fresh_run(tmp_path):
    from lsgsfw.eval.records import load_records

    assert load_records(tmp_path / "results.jsonl") == []
    append_record(tmp_path / "results.jsonl", rec("a"))
    (tmp_path / "config.yaml").write_text("seed: 7\n")
    (tmp_path / "run_config.yaml").write_text("seed: 8\n")
    assert load_run(tmp_path)[1] == {"seed": 8}
    assert [r["name"] for r in load_records(tmp_path / "results.jsonl")] == ["a"]
