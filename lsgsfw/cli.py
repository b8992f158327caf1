"""Command-line entry point ``lsgsfw``.

Subcommands:

* ``lsgsfw localize [OVERRIDES...]`` -- the Hydra app (``--cfg job``, ``-m`` multirun, overrides).
* ``lsgsfw fit [OVERRIDES...]`` -- fit a 3DGS map to a dataset's database views (Hydra app).
* ``lsgsfw plugins`` -- the registered components: kind, name, distribution, version.
* ``lsgsfw render MAP.ply ...`` -- render a map at a pose (see ``lsgsfw render --help``).
* ``lsgsfw report RUN_DIR...`` -- summary tables of one or several runs.
* ``lsgsfw --version``; ``python -m lsgsfw ...`` is the same command.

A user error (a path, a file, a setting: :mod:`lsgsfw.errors`) is one line on stderr and exit
status 2, whatever the command; ``LSGSFW_DEBUG=1`` shows the traceback.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys

from .errors import OneLineArgumentParser, UserAbort, debug_enabled, run_command, user_error_line

USAGE = """usage: lsgsfw [--version] {localize,fit,plugins,render,report} ...

  localize [OVERRIDES]   localize queries (Hydra app; try `lsgsfw localize --help`)
  fit [OVERRIDES]        fit a 3DGS map to a dataset's database images (Hydra app; writes OUT/map.ply)
  plugins                list registered components and plugins that failed to load
  render MAP.ply ...     render a map at a pose to PNG + depth/alpha .npy
  report RUN_DIR ...     write/print the report of runs or a sweep folder

A mistake in a path, a file or a setting is reported as one line (exit status 2);
LSGSFW_DEBUG=1 shows the full traceback.
"""


def prepare_hydra() -> None:
    """Load plugins (which store their schemas) and the framework's schemas in the ConfigStore."""
    from .config import store_framework_configs
    from .fit.config import store_fit_configs
    from .plugin import get_plugin_system

    store_framework_configs()
    store_fit_configs()
    get_plugin_system()


_prepare_hydra = prepare_hydra  # the name tests/plugins/renderer_torch use


def installed_version() -> str:
    """The installed distribution's version (the package's own where it is not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    from . import __version__

    try:
        return version("lsgsfw")
    except PackageNotFoundError:
        return __version__


def localize_main(argv: list[str]) -> int:
    def localize(cfg) -> float | None:
        from .pipeline import run_localization

        _check_hydra_choices()
        summary = run_localization(cfg)
        return summary.get("objective") if isinstance(summary, dict) else None

    return _run_hydra_app("localize", "config", localize, argv)


def fit_main(argv: list[str]) -> int:
    def fit(cfg) -> float | None:
        from .fit.run import run_fit

        summary = run_fit(cfg)
        print(summary["map"])  # the one line a script reads
        return summary["queries"]["psnr"]

    return _run_hydra_app("fit", "fit", fit, argv)


def _run_hydra_app(command: str, config_name: str, task, argv: list[str]) -> int:
    """Run ``task(cfg)`` as the Hydra app of ``conf/<config_name>.yaml``; a user error is one line."""
    import hydra
    from omegaconf import DictConfig

    prepare_hydra()
    debug = debug_enabled()  # before HYDRA_FULL_ERROR is set for the call below

    @hydra.main(config_path="pkg://lsgsfw_conf", config_name=config_name, version_base="1.3")
    def _app(cfg: DictConfig) -> float | None:
        try:
            return task(cfg)
        except Exception as error:
            line = user_error_line(error)
            if line is not None and _in_multirun():  # the launcher records the job's failure; its log says why
                logging.getLogger("lsgsfw").error(line)
            if line is None or debug or _in_multirun():  # a bug, debugging, or a sweep job
                raise
            raise UserAbort(line) from error

    sys.argv = [f"lsgsfw {command}", *argv]
    with _hydra_raises_errors():
        _app()
    return 0


def _check_hydra_choices() -> None:
    """Refuse a misspelt option of an optional group (Hydra skips ``experiment=nope`` silently)."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig

    from .config_checks import check_optional_groups

    loader = GlobalHydra.instance().config_loader()
    check_optional_groups(HydraConfig.get().runtime.choices, loader.get_group_options)


def _in_multirun() -> bool:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


@contextlib.contextmanager
def _hydra_raises_errors():
    """Hydra re-raises composition errors instead of printing them with a traceback hint, so that
    :func:`~lsgsfw.errors.run_command` reports them as one line (Hydra reads HYDRA_FULL_ERROR).
    The variable is restored before the error reaches run_command, which reads the user's."""
    previous = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = previous


def plugins_main(argv: list[str]) -> int:
    from .plugin import BLOCK_ENV_VAR, create_plugin_system

    OneLineArgumentParser(prog="lsgsfw plugins", description="List registered components and plugins that failed to load.").parse_args(argv)
    system = create_plugin_system(store_in_hydra=False)
    rows = [("KIND", "NAME", "DISTRIBUTION", "VERSION", "PLUGIN")]
    rows += [(e.kind, e.name, e.distribution or "-", e.version or "-", e.plugin) for e in system.registry.entries()]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for row in rows:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    if system.blocked:
        print(f"\nblocked by ${BLOCK_ENV_VAR}: {', '.join(system.blocked)}")
    if system.failures:
        print("\nplugins that failed to load:")
        for failure in system.failures:
            first_line = failure.error.splitlines()[0]
            print(f"  {failure.name} ({failure.distribution or '?'} {failure.version or ''}): {first_line}".rstrip())
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0 if argv else 2
    if argv[0] in ("-V", "--version"):
        print(f"lsgsfw {installed_version()}")
        return 0
    command, rest = argv[0], argv[1:]
    commands = {"localize": localize_main, "fit": fit_main, "plugins": plugins_main, "render": _render_main, "report": _report_main}
    if command not in commands:
        print(f"lsgsfw: unknown command {command!r} (commands: {', '.join(commands)}; see lsgsfw --help)", file=sys.stderr)
        return 2
    return run_command(f"lsgsfw {command}", lambda: commands[command](rest))


def _render_main(argv: list[str]) -> int:
    from .commands.render import main as render_main

    return render_main(argv)


def _report_main(argv: list[str]) -> int:
    from .commands.report import main as report_main

    return report_main(argv)


if __name__ == "__main__":
    sys.exit(main())
