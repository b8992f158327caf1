"""Several runs side by side: find the run folders of a sweep, merge shards, label rows by overrides.

A *run folder* holds ``results.jsonl`` (or, for a sweep job that died before its first query, just
Hydra's ``.hydra/overrides.yaml``). Runs whose settings are equal except ``query.shard`` /
``query.num_shards`` are shards of one run and become one row. Rows are labelled by the overrides
that differ between rows (Hydra's ``.hydra/overrides.yaml``), or, without them, by the keys of the
saved configs that differ. Differing ``dataset.*`` settings become the scene (column groups).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from .records import RESULTS_FILE, load_config, load_overrides, read_records

SHARD_KEYS = ("query.shard", "query.num_shards")
# keys that never distinguish runs: where they write, how they print
NOISE_KEYS = ("output_dir", "progress", "hydra")


@dataclass
class RunFolder:
    path: Path
    records: list[dict]
    config: dict | None
    overrides: list[str] | None
    has_results: bool


@dataclass
class RunGroup:
    """One row of the comparison: a run, or the merged shards of one run."""

    folders: list[RunFolder]
    records: list[dict] = field(default_factory=list)
    method: str = ""
    scene: str = ""

    @property
    def config(self) -> dict | None:
        return self.folders[0].config

    @property
    def overrides(self) -> dict[str, str] | None:
        if any(f.overrides is None for f in self.folders):
            return None
        return _strip(parse_overrides(self.folders[0].overrides))


def _natural_key(path: Path) -> list:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.as_posix())]


def is_run_folder(path: Path) -> bool:
    return (path / RESULTS_FILE).is_file() or (path / ".hydra" / "overrides.yaml").is_file()


def find_run_folders(path: str | Path) -> list[Path]:
    """Run folders at or below ``path`` (a run, a sweep folder, a folder of sweeps), naturally sorted."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such folder")
    if is_run_folder(path):
        return [path]
    found = []
    for root, dirs, _files in os.walk(path):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        root_path = Path(root)
        if root_path != path and is_run_folder(root_path):
            found.append(root_path)
            dirs[:] = []  # a run folder's subfolders (plots, split) are not runs
    return sorted(found, key=_natural_key)


def load_run_folder(path: Path) -> RunFolder:
    results = path / RESULTS_FILE
    has_results = results.is_file()
    return RunFolder(
        path=path,
        records=read_records(results) if has_results else [],
        config=load_config(path),
        overrides=load_overrides(path),
        has_results=has_results,
    )


def parse_overrides(overrides: list[str]) -> dict[str, str]:
    """``["+a.b=1", "c=x,y"]`` -> ``{"a.b": "1", "c": "x,y"}`` (``~key`` deletions map to ``"~"``)."""
    parsed = {}
    for item in overrides:
        if item.startswith("~"):
            parsed[item[1:].split("=", 1)[0]] = "~"
            continue
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"override {item!r} is not of the form key=value")
        parsed[key.lstrip("+")] = value
    return parsed


def _is_ignored(key: str) -> bool:
    if key in SHARD_KEYS:
        return True
    head = re.split(r"[./]", key, maxsplit=1)[0]
    return head in NOISE_KEYS


def _strip(mapping: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in mapping.items() if not _is_ignored(k)}


def flatten_config(config: dict, prefix: str = "") -> dict[str, str]:
    """Dotted keys -> JSON text of the leaves (lists stay whole)."""
    flat = {}
    for key, value in config.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten_config(value, f"{dotted}."))
        else:
            flat[dotted] = value if isinstance(value, str) else json.dumps(value)
    return flat


def _group_key(folder: RunFolder, use: str) -> str:
    if use == "config":
        return json.dumps(_strip(flatten_config(folder.config)), sort_keys=True)
    if use == "overrides":
        return json.dumps(_strip(parse_overrides(folder.overrides)), sort_keys=True)
    return str(folder.path)


