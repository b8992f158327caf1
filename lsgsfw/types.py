"""Shared data types of lsgsfw.

Conventions (see docs/design.md):

* Poses are ``cam_from_world`` 4x4 matrices (world-to-camera, COLMAP), OpenCV camera axes
  (x right, y down, z forward). The camera centre is ``-R^T t``.
* Images are float32 tensors ``[H, W, 3]`` in [0, 1]. Pixel centres are at ``(x + 0.5, y + 0.5)``.
* Gaussians are stored *activated*: scales are ``exp`` of the PLY values, opacities ``sigmoid``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Literal

import torch

ViewSource = Literal["real", "rendered"]


@dataclass
class Camera:
    """A pinhole camera.

    Attributes:
        width, height: image size in pixels.
        K: ``[3, 3]`` intrinsics; pixel centres at +0.5 (a pixel (i, j) covers [i, i+1)).
    """

    width: int
    height: int
    K: torch.Tensor  # [3, 3]

    def __post_init__(self) -> None:
        self.K = torch.as_tensor(self.K, dtype=torch.float64)
        if self.K.shape != (3, 3):
            raise ValueError(f"Camera.K must be 3x3, got shape {tuple(self.K.shape)}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"Camera size must be positive, got {self.width}x{self.height}")

    @classmethod
    def from_fxfycxcy(cls, width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> "Camera":
        K = torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=torch.float64)
        return cls(int(width), int(height), K)

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    def resized(self, width: int, height: int) -> "Camera":
        """The same camera for an image resized to ``width x height`` (K scaled with it)."""
        sx, sy = width / self.width, height / self.height
        K = self.K.clone()
        K[0] *= sx
        K[1] *= sy
        return Camera(int(width), int(height), K)

    def scaled(self, factor: float) -> "Camera":
        """The camera for an image scaled by ``factor`` (rounded size)."""
        return self.resized(max(1, round(self.width * factor)), max(1, round(self.height * factor)))


@dataclass
class GaussianScene:
    """A 3DGS map with activated parameters.

    Attributes:
        means: ``[N, 3]`` world positions.
        quats: ``[N, 4]`` unit quaternions, wxyz.
        scales: ``[N, 3]`` standard deviations along the local axes (exp of the PLY values).
        opacities: ``[N]`` in [0, 1] (sigmoid of the PLY values).
        sh: ``[N, (d+1)^2, 3]`` spherical-harmonics coefficients, degree d in 0..3;
            colour = max(SH . basis(dir) + 0.5, 0).
    """

    means: torch.Tensor
    quats: torch.Tensor
    scales: torch.Tensor
    opacities: torch.Tensor
    sh: torch.Tensor

    def __post_init__(self) -> None:
        n = self.means.shape[0]
        expected = {"means": (n, 3), "quats": (n, 4), "scales": (n, 3), "opacities": (n,)}
        for name, shape in expected.items():
            if tuple(getattr(self, name).shape) != shape:
                raise ValueError(f"GaussianScene.{name} must have shape {shape}, got {tuple(getattr(self, name).shape)}")
        if self.sh.ndim != 3 or self.sh.shape[0] != n or self.sh.shape[2] != 3 or self.sh.shape[1] not in (1, 4, 9, 16):
            raise ValueError(f"GaussianScene.sh must have shape [N, 1|4|9|16, 3], got {tuple(self.sh.shape)}")

    def __len__(self) -> int:
        return int(self.means.shape[0])

    @property
    def sh_degree(self) -> int:
        return {1: 0, 4: 1, 9: 2, 16: 3}[int(self.sh.shape[1])]

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> "GaussianScene":
        return GaussianScene(**{f.name: getattr(self, f.name).to(device=device, dtype=dtype) for f in dataclasses.fields(self)})

    def subset(self, index: torch.Tensor) -> "GaussianScene":
        """The Gaussians selected by a boolean mask or an index tensor."""
        return GaussianScene(**{f.name: getattr(self, f.name)[index] for f in dataclasses.fields(self)})

    def with_sh_degree(self, degree: int) -> "GaussianScene":
        """A view of the scene that uses only the SH bands up to ``degree``."""
        keep = (min(degree, self.sh_degree) + 1) ** 2
        return dataclasses.replace(self, sh=self.sh[:, :keep])

    @property
    def dtype(self) -> torch.dtype:
        return self.means.dtype

    @property
    def device(self) -> torch.device:
        return self.means.device


@dataclass
class RenderOutput:
    """What a renderer returns for ``B`` poses of one camera (``B`` leading dims as in the poses).

    Attributes:
        rgb: ``[..., H, W, 3]`` composited colour (background included).
        depth: ``[..., H, W]`` *expected* depth: accumulated z divided by alpha (0 where alpha is 0).
        alpha: ``[..., H, W]`` accumulated opacity in [0, 1].
        num_visible: Gaussians that survived culling (summed over the batch), for diagnostics.
    """

    rgb: torch.Tensor
    depth: torch.Tensor
    alpha: torch.Tensor
    num_visible: int = 0


@dataclass
class View:
    """An image with its camera and pose, real (a photo) or rendered from the map.

    The image is loaded lazily: ``image`` may be ``None`` with a ``loader`` that reads it.
    """

    name: str
    camera: Camera
    cam_from_world: torch.Tensor | None  # [4, 4]; None for a query without a known pose
    source: ViewSource = "real"
    image: torch.Tensor | None = None  # [H, W, 3] float32 in [0, 1]
    loader: Callable[[], torch.Tensor] | None = field(default=None, repr=False, compare=False)
    metadata: dict[str, Any] = field(default_factory=dict)

    def load_image(self) -> torch.Tensor:
        """``[H, W, 3]`` float32 image in [0, 1]; the loader's errors name the file."""
        if self.image is not None:
            return self.image
        if self.loader is None:
            raise ValueError(f"view {self.name!r} has neither an image nor a loader")
        return self.loader()


