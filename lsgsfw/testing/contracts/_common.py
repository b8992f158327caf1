"""Pieces shared by the contract suites."""

from __future__ import annotations

import pytest
import torch

from ..mock_renderer import MockRenderer
from ..scenes import ground_grid_scene


def is_rigid_pose(pose: torch.Tensor) -> bool:
    """``pose`` ``[4, 4]`` is finite, with an orthonormal rotation (det +1) and last row (0, 0, 0, 1)."""
    R = pose[:3, :3].double()
    return (
        bool(torch.isfinite(pose).all())
        and torch.allclose(R @ R.T, torch.eye(3, dtype=torch.float64), atol=1e-5)
        and abs(float(torch.linalg.det(R)) - 1.0) < 1e-5
        and torch.allclose(pose[3].double(), torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64))
    )


class MockPlaneFixtures:
    """Fixtures of the suites that run a component against the MockRenderer's textured plane."""

    @pytest.fixture
    def mock_renderer(self) -> MockRenderer:
        return MockRenderer()

    @pytest.fixture
    def scene(self):
        return ground_grid_scene(size=4)  # ignored by the MockRenderer; a real scene object for the call
