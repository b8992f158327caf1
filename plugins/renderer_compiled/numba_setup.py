"""numba's settings for the kernels, made before any kernel module is imported: cache folder, threading layer.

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


def configure_threading_layer() -> str:
    """The threading layer of the parallel loops, unless ``NUMBA_THREADING_LAYER`` chooses one.

    ``workqueue``: numba's own pool. Its OpenMP layer (the default when available) is a second
    OpenMP runtime beside PyTorch's, and its idle threads spin: with one thread on the 2-core test
    machine, torch's forward+backward in the same process took about 10x its CPU time. The workqueue
    pool may not be entered by two Python threads at once: the renderer serialises its kernel calls.
    """
    import numba.core.config

    if not os.environ.get("NUMBA_THREADING_LAYER"):
        numba.core.config.THREADING_LAYER = "workqueue"
    return numba.core.config.THREADING_LAYER


CACHE_DIR = configure_numba_cache()
THREADING_LAYER = configure_threading_layer()