@dataclass
class RetrievalHit:
    """One retrieval candidate: a database view and its similarity (higher is better)."""

    view: View
    score: float
    rank: int  # 0-based rank among hits of the same source

    @property
    def source(self) -> ViewSource:
        return self.view.source


@dataclass
class RelPoseEstimate:
    """Relative pose between a query and a reference image.

    Attributes:
        query_from_ref: ``[4, 4]``; the rotation maps reference-camera axes to query-camera axes
            (``R_query = R[:3, :3] @ R_ref``). The translation is a unit direction (or zero): it
            carries no scale.
        query_pixel: ``[2]`` (x, y) pixel in the query near the image centre.
        ref_pixel: ``[2]`` (x, y) its match in the reference image.
        confidence: in [0, 1]; below the pipeline's threshold the reference rotation is kept.
    """

    query_from_ref: torch.Tensor
    query_pixel: torch.Tensor
    ref_pixel: torch.Tensor
    confidence: float
    diagnostics: dict[str, Any] = field(default_factory=dict)


@dataclass
class SearchProblem:
    """Input of a Phase-2 searcher for one retrieval candidate.

    Attributes:
        query: ``[H, W, 3]`` query image; ``camera`` its intrinsics.
        query_rotation: ``[3, 3]`` estimated world-to-camera rotation of the query.
        query_pixel: ``[2]`` the query pixel whose match anchors the search.
        anchor_world: ``[3]`` the 3D anchor P (back-projected matched reference pixel).
        anchor_depth: depth d_P of P in the reference camera.
        ref_cam_from_world: ``[4, 4]`` the candidate (reference) pose.
        ref_render: the render at the reference pose (RGB + expected depth + alpha).
        ref_camera: intrinsics of ``ref_render``.
        ref_image: ``[H, W, 3]`` the database photo taken at the reference pose, with ``ref_camera``;
            given only to a searcher that asks for it (``uses_reference_photo``, or on the retry of
            ``pipeline.retry_search_with_photo``) and only for a real database view with the query's
            intrinsics (None otherwise, e.g. a DB-augmentation view).
    """

    query: torch.Tensor
    camera: Camera
    query_rotation: torch.Tensor
    query_pixel: torch.Tensor
    anchor_world: torch.Tensor
    anchor_depth: float
    ref_cam_from_world: torch.Tensor
    ref_render: RenderOutput
    ref_camera: Camera
    ref_image: torch.Tensor | None = None


@dataclass
class SearchResult:
    """Output of a searcher.

    Attributes:
        cam_from_world: ``[4, 4]`` the selected pose.
        loss: photometric loss of the selected pose (lower is better; comparable across candidates).
        candidate_centers: ``[S, 3]`` camera centres that were tried.
        candidate_losses: ``[S]`` their losses.
    """

    cam_from_world: torch.Tensor
    loss: float
    candidate_centers: torch.Tensor
    candidate_losses: torch.Tensor
    diagnostics: dict[str, Any] = field(default_factory=dict)


@dataclass
class RefineResult:
    """Output of a refiner.

    Attributes:
        cam_from_world: ``[4, 4]`` the best-loss pose.
        best_loss: its loss.
        pose_history: ``[T, 4, 4]`` the pose after each iteration (T = iterations run).
        loss_history: ``[T]`` the loss at each iteration.
        stop_reason: "max_iterations", "early_stop", "non_finite_loss", ...
    """

    cam_from_world: torch.Tensor
    best_loss: float
    pose_history: torch.Tensor
    loss_history: torch.Tensor
    stop_reason: str = "max_iterations"
    diagnostics: dict[str, Any] = field(default_factory=dict)
