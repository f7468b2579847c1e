"""The README's sim driving examples do what its text says: each reaches its goal, the main job in the time it
states."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
README = (REPO / "README.md").read_text()
QUICK_PLANNERS = (
    "sampling",
    "pursuit",
)  # the other examples take minutes of CPU each; the main job runs anyway
DEFAULT_PLANNER = re.search(
    r"^  - planner: (\w+)$", (REPO / "conf" / "drive.yaml").read_text(), flags=re.M
).group(1)


def sim_drive_examples() -> list[list[str]]:
    """Overrides of every `python -m tools.drive` command in the README's bash blocks that drives the sim quickly."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", README, flags=re.S):
        for match in re.finditer(r"python -m tools\.drive\b([^\n#&]*)", block):
            args = shlex.split(match.group(1))
            vehicle = next((a.split("=", 1)[1] for a in args if a.startswith("vehicle=")), "sim")
            planner = next((a.split("=", 1)[1] for a in args if a.startswith("planner=")), DEFAULT_PLANNER)
            if vehicle == "sim" and (planner in QUICK_PLANNERS or not args) and args not in commands:
                commands.append(args)
    return commands


def test_the_readme_has_the_examples_this_test_drives():
    assert [] in sim_drive_examples()  # the main job, on its defaults
    assert ["vehicle=sim", "planner=pursuit", "vehicle.world_seed=2", "pace=false"] in sim_drive_examples()


@pytest.mark.timeout(300)
@pytest.mark.parametrize("args", sim_drive_examples(), ids=lambda args: " ".join(args) or "defaults")
@pytest.mark.slow
def test_readme_sim_example_reaches_its_goal(tmp_path, args):
    # pace=false: the lockstep sim gives the same run, faster than real time; without a planning deadline a tick
    # that a loaded machine makes slow cannot change it either
    overrides = [a for a in args if not a.startswith("pace=")] + [
        "pace=false",
        "deadline_s=null",
        "print_every_s=0",
        f"hydra.run.dir={tmp_path}",
    ]
    proc = subprocess.run(
        [sys.executable, "-m", "tools.drive", *overrides],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=280,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["reached_goal"] and not summary["collision"], summary
    assert summary["final_diagnostics"]["status"] == "at_goal"
    if not args:
        claim = r"On world 0 the car reaches the goal, (\d+) m away, in (\d+) s of simulated time"
        stated = re.search(claim.replace(" ", r"\s+"), README)
        assert stated is not None
        assert summary["run_time_s"] == pytest.approx(float(stated.group(2)), abs=1.0)
