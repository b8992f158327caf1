"""Config schema of the relpose option `reloc3r`."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Reloc3rRelPoseConfig:
    """Reloc3r relative rotation + cross-attention centre correspondence (needs a local checkpoint)."""

    name: str = "reloc3r"
    checkpoint: str = "checkpoints/Reloc3r-512.pth"  # .pth ({'model': sd} or plain sd) or folder with model.safetensors + config.json
    variant: int = 512  # input size: 224 (short side 224, centre crop 224x224) or 512 (long side 512)
    device: str = "cpu"
    attention_layer: int = 5  # 0-based decoder block whose cross-attention gives the match (paper: the 6th)
    num_center_tokens: int = 4  # central query tokens (the authors: 4)
    top_k: int = 5  # strongest reference tokens per central token (the authors: 5)
    border_weight: float = 0.0  # attention factor of border reference tokens (0: dropped, as the authors)
    border_width: int = 1  # tokens from the grid edge that count as border
    min_image_std: float = 0.01  # images with a smaller grey-level std are textureless: confidence 0
    max_inconsistency_deg: float = 20.0  # confidence falls linearly to 0 as the two heads' rotations disagree by this much
    # Architecture fallbacks for what a checkpoint's tensor shapes do not show (the head counts);
    # widths and depths are read from the checkpoint. Defaults: the released models.
    enc_num_heads: int = 16
    dec_num_heads: int = 12
