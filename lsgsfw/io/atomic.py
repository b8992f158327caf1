"""Atomic file writes: the content goes to a temporary file next to the target, which then replaces
the target in one rename, so a reader (or a run that resumes after a crash) never sees half a file."""

from __future__ import annotations

import json
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator


@contextmanager
def replacing(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield the temporary path ``<path><suffix>`` to write; when the block ends without an error it
    replaces ``path``. ``suffix`` can be made unique (a process id) where several writers share a folder."""
    path = Path(path)
    tmp = path.with_name(path.name + suffix)
    yield tmp
    os.replace(tmp, path)


def write_text_atomic(path: str | Path, text: str, *, fsync: bool = False) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically; ``fsync`` also flushes it to the disk before
    the rename."""
    with replacing(path) as tmp, open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text)
        if fsync:
            handle.flush()
            os.fsync(handle.fileno())


def write_json_atomic(path: str | Path, data: Any, **dumps: Any) -> None:
    """Write ``json.dumps(data, **dumps)`` to ``path`` atomically."""
    write_text_atomic(path, json.dumps(data, **dumps))
