"""The programs tests run, found from the interpreter that runs the tests: a venv's scripts need not be on PATH."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import runpy
import signal
import subprocess
import sys
import sysconfig
import warnings
from pathlib import Path
from unittest.mock import patch

import torch


def script(name: str) -> str:
    """The console script `name` installed with this interpreter (beside it, or in its scheme's scripts folder)."""
    for folder in (Path(sys.executable).parent, Path(sysconfig.get_path("scripts"))):
        if (folder / name).is_file():
            return str(folder / name)
    raise FileNotFoundError(f"{name} is not installed beside {sys.executable} (pip install -e '.[dev]')")


def run_tool(
    module: str, *args: str, cwd: str | Path, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """`python -m <module> <args>` run inside this process, answered as subprocess.run(capture_output=True,
    text=True) would answer: exit code, stdout, stderr.

    For the tools' refusals, which exit before any work: a subprocess pays 2-3 s of imports each
    time, this pays them once per worker. What a run changes in the process is put back: argv, cwd,
    `env`, signal handlers, the root logger, torch's thread count. Warnings print to the captured
    stderr as they would in a fresh interpreter, not into pytest's record.
    """
    stdout, stderr = io.StringIO(), io.StringIO()
    saved_argv, saved_cwd = sys.argv, os.getcwd()
    saved_signals = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    root = logging.getLogger()
    saved_logging = (root.handlers[:], root.level)
    saved_threads = torch.get_num_threads()
    sys.argv = [module, *args]
    os.chdir(cwd)
    try:
        with (
            patch.dict(os.environ, env or {}),
            contextlib.redirect_stdout(stdout),
            contextlib.redirect_stderr(stderr),
            warnings.catch_warnings(),
        ):
            warnings.simplefilter("default")
            warnings.showwarning = _print_warning
            code = _exit_code(module)
    finally:
        sys.argv = saved_argv
        os.chdir(saved_cwd)
        for sig, handler in saved_signals.items():
            signal.signal(sig, handler)
        for handler in root.handlers:
            if handler not in saved_logging[0]:
                handler.close()
        root.handlers[:], root.level = saved_logging
        torch.set_num_threads(saved_threads)
    return subprocess.CompletedProcess(
        [sys.executable, "-m", module, *args], code, stdout.getvalue(), stderr.getvalue()
    )


def _exit_code(module: str) -> int:
    """The exit code `python -m <module>` ends with, run as `__main__` (so Hydra finds its config beside the file)."""
    imported = sys.modules.pop(module, None)  # runpy warns on stderr about a module imported before
    try:
        runpy.run_module(module, run_name="__main__")
    except SystemExit as exit_:
        if exit_.code is None or isinstance(exit_.code, int):
            return exit_.code or 0
        print(exit_.code, file=sys.stderr)
        return 1
    finally:
        if imported is not None:
            sys.modules[module] = imported
    return 0


def _print_warning(message, category, filename, lineno, file=None, line=None) -> None:
    sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))
