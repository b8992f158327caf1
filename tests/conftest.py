"""Test-wide settings, and the tiny benchmark's run shared by the end-to-end tests."""

import os
from pathlib import Path

import pytest
import torch

from tiny_benchmark import localize

# One intra-op thread, as the pipeline uses by default: tests are many small tensor ops, and on a
# busy 2-core machine spinning worker threads make them an order of magnitude slower.
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def tiny_cache(tmp_path_factory) -> Path:
    """The cache of the tiny benchmark's runs: ``LSGSFW_CACHE`` where set (CI: generated once), else a temporary one."""
    return Path(os.environ.get("LSGSFW_CACHE") or tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory, tiny_cache) -> Path:
    """The run folder of ``lsgsfw localize dataset.preset=tiny`` (all queries, all phases), made once
    per session (about 30 s) for tests/e2e/test_localize_tiny.py and test_api.py; tests only read it."""
    run_dir = tmp_path_factory.mktemp("run") / "tiny"
    result = localize(["dataset.preset=tiny", f"hydra.run.dir={run_dir}"], tiny_cache, timeout=900)
    assert result.returncode == 0, result.stderr[-4000:]
    return run_dir
