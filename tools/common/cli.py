"""What every tool does with a bad input: one line on stderr naming the key and what is wrong, exit code 2.

`HYDRA_FULL_ERROR=1` (Hydra's own debug switch) lets the error through with its traceback instead.
`tool_main` is hydra.main over the project's conf/ that also refuses, in that one line, an override
Hydra cannot compose (an unknown key or group option, a malformed value), which Hydra itself
reports over several lines with exit code 1.
`OutputDirCheck` is a Hydra callback that refuses an output dir that is a file before Hydra
tries to create it (a raw FileExistsError / NotADirectoryError otherwise).
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NoReturn

import hydra
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override
from hydra.errors import HydraException, MissingConfigException
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
MULTIRUN_FLAGS = ("-m", "--multirun")

DEBUG_ENV = "HYDRA_FULL_ERROR"


def fail(tool: str, message: str) -> NoReturn:
    """Print `<tool>: error: <message>` on stderr and exit with code 2."""
    print(f"{tool}: error: {message}", file=sys.stderr, flush=True)
    sys.exit(2)


@contextmanager
def user_errors(tool: str, *errors: type[BaseException]) -> Iterator[None]:
    """Turn the given exception types raised inside the block into `fail(tool, message)`, unless debugging."""
    try:
        yield
    except errors as exc:
        if os.environ.get(DEBUG_ENV) == "1":
            raise
        fail(tool, str(exc) or type(exc).__name__)


def tool_main(name: str) -> Callable[[Callable[[DictConfig], None]], Callable[[], None]]:
    """`@hydra.main` of `python -m tools.<name>` on conf/<name>.yaml, its overrides checked first."""

    def decorate(task: Callable[[DictConfig], None]) -> Callable[[], None]:
        app = hydra.main(version_base=None, config_path=str(CONF_DIR), config_name=name)(task)

        @functools.wraps(task)
        def main() -> None:
            check_overrides(f"tools.{name}", name, sys.argv[1:])
            app()

        return main

    return decorate


def check_overrides(tool: str, config_name: str, args: list[str]) -> None:
    """Compose `config_name` with the command line's overrides; what Hydra refuses becomes `fail(tool, one line)`.

    Each value of a sweep is checked (beside the other sweeps' first values); left to Hydra: command
    lines with its other flags (--cfg, -cp, ...) and sweeps over intervals or globs."""
    overrides = [arg for arg in args if arg not in MULTIRUN_FLAGS]
    if os.environ.get(DEBUG_ENV) == "1" or any(arg.startswith("-") for arg in overrides):
        return
    try:
        choices = [_choices(o) for o in OverridesParser.create().parse_overrides(overrides)]
        if None in choices:
            return
        GlobalHydra.instance().clear()
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            for point in _points(choices):
                compose(config_name, overrides=point)
    except HydraException as exc:
        fail(tool, _one_line(exc))


def _choices(override: Override) -> list[str] | None:
    """The override as a list of plain overrides: itself, or one per value of a sweep (None: a sweep of no list)."""
    if not override.is_sweep_override():
        return [override.input_line]
    try:
        return [f"{override.get_key_element()}={value}" for value in override.sweep_string_iterator()]
    except HydraException:
        return None


def _points(choices: list[list[str]]) -> Iterator[list[str]]:
    """Every value of every sweep once, the others at their first value: not the whole grid."""
    first = [values[0] for values in choices]
    yield first
    for i, values in enumerate(choices):
        for value in values[1:]:
            yield [*first[:i], value, *first[i + 1 :]]


def _one_line(exc: HydraException) -> str:
    """Hydra's several-line composition error as one line; a missing group option lists the available ones."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    if isinstance(exc, MissingConfigException) and exc.options:
        return f"{lines[0]}; available: {', '.join(exc.options)}"
    return "; ".join(line.rstrip(".") for line in lines if not line.startswith("See https://"))


def check_folder(key: str, path: str | Path) -> Path:
    """`path` as a Path if it is a folder or can be made one; ValueError naming `key` when it or a parent is a file."""
    path = Path(path)
    for existing in (path, *path.parents):
        if existing.exists():
            if not existing.is_dir():
                where = "is a file" if existing == path else f"is inside {existing}, which is a file"
                raise ValueError(f"{key}={path} {where}, not a folder; give a folder path")
            break
    return path


class OutputDirCheck(Callback):
    """Refuse hydra.run.dir / hydra.sweep.dir when it is a file (or under one), in one line, before the job starts."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        _check_or_exit(config, "hydra.run.dir", config.hydra.run.dir)

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        _check_or_exit(config, "hydra.sweep.dir", config.hydra.sweep.dir)


def _check_or_exit(config: DictConfig, key: str, path: str) -> None:
    with user_errors(f"tools.{config.hydra.job.name}", ValueError):
        check_folder(key, path)
