"""AnyLoc's local features: the "value" (or key/query/token) facet of one DINOv2 block."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F

from .backbone import DenseBackbone, resize_long_side
from .dinov2_vit import ARCHS, PATCH_SIZE, DinoVisionTransformer, build_dinov2

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
FACETS = ("query", "key", "value", "token")
CHECKPOINT_URL = "https://dl.fbaipublicfiles.com/dinov2/dinov2_{model}14/dinov2_{model}14_pretrain.pth"


def checkpoint_file_name(model: str) -> str:
    return f"dinov2_{model}14_pretrain.pth"


def load_dinov2_checkpoint(model: str, path: str | Path | None) -> DinoVisionTransformer:
    """DINOv2 ``model`` with the weights of an official flat state dict at ``path`` (strict)."""
    where = CHECKPOINT_URL.format(model=model)
    if path is None:
        raise FileNotFoundError(
            f"the dinov2 backbone needs a checkpoint: download {checkpoint_file_name(model)} from {where} "
            f"and set retriever.backbone.checkpoint=/path/to/{checkpoint_file_name(model)}"
        )
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(
            f"DINOv2 checkpoint {path} does not exist: put {checkpoint_file_name(model)} (from {where}) there "
            f"or point retriever.backbone.checkpoint at it"
        )
    state = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(state, dict):
        raise ValueError(f"{path}: expected a state dict, got {type(state).__name__}")
    network = build_dinov2(model)
    expected = network.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise ValueError(
            f"{path} is not a {checkpoint_file_name(model)} state dict: missing keys {missing[:5]}"
            f"{' ...' if len(missing) > 5 else ''}, unexpected keys {unexpected[:5]}{' ...' if len(unexpected) > 5 else ''}"
        )
    for key, tensor in expected.items():
        if tuple(state[key].shape) != tuple(tensor.shape):
            raise ValueError(f"{path}: key {key!r} has shape {tuple(state[key].shape)}, {model} expects {tuple(tensor.shape)}")
    network.load_state_dict(state, strict=True)
    return network.eval()


@torch.no_grad()
def extract_facet(network: DinoVisionTransformer, images: torch.Tensor, layer: int, facet: str) -> torch.Tensor:
    """Patch features ``[B, N, D]`` (CLS dropped) of ``facet`` at block ``layer`` (0-based).

    ``query``/``key``/``value`` are the thirds of that block's ``attn.qkv`` output (heads
    concatenated), ``token`` is the block's output. Blocks after ``layer`` are not run.
    """
    if not 0 <= layer < len(network.blocks):
        raise ValueError(f"DINOv2 layer {layer} out of range: the model has blocks 0..{len(network.blocks) - 1}")
    if facet not in FACETS:
        raise ValueError(f"unknown DINOv2 facet {facet!r}; choose one of {', '.join(FACETS)}")
    tokens = network.prepare_tokens(images)  # [B, 1 + N, D]
    for block in network.blocks[:layer]:
        tokens = block(tokens)
    block = network.blocks[layer]
    if facet == "token":
        features = block(tokens)
    else:
        dim = tokens.shape[-1]
        qkv = block.attn.qkv(block.norm1(tokens))  # [B, 1 + N, 3D]
        part = FACETS.index(facet)
        features = qkv[..., part * dim : (part + 1) * dim]
    return features[:, 1:]


def crop_to_patch_multiple(images: torch.Tensor) -> torch.Tensor:
    """Centre crop of ``[B, 3, H, W]`` to the largest multiple of 14 on each side (at least 14).

    The offsets are torchvision ``CenterCrop``'s, which AnyLoc uses: half the excess rounded to
    even (an excess of 3 starts the crop at 2, not 1)."""
    height, width = images.shape[-2:]
    if height < PATCH_SIZE or width < PATCH_SIZE:  # too small to crop: upscale to one patch
        images = F.interpolate(images, size=(max(height, PATCH_SIZE), max(width, PATCH_SIZE)), mode="bilinear", align_corners=False)
        height, width = images.shape[-2:]
    new_h, new_w = height // PATCH_SIZE * PATCH_SIZE, width // PATCH_SIZE * PATCH_SIZE
    top, left = round((height - new_h) / 2), round((width - new_w) / 2)
    return images[..., top : top + new_h, left : left + new_w]


class DinoV2Backbone(DenseBackbone):
    """DINOv2 facet features, L2-normalised, one per 14 x 14 patch."""

    def __init__(
        self,
        model: str = "vitg",
        checkpoint: str | Path | None = None,
        layer: int | None = None,
        facet: str = "value",
        image_size: int = 320,
        device: str = "cpu",
        network: DinoVisionTransformer | None = None,
    ) -> None:
        if model not in ARCHS:
            raise ValueError(f"unknown retriever.backbone.model {model!r}; choose one of {', '.join(ARCHS)}")
        if facet not in FACETS:
            raise ValueError(f"unknown retriever.backbone.facet {facet!r}; choose one of {', '.join(FACETS)}")
        self.model = model
        self.layer = ARCHS[model].anyloc_layer if layer is None else int(layer)
        if not 0 <= self.layer < ARCHS[model].depth:
            raise ValueError(f"retriever.backbone.layer={self.layer} out of range for {model} (0..{ARCHS[model].depth - 1})")
        self.facet = facet
        self.image_size = int(image_size)
        self.device = torch.device(device)
        self.checkpoint = None if checkpoint is None else Path(checkpoint).expanduser()
        self.network = (network if network is not None else load_dinov2_checkpoint(model, self.checkpoint)).to(self.device).eval()
        self.dim = ARCHS[model].embed_dim

    def settings(self) -> dict[str, Any]:
        checkpoint: Any = None
        if self.checkpoint is not None and self.checkpoint.is_file():
            stat = self.checkpoint.stat()
            checkpoint = [str(self.checkpoint.resolve()), stat.st_size, stat.st_mtime_ns]
        return {
            "backbone": "dinov2", "model": self.model, "layer": self.layer, "facet": self.facet,
            "image_size": self.image_size, "checkpoint": checkpoint, "version": 2,  # 2: CenterCrop offsets
        }

    def preprocess(self, image: torch.Tensor) -> torch.Tensor:
        """``[H, W, 3]`` in [0, 1] -> ``[1, 3, h, w]`` resized, cropped to multiples of 14, ImageNet-normalised."""
        chw = crop_to_patch_multiple(resize_long_side(image, self.image_size).clamp(0, 1))
        mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
        std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
        return ((chw - mean) / std).to(self.device)

    @torch.no_grad()
    def describe(self, image: torch.Tensor) -> torch.Tensor:
        features = extract_facet(self.network, self.preprocess(image), self.layer, self.facet)[0]  # [N, D]
        return F.normalize(features.float(), dim=-1).cpu()
