"""Which database photos Phase 3 may compare the query with: those taken nearest to its pose."""

from __future__ import annotations

import math

import torch

from .geometry import camera_center
from .types import View


def nearest_database_views(database: list[View], cam_from_world: torch.Tensor, count: int, max_axis_angle_deg: float = 20.0) -> list[View]:
    """The ``count`` real database views whose camera centres are nearest to that of the pose
    ``[4, 4]``, among those whose optical axis is within ``max_axis_angle_deg`` of its axis: a view looking
    elsewhere shares less of the image and more occlusions (dev seed 0 of survey_hills, nadir and 25 deg
    oblique strips, weight 1: 0.104 deg median within 20 deg, 0.25 deg without the filter, 6 queries)."""
    if count <= 0:
        return []
    pose = cam_from_world.detach().to(torch.float64).cpu()
    center, axis = camera_center(pose), pose[2, :3]
    min_cos = math.cos(math.radians(max_axis_angle_deg))
    scored = []
    for view in database:
        if view.source != "real" or view.cam_from_world is None:
            continue
        other = view.cam_from_world.detach().to(torch.float64).cpu()
        if float(other[2, :3] @ axis) < min_cos:
            continue
        scored.append((float((camera_center(other) - center).norm()), view))
    scored.sort(key=lambda item: item[0])
    return [view for _, view in scored[:count]]
