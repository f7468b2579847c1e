"""Check a study's command line before Hydra starts any job: the experiment exists, every swept key composes.

Hydra reports a missing config or key as a multi-line block with exit code 1, and a launcher may have
queued jobs by then; a study fails before that, in one line with exit code 2 (tools/common/cli.py's rule).
With `hydra/launcher=joblib` and no `hydra.launcher.n_jobs`, it runs one job per core; `-m` may stand
anywhere among the overrides.
"""

from __future__ import annotations

import os
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from omegaconf.errors import OmegaConfBaseException

from tools.common.cli import fail

CONF_DIR = (
    Path(__file__).resolve().parents[2] / "conf"
)  # tools.study's config_path; not sim.config's, whose import
# loads PyBullet and Gymnasium into the launching process and into every joblib worker

SKIP_FLAGS = (
    "-h",
    "--help",
    "--hydra-help",
    "-i",
    "--info",
    "-cp",
    "--config-path",
    "-cn",
    "--config-name",
    "-cd",
    "--config-dir",
    "--shell-completion",
    "-sc",
)  # Hydra answers these itself
MULTIRUN_FLAGS = ("-m", "--multirun")


def one_line(exc: BaseException) -> str:
    """An exception's message with its lines joined by single spaces, without Hydra's search-path listing."""
    return " ".join(str(exc).split("Config search path")[0].split()) or type(exc).__name__


def _compose(overrides: list[str]):
    """The study's config with these overrides (and the hydra section, which holds the sweep params)."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose("study", overrides=overrides, return_hydra_config=True)


def _check_experiment(tool: str, overrides: list) -> None:
    for override in overrides:
        if override.key_or_group == "experiment" and not override.is_sweep_override():
            name = override.get_value_element_as_str()
            options = sorted(p.stem for p in (CONF_DIR / "experiment").glob("*.yaml"))
            if name not in options:
                fail(tool, f"experiment={name}: no such experiment; available: {', '.join(options)}")


def preflight(tool: str, args: list[str]) -> list[str]:
    """Compose the base config and each value of each swept key once; exit 2 with one line on the first failure.

    Returns the arguments to hand to Hydra (with n_jobs added for joblib).
    """
    if any(arg in SKIP_FLAGS or arg.split("=")[0] in SKIP_FLAGS for arg in args):
        return args
    texts = [
        arg for arg in args if not arg.startswith("-") and ("=" in arg or arg.startswith("~"))
    ]  # not a flag's value
    parser = OverridesParser.create()
    try:
        overrides = parser.parse_overrides(texts)
    except HydraException as exc:
        fail(tool, one_line(exc))
    _check_experiment(tool, overrides)
    fixed = [o.input_line for o in overrides if not o.is_sweep_override()]
    try:
        base = _compose(fixed)
    except (HydraException, OmegaConfBaseException) as exc:
        fail(tool, one_line(exc))
    sweeps = {}
    params = base.hydra.sweeper.get("params") or {}
    for text in [f"{k}={v}" for k, v in params.items()] + [o.input_line for o in overrides]:
        override = parser.parse_overrides([text])[0]
        key = override.get_key_element()
        values = list(override.sweep_string_iterator()) if override.is_sweep_override() else None
        sweeps.pop(key, None)
        if values is not None:
            sweeps[key] = values
    for key, values in sweeps.items():
        for value in values:
            try:
                _compose(fixed + [f"{key}={value}"])
            except (HydraException, OmegaConfBaseException) as exc:
                fail(tool, f"{key}={value}: {one_line(exc)}")
    multirun = any(arg in MULTIRUN_FLAGS for arg in args)
    if multirun:  # argparse takes the overrides as one block: -m between them would split it
        args = ["--multirun", *(arg for arg in args if arg not in MULTIRUN_FLAGS)]
    if (
        multirun
        and "joblib" in str(base.hydra.launcher.get("_target_", ""))
        and not any(o.get_key_element() == "hydra.launcher.n_jobs" for o in overrides)
    ):
        at = args.index(texts[-1]) + 1  # beside the other overrides: argparse takes them as one block
        args = [*args[:at], f"hydra.launcher.n_jobs={len(os.sched_getaffinity(0))}", *args[at:]]
    return args
