"""The Reloc3r relative-pose network (an independent implementation).

Module and parameter names follow the released checkpoints (CroCo/DUSt3R lineage), so a
released state dict loads with ``strict=True``:

* ``patch_embed.proj`` — 16x16 patchify convolution, no absolute position embedding (2D RoPE).
* ``enc_blocks.N.{norm1, attn.qkv, attn.proj, norm2, mlp.fc1, mlp.fc2}``, ``enc_norm`` — the ViT
  encoder shared by both images.
* ``decoder_embed`` — encoder width -> decoder width.
* ``dec_blocks.N.{norm1, attn.qkv, attn.proj, norm2, cross_attn.{projq, projk, projv, proj},
  norm_y, norm3, mlp.fc1, mlp.fc2}``, ``dec_norm`` — the decoder shared by both branches;
  branch 1 cross-attends to branch 2 and vice versa, both with the previous block's outputs.
* ``pose_head.{proj, res_conv.N.res_conv{1,2,3}, more_mlps.{0,2}, fc_t, fc_rot}`` — per-token
  linear, residual 1x1-convolution blocks, global average pooling, MLP, a 3-vector translation
  and a 9-vector projected onto SO(3) by SVD.

Output convention (as the authors define it): the head of branch ``b`` returns the pose of
camera ``b`` relative to the other one; for the pair (view1, view2) ``pose2`` is
``pose2to1 = inv(cam1_to_world) @ cam2_to_world``, i.e. it maps camera-2 coordinates into
camera-1 coordinates (``cam1_from_cam2``). Translations carry no metric scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

LAYER_NORM_EPS = 1e-6


@dataclass(frozen=True)
class Reloc3rArchitecture:
    """Sizes of the network. Defaults are the released Reloc3r-224/512 checkpoints (ViT-L encoder, ViT-B decoder)."""

    patch_size: int = 16
    enc_embed_dim: int = 1024
    enc_depth: int = 24
    enc_num_heads: int = 16
    dec_embed_dim: int = 768
    dec_depth: int = 12
    dec_num_heads: int = 12
    mlp_ratio: float = 4.0
    rope_freq: float = 100.0
    num_resconv_blocks: int = 2
    head_width: int = 0  # pose-head channels; 0: 4 * patch_size^2 as released (smaller only for fast tests)

    @property
    def pose_head_width(self) -> int:
        return self.head_width or 4 * self.patch_size**2

    def __post_init__(self) -> None:
        for dim, heads, what in ((self.enc_embed_dim, self.enc_num_heads, "encoder"), (self.dec_embed_dim, self.dec_num_heads, "decoder")):
            if dim % heads or (dim // heads) % 4:
                raise ValueError(f"{what} width {dim} must split into {heads} heads of a size divisible by 4 (2D RoPE)")


class RoPE2D(nn.Module):
    """2D rotary position embedding: the first half of each head's channels rotates with the
    token row ``y``, the second half with its column ``x`` (frequencies ``freq^(-2k/D)``)."""

    def __init__(self, freq: float = 100.0) -> None:
        super().__init__()
        self.freq = freq
        self._tables: dict[tuple, tuple[torch.Tensor, torch.Tensor]] = {}

    def _cos_sin(self, dim: int, length: int, device: torch.device, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        """``[length, dim]`` cosines and sines of the angles of integer positions 0..length-1."""
        key = (dim, length, device, dtype)
        if key not in self._tables:
            inv_freq = 1.0 / (self.freq ** (torch.arange(0, dim, 2, device=device, dtype=torch.float32) / dim))  # [D/2]
            angles = torch.arange(length, device=device, dtype=torch.float32)[:, None] * inv_freq  # [L, D/2]
            angles = torch.cat([angles, angles], dim=-1)
            self._tables[key] = (angles.cos().to(dtype), angles.sin().to(dtype))
        return self._tables[key]

    def _rotate(self, tokens: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
        """1D RoPE of ``tokens`` ``[B, heads, N, D]`` at integer ``positions`` ``[B, N]``."""
        cos, sin = self._cos_sin(tokens.shape[-1], int(positions.max()) + 1, tokens.device, tokens.dtype)
        cos, sin = cos[positions][:, None], sin[positions][:, None]  # [B, 1, N, D]
        first, second = tokens.chunk(2, dim=-1)
        rotated_half = torch.cat([-second, first], dim=-1)
        return tokens * cos + rotated_half * sin

    def forward(self, tokens: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
        """``tokens`` ``[B, heads, N, D]``, ``positions`` ``[B, N, 2]`` (row y, column x)."""
        y_part, x_part = tokens.chunk(2, dim=-1)
        return torch.cat([self._rotate(y_part, positions[..., 0]), self._rotate(x_part, positions[..., 1])], dim=-1)


def attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, return_weights: bool) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Softmax attention of ``[B, heads, N, D]`` tensors; the weights ``[B, heads, Nq, Nk]`` on request."""
    if not return_weights:
        return F.scaled_dot_product_attention(q, k, v), None
    weights = torch.softmax((q @ k.transpose(-2, -1)) * q.shape[-1] ** -0.5, dim=-1)
    return weights @ v, weights


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class SelfAttention(nn.Module):
    def __init__(self, dim: int, num_heads: int, rope: RoPE2D) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.rope = rope

    def forward(self, x: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
        B, N, C = x.shape
        qkv = self.qkv(x).reshape(B, N, 3, self.num_heads, C // self.num_heads).permute(2, 0, 3, 1, 4)  # [3, B, heads, N, D]
        q, k, v = qkv[0], qkv[1], qkv[2]
        out, _ = attend(self.rope(q, positions), self.rope(k, positions), v, return_weights=False)
        return self.proj(out.transpose(1, 2).reshape(B, N, C))


class CrossAttention(nn.Module):
    def __init__(self, dim: int, num_heads: int, rope: RoPE2D) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.projq = nn.Linear(dim, dim)
        self.projk = nn.Linear(dim, dim)
        self.projv = nn.Linear(dim, dim)
        self.proj = nn.Linear(dim, dim)
        self.rope = rope

    def _heads(self, x: torch.Tensor) -> torch.Tensor:
        B, N, C = x.shape
        return x.reshape(B, N, self.num_heads, C // self.num_heads).transpose(1, 2)  # [B, heads, N, D]

    def forward(
        self, x: torch.Tensor, memory: torch.Tensor, x_positions: torch.Tensor, memory_positions: torch.Tensor, return_weights: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Tokens ``x`` ``[B, Nq, C]`` attend to ``memory`` ``[B, Nk, C]``; weights ``[B, heads, Nq, Nk]``."""
        B, Nq, C = x.shape
        q = self.rope(self._heads(self.projq(x)), x_positions)
        k = self.rope(self._heads(self.projk(memory)), memory_positions)
        out, weights = attend(q, k, self._heads(self.projv(memory)), return_weights)
        return self.proj(out.transpose(1, 2).reshape(B, Nq, C)), weights


class EncoderBlock(nn.Module):
    def __init__(self, dim: int, num_heads: int, mlp_ratio: float, rope: RoPE2D) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=LAYER_NORM_EPS)
        self.attn = SelfAttention(dim, num_heads, rope)
        self.norm2 = nn.LayerNorm(dim, eps=LAYER_NORM_EPS)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))

    def forward(self, x: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), positions)
        return x + self.mlp(self.norm2(x))


class DecoderBlock(nn.Module):
    def __init__(self, dim: int, num_heads: int, mlp_ratio: float, rope: RoPE2D) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=LAYER_NORM_EPS)
        self.attn = SelfAttention(dim, num_heads, rope)
        self.cross_attn = CrossAttention(dim, num_heads, rope)
        self.norm2 = nn.LayerNorm(dim, eps=LAYER_NORM_EPS)
        self.norm3 = nn.LayerNorm(dim, eps=LAYER_NORM_EPS)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.norm_y = nn.LayerNorm(dim, eps=LAYER_NORM_EPS)  # normalises the other branch ("memory")

    def forward(
        self, x: torch.Tensor, memory: torch.Tensor, x_positions: torch.Tensor, memory_positions: torch.Tensor, return_weights: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        x = x + self.attn(self.norm1(x), x_positions)
        cross, weights = self.cross_attn(self.norm2(x), self.norm_y(memory), x_positions, memory_positions, return_weights)
        x = x + cross
        return x + self.mlp(self.norm3(x)), weights


class ResConvBlock(nn.Module):
    """Three 1x1 convolutions with ReLU, added to the input."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.res_conv1 = nn.Conv2d(channels, channels, 1)
        self.res_conv2 = nn.Conv2d(channels, channels, 1)
        self.res_conv3 = nn.Conv2d(channels, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + F.relu(self.res_conv3(F.relu(self.res_conv2(F.relu(self.res_conv1(x))))))


def svd_rotation(matrix9: torch.Tensor) -> torch.Tensor:
    """``[B, 9]`` -> ``[B, 3, 3]``: the rotation nearest the matrix with unit-normalised rows."""
    m = F.normalize(matrix9.reshape(-1, 3, 3), p=2, dim=-1)
    u, _, vh = torch.linalg.svd(m)
    det = torch.det(u @ vh)
    fix = torch.ones_like(m[:, 0])  # [B, 3]
    fix[:, 2] = det
    return u @ torch.diag_embed(fix) @ vh


class PoseHead(nn.Module):
    """Decoder tokens ``[B, h*w, C]`` -> relative pose ``[B, 4, 4]``."""

    def __init__(self, dec_embed_dim: int, width: int, num_resconv_blocks: int) -> None:
        super().__init__()
        self.proj = nn.Linear(dec_embed_dim, width)
        self.res_conv = nn.ModuleList([ResConvBlock(width) for _ in range(num_resconv_blocks)])
        self.more_mlps = nn.Sequential(nn.Linear(width, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU())
        self.fc_t = nn.Linear(width, 3)
        self.fc_rot = nn.Linear(width, 9)

    def forward(self, tokens: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
        B = tokens.shape[0]
        feat = self.proj(tokens).transpose(1, 2).reshape(B, -1, grid[0], grid[1])  # [B, C', h, w]
        for block in self.res_conv:
            feat = block(feat)
        feat = self.more_mlps(feat.mean(dim=(2, 3)))  # global average pooling -> [B, C']
        pose = torch.zeros(B, 4, 4, dtype=feat.dtype, device=feat.device)
        pose[:, :3, :3] = svd_rotation(self.fc_rot(feat))
        pose[:, :3, 3] = self.fc_t(feat)
        pose[:, 3, 3] = 1.0
        return pose


@dataclass
class Reloc3rOutput:
    """Network outputs for a batch of pairs (view1, view2).

    Attributes:
        pose1to2: ``[B, 4, 4]`` head of branch 1 (cam2_from_cam1).
        pose2to1: ``[B, 4, 4]`` head of branch 2 (cam1_from_cam2), the one the authors use.
        cross_attention: ``[B, heads, N2, N1]`` cross-attention of branch 2's tokens to branch 1's
            in the captured decoder block (None when none was asked for).
        grid1, grid2: token grids ``(rows, cols)`` of both images.
    """

    pose1to2: torch.Tensor
    pose2to1: torch.Tensor
    cross_attention: torch.Tensor | None
    grid1: tuple[int, int]
    grid2: tuple[int, int]


class Reloc3rNet(nn.Module):
    """Siamese ViT encoder, two-branch cross-attention decoder and pose head."""

    def __init__(self, arch: Reloc3rArchitecture = Reloc3rArchitecture()) -> None:
        super().__init__()
        self.arch = arch
        self.rope = RoPE2D(arch.rope_freq)  # no parameters: nothing in the state dict
        self.patch_embed = nn.Module()
        self.patch_embed.proj = nn.Conv2d(3, arch.enc_embed_dim, arch.patch_size, stride=arch.patch_size)
        self.enc_blocks = nn.ModuleList(
            [EncoderBlock(arch.enc_embed_dim, arch.enc_num_heads, arch.mlp_ratio, self.rope) for _ in range(arch.enc_depth)]
        )
        self.enc_norm = nn.LayerNorm(arch.enc_embed_dim, eps=LAYER_NORM_EPS)
        self.decoder_embed = nn.Linear(arch.enc_embed_dim, arch.dec_embed_dim)
        self.dec_blocks = nn.ModuleList(
            [DecoderBlock(arch.dec_embed_dim, arch.dec_num_heads, arch.mlp_ratio, self.rope) for _ in range(arch.dec_depth)]
        )
        self.dec_norm = nn.LayerNorm(arch.dec_embed_dim, eps=LAYER_NORM_EPS)
        self.pose_head = PoseHead(arch.dec_embed_dim, arch.pose_head_width, arch.num_resconv_blocks)

    def encode(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int]]:
        """``[B, 3, H, W]`` in [-1, 1] -> tokens ``[B, h*w, C]``, positions ``[B, h*w, 2]`` (y, x), grid (h, w)."""
        B, _, H, W = image.shape
        p = self.arch.patch_size
        if H % p or W % p:
            raise ValueError(f"Reloc3r input size {W}x{H} must be a multiple of the patch size {p}")
        x = self.patch_embed.proj(image)  # [B, C, h, w]
        h, w = x.shape[-2:]
        x = x.flatten(2).transpose(1, 2)  # row-major tokens: index = row * w + col
        rows, cols = torch.meshgrid(torch.arange(h, device=image.device), torch.arange(w, device=image.device), indexing="ij")
        positions = torch.stack([rows.reshape(-1), cols.reshape(-1)], dim=-1)[None].expand(B, -1, -1)
        for block in self.enc_blocks:
            x = block(x, positions)
        return self.enc_norm(x), positions, (h, w)

    def forward(self, view1: torch.Tensor, view2: torch.Tensor, attention_layer: int | None = None) -> Reloc3rOutput:
        """Relative poses of ``view1``, ``view2`` ``[B, 3, H_i, W_i]`` (normalised to [-1, 1]).

        ``attention_layer``: 0-based decoder block whose branch-2 cross-attention is returned.
        """
        if attention_layer is not None and not 0 <= attention_layer < len(self.dec_blocks):
            raise ValueError(f"attention_layer {attention_layer} is outside the decoder's blocks 0..{len(self.dec_blocks) - 1}")
        if view1.shape[-2:] == view2.shape[-2:]:  # one encoder pass for both
            tokens, positions, grid = self.encode(torch.cat([view1, view2]))
            (f1, f2), (pos1, pos2), grid1, grid2 = tokens.chunk(2), positions.chunk(2), grid, grid
        else:
            (f1, pos1, grid1), (f2, pos2, grid2) = self.encode(view1), self.encode(view2)
        f1, f2 = self.decoder_embed(f1), self.decoder_embed(f2)
        captured = None
        for index, block in enumerate(self.dec_blocks):
            capture = index == attention_layer
            new_f1, _ = block(f1, f2, pos1, pos2)
            new_f2, weights = block(f2, f1, pos2, pos1, return_weights=capture)
            if capture:
                captured = weights
            f1, f2 = new_f1, new_f2
        f1, f2 = self.dec_norm(f1), self.dec_norm(f2)
        return Reloc3rOutput(self.pose_head(f1, grid1), self.pose_head(f2, grid2), captured, grid1, grid2)


def expected_state_dict_shapes(arch: Reloc3rArchitecture = Reloc3rArchitecture()) -> dict[str, tuple[int, ...]]:
    """Parameter name -> shape of a checkpoint for ``arch``, built on the meta device (no memory)."""
    with torch.device("meta"):
        net = Reloc3rNet(arch)
    return {name: tuple(tensor.shape) for name, tensor in net.state_dict().items()}
