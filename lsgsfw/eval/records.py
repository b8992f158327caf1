"""Reading and writing ``results.jsonl``: one JSON object per localized query.

Writes are crash-safe appends (one ``os.write`` of a whole line, then fsync), so a killed run leaves
at most one truncated last line. Reading skips such a line with a warning, and keeps the last record
of a query written twice (a resumed run may redo a query).
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..io.atomic import write_text_atomic
from ..io.jsonable import jsonable

RESULTS_FILE = "results.jsonl"
# the pipeline's copy of the result-determining config first, then Hydra's full job config
CONFIG_FILES = ("run_config.yaml", "config.yaml", ".hydra/config.yaml")


def _json_default(value: Any) -> Any:
    """Numpy / torch scalars and arrays to plain JSON values."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def to_json_line(record: dict) -> str:
    """One record as a single JSON line (no NaN, no embedded newline), ending in ``\\n``."""
    plain = json.loads(json.dumps(record, default=_json_default))  # numpy/torch -> plain values
    return json.dumps(jsonable(plain), allow_nan=False, separators=(",", ":")) + "\n"


def append_record(path: str | Path, record: dict) -> None:
    """Append ``record`` as one line of ``path`` (created if missing), flushed and fsynced.

    If an earlier crash left a partial last line (no trailing newline), a newline is written first so
    the partial line stays isolated and is skipped on reading instead of corrupting this record.
    """
    if not isinstance(record.get("name"), str):
        raise ValueError(f"record for {path} has no string 'name': {sorted(record)}")
    path = Path(path)
    data = to_json_line(record).encode("utf-8")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        size = os.fstat(fd).st_size
        if size > 0:
            with open(path, "rb") as existing:
                existing.seek(size - 1)
                if existing.read(1) != b"\n":
                    data = b"\n" + data
        written = os.write(fd, data)  # a single write: concurrent appenders never interleave a line
        while written < len(data):
            written += os.write(fd, data[written:])
        os.fsync(fd)
    finally:
        os.close(fd)


def read_records(path: str | Path) -> list[dict]:
    """Records of ``results.jsonl``, deduplicated by ``name`` (the last one wins, first position kept).

    A truncated or corrupt line (a run killed while writing) is skipped with a warning that names the
    file and line. A missing file raises ``FileNotFoundError``.
    """
    path = Path(path)
    by_name: dict[str, dict] = {}
    with open(path, "r", encoding="utf-8", errors="replace") as handle:
        lines = handle.read().split("\n")
    last_index = len(lines) - 1
    for index, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as error:
            where = "truncated last line" if index == last_index else "corrupt line"
            warnings.warn(f"{path}:{index + 1}: skipping {where} ({error.msg})", RuntimeWarning, stacklevel=2)
            continue
        if not isinstance(record, dict) or not isinstance(record.get("name"), str):
            warnings.warn(f"{path}:{index + 1}: skipping a line that is not a record with a 'name'", RuntimeWarning, stacklevel=2)
            continue
        by_name[record["name"]] = record
    return list(by_name.values())


def load_records(path: str | Path) -> list[dict]:
    """:func:`read_records`, but an empty list when the file does not exist yet (a fresh run)."""
    path = Path(path)
    return read_records(path) if path.exists() else []


def write_records(path: str | Path, records: list[dict]) -> None:
    """Write ``records`` as a fresh ``results.jsonl`` atomically (temporary file + rename)."""
    write_text_atomic(path, "".join(to_json_line(record) for record in records), fsync=True)


