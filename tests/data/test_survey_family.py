"""The survey scene family: what each new generator parameter does, and the dev / report split."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lsgsfw.data.synthetic_uav import PRESETS, preset_params
from lsgsfw.data.synthetic_uav.city import terrain_height
from lsgsfw.data.synthetic_uav.degrade import photometric_variation
from lsgsfw.data.synthetic_uav.flight import camera_centres, plan_flight
from lsgsfw.data.synthetic_uav.presets import DEV_SEEDS, REPORT_SEEDS, SURVEY_PRESETS


def _no_jitter(params):
    return params.replace(yaw_jitter_deg=0.0, tilt_jitter_deg=0.0, position_jitter=0.0, altitude_jitter=0.0)


def _heading_deg(cam_from_world: torch.Tensor) -> float:
    """World direction of the image's "up" (minus camera y) projected on the ground, in degrees."""
    up = -cam_from_world[1, :3]
    return math.degrees(math.atan2(float(up[1]), float(up[0])))


def _tilt_deg(cam_from_world: torch.Tensor) -> float:
    forward = cam_from_world[2, :3]
    return math.degrees(math.acos(float(-forward[2])))


def test_dev_and_report_seeds_are_disjoint_and_every_survey_preset_validates():
    assert DEV_SEEDS and REPORT_SEEDS and not set(DEV_SEEDS) & set(REPORT_SEEDS)
    assert len(SURVEY_PRESETS) >= 6
    for name, params in SURVEY_PRESETS.items():
        assert PRESETS[name] is params
        params.validate()


def test_alternate_heading_turns_the_camera_on_odd_strips():
    params = _no_jitter(preset_params("small", num_strips=2, num_frames=8, alternate_heading=True, tilt_deg=0.0))
    poses = plan_flight(params, np.random.default_rng(0))
    first, second = _heading_deg(poses[0]), _heading_deg(poses[4])
    assert abs((first - second) % 360.0 - 180.0) < 1e-6
    same = plan_flight(params.replace(alternate_heading=False), np.random.default_rng(0))
    assert abs(_heading_deg(same[0]) - _heading_deg(same[4])) < 1e-6


def test_odd_strips_fly_with_their_own_tilt():
    params = _no_jitter(preset_params("small", num_strips=2, num_frames=8, tilt_deg=0.0, odd_strip_tilt_deg=25.0))
    poses = plan_flight(params, np.random.default_rng(0))
    assert _tilt_deg(poses[1]) == pytest.approx(0.0, abs=1e-6)
    assert _tilt_deg(poses[5]) == pytest.approx(25.0, abs=1e-6)


def test_queries_come_from_a_second_flight():
    base = _no_jitter(preset_params("small", num_frames=9, num_strips=1, tilt_deg=0.0))
    moved = base.replace(query_heading_offset_deg=40.0, query_altitude_offset=15.0)
    a, b = plan_flight(base, np.random.default_rng(0)), plan_flight(moved, np.random.default_rng(0))
    for index in range(9):
        is_query = index % base.query_every == base.query_offset
        lift = camera_centres(b[index : index + 1])[0, 2] - camera_centres(a[index : index + 1])[0, 2]
        turn = (_heading_deg(b[index]) - _heading_deg(a[index])) % 360.0
        assert lift == pytest.approx(15.0 if is_query else 0.0, abs=1e-9)
        assert turn == pytest.approx(40.0 if is_query else 0.0, abs=1e-6)


def test_terrain_stays_within_its_amplitude_and_is_smooth():
    params = preset_params("survey_hills")
    x, y = np.meshgrid(np.linspace(-150, 150, 121), np.linspace(-150, 150, 121))
    height = terrain_height(x.ravel(), y.ravel(), params)
    assert np.abs(height).max() <= params.terrain_amplitude + 1e-9
    assert height.std() > 0.1 * params.terrain_amplitude  # hills, not a plane
    slope = np.abs(np.diff(height.reshape(121, 121), axis=1)).max() / 2.5  # 2.5 m grid
    assert slope < 0.5  # gentle


def test_haze_and_white_balance_change_the_query():
    image = np.full((16, 16, 3), 0.3, dtype=np.float32)
    plain = preset_params("small", sensor_noise=0.0)
    hazy = plain.replace(haze_max=0.5, white_balance_std=0.2)
    out_plain, _ = photometric_variation(image, plain, np.random.default_rng(1))
    out_hazy, _ = photometric_variation(image, hazy, np.random.default_rng(1))
    channel_spread = lambda out: float(np.ptp(out.reshape(-1, 3).mean(0)))
    assert channel_spread(out_hazy) != pytest.approx(channel_spread(out_plain), abs=1e-3)
    assert not np.allclose(out_plain, out_hazy, atol=1e-3)
