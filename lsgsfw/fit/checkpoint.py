"""Training checkpoints: one file, replaced atomically, so a ``kill -9`` leaves the last complete one.

A checkpoint holds everything the next iteration depends on: the raw Gaussians, Adam's moments,
the densifier's accumulators and random state, the exposure maps, the view order and the curves;
resuming from it continues the run as if it had not stopped. It also records the settings it was
made with, and a resume with other settings is refused.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from ..errors import UserError
from ..io.atomic import replacing

CHECKPOINT_NAME = "checkpoint.pt"
FORMAT_VERSION = 1


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> None:
    """Write ``state`` to ``path`` (temporary file, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path, suffix=f".tmp{os.getpid()}") as tmp:
        with open(tmp, "wb") as handle:
            torch.save({"format_version": FORMAT_VERSION, **state}, handle)
            handle.flush()
            os.fsync(handle.fileno())


def load_checkpoint(path: str | Path, settings: dict[str, Any]) -> dict[str, Any] | None:
    """The checkpoint at ``path`` (None if there is none); UserError when it was made with other
    ``settings`` or cannot be read."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as error:  # a file that is not a checkpoint of ours
        raise UserError(f"{path}: cannot read the checkpoint ({type(error).__name__}: {error}); delete it to start over") from error
    if state.get("format_version") != FORMAT_VERSION:
        raise UserError(f"{path}: checkpoint format {state.get('format_version')}, expected {FORMAT_VERSION}; delete it to start over")
    if state.get("settings") != settings:
        changed = sorted(k for k in set(settings) | set(state.get("settings", {})) if settings.get(k) != state.get("settings", {}).get(k))
        raise UserError(f"{path}: the checkpoint was made with other settings ({', '.join(changed)}); "
                        "use the same ones, another hydra.run.dir, or delete it to start over")
    return state


__all__ = ["CHECKPOINT_NAME", "load_checkpoint", "save_checkpoint"]
