"""How lsgsfw is started and installed: `python -m lsgsfw`, `--version`, the torch requirement."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

from lsgsfw import __version__
from lsgsfw.cli import main

ROOT = Path(__file__).resolve().parents[1]
TESTED_TORCH = "torch==2.13.0"


def test_python_dash_m_runs_the_command():
    done = subprocess.run([sys.executable, "-m", "lsgsfw", "--version"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"lsgsfw {__version__}"


def test_version_and_unknown_command(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"lsgsfw {__version__}"
    assert main(["lokalize"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "'lokalize'" in err and "localize" in err


def test_torch_has_a_lower_bound_and_the_install_lines_bring_the_tested_build():
    """A user's CUDA torch is kept by `pip install lsgsfw`; the README and CI install the tested CPU build."""
    dependencies = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    (torch_requirement,) = [d for d in dependencies if re.match(r"torch\b", d)]
    assert torch_requirement.replace(" ", "") == "torch>=2.1"
    readme_install = next(line for line in (ROOT / "README.md").read_text().splitlines() if "pip install" in line)
    ci_install = next(line for line in (ROOT / ".ci" / "run").read_text().splitlines() if "-e '.[" in line)
    for line in (readme_install, ci_install):
        assert f"pip install {TESTED_TORCH} -e " in line or f"pip install -q {TESTED_TORCH} -e " in line, line
