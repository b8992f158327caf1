"""Config schema of the relpose option `opencv`."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class OpenCVRelPoseConfig:
    """Classical relative pose: SIFT + ratio test + essential matrix (USAC MAGSAC) + recoverPose."""

    name: str = "opencv"
    max_keypoints: int = 4000  # SIFT nfeatures per image (0: unlimited)
    contrast_threshold: float = 0.02  # SIFT contrastThreshold; lower than OpenCV's 0.04 for smooth renders
    max_image_size: int = 1600  # long side used for detection; larger images are downscaled (keypoints scaled back)
    ratio: float = 0.8  # Lowe's ratio test
    ransac_threshold_px: float = 1.0  # inlier threshold in pixels (converted to normalised coordinates by the focal)
    ransac_confidence: float = 0.9999
    ransac_max_iters: int = 10000
    min_matches: int = 12  # fewer ratio-test matches: low-confidence result
    min_inliers: int = 12  # fewer model inliers: low-confidence result
    full_confidence_inliers: int = 100  # this many inliers give confidence 1 (linear in between)
    rotation_only_fraction: float = 0.9  # pure-rotation model wins when it explains this fraction of the E inliers
    center_neighbors: int = 20  # inliers nearest the query centre used for the local affine fit
    seed: int = 0  # OpenCV RNG seed (USAC sampling), for repeatable results