def make_record(
    name: str,
    phase_poses: dict | None = None,
    gt_cam_from_world=None,
    *,
    status: str = "ok",
    error: str | None = None,
    failed_stage: str | None = None,
    timings: dict | None = None,
    refine_history: dict | None = None,
    metadata: dict | None = None,
    diagnostics: dict | None = None,
    reprojection_px: dict | None = None,
) -> dict:
    """A record in the ``results.jsonl`` format from cam_from_world poses [4, 4].

    ``phase_poses`` maps phase (1, 2, 3) to the estimated pose; errors are filled in when
    ``gt_cam_from_world`` is given, else left null; ``reprojection_px`` maps phase to its
    reprojection-equivalent error in pixels (:mod:`lsgsfw.eval.reprojection`; null when not scored).
    """
    from ..geometry import pose_to_qvec_tvec
    from .metrics import pose_errors
    import torch

    def as_tensor(pose) -> torch.Tensor:  # [4, 4] float64 from a tensor, array or nested list
        return pose.detach().double() if torch.is_tensor(pose) else torch.as_tensor(np.asarray(pose, dtype=np.float64))

    gt = None if gt_cam_from_world is None else as_tensor(gt_cam_from_world)
    pixels_of = {str(phase): value for phase, value in (reprojection_px or {}).items()}
    phases = {}
    for phase, pose in sorted((phase_poses or {}).items(), key=lambda item: int(item[0])):
        pose = as_tensor(pose)
        qvec, tvec = pose_to_qvec_tvec(pose)
        rot, center = pose_errors(pose, gt) if gt is not None else (None, None)
        phases[str(phase)] = {"qvec": qvec, "tvec": tvec, "rotation_error_deg": rot, "center_error": center,
                              "reprojection_px": pixels_of.get(str(phase))}
    gt_entry = None
    if gt is not None:
        qvec, tvec = pose_to_qvec_tvec(gt)
        gt_entry = {"qvec": qvec, "tvec": tvec}
    return {
        "name": name,
        "status": status,
        "error": error,
        "failed_stage": failed_stage,
        "phases": phases,
        "gt": gt_entry,
        "timings": dict(timings or {}),
        "refine_history": refine_history,
        "metadata": dict(metadata or {}),
        "diagnostics": dict(diagnostics or {}),
    }


def load_config(run_dir: str | Path) -> dict | None:
    """The run's saved config as a plain dict (interpolations left unresolved), or None if absent."""
    from omegaconf import OmegaConf

    run_dir = Path(run_dir)
    for relative in CONFIG_FILES:
        candidate = run_dir / relative
        if candidate.is_file():
            try:
                loaded = OmegaConf.load(candidate)
            except Exception as error:  # yaml errors come in several types
                raise ValueError(f"{candidate}: cannot parse the run config: {error}") from error
            container = OmegaConf.to_container(loaded, resolve=False)
            if not isinstance(container, dict):
                raise ValueError(f"{candidate}: the run config is not a mapping")
            return container
    return None


def load_overrides(run_dir: str | Path) -> list[str] | None:
    """Hydra's ``.hydra/overrides.yaml`` of a job (list of ``key=value``), or None if absent."""
    from omegaconf import OmegaConf

    path = Path(run_dir) / ".hydra" / "overrides.yaml"
    if not path.is_file():
        return None
    try:
        loaded = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    except Exception as error:  # yaml errors come in several types
        raise ValueError(f"{path}: cannot parse Hydra's overrides: {error}") from error
    if loaded is None:
        return []
    if not isinstance(loaded, list) or not all(isinstance(item, str) for item in loaded):
        raise ValueError(f"{path}: expected a list of 'key=value' strings")
    return loaded


def load_run(run_dir: str | Path) -> tuple[list[dict], dict | None]:
    """``(records, run_config)`` of a run directory; config is None when none was saved.

    Raises ``FileNotFoundError`` naming the folder when it has no ``results.jsonl``.
    """
    run_dir = Path(run_dir)
    results = run_dir / RESULTS_FILE
    if not results.is_file():
        raise FileNotFoundError(f"{run_dir}: no {RESULTS_FILE} (not a run directory, or the run wrote no result yet)")
    return read_records(results), load_config(run_dir)


__all__ = [
    "RESULTS_FILE", "append_record", "make_record", "read_records", "load_records", "write_records", "to_json_line",
    "load_config", "load_overrides", "load_run",
]
