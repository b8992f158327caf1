"""The `reloc3r` RelPose: Reloc3r's relative rotation and a cross-attention centre match.

Input order as in the authors' LSGS-Loc code: view1 = the reference (render), view2 = the
query. The network's ``pose2to1`` then maps query-camera coordinates into the reference camera
(``ref_from_query``); lsgsfw's ``query_from_ref`` is its inverse:
``R = R_2to1^T``, ``t = -R_2to1^T t_2to1`` (normalised to a unit direction). The match comes from
the query branch's cross-attention to the reference in decoder block ``attention_layer``.

Confidence: 0 for textureless images (the network's output means nothing there); otherwise
how well the two heads agree — ``pose1to2`` should be the inverse of ``pose2to1`` — falling
linearly from 1 (agreement) to 0 at ``max_inconsistency_deg``.
"""

from __future__ import annotations

from typing import Any

import torch

from lsgsfw.interfaces import RelPose
from lsgsfw.types import Camera, RelPoseEstimate

from .attention_match import match_center
from .checkpoint import load_network
from .network import Reloc3rArchitecture, Reloc3rNet
from .preprocess import plan_transform, prepare_input

# x <-> y swap of camera axes (a reflection, P = P^T = P^-1): portrait pairs run transposed
SWAP_XY = torch.tensor([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)


def rotation_angle_deg(R: torch.Tensor) -> float:
    return float(torch.rad2deg(torch.arccos(((torch.trace(R) - 1.0) / 2.0).clamp(-1.0, 1.0))))


def clamp_to_image(pixel: torch.Tensor, width: int, height: int) -> torch.Tensor:
    return torch.stack([pixel[0].clamp(0.5, width - 0.5), pixel[1].clamp(0.5, height - 0.5)])


class Reloc3rRelPose(RelPose):
    """Reloc3r relative pose (see module doc). Build with :meth:`from_checkpoint` or give a network."""

    def __init__(self, cfg: Any, network: Reloc3rNet) -> None:
        self.cfg = cfg
        self.device = torch.device(cfg.device)
        self.network = network.to(self.device).eval()
        if not 0 <= cfg.attention_layer < len(network.dec_blocks):
            raise ValueError(f"relpose.attention_layer={cfg.attention_layer} but the network has decoder blocks 0..{len(network.dec_blocks) - 1}")

    @classmethod
    def from_checkpoint(cls, cfg: Any) -> "Reloc3rRelPose":
        """Load ``cfg.checkpoint`` (a missing file raises an error that says where to put it)."""
        default = Reloc3rArchitecture(enc_num_heads=cfg.enc_num_heads, dec_num_heads=cfg.dec_num_heads)
        return cls(cfg, load_network(cfg.checkpoint, default))

    def estimate(self, query: torch.Tensor, query_camera: Camera, reference: torch.Tensor, reference_camera: Camera) -> RelPoseEstimate:
        cfg = self.cfg
        flat = [float(img.detach().float().mean(dim=-1).std()) for img in (query, reference)]
        if min(flat) < cfg.min_image_std or not all(torch.isfinite(torch.tensor(flat))):
            return self._low_confidence(query_camera, reference_camera, f"textureless image (grey std {min(flat):.4f} < {cfg.min_image_std})")

        transposed = query.shape[0] > query.shape[1]  # portrait: run the (landscape-trained) network on x<->y swapped images
        if transposed:
            query, reference = query.transpose(0, 1), reference.transpose(0, 1)
        query_tf = plan_transform(query.shape[1], query.shape[0], cfg.variant, self.network.arch.patch_size)
        ref_tf = plan_transform(reference.shape[1], reference.shape[0], cfg.variant, self.network.arch.patch_size)
        view_ref = prepare_input(reference, ref_tf).to(self.device)
        view_query = prepare_input(query, query_tf).to(self.device)
        with torch.inference_mode():
            out = self.network(view_ref, view_query, attention_layer=cfg.attention_layer)

        ref_from_query = out.pose2to1[0].double().cpu()  # [4, 4] cam1_from_cam2
        rotation = ref_from_query[:3, :3].T
        translation = -rotation @ ref_from_query[:3, 3]
        inconsistency = rotation_angle_deg(out.pose1to2[0, :3, :3].double().cpu() @ ref_from_query[:3, :3])

        match = match_center(
            out.cross_attention[0].cpu(), out.grid2, out.grid1, self.network.arch.patch_size,
            cfg.num_center_tokens, cfg.top_k, cfg.border_weight, cfg.border_width,
        )
        query_pixel = query_tf.to_image(match.query_pixel)
        ref_pixel = ref_tf.to_image(match.ref_pixel)
        if transposed:
            rotation, translation = SWAP_XY @ rotation @ SWAP_XY, SWAP_XY @ translation
            query_pixel, ref_pixel = query_pixel.flip(0), ref_pixel.flip(0)

        norm = float(translation.norm())
        translation = translation / norm if norm > 1e-12 else torch.zeros(3, dtype=torch.float64)
        pose = torch.eye(4, dtype=torch.float64)
        pose[:3, :3], pose[:3, 3] = rotation, translation
        confidence = max(0.0, 1.0 - inconsistency / cfg.max_inconsistency_deg)
        return RelPoseEstimate(
            query_from_ref=pose,
            query_pixel=clamp_to_image(query_pixel, query_camera.width, query_camera.height),
            ref_pixel=clamp_to_image(ref_pixel, reference_camera.width, reference_camera.height),
            confidence=float(confidence),
            diagnostics={
                "method": "reloc3r", "reason": "", "head_inconsistency_deg": inconsistency,
                "attention_top_mass": match.top_mass, "attention_layer": cfg.attention_layer,
                "input_size_query": list(query_tf.input_size), "input_size_ref": list(ref_tf.input_size), "transposed": transposed,
            },
        )

    @staticmethod
    def _low_confidence(query_camera: Camera, reference_camera: Camera, reason: str) -> RelPoseEstimate:
        """Identity rotation, confidence 0; the query centre is mapped as if the cameras coincided."""
        query_pixel = torch.tensor([query_camera.width / 2.0, query_camera.height / 2.0], dtype=torch.float64)
        ray = torch.linalg.inv(query_camera.K) @ torch.cat([query_pixel, torch.ones(1, dtype=torch.float64)])
        projected = reference_camera.K @ ray
        ref_pixel = clamp_to_image(projected[:2] / projected[2], reference_camera.width, reference_camera.height)
        return RelPoseEstimate(torch.eye(4, dtype=torch.float64), query_pixel, ref_pixel, 0.0, {"method": "reloc3r", "reason": reason})
