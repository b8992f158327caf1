"""Where numba keeps the compiled kernels, set before any kernel module is imported.

The kernels are compiled with ``cache=True``: the first call in a fresh environment compiles them
(tens of seconds), later processes load the machine code from the cache. numba's default cache
is ``__pycache__`` beside this file; when that is not writable (a read-only install) the cache
goes to ``$NUMBA_CACHE_DIR`` if set, else ``$LSGSFW_CACHE/numba`` (default
``~/.cache/lsgsfw/numba``), the same root as lsgsfw's other caches.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def _writable(folder: Path) -> bool:
    """Can files be created in ``folder`` (created if missing)?"""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK | os.X_OK)


def fallback_cache_dir() -> Path:
    """``$LSGSFW_CACHE/numba``, or ``~/.cache/lsgsfw/numba``."""
    base = os.environ.get("LSGSFW_CACHE") or str(Path.home() / ".cache" / "lsgsfw")
    return Path(base) / "numba"


def configure_numba_cache() -> Path | None:
    """Point numba's cache at a writable folder when the package's own is not; returns the folder
    chosen here (``None``: numba's default beside the sources, or the user's ``NUMBA_CACHE_DIR``)."""
    if os.environ.get("NUMBA_CACHE_DIR") or _writable(PACKAGE_DIR / "__pycache__"):
        return None
    folder = fallback_cache_dir()
    if not _writable(folder):
        raise RuntimeError(
            f"renderer=compiled: no writable folder for numba's kernel cache ({PACKAGE_DIR / '__pycache__'} "
            f"and {folder} are not writable); set NUMBA_CACHE_DIR"
        )
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    import numba.core.config

    numba.core.config.CACHE_DIR = str(folder)  # numba may already have read the environment
    return folder


CACHE_DIR = configure_numba_cache()
