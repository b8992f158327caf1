"""Config schema of the photometric Phase-2 searcher (`searcher=photometric`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PhotometricSearchConfig:
    """Settings of the 1D camera-centre search along the anchor ray (paper Sec. III-C).

    ``variant`` picks the paper's method (render every candidate, L1, gradient-weighted
    selection) or the authors' released code (point-cloud reprojection, MSE, window vote).
    """

    name: str = "photometric"
    variant: str = "paper"  # paper | authors
    search_scale: float = 0.25  # query and camera are downscaled together for the losses
    batch_size: int = 8  # candidate poses rendered per renderer call (bounds memory)
    # --- paper variant: t_k = P - (d_min + k * dd) * v, k = 0..num_steps
    gamma_min: float = 0.2
    gamma_max: float = 2.0
    num_steps: int = 30  # Ns; num_steps + 1 candidates
    alpha: float = 0.8  # weight of the loss term
    beta: float = 0.2  # weight of the 1 / (gradient + eps) term
    eps: float = 1e-3
    normalize: bool = True  # min-max normalise both terms over k (False: the paper's raw form)
    min_alpha: float = 0.0  # pixels whose rendered alpha is below this are left out of L_k (0: all pixels)
    # --- authors variant: P - d * f, f the optical axis, no re-render
    authors_num_candidates: int = 50
    authors_min_factor: float = 0.2  # d in [min_factor * d0, max_factor * d0]
    authors_max_factor: float = 4.0
    authors_radius_scale: float = 1.15  # d0 = radius_scale * quantile(|X - P|)
    authors_radius_quantile: float = 0.75
    authors_window: int = 10
    authors_max_points: int = 200000  # the point cloud is subsampled to at most this many points
    authors_min_valid_fraction: float = 0.005  # candidates that see fewer cloud points are skipped
    authors_min_alpha: float = 0.5  # reference pixels below this alpha are not back-projected
    seed: int = 0  # subsampling of the point cloud
