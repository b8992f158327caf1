"""`lsgsfw localize` on the tiny synthetic preset as a subprocess: shared by the end-to-end tests and
the session's ``tiny_run`` fixture (tests/conftest.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

LSGSFW = [sys.executable, "-m", "lsgsfw.cli"]


def run_env(cache: Path) -> dict[str, str]:
    """This process's environment with ``LSGSFW_CACHE=cache``."""
    env = dict(os.environ)
    env["LSGSFW_CACHE"] = str(cache)
    env.setdefault("OMP_NUM_THREADS", "2")
    return env


def localize(args: list[str], cache: Path, **kwargs) -> subprocess.CompletedProcess:
    """``lsgsfw localize progress=false *args`` with its output captured; ``kwargs`` go to subprocess.run."""
    return subprocess.run([*LSGSFW, "localize", "progress=false", *args], env=run_env(cache), capture_output=True,
                          text=True, **kwargs)
