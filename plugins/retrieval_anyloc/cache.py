"""On-disk cache of database descriptors, keyed by a hash of everything that produced them."""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any, Sequence

import torch

from lsgsfw.io.atomic import replacing
from lsgsfw.types import GaussianScene, View

log = logging.getLogger(__name__)


def tensor_digest(tensor: torch.Tensor) -> str:
    return hashlib.sha256(tensor.detach().cpu().contiguous().numpy().tobytes()).hexdigest()


def views_fingerprint(views: Sequence[View]) -> list[Any]:
    """JSON-able identity of a database: names, sources, poses and cameras (rounded to 1e-9)."""
    out = []
    for view in views:
        pose = None if view.cam_from_world is None else [round(float(v), 9) for v in view.cam_from_world.reshape(-1)]
        camera = [view.camera.width, view.camera.height, [round(float(v), 9) for v in view.camera.K.reshape(-1)]]
        out.append([view.name, view.source, pose, camera])
    return out


def scene_fingerprint(scene: GaussianScene) -> str:
    """Digest of a map's parameters (a rebuilt map must not reuse rendered-view descriptors)."""
    digest = hashlib.sha256()
    for tensor in (scene.means, scene.quats, scene.scales, scene.opacities, scene.sh):
        digest.update(tensor_digest(tensor).encode())
    return digest.hexdigest()


def cache_key(**parts: Any) -> str:
    """A short stable hash of ``parts`` (JSON-serialisable; tensors must be digested first)."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


class DescriptorCache:
    """``<cache_dir>/anyloc/<kind>-<key>.pt`` files; disabled when ``cache_dir`` is None."""

    def __init__(self, cache_dir: Path | str | None) -> None:
        self.root = None if cache_dir is None else Path(cache_dir) / "anyloc"

    def path(self, kind: str, key: str) -> Path | None:
        return None if self.root is None else self.root / f"{kind}-{key}.pt"

    def load(self, kind: str, key: str) -> dict[str, Any] | None:
        path = self.path(kind, key)
        if path is None or not path.is_file():
            return None
        try:
            data = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # a truncated or foreign file: recompute rather than fail
            log.warning("ignoring unreadable descriptor cache %s: %s", path, exc)
            return None
        if not isinstance(data, dict) or data.get("key") != key:
            log.warning("ignoring descriptor cache %s: its key does not match", path)
            return None
        return data

    def save(self, kind: str, key: str, data: dict[str, Any]) -> None:
        path = self.path(kind, key)
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        with replacing(path, suffix=f".tmp{os.getpid()}") as tmp:  # a parallel run never reads half a file
            torch.save({**data, "key": key}, tmp)
