"""Config schema of the structure-based Phase-2 searcher (`searcher=pnp`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PnPSearchConfig:
    """Feature matches between the query and the candidate's render, lifted to 3D with the rendered
    depth, then PnP + RANSAC (OpenCV): the weight-free analogue of HLoc inside a 3DGS map.

    ``rounds`` > 1 renders the map at the estimated pose and matches again: the second render
    shares the query's viewpoint, so more and better-spread matches survive.
    """

    name: str = "pnp"
    # 8000 keypoints down to contrast 0.01: renders of a degraded map are smoother than photos and a
    # low-altitude city view changes fast between frames. On the dev seed 3 of survey_city_low
    # (top-3 real candidates of a Phase-2 run, all searched) PnP failed on 2 of
    # 10 queries with 4000 / 0.02 and on none with 8000 / 0.01; survey_highrise: 10 of 10 both ways.
    max_keypoints: int = 8000
    contrast_threshold: float = 0.01
    ratio: float = 0.85  # Lowe's ratio test
    mutual: bool = True  # keep only mutual nearest neighbours
    min_alpha: float = 0.5  # rendered pixels below this alpha have no reliable depth
    # a keypoint whose 3x3 depth neighbourhood spans more than this fraction of its depth sits on an
    # occluding edge, where the expected depth blends two surfaces; inf = keep all
    max_depth_step: float = float("inf")
    ransac_threshold_px: float = 3.0  # at 320 px width; scaled with the image width
    ransac_iterations: int = 2000
    ransac_confidence: float = 0.9999
    min_inliers: int = 12  # fewer: the candidate gives no pose
    rounds: int = 2
    # the image the query is matched with in the first round: render (the candidate's render of the map)
    # or photo (the database photo at the candidate's pose, lifted with the render's depth: no map
    # artefacts in the matching; a DB-augmentation view, which has no photo, uses its render).
    # Dev set (benchmarks/pnp_variants.py, top-3 recorded candidates): photo has 3-8x the inliers on
    # low-altitude city_low s3 (median 0.268 deg vs 0.484) and hills s0 (6/6 vs 4/6 at 1 deg / 10 m), but
    # is worse on fields_high s0, highrise s0/s3 and second_flight s0 (e.g. 0.439 vs 0.215 deg): not the default
    reference: str = "render"
    loss_scale: float = 0.25  # the photometric check renders at this scale
    seed: int = 0
