"""The reprojection-equivalent error: exact values on a plane, the tilt / shift valley, robustness, scoring."""

from __future__ import annotations

import logging
import math

import pytest
import torch

from lsgsfw.eval.family import family_table, median_reprojection_px
from lsgsfw.eval.records import make_record
from lsgsfw.eval.reprojection import (
    displacement_px,
    phase_reprojection_px,
    reprojection_error_px,
    score_reprojection,
    view_surface,
)
from lsgsfw.eval.summary import summarize
from lsgsfw.eval.tables import phase_median_table
from lsgsfw.geometry import look_at, se3_exp
from lsgsfw.testing.mock_renderer import MockRenderer
from lsgsfw.types import Camera

CAMERA = Camera.from_fxfycxcy(64, 48, 80.0, 80.0, 32.0, 24.0)
ALTITUDE = 20.0


def _nadir(x: float = 0.0, y: float = 0.0, altitude: float = ALTITUDE) -> torch.Tensor:
    return look_at(torch.tensor([x, y, altitude]), torch.tensor([x, y, 0.0]), up=torch.tensor([0.0, 1.0, 0.0])).double()


def _plane_surface(depth: float = ALTITUDE):
    return view_surface(torch.full((CAMERA.height, CAMERA.width), depth), torch.ones(CAMERA.height, CAMERA.width), CAMERA)


def test_the_surface_sits_at_the_pixel_centres_and_leaves_out_what_the_map_does_not_cover():
    depth = torch.full((CAMERA.height, CAMERA.width), 5.0)
    alpha = torch.ones_like(depth)
    alpha[0, :] = 0.4  # below 0.5: the expected depth is not trusted
    depth[1, 0], depth[1, 1] = 0.0, math.nan
    pixels, points = view_surface(depth, alpha, CAMERA)
    assert pixels.shape[0] == CAMERA.width * (CAMERA.height - 1) - 2
    assert pixels[0].tolist() == [2.5, 1.5]  # (col + 0.5, row + 0.5) of the first kept pixel
    assert torch.allclose(points[:, 2], torch.full_like(points[:, 2], 5.0))
    # the identity moves nothing: the points project back onto their own pixel centres
    pose = _nadir()
    assert displacement_px(pixels, points, CAMERA, pose, pose).abs().max() < 1e-9


def test_a_sideways_shift_moves_a_plane_by_focal_times_shift_over_depth():
    pixels, points = _plane_surface()
    truth = _nadir()
    shifted = _nadir(x=0.5)
    expected = CAMERA.fx * 0.5 / ALTITUDE  # 2 px
    distance = displacement_px(pixels, points, CAMERA, shifted, truth)
    assert torch.allclose(distance, torch.full_like(distance, expected), atol=1e-9)
    assert reprojection_error_px(pixels, points, CAMERA, shifted, truth) == pytest.approx(expected)


def test_a_tilt_and_the_shift_that_undoes_it_nearly_cancel_over_flat_ground():
    """The tilt / shift valley: 0.2° of tilt moves the image by f * 0.0035 = 0.28 px, the tilt with
    the camera moved by altitude * tilt under it by a small fraction of that."""
    pixels, points = _plane_surface()
    truth = _nadir()
    tilt = math.radians(0.2)
    tilted = se3_exp(torch.tensor([0.0, 0.0, 0.0, 0.0, tilt, 0.0], dtype=torch.float64)) @ truth
    alone = reprojection_error_px(pixels, points, CAMERA, tilted, truth)
    assert alone == pytest.approx(CAMERA.fx * tilt, rel=0.05)
    # the tilt about the camera's y axis moves the ground by +f * tilt in u (x_cam += z * tilt);
    # taking altitude * tilt off the camera-frame x brings it back under its pixels
    compensated = tilted.clone()
    compensated[0, 3] -= ALTITUDE * tilt
    both = reprojection_error_px(pixels, points, CAMERA, compensated, truth)
    assert both < 0.1 * alone


