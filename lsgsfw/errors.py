"""Errors a user can fix, and how every command reports them: one line, exit status 2.

A *user error* is a problem with what the user gave: a path, a file's content, a setting, a missing
optional package. Commands print it as one line that says what and where (path, line, option) and
exit with 2, without a traceback; ``LSGSFW_DEBUG=1`` (or Hydra's ``HYDRA_FULL_ERROR=1``) shows the
full traceback instead. Anything else is a bug and keeps its traceback.

The known kinds: :class:`UserError` and its subclasses, the file readers' ``FormatError``, missing or
unreadable files (``FileNotFoundError`` and friends), Hydra's and OmegaConf's composition errors,
the registry's unknown/unavailable components, and a missing optional package (:data:`EXTRAS`).
"""

from __future__ import annotations

import argparse
import difflib
import os
import sys
from typing import Callable, NoReturn

#: environment variables that ask for the full traceback instead of the one line
DEBUG_ENV_VARS = ("LSGSFW_DEBUG", "HYDRA_FULL_ERROR")
#: one line, even for a list of a thousand missing files
MAX_LINE = 400

#: optional packages (import name) -> the install line that brings them
EXTRAS = {
    "safetensors": "pip install 'lsgsfw[reloc3r]'",
    "hydra_plugins.hydra_joblib_launcher": "pip install 'lsgsfw[sweep]'",
    "hydra_plugins.hydra_submitit_launcher": "pip install 'lsgsfw[sweep]'",
    "joblib": "pip install 'lsgsfw[sweep]'",
    "submitit": "pip install 'lsgsfw[sweep]'",
    "faiss": "pip install faiss-cpu",
    "gsplat": "pip install 'lsgsfw[gsplat]'",
    "pycolmap": "pip install pycolmap",
}
#: Hydra launcher options that come from an optional package
LAUNCHER_EXTRAS = {
    "joblib": "pip install 'lsgsfw[sweep]'",
    "submitit_local": "pip install 'lsgsfw[sweep]'",
    "submitit_slurm": "pip install 'lsgsfw[sweep]'",
}


class UserError(Exception):
    """A problem the user can fix; its message is the line the command prints."""


class ConfigError(UserError, ValueError):
    """A setting has a value it cannot have; the message names the option and the valid values."""


class MissingExtraError(UserError, ImportError):
    """An optional package is needed; the message gives the install line."""


class UserAbort(BaseException):
    """Carries a user error's line out of a Hydra task function.

    A ``BaseException`` on purpose: Hydra's job runner catches ``Exception`` and prints
    "Error executing job" and a traceback before re-raising.
    """

    def __init__(self, line: str) -> None:
        super().__init__(line)
        self.line = line


class OneLineArgumentParser(argparse.ArgumentParser):
    """argparse without the usage block on a bad command line: the error becomes a :class:`UserError`."""

    def error(self, message: str) -> NoReturn:
        raise UserError(f"{message} (see {self.prog} --help)")


def debug_enabled() -> bool:
    """True when ``LSGSFW_DEBUG`` or ``HYDRA_FULL_ERROR`` is set to something other than 0/empty."""
    return any(os.environ.get(name, "") not in ("", "0") for name in DEBUG_ENV_VARS)


def user_error_line(error: BaseException) -> str | None:
    """The one line that reports ``error`` to the user, or None when it is not a known user error."""
    if isinstance(error, UserAbort):
        return error.line
    text = _hydra_line(error)
    if text is None:
        text = _omegaconf_line(error)
    if text is None:
        text = _extra_line(error)
    if text is None and _is_known(error):
        text = str(error) or type(error).__name__
    return None if text is None else one_line(text)


def one_line(text: str) -> str:
    """``text`` on one line: indented list items joined by commas, cut at :data:`MAX_LINE` characters."""
    lines = [line.strip() for line in str(text).splitlines() if line.strip()]
    if not lines:
        return ""
    head, rest = lines[0], lines[1:]
    joined = head if not rest else head + (" " if head.endswith(":") else ": ") + ", ".join(rest)
    return joined if len(joined) <= MAX_LINE else joined[: MAX_LINE - 4] + " ..."


