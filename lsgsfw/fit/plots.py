"""Training curves of a fit (loss, PSNR of the training view, Gaussian count) as a PNG."""

from __future__ import annotations

import os
from pathlib import Path

from .trainer import CurvePoint


def plot_curves(curves: list[CurvePoint], path: str | Path) -> Path:
    """Write the three curves against the iteration to ``path`` (atomically); returns it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    iterations = [p.iteration for p in curves]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    panels = [("loss", "loss (L1 + w D-SSIM)", True), ("psnr", "training-view PSNR (dB)", False), ("num_gaussians", "Gaussians", False)]
    for ax, (key, label, log_scale) in zip(axes, panels):
        ax.plot(iterations, [getattr(p, key) for p in curves], lw=1)
        ax.set_xlabel("iteration")
        ax.set_title(label)
        ax.grid(alpha=0.3)
        if log_scale:
            ax.set_yscale("log")
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    os.replace(tmp, path)
    return path


__all__ = ["plot_curves"]
