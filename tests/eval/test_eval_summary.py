"""summarize() on a small hand-made record list: exact medians, recalls, pass-rate curve, counts."""

import json

import pytest

from lsgsfw.eval.summary import recall_of, summarize


def rec(name, phases, status="ok", history=None, challenging=False, timings=None, gt=True):
    return {
        "name": name,
        "status": status,
        "error": None if status == "ok" else "RuntimeError: no match",
        "failed_stage": None if status == "ok" else "relpose",
        "phases": {
            str(p): {"qvec": [1, 0, 0, 0], "tvec": [0, 0, 0], "rotation_error_deg": r, "center_error": c}
            for p, (r, c) in phases.items()
        },
        "gt": {"qvec": [1, 0, 0, 0], "tvec": [0, 0, 0]} if gt else None,
        "timings": timings or {},
        "refine_history": history,
        "metadata": {"challenging": challenging},
        "diagnostics": {},
    }


@pytest.fixture
def records():
    return [
        rec("q0", {1: (1.5, 15.0), 2: (0.5, 2.0), 3: (0.05, 0.1)},
            history={"rotation_error_deg": [0.5, 0.2, 0.05], "center_error": [2.0, 0.5, 0.1]},
            timings={"retrieval": 1.0, "search": 2.0, "total": 4.0}),
        rec("q1", {1: (3.0, 30.0), 2: (0.8, 8.0), 3: (0.08, 0.15)},
            history={"rotation_error_deg": [0.8, 0.09], "center_error": [8.0, 0.15]},  # early stop
            challenging=True, timings={"retrieval": 3.0, "search": 4.0, "total": 8.0}),
        rec("q2", {1: (0.5, 5.0), 2: (0.3, 1.0), 3: (0.5, 1.0)},
            history={"rotation_error_deg": [0.3, 0.4, 0.5], "center_error": [1.0, 1.0, 1.0]},
            challenging=True, timings={"retrieval": 2.0, "search": 9.0, "total": 20.0}),
        rec("q3", {1: (10.0, 100.0)}, status="failed", challenging=True, timings={"retrieval": 100.0}),
    ]


def test_counts_and_failed_list(records):
    s = summarize(records)
    assert s["counts"] == {"total": 4, "ok": 3, "failed": 1, "scored": 4, "challenging": 3}
    assert s["failed"] == [{"name": "q3", "failed_stage": "relpose", "error": "RuntimeError: no match"}]
    assert s["final_phase"] == "3"
    assert list(s["phases"]) == ["1", "2", "3"]


def test_exact_medians_over_queries_that_completed_the_phase(records):
    s = summarize(records)
    # phase 1: q3 completed it before failing in relpose: rot 1.5, 3.0, 0.5, 10 -> 2.25; centre -> 22.5
    assert s["phases"]["1"]["median_rotation_error_deg"] == 2.25
    assert s["phases"]["1"]["median_center_error"] == 22.5
    assert s["phases"]["1"]["num_evaluated"] == 4
    assert s["phases"]["2"]["num_evaluated"] == 3
    assert s["phases"]["2"]["median_rotation_error_deg"] == 0.5
    assert s["phases"]["2"]["median_center_error"] == 2.0
    assert s["phases"]["3"]["median_rotation_error_deg"] == 0.08
    assert s["phases"]["3"]["median_center_error"] == 0.15


def test_recalls_count_failed_as_miss(records):
    s = summarize(records)
    assert s["thresholds"] == [[2.0, 20.0], [1.0, 10.0], [0.1, 0.2]]
    assert recall_of(s["phases"]["1"], 2.0, 20.0) == pytest.approx(2 / 4)  # q0, q2
    assert recall_of(s["phases"]["1"], 1.0, 10.0) == pytest.approx(1 / 4)  # q2
    assert recall_of(s["phases"]["2"], 1.0, 10.0) == pytest.approx(3 / 4)
    assert recall_of(s["phases"]["3"], 0.1, 0.2) == pytest.approx(2 / 4)  # q0, q1
    assert recall_of(s["phases"]["3"], 2.0, 20.0) == pytest.approx(3 / 4)


def test_custom_thresholds(records):
    s = summarize(records, thresholds=[[5, 50]], pass_threshold=(1.0, 10.0))
    assert [e["rotation_deg"] for e in s["phases"]["1"]["recall"]] == [5.0]
    assert recall_of(s["phases"]["1"], 5.0, 50.0) == pytest.approx(3 / 4)
    assert s["pass_rate_curve"]["pass_rate"] == pytest.approx([3 / 4, 3 / 4, 3 / 4])


def test_pass_rate_curve(records):
    curve = summarize(records)["pass_rate_curve"]
    assert curve["iterations"] == [0, 1, 2]
    assert curve["num_queries"] == 4 and curve["num_with_history"] == 3
    # it 0: none pass; it 1: q1 (0.09, 0.15); it 2: q0 and q1 (q1 keeps its last pose)
    assert curve["pass_rate"] == pytest.approx([0.0, 1 / 4, 2 / 4])


def test_timing_medians_exclude_failed(records):
    timings = summarize(records)["timings"]
    assert timings["retrieval"]["median_s"] == 2.0
    assert timings["retrieval"]["count"] == 3
    assert timings["search"]["median_s"] == 4.0
    assert timings["total"]["median_s"] == 8.0
    assert timings["total"]["total_s"] == 32.0
    assert "refine" not in timings


def test_challenging_subset(records):
    sub = summarize(records)["challenging"]
    assert sub["counts"] == {"total": 3, "ok": 2, "failed": 1, "scored": 3}
    assert sub["phases"]["3"]["median_rotation_error_deg"] == pytest.approx((0.08 + 0.5) / 2)
    assert recall_of(sub["phases"]["3"], 0.1, 0.2) == pytest.approx(1 / 3)
    assert sub["pass_rate_curve"]["pass_rate"] == pytest.approx([0.0, 1 / 3, 1 / 3])


def test_no_challenging_no_history_no_gt():
    records = [rec("a", {1: (None, None)}, gt=False), rec("b", {1: (None, None)}, gt=False)]
    s = summarize(records)
    assert s["challenging"] is None and s["pass_rate_curve"] is None
    assert s["counts"]["scored"] == 0
    assert s["phases"]["1"]["median_rotation_error_deg"] is None
    assert recall_of(s["phases"]["1"], 2.0, 20.0) is None
    json.dumps(s, allow_nan=False)


def test_summary_is_json_serialisable(records):
    text = json.dumps(summarize(records), allow_nan=False)
    assert json.loads(text)["counts"]["total"] == 4


def test_empty_records():
    s = summarize([])
    assert s["counts"]["total"] == 0 and s["phases"] == {} and s["final_phase"] is None
