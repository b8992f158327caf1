"""Flight plans of the synthetic UAV: lawnmower strips or an orbit, as cam_from_world poses.

World frame: z up, the ground is z = 0, metres. Camera axes are OpenCV (x right, y down,
z forward). Frames are numbered along the flight path, so consecutive frames overlap; the
dataset split (every ``query_every``-th frame is a query) therefore puts each query between
database frames that see the same ground.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ...geometry import pose_from_rotation_center, so3_exp
from ...types import Camera
from .presets import SyntheticUAVParams


def flight_camera(params: SyntheticUAVParams) -> Camera:
    """The pinhole camera of every frame (square pixels, principal point at the image centre)."""
    w, h = params.image_width, params.image_height
    f = params.focal_px if params.focal_px > 0 else 0.5 * w / math.tan(math.radians(params.fov_deg) / 2)
    return Camera.from_fxfycxcy(w, h, f, f, w / 2, h / 2)


def camera_rotation(forward: np.ndarray, up_hint: np.ndarray) -> np.ndarray:
    """World-to-camera rotation ``[3, 3]`` (rows: camera x, y, z in world) looking along ``forward``
    with ``up_hint`` (a world direction not parallel to ``forward``) pointing up in the image."""
    z = forward / np.linalg.norm(forward)
    x = np.cross(z, up_hint)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)  # image down
    return np.stack([x, y, z])


def _tilted_rotation(heading_rad: float, tilt_rad: float) -> np.ndarray:
    """Camera looking down, pitched by ``tilt`` towards the horizontal ``heading`` (also image up)."""
    heading = np.array([math.cos(heading_rad), math.sin(heading_rad), 0.0])
    forward = math.sin(tilt_rad) * heading + np.array([0.0, 0.0, -math.cos(tilt_rad)])
    return camera_rotation(forward, heading)


def _lawnmower_nominal(params: SyntheticUAVParams, camera: Camera) -> list[tuple[np.ndarray, float, float]]:
    """(centre [3], heading, tilt) per frame of back-and-forth strips along the heading."""
    tilt = math.radians(params.tilt_deg)
    heading = math.radians(params.heading_deg)
    along = np.array([math.cos(heading), math.sin(heading), 0.0])
    across = np.array([math.sin(heading), -math.cos(heading), 0.0])  # image right
    slant = params.altitude / math.cos(tilt)
    footprint_along = slant * camera.height / camera.fy
    footprint_across = slant * camera.width / camera.fx
    spacing = params.frame_spacing if params.frame_spacing > 0 else (1.0 - params.forward_overlap) * footprint_along
    strip_spacing = (1.0 - params.side_overlap) * footprint_across
    strips = params.num_strips
    per_strip = [params.num_frames // strips + (1 if j < params.num_frames % strips else 0) for j in range(strips)]
    odd_tilt = math.radians(params.odd_strip_tilt_deg) if params.odd_strip_tilt_deg >= 0 else tilt
    frames = []
    for j, count in enumerate(per_strip):
        offsets = (np.arange(count) - (count - 1) / 2) * spacing
        strip_tilt = odd_tilt if j % 2 == 1 else tilt
        strip_heading, strip_along = heading, along
        if j % 2 == 1:
            offsets = offsets[::-1]  # serpentine: consecutive strips fly in opposite directions
            if params.alternate_heading:  # the camera turns with the drone
                strip_heading, strip_along = heading + math.pi, -along
        look_back = params.altitude * math.tan(strip_tilt)  # the view centre, not the drone, follows the strip line
        across_offset = (j - (strips - 1) / 2) * strip_spacing
        for s in offsets:
            centre = s * along + across_offset * across - look_back * strip_along + np.array([0.0, 0.0, params.altitude])
            frames.append((centre, strip_heading, strip_tilt))
    return frames


def _orbit_nominal(params: SyntheticUAVParams) -> list[tuple[np.ndarray, float, float]]:
    """(centre [3], heading, tilt) per frame on a circle around the origin, tilted towards it."""
    radius = params.orbit_radius if params.orbit_radius > 0 else 1.2 * params.altitude
    tilt = math.radians(params.tilt_deg)
    frames = []
    for k in range(params.num_frames):
        angle = 2 * math.pi * k / params.num_frames
        centre = np.array([radius * math.cos(angle), radius * math.sin(angle), params.altitude])
        frames.append((centre, angle + math.pi, tilt))  # heading towards the orbit centre
    return frames


def plan_flight(params: SyntheticUAVParams, rng: np.random.Generator) -> torch.Tensor:
    """cam_from_world poses ``[F, 4, 4]`` float64 of the flight, with realistic jitter.

    Jitter: yaw (about world z), pitch and roll (camera axes), horizontal position and altitude.
    """
    camera = flight_camera(params)
    nominal = _lawnmower_nominal(params, camera) if params.pattern == "lawnmower" else _orbit_nominal(params)
    poses = []
    for index, (centre, heading, tilt) in enumerate(nominal):
        if index % params.query_every == params.query_offset:  # a query: taken on the second flight
            heading += math.radians(params.query_heading_offset_deg)
            centre = centre + np.array([0.0, 0.0, params.query_altitude_offset])
        heading += math.radians(params.yaw_jitter_deg) * rng.standard_normal()
        tilt = abs(tilt + math.radians(params.tilt_jitter_deg) * rng.standard_normal())
        rotation = _tilted_rotation(heading, tilt)
        roll_pitch = torch.tensor([rng.standard_normal(), 0.0, rng.standard_normal()]) * math.radians(params.tilt_jitter_deg) * 0.5
        rotation = so3_exp(roll_pitch.double()).numpy() @ rotation  # small rotation about camera x (pitch) and z (roll)
        jitter = np.array(
            [params.position_jitter * rng.standard_normal(), params.position_jitter * rng.standard_normal(), params.altitude_jitter * rng.standard_normal()]
        )
        poses.append(pose_from_rotation_center(torch.from_numpy(rotation), torch.from_numpy(centre + jitter)))
    return torch.stack(poses)


def ground_footprint(camera: Camera, cam_from_world: torch.Tensor, max_range: float) -> np.ndarray:
    """Points ``[F * 9, 2]`` where the image corners, edge midpoints and centre see the ground z = 0.

    Rays that miss the ground (or meet it farther than ``max_range`` horizontally) are cut at
    ``max_range``.
    """
    us = np.array([0.0, 0.5, 1.0]) * camera.width
    vs = np.array([0.0, 0.5, 1.0]) * camera.height
    uu, vv = np.meshgrid(us, vs)
    rays_cam = np.stack([(uu.ravel() - camera.cx) / camera.fx, (vv.ravel() - camera.cy) / camera.fy, np.ones(9)], -1)  # [9, 3]
    points = []
    for pose in cam_from_world.numpy():
        R, t = pose[:3, :3], pose[:3, 3]
        centre = -R.T @ t
        rays = rays_cam @ R  # R^T d per row: [9, 3]
        down = np.minimum(rays[:, 2], -1e-9)
        s = -centre[2] / down
        horizontal = np.linalg.norm(rays[:, :2], axis=1) * s
        s = np.where((rays[:, 2] < -1e-6) & (horizontal <= max_range), s, max_range / np.maximum(np.linalg.norm(rays[:, :2], axis=1), 1e-9))
        points.append(centre[None, :2] + s[:, None] * rays[:, :2])
    return np.concatenate(points)


def camera_centres(cam_from_world: torch.Tensor) -> np.ndarray:
    """``[F, 3]`` camera centres."""
    R = cam_from_world[:, :3, :3]
    t = cam_from_world[:, :3, 3:]
    return (-(R.transpose(1, 2) @ t))[..., 0].numpy()
