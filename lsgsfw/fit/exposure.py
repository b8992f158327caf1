"""Per-image affine colour compensation: ``rgb' = A_i rgb + b_i`` for database image ``i``.

Photos of one capture differ in exposure and white balance; without this the map absorbs the
differences as view-dependent colour or floaters. The correction belongs to the photo, not to the
scene, so it is used only in training and never written into the map.
"""

from __future__ import annotations

import torch


class ExposureCompensation:
    """``[V, 3, 4]`` affine maps (identity at the start) optimised with their own Adam."""

    def __init__(self, num_views: int, lr: float) -> None:
        eye = torch.eye(3, 4)
        self.transforms = eye.repeat(num_views, 1, 1).requires_grad_(True)
        self.adam = torch.optim.Adam([self.transforms], lr=lr)

    def apply(self, rgb: torch.Tensor, view_index: int) -> torch.Tensor:
        """``[H, W, 3]`` -> ``[H, W, 3]`` colour-corrected for database view ``view_index``."""
        transform = self.transforms[view_index]  # [3, 4]
        return rgb @ transform[:, :3].T + transform[:, 3]

    def zero_grad(self) -> None:
        self.adam.zero_grad(set_to_none=True)

    def step(self) -> None:
        self.adam.step()

    def state_dict(self) -> dict:
        return {"transforms": self.transforms.detach().clone(), "adam": self.adam.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        with torch.no_grad():
            self.transforms.copy_(state["transforms"])
        self.adam.load_state_dict(state["adam"])


__all__ = ["ExposureCompensation"]
