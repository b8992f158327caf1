"""``pipeline.device``: where the map, the query images, the renderer and the refiner run.

``cpu`` (the default) or ``cuda``. The map and each query image are moved to the device; the
renderer renders on the map's device, and the refiner optimises through those renders. Stages
with a device option of their own (the retriever's and Reloc3r's networks) keep it: the
retriever describes the query on the CPU side, where it described the database images.

Both checks run before anything is loaded, and each refusal is one line (exit status 2): a CUDA
run on a machine without CUDA, and a renderer that does not run on the device (``renderer=torch``
sorts and bins on the host: CPU only; its ``supported_devices`` say so).
"""

from __future__ import annotations

import torch

from .errors import ConfigError

DEVICES = ("cpu", "cuda")


def pipeline_device(name: str) -> torch.device:
    """The torch device of ``pipeline.device=name``; ConfigError when it is not available here."""
    if name not in DEVICES:
        raise ConfigError(f"pipeline.device={name}: not a valid value; valid: {', '.join(DEVICES)}")
    if name == "cuda" and not torch.cuda.is_available():
        build = f"torch {torch.__version__}" + ("" if torch.version.cuda else ", a build without CUDA")
        raise ConfigError(f"pipeline.device=cuda: CUDA is not available on this machine ({build}); use pipeline.device=cpu")
    return torch.device(name)


def check_renderer_device(renderer: object, renderer_name: str, device: torch.device) -> None:
    """Refuse a renderer that cannot render on ``device`` (its ``supported_devices``, default CPU only)."""
    supported = tuple(getattr(renderer, "supported_devices", ("cpu",)))
    if device.type not in supported:
        raise ConfigError(
            f"pipeline.device={device.type}: renderer={renderer_name} runs on {', '.join(supported)} only; "
            f"use renderer=gsplat (pip install 'lsgsfw[gsplat]') or pipeline.device=cpu"
        )


__all__ = ["DEVICES", "check_renderer_device", "pipeline_device"]
