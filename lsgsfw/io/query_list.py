"""hloc query lists with intrinsics: one line ``name MODEL WIDTH HEIGHT PARAMS...`` per query.

The format of hloc's ``query_list_with_intrinsics.txt`` (as in its Aachen/Cambridge pipelines);
``name`` is relative to the dataset's image folder, the camera is a COLMAP model and params.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .colmap import ColmapCamera, check_camera_model
from .errors import FormatError


def read_query_list(path: str | Path) -> list[tuple[str, ColmapCamera]]:
    """``[(name, camera), ...]`` in file order. Blank lines and ``#`` comments are skipped; a name listed
    twice or a list without any query is a :class:`FormatError`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: query list not found")
    queries = []
    first_line: dict[str, int] = {}  # name -> the line that listed it first
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            fields = line.split()
            if not fields or fields[0].startswith("#"):
                continue
            if len(fields) < 4:
                raise FormatError(path, f"line {number}: expected 'NAME MODEL WIDTH HEIGHT PARAMS...', got {line.strip()!r}")
            name, model = fields[0], fields[1]
            if name in first_line:  # results are keyed by name: a second entry would overwrite the first's
                raise FormatError(path, f"line {number}: {name} is listed twice (first on line {first_line[name]})")
            first_line[name] = number
            try:
                camera = ColmapCamera(len(queries) + 1, model, int(fields[2]), int(fields[3]),
                                      np.array([float(v) for v in fields[4:]]), source=path)
            except ValueError as e:
                raise FormatError(path, f"line {number}: {e}") from e
            check_camera_model(camera, f"{path} line {number}")
            queries.append((name, camera))
    if not queries:
        raise FormatError(path, "the query list names no query (only blank lines or # comments)")
    return queries


def write_query_list(path: str | Path, queries: list[tuple[str, ColmapCamera]]) -> None:
    """Write ``[(name, camera), ...]`` in the same format."""
    lines = []
    for name, cam in queries:
        if any(c.isspace() for c in name):
            raise ValueError(f"query name {name!r} contains whitespace, which the format cannot hold")
        lines.append(" ".join([name, cam.model, str(cam.width), str(cam.height), *(repr(float(v)) for v in cam.params)]))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


__all__ = ["read_query_list", "write_query_list"]
