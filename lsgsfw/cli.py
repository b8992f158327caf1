"""Command-line entry point ``lsgsfw``.

Subcommands:

* ``lsgsfw localize [OVERRIDES...]`` -- the Hydra app (``--cfg job``, ``-m`` multirun, overrides).
* ``lsgsfw plugins`` -- the registered components: kind, name, distribution, version.
* ``lsgsfw render MAP.ply ...`` -- render a map at a pose (see ``lsgsfw render --help``).
* ``lsgsfw report RUN_DIR...`` -- summary tables of one or several runs.
"""

from __future__ import annotations

import sys

USAGE = """usage: lsgsfw {localize,plugins,render,report} ...

  localize [OVERRIDES]   localize queries (Hydra app; try `lsgsfw localize --help`)
  plugins                list registered components and plugins that failed to load
  render MAP.ply ...     render a map at a pose to PNG + depth/alpha .npy
  report RUN_DIR ...     write/print the report of runs or a sweep folder
"""


def _prepare_hydra() -> None:
    """Load plugins (which store their schemas) and the framework's schemas in the ConfigStore."""
    from .config import store_framework_configs
    from .plugin import get_plugin_system

    store_framework_configs()
    get_plugin_system()


def localize_main(argv: list[str]) -> int:
    import hydra
    from omegaconf import DictConfig

    _prepare_hydra()

    @hydra.main(config_path="pkg://lsgsfw_conf", config_name="config", version_base="1.3")
    def _app(cfg: DictConfig) -> float | None:
        from .pipeline import run_localization

        summary = run_localization(cfg)
        return summary.get("objective") if isinstance(summary, dict) else None

    sys.argv = ["lsgsfw localize", *argv]
    _app()
    return 0


def plugins_main(argv: list[str]) -> int:
    from .plugin import BLOCK_ENV_VAR, create_plugin_system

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
    command, rest = argv[0], argv[1:]
    if command == "localize":
        return localize_main(rest)
    if command == "plugins":
        return plugins_main(rest)
    if command == "render":
        from .commands.render import main as render_main

        return render_main(rest)
    if command == "report":
        from .commands.report import main as report_main

        return report_main(rest)
    print(f"lsgsfw: unknown command {command!r}\n\n{USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
