"""Plot data of a run's report: frustum glyphs with heading, zoomed x-y errors, error CDFs, the
pass-rate curve's returned-pose point, the worst queries as split images, the unit."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from lsgsfw.eval.plots import error_cdfs, frustum_segments, horizontal_errors, pass_rate_points
from lsgsfw.eval.records import make_record
from lsgsfw.eval.report import write_report
from lsgsfw.eval.summary import recall_of, summarize
from lsgsfw.geometry import look_at, pose_to_qvec_tvec
from lsgsfw.pipeline import _split_images, run_unit, worst_first


def nadir(x, y, up=(0.0, 1.0, 0.0), z=50.0):
    return look_at(torch.tensor([x, y, z]), torch.tensor([x, y, 0.0]), up=torch.tensor(up))


def refined(name, gt_xy, est_offset, history=None):
    """A record whose phases 1-3 sit 20 m, 2 m and ``est_offset`` (x, y) metres from the truth."""
    x, y = gt_xy
    dx, dy = est_offset
    phases = {1: nadir(x + 20.0, y), 2: nadir(x + 2.0, y), 3: nadir(x + dx, y + dy)}
    return make_record(name, phases, nadir(x, y), refine_history=history)


def test_frustum_heading_points_to_the_top_of_the_image():
    for up in ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)):
        qvec, tvec = pose_to_qvec_tvec(nadir(5.0, -3.0, up=up))
        segments = frustum_segments([qvec], [tvec], size=2.0)  # [1, 5, 2, 2]
        assert segments.shape == (1, 5, 2, 2)
        start, end = segments[0, 4]
        assert start == pytest.approx([5.0, -3.0], abs=1e-9)  # from the camera centre
        direction = (end - start) / np.linalg.norm(end - start)
        assert direction == pytest.approx(up[:2], abs=1e-9)  # towards the image's top edge
        # the four edges close the image rectangle around the centre (nadir: 2 * tan(half fov) * size wide)
        corners = segments[0, :4, 0]
        assert np.ptp(corners @ np.asarray(up[:2]), axis=0) == pytest.approx(2 * 0.375 * 2.0)


def test_horizontal_errors_are_estimate_minus_truth():
    records = [refined("a", (0.0, 0.0), (0.03, -0.02)), refined("b", (100.0, 0.0), (-0.01, 0.0)),
               make_record("c", {1: nadir(0.0, 0.0)})]  # no ground truth: not drawn
    names, offsets = horizontal_errors(records, "3")
    assert names == ["a", "b"]
    assert offsets == pytest.approx(np.array([[0.03, -0.02], [-0.01, 0.0]]), abs=1e-5)


def test_error_cdf_data_and_file(tmp_path):
    records = [refined("a", (0.0, 0.0), (0.3, 0.0)), refined("b", (50.0, 0.0), (0.1, 0.0)),
               make_record("c", {1: nadir(200.0, 0.0)}, nadir(100.0, 0.0), status="failed", failed_stage="search")]
    cdfs = error_cdfs(records)
    assert set(cdfs) == {"1", "2", "3"}
    assert cdfs["3"]["num_scored"] == 3  # the failed query keeps the curve below 100 %
    assert cdfs["3"]["center_error"] == pytest.approx([0.1, 0.3], abs=1e-5)
    assert cdfs["1"]["center_error"] == pytest.approx([20.0, 20.0, 100.0], abs=1e-4)
    write_report(tmp_path, records, summarize(records))
    assert (tmp_path / "plots" / "error_cdf.png").is_file()
    assert json.loads((tmp_path / "plots" / "error_cdf.json").read_text()) == cdfs
    assert "(plots/error_cdf.png)" in (tmp_path / "report.md").read_text()


def test_pass_rate_curve_ends_at_the_final_recall(tmp_path):
    # a: the last iteration drifted off (0.5 m) but the best-loss pose returned is 0.05 m off
    # b: the last iteration passes but the returned pose does not (another level's best loss)
    records = [
        refined("a", (0.0, 0.0), (0.05, 0.0), history={"rotation_error_deg": [0.0, 0.0], "center_error": [1.0, 0.5]}),
        refined("b", (50.0, 0.0), (0.3, 0.0), history={"rotation_error_deg": [0.0, 0.0], "center_error": [1.0, 0.1]}),
        refined("c", (100.0, 0.0), (0.01, 0.0), history={"rotation_error_deg": [0.0, 0.0], "center_error": [0.5, 0.01]}),
    ]
    summary = summarize(records, thresholds=[[0.1, 0.2]], pass_threshold=(0.1, 0.2))
    curve = summary["pass_rate_curve"]
    final_recall = recall_of(summary["phases"]["3"], 0.1, 0.2)
    assert final_recall == pytest.approx(2 / 3)  # a and c
    assert curve["pass_rate"][-1] == pytest.approx(2 / 3)  # b and c: the history alone disagrees in who passes
    assert curve["returned_pass_rate"] == pytest.approx(final_recall)
    xs, ys = pass_rate_points(curve)
    assert xs == [0.0, 1.0, 2.0] and ys[-1] == pytest.approx(100 * final_recall)
    # a run whose history ends below its recall: the plotted last point is still the recall
    records[2] = refined("c", (100.0, 0.0), (0.01, 0.0), history={"rotation_error_deg": [0.0, 0.0], "center_error": [0.5, 0.4]})
    summary = summarize(records, thresholds=[[0.1, 0.2]], pass_threshold=(0.1, 0.2))
    assert summary["pass_rate_curve"]["pass_rate"][-1] == pytest.approx(1 / 3)
    assert pass_rate_points(summary["pass_rate_curve"])[1][-1] == pytest.approx(100 * recall_of(summary["phases"]["3"], 0.1, 0.2))
    text = write_report(tmp_path, records, summary).read_text()
    assert "| Iteration | 0 | 1 | returned |" in text and "| Pass rate (%) | 0.00 | 33.33 | 66.67 |" in text


def test_worst_queries_come_first():
    records = [refined("a_best", (0.0, 0.0), (0.01, 0.0)), refined("z_worst", (50.0, 0.0), (0.9, 0.0)),
               refined("m_middle", (100.0, 0.0), (0.2, 0.0)), make_record("b_nogt", {1: nadir(0.0, 0.0)}),
               make_record("c_nopose", {}, nadir(0.0, 0.0), status="failed", failed_stage="retrieval")]
    assert [r["name"] for r in worst_first(records)] == ["z_worst", "m_middle", "a_best", "b_nogt"]


def test_split_images_show_the_worst_queries():
    records = [refined(f"q{i}", (10.0 * i, 0.0), (0.01, 0.0)) for i in range(5)]
    records[3] = refined("q3", (30.0, 0.0), (2.0, 0.0))  # the worst, not first by name
    image = torch.zeros(6, 8, 3)
    views = [SimpleNamespace(name=r["name"], camera=None, load_image=lambda: image) for r in records]
    renderer = SimpleNamespace(render=lambda scene, camera, pose: SimpleNamespace(rgb=torch.ones(6, 8, 3)))
    splits = _split_images(records, views, SimpleNamespace(dtype=torch.float32), SimpleNamespace(renderer=renderer), 2)
    assert [name for name, _, _ in splits][0] == "q3"
    assert len(splits) == 2


def test_unit_comes_from_the_dataset_unless_set(tmp_path):
    from omegaconf import OmegaConf

    assert run_unit(OmegaConf.create({"unit": None}), {"unit": "ft"}) == "ft"
    assert run_unit(OmegaConf.create({"unit": "km"}), {"unit": "ft"}) == "km"
    assert run_unit(OmegaConf.create({}), {}) == "m"
    records = [refined("a", (0.0, 0.0), (0.05, 0.0))]
    text = write_report(tmp_path, records, summarize(records), unit="ft").read_text()
    assert "| Method | Rot. (°) ↓ | Trans. (ft) ↓ | N |" in text


def test_report_command_keeps_the_unit_of_the_run(tmp_path):
    from lsgsfw.commands.report import main as report_main
    from lsgsfw.eval.records import append_record

    run = tmp_path / "run"
    run.mkdir()
    append_record(run / "results.jsonl", refined("a", (0.0, 0.0), (0.05, 0.0)))
    (run / "summary.json").write_text(json.dumps({"unit": "ft"}))
    assert report_main([str(run)]) == 0
    assert "Trans. (ft)" in (run / "report.md").read_text()
    assert json.loads((run / "summary.json").read_text())["unit"] == "ft"