def merge_shards(folders: list[RunFolder]) -> list[RunGroup]:
    """Group folders that differ only in ``query.shard`` (by config if all have one, else by overrides)."""
    if folders and all(f.config is not None for f in folders):
        use = "config"
    elif folders and all(f.overrides is not None for f in folders):
        use = "overrides"
    else:
        use = "path"
    groups: dict[str, RunGroup] = {}
    for folder in folders:
        groups.setdefault(_group_key(folder, use), RunGroup(folders=[])).folders.append(folder)
    for group in groups.values():
        by_name: dict[str, dict] = {}
        for folder in group.folders:
            for record in folder.records:
                by_name[record["name"]] = record  # a query in two shards: the later folder wins
        group.records = list(by_name.values())
    return list(groups.values())


def _differing(mappings: list[dict[str, str]]) -> list[str]:
    """Keys whose value is not the same in every mapping (missing counts as different), in first-seen order."""
    keys = list(dict.fromkeys(k for m in mappings for k in m))
    return [k for k in keys if len({m.get(k) for m in mappings}) > 1]


def _scene_name(config: dict | None, overrides: dict[str, str] | None = None) -> str:
    """``synthetic_uav/tiny`` from the config's dataset, else the dataset overrides, else ``scene``."""
    dataset = (config or {}).get("dataset") or {}
    name = dataset.get("name")
    if not name:
        given = [f"{k}={v}" for k, v in (overrides or {}).items() if _is_dataset_key(k)]
        return ", ".join(given) or "scene"
    for detail_key in ("preset", "root"):
        detail = dataset.get(detail_key)
        if isinstance(detail, str) and detail and "${" not in detail:
            return f"{name}/{Path(detail).name if detail_key == 'root' else detail}"
    return str(name)


def _is_dataset_key(key: str) -> bool:
    return key == "dataset" or key.startswith("dataset.") or key.startswith("dataset/")


def label_groups(groups: list[RunGroup]) -> list[RunGroup]:
    """Set ``method`` and ``scene`` of each group from the settings that differ between groups."""
    if all(g.overrides is not None for g in groups):
        settings = [g.overrides for g in groups]
    elif all(g.config is not None for g in groups):
        settings = [_strip(flatten_config(g.config)) for g in groups]
    else:
        settings = None
    if settings is None or len(groups) == 1:
        for group in groups:
            group.scene = _scene_name(group.config, group.overrides)
            group.method = group.folders[0].path.name if settings is None else (
                ", ".join(f"{k}={v}" for k, v in settings[0].items()) or "(defaults)"
            )
        return groups
    differing = _differing(settings)
    scene_keys = [k for k in differing if _is_dataset_key(k)]
    method_keys = [k for k in differing if not _is_dataset_key(k)]
    for group, setting in zip(groups, settings):
        scene = ", ".join(f"{k}={setting[k]}" for k in scene_keys if k in setting)
        group.scene = scene or _scene_name(group.config, group.overrides)
        method = ", ".join(f"{k}={setting[k]}" for k in method_keys if k in setting)
        group.method = method or "(defaults)"
    # same label twice (e.g. only the folder differs): make them distinguishable
    seen: dict[tuple[str, str], int] = {}
    for group in groups:
        seen[(group.method, group.scene)] = seen.get((group.method, group.scene), 0) + 1
    for group in groups:
        if seen[(group.method, group.scene)] > 1:
            group.method = f"{group.method} [{group.folders[0].path.name}]"
    return groups


def collect_runs(paths: list[str | Path]) -> list[RunGroup]:
    """Run folders under ``paths``, shards merged, labelled; in folder order."""
    folders: list[Path] = []
    for path in paths:
        for folder in find_run_folders(path):
            if folder not in folders:
                folders.append(folder)
    if not folders:
        raise FileNotFoundError(f"no run folder ({RESULTS_FILE} or .hydra/overrides.yaml) under: {', '.join(map(str, paths))}")
    return label_groups(merge_shards([load_run_folder(f) for f in folders]))


__all__ = [
    "RunFolder", "RunGroup", "find_run_folders", "load_run_folder", "parse_overrides", "flatten_config",
    "merge_shards", "label_groups", "collect_runs", "is_run_folder",
]
