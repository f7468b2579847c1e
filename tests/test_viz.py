"""`viz=rerun`: tools.drive and tools.evaluate_drive record a rerun .rrd of every tick that rerun reads back;
viz=none never imports rerun; a missing rerun-sdk or a bad choice is one line and exit 2."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest
from omegaconf import OmegaConf
from programs import run_tool

from tools.driving.viz import check_viz

REPO = Path(__file__).resolve().parents[1]
SHORT = "vehicle.sim_overrides={max_episode_steps: 10}"  # 10 ticks of the sim
PER_TICK = {"/camera/image", "/world/car", "/world/goal", "/car/speed", "/command"}
PLAN = {"/world/candidates", "/world/chosen", "/plan/collision", "/plan/uncertainty", "/plan/events"}
MISSING = 'viz=rerun needs rerun-sdk: pip install -e ".[viz]"'


def run(module: str, *args: str, prelude: str = "pass") -> subprocess.CompletedProcess:
    """`python -m module args` from the repo, with `prelude` run first in the same interpreter."""
    code = (
        f"import runpy, sys; {prelude}; sys.argv = ['{module}', *sys.argv[1:]]; "
        f"runpy.run_module('{module}', run_name='__main__')"
    )
    return subprocess.run(
        [sys.executable, "-c", code, *args], cwd=REPO, capture_output=True, text=True, timeout=300
    )


def recorded(path: Path) -> tuple[dict[str, list[float]], dict[str, list[int]], set[str]]:
    """Per entity path of the .rrd as rerun's own reader loads it: loop times, line strips per row, timelines."""
    from rerun.chunk import RrdReader

    times: dict[str, list[float]] = defaultdict(list)
    strips: dict[str, list[int]] = defaultdict(list)
    timelines: set[str] = set()
    for chunk in RrdReader(path).store().stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        timelines.update(chunk.timeline_names)
        times[chunk.entity_path] += [t.total_seconds() for t in batch.column("loop_time").to_pylist()]
        if "LineStrips2D:strips" in batch.schema.names:
            strips[chunk.entity_path] += [len(row) for row in batch.column("LineStrips2D:strips").to_pylist()]
    return times, strips, timelines


def loop_times(run_dir: Path) -> list[float]:
    """The `t` of every tick in drive.jsonl."""
    return [json.loads(line)["t"] for line in (run_dir / "drive.jsonl").read_text().splitlines()]


def check_recording(run_dir: Path) -> dict[str, list[int]]:
    """rerun verifies the file; every entity holds one row per tick at the tick's loop time, on one timeline.

    Returns the line strips per row of each line entity.
    """
    verify = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(run_dir / "drive.rrd")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert verify.returncode == 0, verify.stderr
    times, strips, timelines = recorded(run_dir / "drive.rrd")
    ticks = json.loads((run_dir / "summary.json").read_text())["ticks"]
    assert ticks == 10
    assert set(times) == PER_TICK | PLAN
    assert timelines == {"loop_time"}
    expected = loop_times(run_dir)
    for entity, at in times.items():
        assert sorted(at) == pytest.approx(expected, abs=1e-6), entity
    return strips


@pytest.mark.slow
def test_viz_none_does_not_import_rerun():
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            (
                "import sys; from omegaconf import OmegaConf; import tools.drive; "
                "from tools.driving.viz import open_viz; "
                "cfg = OmegaConf.create({'viz': 'none'}); assert open_viz(cfg, None, None) is None; "
                "assert not any(m.split('.')[0] in ('rerun', 'rerun_bindings') for m in sys.modules), 'rerun imported'"
            ),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr


def test_unknown_choice_names_the_key():
    with pytest.raises(ValueError, match=r"^viz must be one of none, rerun, got 'rerun3d'$"):
        check_viz(OmegaConf.create({"viz": "rerun3d"}))


@pytest.mark.parametrize("module", ["tools.drive", "tools.evaluate_drive"])
@pytest.mark.slow
def test_missing_rerun_sdk_is_one_line(tmp_path, module, monkeypatch):
    # sys.modules['rerun'] = None is how Python marks a module as not importable
    if module == "tools.drive":  # through a real `python -m`
        proc = run(module, f"hydra.run.dir={tmp_path}", "viz=rerun", prelude="sys.modules['rerun'] = None")
    else:
        monkeypatch.setitem(sys.modules, "rerun", None)
        proc = run_tool(module, f"hydra.run.dir={tmp_path}", "viz=rerun", cwd=REPO)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == f"{module}: error: {MISSING}"
    assert not (tmp_path / "drive.rrd").exists()


@pytest.mark.slow
def test_sim_drive_records_every_tick(tmp_path):
    pytest.importorskip("rerun", reason=f"rerun-sdk is not installed ({MISSING})")
    proc = run(
        "tools.drive",
        f"hydra.run.dir={tmp_path}",
        "vehicle=sim",
        "planner=sampling",
        "pace=false",
        "print_every_s=0",
        SHORT,
        "viz=rerun",
    )
    assert proc.returncode == 0, proc.stderr
    strips = check_recording(tmp_path)
    assert set(strips["/world/candidates"]) == {64}  # the sampling planner's candidates of every tick
    assert set(strips["/world/chosen"]) == {1}


@pytest.mark.slow
def test_evaluate_drive_records_each_world_under_the_hybrid_planner(tmp_path):
    pytest.importorskip("rerun", reason=f"rerun-sdk is not installed ({MISSING})")
    proc = run(
        "tools.evaluate_drive",
        f"hydra.run.dir={tmp_path}",
        "progress=false",
        "worlds=2",
        "planner=hybrid",
        SHORT,
        "viz=rerun",
    )
    assert proc.returncode == 0, proc.stderr
    for seed in (0, 1):
        strips = check_recording(tmp_path / f"world_{seed}")
        assert min(strips["/world/candidates"]) >= 32  # at least the optimizer's first generation
        assert set(strips["/world/chosen"]) == {1}
