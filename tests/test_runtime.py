"""Process settings of lsgsfw.runtime."""

from __future__ import annotations

import platform

import pytest
import torch

from lsgsfw.runtime import configure_process, keep_freed_memory, release_free_memory


def test_configure_process_rejects_an_unknown_allocator():
    with pytest.raises(ValueError, match="pipeline.allocator"):
        configure_process(1, "jemalloc")


def test_configure_process_sets_threads_and_keeps_them_for_zero():
    previous = torch.get_num_threads()
    try:
        configure_process(1, "default")
        assert torch.get_num_threads() == 1
        configure_process(0, "default")  # 0: leave torch's setting alone
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(previous)


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_keep_freed_memory_is_accepted_by_glibc_and_rendering_still_works():
    assert keep_freed_memory() is True
    big = torch.ones(4 * 2**20)  # 16 MB: now from the heap, not mmap
    assert float(big.sum()) == 4 * 2**20


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_release_free_memory_returns_kept_memory():
    def rss_mb() -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 / 2**20

    keep_freed_memory()
    blocks = [torch.ones(2**20) for _ in range(64)]  # 64 x 4 MB from the heap
    del blocks
    kept = rss_mb()
    assert release_free_memory() is True
    assert rss_mb() < kept - 100  # most of the 256 MB freed above goes back to the kernel
