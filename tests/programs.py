"""The programs tests run, found from the interpreter that runs the tests: a venv's scripts need not be on PATH."""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path


def script(name: str) -> str:
    """The console script `name` installed with this interpreter (beside it, or in its scheme's scripts folder)."""
    for folder in (Path(sys.executable).parent, Path(sysconfig.get_path("scripts"))):
        if (folder / name).is_file():
            return str(folder / name)
    raise FileNotFoundError(f"{name} is not installed beside {sys.executable} (pip install -e '.[dev]')")
