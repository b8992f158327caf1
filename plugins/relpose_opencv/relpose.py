"""The `opencv` RelPose: SIFT matches, essential matrix or pure rotation, centre by local affine."""

from __future__ import annotations

import hashlib
from typing import Any

import cv2
import numpy as np
import torch

from lsgsfw.interfaces import RelPose
from lsgsfw.types import Camera, RelPoseEstimate

from .center import apply_homography, local_affine_transfer, rotation_homography
from .features import Features, detect_sift, ratio_test_matches, to_gray_uint8
from .two_view import Matches, select_model


def image_center(camera: Camera) -> np.ndarray:
    """``[2]`` the centre of the image, (W/2, H/2) in pixel coordinates (centres at +0.5)."""
    return np.array([camera.width / 2.0, camera.height / 2.0])


def clamp_to_image(pixel: np.ndarray, camera: Camera) -> tuple[np.ndarray, bool]:
    """``pixel`` moved onto the nearest pixel centre range [0.5, W-0.5] x [0.5, H-0.5]; was it moved?"""
    low = np.array([0.5, 0.5])
    high = np.array([camera.width - 0.5, camera.height - 0.5])
    clamped = np.clip(pixel, low, high)
    return clamped, bool(np.any(clamped != pixel))


class OpenCVRelPose(RelPose):
    """Relative pose from SIFT matches (see :mod:`.two_view` for the model choice).

    ``estimate`` never raises on hard inputs: too few matches or inliers give identity rotation,
    confidence 0 and the reason in ``diagnostics["reason"]``.
    """

    def __init__(self, cfg: Any = None) -> None:
        from .config import OpenCVRelPoseConfig

        self.cfg = cfg if cfg is not None else OpenCVRelPoseConfig()
        self._query_features: tuple[bytes, Features] | None = None  # the last query's, keyed by its pixels

    def _features_of_query(self, gray: np.ndarray) -> Features:
        """SIFT of the query, computed once for all the candidates it is compared with."""
        cfg = self.cfg
        key = hashlib.blake2b(gray.tobytes(), digest_size=16).digest() + repr(
            (gray.shape, cfg.max_keypoints, cfg.contrast_threshold, cfg.max_image_size)).encode()
        if self._query_features is None or self._query_features[0] != key:
            self._query_features = (key, detect_sift(gray, cfg.max_keypoints, cfg.contrast_threshold, cfg.max_image_size))
        return self._query_features[1]

    def estimate(self, query: torch.Tensor, query_camera: Camera, reference: torch.Tensor, reference_camera: Camera) -> RelPoseEstimate:
        cfg = self.cfg
        cv2.setRNGSeed(int(cfg.seed))
        K_query = query_camera.K.numpy()
        K_ref = reference_camera.K.numpy()
        query_pixel = image_center(query_camera)
        diagnostics: dict[str, Any] = {"method": "opencv"}

        query_features = self._features_of_query(to_gray_uint8(query))
        ref_features = detect_sift(to_gray_uint8(reference), cfg.max_keypoints, cfg.contrast_threshold, cfg.max_image_size)
        diagnostics.update(num_keypoints_query=len(query_features), num_keypoints_ref=len(ref_features))
        matches = ratio_test_matches(ref_features, query_features, cfg.ratio)  # [M, 2] (ref, query)
        diagnostics["num_matches"] = int(matches.shape[0])
        if matches.shape[0] < cfg.min_matches:
            return self._low_confidence(query_pixel, query_camera, reference_camera, f"too few matches ({matches.shape[0]} < {cfg.min_matches})", diagnostics)

        ref_xy = ref_features.xy[matches[:, 0]]  # [M, 2]
        query_xy = query_features.xy[matches[:, 1]]  # [M, 2]
        model = select_model(
            Matches(ref_xy, query_xy, K_ref, K_query), cfg.ransac_threshold_px,
            cfg.ransac_confidence, cfg.ransac_max_iters, cfg.rotation_only_fraction,
        )
        if model is None:
            return self._low_confidence(query_pixel, query_camera, reference_camera, "no two-view model could be fitted (degenerate matches)", diagnostics)
        diagnostics.update(model=model.kind, num_inliers=model.num_inliers, inlier_ratio=model.num_inliers / matches.shape[0])
        if model.num_inliers < cfg.min_inliers:
            return self._low_confidence(query_pixel, query_camera, reference_camera, f"too few inliers ({model.num_inliers} < {cfg.min_inliers})", diagnostics)

        if model.kind == "rotation":  # exact transfer for a pure rotation, any depth
            ref_pixel = apply_homography(rotation_homography(model.rotation, K_query, K_ref), query_pixel)
            center_method, used = "rotation_homography", model.num_inliers
        else:
            ref_pixel, center_method, used = local_affine_transfer(
                query_pixel, query_xy[model.inliers], ref_xy[model.inliers], cfg.center_neighbors, 3.0 * cfg.ransac_threshold_px
            )
        if ref_pixel is None:
            return self._low_confidence(query_pixel, query_camera, reference_camera, "the query centre maps to infinity", diagnostics)
        ref_pixel, clamped = clamp_to_image(ref_pixel, reference_camera)
        span = cfg.full_confidence_inliers - cfg.min_inliers
        confidence = float(np.clip((model.num_inliers - cfg.min_inliers) / max(span, 1), 0.0, 1.0))
        if clamped:  # the centre's match lies outside the reference: the anchor is a guess
            confidence *= 0.5
        diagnostics.update(center_method=center_method, center_matches_used=used, ref_pixel_clamped=clamped, reason="")
        return RelPoseEstimate(
            query_from_ref=self._pose(model.rotation, model.translation),
            query_pixel=torch.as_tensor(query_pixel, dtype=torch.float64),
            ref_pixel=torch.as_tensor(ref_pixel, dtype=torch.float64),
            confidence=confidence,
            diagnostics=diagnostics,
        )

    @staticmethod
    def _pose(rotation: np.ndarray, translation: np.ndarray) -> torch.Tensor:
        pose = torch.eye(4, dtype=torch.float64)
        pose[:3, :3] = torch.as_tensor(rotation, dtype=torch.float64)
        pose[:3, 3] = torch.as_tensor(translation, dtype=torch.float64)
        return pose

    def _low_confidence(self, query_pixel: np.ndarray, query_camera: Camera, reference_camera: Camera, reason: str, diagnostics: dict) -> RelPoseEstimate:
        """Identity rotation, confidence 0; the centre is transferred as if the cameras coincided."""
        ref_pixel = apply_homography(rotation_homography(np.eye(3), query_camera.K.numpy(), reference_camera.K.numpy()), query_pixel)
        if ref_pixel is None:
            ref_pixel = image_center(reference_camera)
        ref_pixel, _ = clamp_to_image(ref_pixel, reference_camera)
        diagnostics.update(reason=reason, model="none")
        return RelPoseEstimate(
            query_from_ref=torch.eye(4, dtype=torch.float64),
            query_pixel=torch.as_tensor(query_pixel, dtype=torch.float64),
            ref_pixel=torch.as_tensor(ref_pixel, dtype=torch.float64),
            confidence=0.0,
            diagnostics=diagnostics,
        )
