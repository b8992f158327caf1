"""The DINOv2 vision transformer (patch 14), written to load the official checkpoints.

Parameter names and shapes follow the released ``dinov2_vit{s,b,l,g}14_pretrain.pth`` flat
state dicts: ``cls_token [1, 1, D]``, ``pos_embed [1, 1 + 37 * 37, D]`` (trained at 518 px),
``mask_token [1, D]``, ``patch_embed.proj.{weight [D, 3, 14, 14], bias}``, per block
``blocks.N.norm1``, ``attn.qkv [3D, D]``, ``attn.proj``, ``ls1.gamma [D]``, ``norm2``, ``mlp.fc1/fc2``
(ViT-S/B/L) or the SwiGLU ``mlp.w12 [2H, D]/mlp.w3 [D, H]`` (ViT-G), ``ls2.gamma``, and the final
``norm``. The pretrain models have no register tokens.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

PATCH_SIZE = 14
PRETRAIN_GRID = 37  # 518 / 14: pos_embed covers a 37 x 37 patch grid


@dataclass(frozen=True)
class VitArch:
    embed_dim: int
    depth: int
    num_heads: int
    swiglu: bool  # ViT-G's fused SwiGLU FFN instead of the GELU MLP
    anyloc_layer: int  # AnyLoc's 0-based block for the value facet


ARCHS: dict[str, VitArch] = {
    "vits": VitArch(384, 12, 6, False, 10),
    "vitb": VitArch(768, 12, 12, False, 10),
    "vitl": VitArch(1024, 24, 16, False, 20),
    "vitg": VitArch(1536, 40, 24, True, 31),
}


class PatchEmbed(nn.Module):
    def __init__(self, embed_dim: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(3, embed_dim, kernel_size=PATCH_SIZE, stride=PATCH_SIZE)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """``[B, 3, H, W]`` (multiples of 14) -> ``[B, H/14 * W/14, D]``."""
        return self.proj(images).flatten(2).transpose(1, 2)


class LayerScale(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.gamma = nn.Parameter(torch.ones(dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gamma


class Attention(nn.Module):
    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        batch, tokens, dim = x.shape
        qkv = self.qkv(x).reshape(batch, tokens, 3, self.num_heads, dim // self.num_heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)  # each [B, heads, N, D / heads]
        out = F.scaled_dot_product_attention(q, k, v)
        return self.proj(out.transpose(1, 2).reshape(batch, tokens, dim))


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class SwiGLUFFN(nn.Module):
    """ViT-G's FFN: ``w3(silu(a) * b)`` with ``[a, b] = w12(x)``; hidden size 2/3 of 4D, rounded up to 8."""

    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        hidden = (int(hidden * 2 / 3) + 7) // 8 * 8
        self.w12 = nn.Linear(dim, 2 * hidden)
        self.w3 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        gate, value = self.w12(x).chunk(2, dim=-1)
        return self.w3(F.silu(gate) * value)


class Block(nn.Module):
    def __init__(self, dim: int, num_heads: int, swiglu: bool) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = Attention(dim, num_heads)
        self.ls1 = LayerScale(dim)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = SwiGLUFFN(dim, 4 * dim) if swiglu else Mlp(dim, 4 * dim)
        self.ls2 = LayerScale(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.ls1(self.attn(self.norm1(x)))
        return x + self.ls2(self.mlp(self.norm2(x)))


class DinoVisionTransformer(nn.Module):
    """DINOv2 ViT/14 backbone (no head), inputs ``[B, 3, H, W]`` with H, W multiples of 14."""

    #: DINOv2's hub models interpolate the position grid with this offset (antialias off)
    interpolate_offset = 0.1

    def __init__(self, arch: VitArch) -> None:
        super().__init__()
        dim = arch.embed_dim
        self.arch = arch
        self.patch_embed = PatchEmbed(dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, 1 + PRETRAIN_GRID**2, dim))
        self.mask_token = nn.Parameter(torch.zeros(1, dim))  # used in training only; kept for strict loading
        self.blocks = nn.ModuleList(Block(dim, arch.num_heads, arch.swiglu) for _ in range(arch.depth))
        self.norm = nn.LayerNorm(dim, eps=1e-6)

    def interpolate_pos_encoding(self, grid_h: int, grid_w: int) -> torch.Tensor:
        """Position embeddings ``[1, 1 + grid_h * grid_w, D]`` for a ``grid_h x grid_w`` patch grid (bicubic)."""
        num_trained = self.pos_embed.shape[1] - 1
        if grid_h * grid_w == num_trained and grid_h == grid_w:
            return self.pos_embed
        side = int(math.sqrt(num_trained))
        cls_pos, patch_pos = self.pos_embed[:, :1], self.pos_embed[:, 1:]
        patch_pos = patch_pos.reshape(1, side, side, -1).permute(0, 3, 1, 2).float()  # [1, D, side, side]
        scale = ((grid_h + self.interpolate_offset) / side, (grid_w + self.interpolate_offset) / side)
        patch_pos = F.interpolate(patch_pos, scale_factor=scale, mode="bicubic", align_corners=False)
        if patch_pos.shape[-2:] != (grid_h, grid_w):  # guard against rounding of the scale factor
            patch_pos = F.interpolate(patch_pos, size=(grid_h, grid_w), mode="bicubic", align_corners=False)
        patch_pos = patch_pos.permute(0, 2, 3, 1).reshape(1, grid_h * grid_w, -1).to(self.pos_embed.dtype)
        return torch.cat([cls_pos, patch_pos], dim=1)

    def prepare_tokens(self, images: torch.Tensor) -> torch.Tensor:
        """``[B, 3, H, W]`` -> tokens ``[B, 1 + H/14 * W/14, D]`` (CLS first) with position embeddings."""
        height, width = images.shape[-2:]
        if height % PATCH_SIZE or width % PATCH_SIZE:
            raise ValueError(f"DINOv2 input size must be a multiple of {PATCH_SIZE}, got {height}x{width}")
        patches = self.patch_embed(images)  # [B, N, D]
        tokens = torch.cat([self.cls_token.expand(patches.shape[0], -1, -1), patches], dim=1)
        return tokens + self.interpolate_pos_encoding(height // PATCH_SIZE, width // PATCH_SIZE)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Normalised tokens ``[B, 1 + N, D]`` after the last block."""
        tokens = self.prepare_tokens(images)
        for block in self.blocks:
            tokens = block(tokens)
        return self.norm(tokens)


def build_dinov2(model: str) -> DinoVisionTransformer:
    """An uninitialised DINOv2 ``vits`` / ``vitb`` / ``vitl`` / ``vitg`` (patch 14)."""
    if model not in ARCHS:
        raise ValueError(f"unknown DINOv2 model {model!r}; choose one of {', '.join(ARCHS)}")
    return DinoVisionTransformer(ARCHS[model])
