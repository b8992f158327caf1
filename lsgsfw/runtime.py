"""Process-wide settings that the hot path depends on: torch threads and how freed memory is kept.

Why the allocator matters: a render allocates and frees the same few-MB tensors every iteration.
glibc gives freed memory above its trim threshold back to the kernel, so the next iteration
page-faults it in again (zeroed); at 160x120 that was about a quarter of a forward+backward pass
(``benchmarks/render.py --allocator default`` against the default ``keep``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import platform

import torch

log = logging.getLogger(__name__)

M_TRIM_THRESHOLD = -1  # glibc mallopt parameters (malloc.h)
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_MAX = 32 * 2**20  # glibc's ceiling for M_MMAP_THRESHOLD on 64-bit
KEPT_BYTES = 2**30  # free memory at the top of the heap that is kept instead of returned


def _glibc() -> ctypes.CDLL | None:
    """The C library when it is glibc (it has ``mallopt`` and ``malloc_trim``), else None."""
    if platform.system() != "Linux":
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.mallopt, libc.malloc_trim  # noqa: B018 - both must exist
    except (OSError, AttributeError):
        return None
    return libc


def keep_freed_memory() -> bool:
    """Make glibc keep freed memory for reuse: blocks up to 32 MB come from the heap, and up to
    1 GB of free heap stays mapped. Process-wide; returns False (and changes nothing) where the
    C library is not glibc."""
    libc = _glibc()
    if libc is None:
        return False
    ok = libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_MAX) == 1 and libc.mallopt(M_TRIM_THRESHOLD, KEPT_BYTES) == 1
    if not ok:
        log.warning("mallopt refused the allocator settings; rendering keeps the C library defaults")
    return ok


def release_free_memory() -> bool:
    """Hand the C library's free memory back to the kernel now (``malloc_trim``), e.g. before a
    peak-memory measurement; False where the C library is not glibc."""
    libc = _glibc()
    return libc is not None and bool(libc.malloc_trim(0))


def configure_process(num_threads: int, allocator: str = "keep") -> None:
    """Apply ``pipeline.num_threads`` (0: torch's default) and ``pipeline.allocator`` (keep | default)."""
    if allocator not in ("keep", "default"):
        raise ValueError(f"pipeline.allocator must be 'keep' or 'default', got {allocator!r}")
    if num_threads > 0:
        torch.set_num_threads(num_threads)
    if allocator == "keep":
        keep_freed_memory()
