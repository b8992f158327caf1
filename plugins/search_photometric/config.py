"""Config schemas of the Phase-2 searchers of this plugin: the paper's 1D photometric search
(`searcher=photometric`) and the released code's point-cloud reprojection (`searcher=authors_reprojection`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

#: keys of the photometric searcher that left it with the authors' variant, which is a searcher of its own now
MOVED_TO_AUTHORS = {
    "variant": "searcher=authors_reprojection for the released code's search (searcher=photometric is the paper's)",
    **{f"authors_{key}": f"searcher.{key} with searcher=authors_reprojection" for key in (
        "num_candidates", "min_factor", "max_factor", "radius_scale", "radius_quantile", "window", "max_points",
        "min_valid_fraction", "min_alpha")},
}


@dataclass
class SearchResolution:
    """Where the candidates are compared with the query (shared by both searchers)."""

    name: str = ""
    search_scale: float = 0.25  # query and camera are downscaled together for the losses
    # > 0: downscale to this long side instead (never up), overriding search_scale; the released code: 1600
    search_long_side: int = 0
    batch_size: int = 8  # candidate poses rendered per renderer call (bounds memory)


@dataclass
class PhotometricSearchConfig(SearchResolution):
    """The paper's search (Sec. III-C): render ``t_k = P - (d_min + k dd) v``, ``k = 0..Ns``, L1, and
    ``argmin alpha L_k + beta / (grad L_k + eps)``."""

    moved_keys: ClassVar[dict[str, str]] = MOVED_TO_AUTHORS

    name: str = "photometric"
    gamma_min: float = 0.2
    gamma_max: float = 2.0
    num_steps: int = 30  # Ns; num_steps + 1 candidates
    alpha: float = 0.8  # weight of the loss term
    beta: float = 0.2  # weight of the 1 / (gradient + eps) term
    eps: float = 1e-3
    normalize: bool = True  # min-max normalise both terms over k (False: the paper's raw form)
    min_alpha: float = 0.0  # pixels whose rendered alpha is below this are left out of L_k (0: all pixels)


@dataclass
class AuthorsReprojectionSearchConfig(SearchResolution):
    """The released code's search: ``P - d f`` along the optical axis, a reprojected point cloud, MSE,
    a sliding-window vote (``src/models/pose_distance_search.py``)."""

    name: str = "authors_reprojection"
    num_candidates: int = 50
    min_factor: float = 0.2  # d in [min_factor * d0, max_factor * d0]
    max_factor: float = 4.0
    radius_scale: float = 1.15  # d0 = radius_scale * quantile(|X - P|)
    radius_quantile: float = 0.75
    window: int = 10
    max_points: int = 200000  # the point cloud is subsampled to at most this many points
    min_valid_fraction: float = 0.005  # candidates that see fewer cloud points are skipped
    min_alpha: float = 0.5  # reference pixels below this alpha are not back-projected
    seed: int = 0  # subsampling of the point cloud
