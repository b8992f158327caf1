"""Loading (and, for tests and conversion, saving) Reloc3r checkpoints in the released forms.

* ``Reloc3r-512.pth`` / ``Reloc3r-224.pth``: ``torch.save({'model': state_dict, ...})``;
* a plain state dict saved with ``torch.save``;
* a Hugging Face folder (``siyan824/reloc3r-512``) with ``model.safetensors`` and ``config.json``
  (the model's constructor arguments).

The widths and depths are read from the tensors' shapes; the head counts, which no shape shows,
from ``config.json`` when present, else from the caller's architecture.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
from pathlib import Path

import torch

from lsgsfw.io.errors import FormatError

from .network import Reloc3rArchitecture, Reloc3rNet

WHERE_TO_GET_IT = (
    "download Reloc3r-512.pth or Reloc3r-224.pth (Hugging Face siyan824/reloc3r-512, siyan824/reloc3r-224) "
    "and put it there, or set relpose.checkpoint=/path/to/Reloc3r-512.pth (a .pth file, or a folder with "
    "model.safetensors and config.json)"
)


class CheckpointNotFoundError(FileNotFoundError):
    """The configured checkpoint file does not exist; the message says where to put it."""


def read_state_dict(path: str | Path) -> tuple[dict[str, torch.Tensor], dict]:
    """The state dict and the ``config.json`` contents (``{}`` without one) at ``path``."""
    path = Path(path).expanduser()
    if path.is_dir():
        path = path / "model.safetensors"
    if not path.exists():
        raise CheckpointNotFoundError(f"Reloc3r checkpoint not found: {path}; {WHERE_TO_GET_IT}")
    config = {}
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        try:
            state = load_file(str(path), device="cpu")
        except Exception as exc:
            raise FormatError(path, f"not a readable safetensors file ({exc})") from exc
        config_path = path.with_name("config.json")
        if config_path.exists():
            try:
                config = json.loads(config_path.read_text())
            except json.JSONDecodeError as exc:
                raise FormatError(config_path, f"invalid JSON ({exc})") from exc
    else:
        try:
            # Training checkpoints also pickle their argparse namespace; allow just that class.
            with torch.serialization.safe_globals([argparse.Namespace]):
                state = torch.load(str(path), map_location="cpu", weights_only=True)
        except Exception as exc:
            raise FormatError(path, f"not a readable torch checkpoint ({type(exc).__name__}: {exc})") from exc
        if isinstance(state, dict) and isinstance(state.get("model"), dict):
            state = state["model"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise FormatError(path, "expected a state dict (name -> tensor) or {'model': state dict}")
    # checkpoints saved from DistributedDataParallel prefix every key with "module."
    state = {k[len("module."):] if k.startswith("module.") else k: v for k, v in state.items()}
    return state, config


def architecture_from_state_dict(state: dict[str, torch.Tensor], config: dict, default: Reloc3rArchitecture, path: str | Path) -> Reloc3rArchitecture:
    """Sizes read from the tensors (widths, depths, patch) and ``config`` (heads, RoPE frequency)."""

    def tensor(key: str) -> torch.Tensor:
        if key not in state:
            raise FormatError(path, f"missing key {key!r}: not a Reloc3r checkpoint")
        return state[key]

    def depth(prefix: str) -> int:
        indices = {int(m.group(1)) for k in state if (m := re.match(rf"{prefix}\.(\d+)\.", k))}
        return max(indices) + 1 if indices else 0

    patch = tensor("patch_embed.proj.weight")  # [C_enc, 3, p, p]
    dec_fc1 = tensor("dec_blocks.0.mlp.fc1.weight")  # [hidden, C_dec]
    rope_freq = default.rope_freq
    if isinstance(config.get("pos_embed"), str) and config["pos_embed"].startswith("RoPE"):
        rope_freq = float(config["pos_embed"][len("RoPE"):])
    return Reloc3rArchitecture(
        patch_size=int(patch.shape[-1]),
        enc_embed_dim=int(patch.shape[0]),
        enc_depth=depth("enc_blocks"),
        enc_num_heads=int(config.get("enc_num_heads", default.enc_num_heads)),
        dec_embed_dim=int(tensor("decoder_embed.weight").shape[0]),
        dec_depth=depth("dec_blocks"),
        dec_num_heads=int(config.get("dec_num_heads", default.dec_num_heads)),
        mlp_ratio=float(dec_fc1.shape[0] / dec_fc1.shape[1]),
        rope_freq=rope_freq,
        num_resconv_blocks=depth("pose_head.res_conv"),
        head_width=int(tensor("pose_head.proj.weight").shape[0]),
    )


def load_network(path: str | Path, default: Reloc3rArchitecture = Reloc3rArchitecture()) -> Reloc3rNet:
    """A :class:`Reloc3rNet` with the weights at ``path`` (any released form), in eval mode.

    Every network parameter must be in the file with its shape; extra keys (training state,
    other heads) are ignored.
    """
    state, config = read_state_dict(path)
    arch = architecture_from_state_dict(state, config, default, path)
    with torch.device("meta"):
        net = Reloc3rNet(arch)
    expected = net.state_dict()
    missing = [k for k in expected if k not in state]
    if missing:
        raise FormatError(path, f"{len(missing)} Reloc3r parameters are missing, e.g. {missing[:5]}")
    for key, value in expected.items():
        if tuple(state[key].shape) != tuple(value.shape):
            raise FormatError(path, f"parameter {key!r} has shape {tuple(state[key].shape)}, expected {tuple(value.shape)}")
    net.load_state_dict({k: state[k].float() for k in expected}, strict=True, assign=True)
    return net.eval()


def save_network(net: Reloc3rNet, path: str | Path, form: str = "wrapped") -> Path:
    """Write ``net`` as a released checkpoint would be: ``form`` = "wrapped" (``{'model': sd}``
    .pth), "plain" (state-dict .pth) or "safetensors" (folder with model.safetensors + config.json)."""
    path = Path(path)
    state = {k: v.detach().contiguous() for k, v in net.state_dict().items()}
    if form == "wrapped":
        torch.save({"model": state, "epoch": 0}, path)
    elif form == "plain":
        torch.save(state, path)
    elif form == "safetensors":
        from safetensors.torch import save_file

        path.mkdir(parents=True, exist_ok=True)
        save_file(state, str(path / "model.safetensors"))
        arch = dataclasses.asdict(net.arch)
        config = {k: arch[k] for k in ("patch_size", "enc_embed_dim", "enc_depth", "enc_num_heads", "dec_embed_dim", "dec_depth", "dec_num_heads", "mlp_ratio")}
        config["pos_embed"] = f"RoPE{arch['rope_freq']:g}"
        (path / "config.json").write_text(json.dumps(config, indent=2))
    else:
        raise ValueError(f"unknown checkpoint form {form!r}; use 'wrapped', 'plain' or 'safetensors'")
    return path