def test_points_behind_the_estimate_count_as_infinite_and_the_median_ignores_a_few():
    pixels, points = _plane_surface()
    points[:10, 2] = -1.0  # a few points behind the camera (as a wrong floater depth could put them)
    truth = _nadir()
    distance = displacement_px(pixels, points, CAMERA, truth, truth)
    assert torch.isinf(distance[:10]).all() and distance[10:].abs().max() < 1e-9
    assert reprojection_error_px(pixels, points, CAMERA, truth, truth) == pytest.approx(0.0, abs=1e-9)
    assert reprojection_error_px(pixels[:0], points[:0], CAMERA, truth, truth) is None


def test_phases_are_scored_against_the_map_rendered_at_the_true_pose():
    renderer = MockRenderer()  # a test double: the textured ground plane z = 0
    truth = _nadir()
    scores = phase_reprojection_px(_FakeScene(), renderer, CAMERA, truth, {2: _nadir(x=0.5), 3: truth})
    assert renderer.calls == 1
    assert scores[2] == pytest.approx(CAMERA.fx * 0.5 / ALTITUDE, rel=1e-6)
    assert scores[3] == pytest.approx(0.0, abs=1e-6)


def test_a_render_that_fails_costs_only_the_score(caplog):
    class Broken(MockRenderer):
        def render(self, *args, **kwargs):
            raise RuntimeError("out of memory")

    with caplog.at_level(logging.WARNING):
        assert score_reprojection(_FakeScene(), Broken(), CAMERA, _nadir(), {3: _nadir()}) == {}
    assert "not scored: RuntimeError: out of memory" in caplog.text
    assert score_reprojection(_FakeScene(), MockRenderer(), CAMERA, None, {3: _nadir()}) == {}  # no truth


def test_the_report_explains_the_pixel_column_when_it_has_one(tmp_path):
    from lsgsfw.eval.report import write_report

    truth = _nadir()
    scored = [make_record("q", {3: truth}, truth, reprojection_px={3: 0.1})]
    write_report(tmp_path / "new", scored, summarize(scored))
    assert "Reproj.: the reprojection-equivalent error" in (tmp_path / "new" / "report.md").read_text()
    unscored = [make_record("q", {3: truth}, truth)]
    write_report(tmp_path / "old", unscored, summarize(unscored))
    assert "Reproj." not in (tmp_path / "old" / "report.md").read_text()


def test_records_summaries_and_tables_carry_the_pixels():
    truth = _nadir()
    records = [make_record(f"q{i}", {2: _nadir(x=0.5), 3: truth}, truth, reprojection_px={2: 2.0, 3: 0.1 * i}) for i in range(3)]
    records.append(make_record("lost", {}, truth, status="failed", failed_stage="search"))
    assert records[1]["phases"]["3"]["reprojection_px"] == 0.1
    summary = summarize(records)
    assert summary["phases"]["3"]["median_reprojection_px"] == pytest.approx(0.1)  # over the queries that have the phase
    assert summary["phases"]["2"]["num_reprojection_scored"] == 3
    assert "Reproj. (px)" in phase_median_table(summary) and "| 0.100 |" in phase_median_table(summary)
    assert "Reproj. (px)" not in phase_median_table(summarize([make_record("old", {3: truth}, truth)]))  # a run from before
    # the family tables count a failed query as infinitely far off, as for the other medians
    assert median_reprojection_px(records) == pytest.approx(0.15)
    assert math.isnan(median_reprojection_px([make_record("old", {3: truth}, truth)]))  # a run from before the score
    table = family_table({"hills": {"dev": records, "report": []}})
    assert "dev med px" in table.splitlines()[0] and "| 0.150 |" in table


class _FakeScene:
    """Stands in for a GaussianScene with the MockRenderer (which ignores the map)."""

    means = torch.zeros(1, 3)
    dtype = torch.float64
