"""The layer rule, checked on the source: the core never imports a plugin, and no plugin imports
another one; everything meets through the registry (docs/design.md, "Plugin rules")."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "lsgsfw"
PLUGINS = ROOT / "plugins"
PLUGIN_PACKAGE = "lsgsfw_plugins"  # plugins/ is installed under this name (pyproject package-dir)


def imported_modules(path: Path, package: list[str]) -> list[tuple[int, str]]:
    """``(line, dotted module)`` of every import in ``path``, relative ones resolved against
    ``package`` (the dotted package of the file), plus ``importlib.import_module("...")`` strings."""
    modules: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            modules += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - (node.level - 1)] if node.level else []
            if node.module:
                modules.append((node.lineno, ".".join([*base, node.module])))
            else:  # `from .. import name`: each name may be a module
                modules += [(node.lineno, ".".join([*base, alias.name])) for alias in node.names]
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            modules.append((node.lineno, node.args[0].value))
    return modules


def package_of(path: Path, root: Path, top: str) -> list[str]:
    """Dotted package (as parts) that the module ``path`` under ``root`` belongs to."""
    return [top, *path.parent.relative_to(root).parts]


def core_violations(core: Path) -> list[str]:
    return [
        f"{path.relative_to(core.parent)}:{line} imports {module}"
        for path in sorted(core.rglob("*.py"))
        for line, module in imported_modules(path, package_of(path, core, "lsgsfw"))
        if module.split(".")[0] == PLUGIN_PACKAGE
    ]


def cross_plugin_violations(plugins: Path) -> list[str]:
    violations = []
    for path in sorted(plugins.glob("*/**/*.py")):
        package = package_of(path, plugins, PLUGIN_PACKAGE)
        own = package[1]
        for line, module in imported_modules(path, package):
            parts = module.split(".")
            if parts[0] == PLUGIN_PACKAGE and parts[1:2] != [own]:
                violations.append(f"{path.relative_to(plugins.parent)}:{line} (plugin {own}) imports {module}")
    return violations


def test_the_core_imports_no_plugin():
    assert core_violations(CORE) == []


def test_no_plugin_imports_another_plugin():
    assert cross_plugin_violations(PLUGINS) == []


@pytest.mark.parametrize(
    "source",
    [
        "from lsgsfw_plugins.renderer_torch import TorchRenderer\n",
        "import lsgsfw_plugins.renderer_torch.renderer as r\n",
        "def f():\n    import importlib\n    return importlib.import_module('lsgsfw_plugins.refine_laplacian')\n",
    ],
)
def test_the_core_check_finds_plugin_imports(tmp_path, source):
    (tmp_path / "lsgsfw" / "data").mkdir(parents=True)
    (tmp_path / "lsgsfw" / "data" / "loader.py").write_text(source)
    assert len(core_violations(tmp_path / "lsgsfw")) == 1


@pytest.mark.parametrize(
    "file, source, violates",
    [
        ("module.py", "from ..renderer_torch import TorchRenderer\n", True),
        ("module.py", "from .. import renderer_torch\n", True),
        ("module.py", "from lsgsfw_plugins.renderer_torch.sh import eval_sh\n", True),
        ("variants/module.py", "from ...renderer_torch import sh\n", True),
        ("module.py", "from .config import SearchConfig\n", False),
        ("variants/module.py", "from ..config import SearchConfig\n", False),  # its own plugin, from below
        ("module.py", "from lsgsfw.interfaces import Searcher\n", False),
    ],
)
def test_the_plugin_check_finds_imports_of_other_plugins(tmp_path, file, source, violates):
    path = tmp_path / "plugins" / "search_photometric" / file
    path.parent.mkdir(parents=True)
    path.write_text(source)
    assert bool(cross_plugin_violations(tmp_path / "plugins")) == violates
