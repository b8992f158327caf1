"""Two-view geometry: essential matrix, plane homography or pure rotation, whichever fits.

Convention: every model returns ``query_from_ref``: a point ``X_ref`` in the reference camera
is ``X_query = R X_ref + t`` in the query camera. ``cv2.recoverPose`` and
``cv2.decomposeHomographyMat`` return exactly this when the reference is their "first" camera.
Normalised coordinates are ``K^-1 [u, v, 1]`` with pixel centres at +0.5 (as lsgsfw's K assumes).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass
class TwoViewModel:
    """A fitted relative pose.

    Attributes:
        kind: "essential", "homography" (planar scene) or "rotation" (t = 0: no visible parallax).
        rotation: ``[3, 3]`` query_from_ref rotation.
        translation: ``[3]`` unit direction, or zeros for a rotation-only model.
        inliers: ``[M]`` bool mask over the matches.
    """

    kind: str
    rotation: np.ndarray
    translation: np.ndarray
    inliers: np.ndarray

    @property
    def num_inliers(self) -> int:
        return int(self.inliers.sum())


@dataclass
class Matches:
    """Matched points in both images: pixels ``[M, 2]`` and normalised coordinates ``[M, 2]``."""

    ref_px: np.ndarray
    query_px: np.ndarray
    K_ref: np.ndarray
    K_query: np.ndarray

    def __post_init__(self) -> None:
        self.ref_norm = normalise(self.ref_px, self.K_ref)
        self.query_norm = normalise(self.query_px, self.K_query)

    def __len__(self) -> int:
        return int(self.ref_px.shape[0])


def normalise(pixels: np.ndarray, K: np.ndarray) -> np.ndarray:
    """``[N, 2]`` pixels -> ``[N, 2]`` normalised camera coordinates."""
    homogeneous = np.concatenate([pixels, np.ones((pixels.shape[0], 1))], axis=1) @ np.linalg.inv(K).T  # [N, 3]
    return homogeneous[:, :2] / homogeneous[:, 2:3]


def bearings(normalised: np.ndarray) -> np.ndarray:
    """``[N, 2]`` normalised coordinates -> ``[N, 3]`` unit viewing directions."""
    rays = np.concatenate([normalised, np.ones((normalised.shape[0], 1))], axis=1)
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def rotation_angle(rotation: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)))


def kabsch_rotation(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Rotation ``R`` ``[3, 3]`` minimising ``sum |dst_i - R src_i|^2`` for unit vectors ``[N, 3]``."""
    u, _, vt = np.linalg.svd(dst.T @ src)
    d = 1.0 if np.linalg.det(u @ vt) >= 0 else -1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def transfer_error_px(H_norm: np.ndarray, matches: Matches) -> np.ndarray:
    """``[M]`` query-image distance in pixels between ``H_norm`` x_ref (normalised) and the match."""
    rays = np.concatenate([matches.ref_norm, np.ones((len(matches), 1))], axis=1) @ (matches.K_query @ H_norm).T  # [M, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        projected = rays[:, :2] / rays[:, 2:3]
    error = np.linalg.norm(projected - matches.query_px, axis=1)
    error[~np.isfinite(error) | (rays[:, 2] <= 0)] = np.inf
    return error