def run_command(prog: str, command: Callable[[], int]) -> int:
    """Run ``command``; a known user error is printed as ``prog: line`` on stderr and gives 2.

    With :func:`debug_enabled` the error propagates (full traceback). A ``SystemExit`` with a
    message (the commands' own usage errors) is a user error too, and exits with 2 as well.
    """
    try:
        return command()
    except SystemExit as exit_:
        if not isinstance(exit_.code, str):
            raise
        print(one_line(exit_.code), file=sys.stderr)
        return 2
    except (Exception, UserAbort) as error:  # a UserAbort only comes when debugging is off
        line = None if debug_enabled() else user_error_line(error)
        if line is None:
            raise
        print(f"{prog}: {line}", file=sys.stderr)
        return 2


def _is_known(error: BaseException) -> bool:
    from .io.errors import FormatError
    from .plugin.registry import StageNotAvailableError, UnknownComponentError

    user_os_errors = (FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError, FileExistsError)
    return isinstance(error, (UserError, FormatError, UnknownComponentError, StageNotAvailableError, *user_os_errors))


def _hydra_line(error: BaseException) -> str | None:
    """Hydra's composition errors without the search path, the ``*_schema`` options and the URL."""
    from hydra.errors import HydraException, MissingConfigException

    if not isinstance(error, HydraException):
        return None
    if isinstance(error, MissingConfigException) and error.missing_cfg_file and "/" in error.missing_cfg_file:
        group, _, option = error.missing_cfg_file.rpartition("/")
        if group == "hydra/launcher" and option in LAUNCHER_EXTRAS:
            return f"hydra/launcher={option} needs its launcher package: {LAUNCHER_EXTRAS[option]}"
        return unknown_option_line(group, option, error.options or [])
    noise = ("See https", "To append to your config")
    lines = [line.strip() for line in str(error).split("\n\n")[0].splitlines() if line.strip() and not line.startswith(noise)]
    text = ": ".join(line.rstrip(".") for line in lines) or type(error).__name__
    cause = error.__cause__
    if cause is not None:
        cause_line = _omegaconf_line(cause, context=text)
        text += f": {cause_line if cause_line is not None else (str(cause).splitlines() or [''])[0]}"
    return text


def unknown_option_line(group: str, option: str, options: list[str]) -> str:
    """``group=option`` is not an option of the config group; the valid ones (schemas left out)."""
    valid = sorted(o for o in options if not o.endswith("_schema"))
    return f"{group}={option}: no such option; available: {', '.join(valid) or '(none)'}"


def _omegaconf_line(error: BaseException, context: str = "") -> str | None:
    """An OmegaConf error's first line, prefixed by the full key unless ``context`` (the line it is
    appended to) names it, and with close key names suggested."""
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException

    if not isinstance(error, OmegaConfBaseException):
        return None
    message = error.msg or str(error)
    first = message.splitlines()[0] if message.strip() else type(error).__name__
    key = getattr(error, "full_key", None)
    text = f"{key}: {first}" if key and key not in context + first else first
    if isinstance(error, (ConfigAttributeError, ConfigKeyError)) and error.key is not None:
        object_type = getattr(error, "object_type", None)
        moved = getattr(object_type, "moved_keys", {})  # a schema's ClassVar: old key -> where it went
        known = _field_names(object_type)
        close = difflib.get_close_matches(str(error.key), known, n=3)
        if str(error.key) in moved:
            text += f" ({error.key} moved: use {moved[str(error.key)]})"
        elif close:
            text += f" (did you mean {', '.join(close)}?)"
    return text


def _field_names(object_type) -> list[str]:
    import dataclasses

    return [f.name for f in dataclasses.fields(object_type)] if dataclasses.is_dataclass(object_type) else []


def _extra_line(error: BaseException) -> str | None:
    """A missing optional package, with the line that installs it."""
    if not isinstance(error, ImportError) or isinstance(error, UserError):
        return None
    name = getattr(error, "name", None) or ""
    for module, install in EXTRAS.items():
        if name == module or name.startswith(module + "."):
            return f"the optional package {module.split('.')[-1]} is not installed: {install}"
    message = str(error)
    return message if "pip install" in message else None


__all__ = [
    "ConfigError", "DEBUG_ENV_VARS", "EXTRAS", "MissingExtraError", "OneLineArgumentParser", "UserAbort", "UserError",
    "debug_enabled", "one_line", "run_command", "unknown_option_line", "user_error_line",
]
