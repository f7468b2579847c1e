"""What every tool does with a bad input: one line on stderr naming the key and what is wrong, exit code 2.

`HYDRA_FULL_ERROR=1` (Hydra's own debug switch) lets the error through with its traceback instead.
`OutputDirCheck` is a Hydra callback that refuses an output dir that is a file before Hydra
tries to create it (a raw FileExistsError / NotADirectoryError otherwise).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NoReturn

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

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