def fit_homography(matches: Matches, threshold_px: float, confidence: float, max_iters: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Robust homography in *pixels* (USAC's thresholds are pixel-scaled), returned in normalised
    coordinates ``[3, 3]`` (``x_query ~ H x_ref``) with its inlier mask ``[M]``."""
    if len(matches) < 4:
        return None
    H_px, mask = cv2.findHomography(matches.ref_px, matches.query_px, cv2.USAC_MAGSAC, threshold_px, maxIters=max_iters, confidence=confidence)
    if H_px is None or mask is None:
        return None
    return np.linalg.inv(matches.K_query) @ H_px @ matches.K_ref, mask.ravel().astype(bool)


def fit_rotation_only(matches: Matches, seed_inliers: np.ndarray, threshold_px: float) -> TwoViewModel | None:
    """Pure rotation ``x_query ~ R x_ref``: Kabsch on the homography inliers, re-selected a few times."""
    inliers = seed_inliers.copy()
    if inliers.sum() < 3:
        return None
    b_ref, b_query = bearings(matches.ref_norm), bearings(matches.query_norm)
    rotation = kabsch_rotation(b_ref[inliers], b_query[inliers])
    for _ in range(3):
        new_inliers = transfer_error_px(rotation, matches) < threshold_px
        if new_inliers.sum() < 3 or np.array_equal(new_inliers, inliers):
            break
        inliers = new_inliers
        rotation = kabsch_rotation(b_ref[inliers], b_query[inliers])
    inliers = transfer_error_px(rotation, matches) < threshold_px
    return TwoViewModel("rotation", rotation, np.zeros(3), inliers)


def fit_essential(matches: Matches, threshold_norm: float, confidence: float, max_iters: int) -> TwoViewModel | None:
    """Essential matrix (USAC MAGSAC, normalised coordinates) decomposed by ``cv2.recoverPose``."""
    if len(matches) < 5:
        return None
    E, mask = cv2.findEssentialMat(
        matches.ref_norm, matches.query_norm, np.eye(3), method=cv2.USAC_MAGSAC, prob=confidence, threshold=threshold_norm, maxIters=max_iters
    )
    if E is None or mask is None or E.shape[0] < 3:
        return None
    count, rotation, translation, mask = cv2.recoverPose(E[:3], matches.ref_norm, matches.query_norm, np.eye(3), mask=mask.copy())
    if count == 0:
        return None
    return TwoViewModel("essential", rotation, translation.ravel() / max(np.linalg.norm(translation), 1e-12), mask.ravel() > 0)


def decompose_plane_homography(H_norm: np.ndarray, matches: Matches, inliers: np.ndarray) -> TwoViewModel | None:
    """Motion of a planar scene from its homography.

    A plane leaves two physically valid motions (and so two essential matrices) that no point
    can tell apart; the one with the smaller rotation is kept, since the reference is a view
    retrieved near the query.
    """
    _, rotations, translations, normals = cv2.decomposeHomographyMat(H_norm, np.eye(3))
    visible = cv2.filterHomographyDecompByVisibleRefpoints(
        rotations, normals, matches.ref_norm[inliers].reshape(-1, 1, 2).astype(np.float32),
        matches.query_norm[inliers].reshape(-1, 1, 2).astype(np.float32),
    )
    candidates = list(range(len(rotations))) if visible is None else [int(i) for i in np.asarray(visible).ravel()]
    if not candidates:
        return None
    best = min(candidates, key=lambda i: rotation_angle(rotations[i]))
    t = translations[best].ravel()
    t = t / np.linalg.norm(t) if np.linalg.norm(t) > 1e-12 else np.zeros(3)
    return TwoViewModel("homography", rotations[best], t, inliers)


def select_model(
    matches: Matches, threshold_px: float, confidence: float, max_iters: int, rotation_only_fraction: float
) -> TwoViewModel | None:
    """The best-conditioned model for the matches.

    * rotation-only when a rotation explains (almost) as many matches as the essential matrix:
      with tiny parallax (identical images, pure rotation, far scene) E is ill-conditioned;
    * plane homography when a homography does: E is ambiguous for planar scenes;
    * the essential matrix otherwise.
    """
    mean_focal = float(np.mean([matches.K_query[0, 0], matches.K_query[1, 1], matches.K_ref[0, 0], matches.K_ref[1, 1]]))
    essential = fit_essential(matches, threshold_px / mean_focal, confidence, max_iters)
    homography = fit_homography(matches, threshold_px, confidence, max_iters)
    if homography is None:
        return essential
    H_norm, h_inliers = homography
    e_count = essential.num_inliers if essential is not None else 0
    rotation = fit_rotation_only(matches, h_inliers, threshold_px)
    if rotation is not None and rotation.num_inliers >= rotation_only_fraction * max(e_count, int(h_inliers.sum())):
        return rotation
    if h_inliers.sum() >= rotation_only_fraction * e_count:
        planar = decompose_plane_homography(H_norm, matches, h_inliers)
        if planar is not None:
            return planar
    return essential
