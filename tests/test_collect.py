"""tools.collect end to end: shards and manifest, worker-count independence, resume after a kill,
shard atomicity, and bad input refused before any work."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from programs import run_tool

import sim.collection

ROOT = Path(__file__).resolve().parents[1]
FAST = ["sim.max_episode_steps=10", "progress=false"]


def collect(out: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    """`python -m tools.collect` into `out` with short episodes, inside this process (tests/programs.py)."""
    result = run_tool("tools.collect", f"out_dir={out}", f"hydra.run.dir={out}_hydra", *FAST, *args, cwd=ROOT)
    if check:
        assert result.returncode == 0, result.stderr[-2000:]
    return result


def shard_bytes(root: Path) -> dict[str, bytes]:
    out = {}
    for path in sorted((root / "shards").glob("*.h5")):
        with h5py.File(path, "r") as f:
            out[path.name] = b"".join(f[k][:].tobytes() for k in sorted(f.keys()))
    return out


@pytest.mark.slow
def test_collection_writes_shards_manifest_and_preview_independent_of_workers(tmp_path):
    one, two = tmp_path / "w1", tmp_path / "w2"
    result = collect(one, "episodes=3", "workers=1", "seed=3", "preview=true", "preview_frames=8")
    collect(two, "episodes=3", "workers=2", "seed=3")
    manifest = json.loads((one / "manifest.json").read_text())
    assert manifest["episodes"] == 3 and manifest["complete"]
    assert sum(manifest["class_counts"].values()) == manifest["samples"] > 0
    assert list(manifest["class_counts"]) == [
        "tree",
        "other_obstacle",
        "human",
        "waterhole",
        "mud",
        "jump",
        "grass",
        "road",
        "wet_leaves",
    ]
    assert manifest["frames_per_second"] > 0 and "world_seeds" in manifest
    assert "| class | samples | share |" in result.stdout
    assert (one / "preview.png").stat().st_size > 10_000
    assert shard_bytes(one) == shard_bytes(two)
    with h5py.File(one / "shards" / "episode_000000.h5", "r") as f:
        n = len(f["event"])
        assert f["images"].shape == (n, 72, 128, 3) and f["images"].dtype == np.uint8
        assert f["actions"].shape == (n, 2) and f["pose"].shape == (n, 5)
        assert f.attrs["end_reason"] in ("collision", "flip", "goal", "out_of_map", "step_limit")


@pytest.mark.slow
def test_killed_collection_keeps_complete_shards_and_resumes_to_the_same_data(tmp_path):
    reference, killed = tmp_path / "ref", tmp_path / "killed"
    collect(reference, "episodes=4", "workers=1", "seed=5")
    cmd = [
        sys.executable,
        "-m",
        "tools.collect",
        f"out_dir={killed}",
        f"hydra.run.dir={killed}_hydra",
        "episodes=4",
        "workers=1",
        "seed=5",
        *FAST,
    ]
    scratch = tmp_path / "tmp"  # a killed process cannot remove its scratch folder: keep it out of /tmp
    scratch.mkdir()
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "TMPDIR": str(scratch)},
    )
    deadline = time.time() + 300
    while time.time() < deadline and not list((killed / "shards").glob("*.h5")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    (killed / "shards" / "episode_000003.h5.tmp").write_bytes(b"half a shard")  # as a kill mid-write leaves
    partial = json.loads((killed / "manifest.json").read_text())
    assert partial["episodes"] <= len(list((killed / "shards").glob("*.h5")))
    collect(killed, "episodes=4", "workers=1", "seed=5")
    assert not list((killed / "shards").glob("*.tmp"))
    assert shard_bytes(killed) == shard_bytes(reference)
    assert (
        json.loads((killed / "manifest.json").read_text())["samples"]
        == json.loads((reference / "manifest.json").read_text())["samples"]
    )


@pytest.mark.slow
def test_bad_input_is_refused_before_any_work(tmp_path):
    for args, message in [
        (["episodes=0"], "episodes must be a positive integer"),
        (["workers=-2"], "workers must be a positive integer"),
        (["world=nowhere"], "nowhere"),
        (["+exploration.target_weights.people=2"], "unknown target kinds ['people']"),
        (["sim.labels.near_distance_m=-1"], "labels.near_distance_m must be finite and >= 0"),
    ]:
        result = collect(tmp_path / "bad", *args, check=False)
        assert result.returncode == 2 and message in result.stderr, result.stderr[-800:]
        assert not (tmp_path / "bad" / "shards").exists()
    out = tmp_path / "ds"
    collect(out, "episodes=1", "seed=1", "workers=1")
    refused = collect(out, "episodes=1", "seed=2", "workers=1", check=False)
    assert refused.returncode == 2 and "different config" in refused.stderr
    collect(out, "episodes=1", "seed=2", "workers=1", "overwrite=true")
    assert json.loads((out / "manifest.json").read_text())["seed"] == 2
    assert sim.collection._worker_sim is None  # the in-process collections closed their sim
    assert signal.getsignal(signal.SIGTERM) is not sim.collection._leave


@pytest.mark.slow
def test_sigterm_stops_workers_and_leaves_a_manifest_matching_the_shards(tmp_path):
    out = tmp_path / "term"
    cmd = [
        sys.executable,
        "-m",
        "tools.collect",
        f"out_dir={out}",
        f"hydra.run.dir={out}_hydra",
        "episodes=30",
        "workers=2",
        "seed=2",
        *FAST,
    ]
    scratch = tmp_path / "scratch"  # the processes' temporary folders, to see that none is left
    scratch.mkdir()
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "TMPDIR": str(scratch)},
    )
    deadline = time.time() + 300
    while time.time() < deadline and len(list((out / "shards").glob("*.h5"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "rerun the same command to resume" in err
    assert not list(scratch.iterdir())  # the terminated workers removed their scratch folders
    manifest = json.loads((out / "manifest.json").read_text())
    shards = sorted((out / "shards").glob("*.h5"))
    assert manifest["episodes"] == len(shards) < 30 and not manifest["complete"]
    assert not list((out / "shards").glob("*.tmp"))


def test_manifest_counts_approaches_and_crashes_per_obstacle_class():
    from offroad_types import EVENT_INDEX
    from sim.collection import encounters

    h, t, g = EVENT_INDEX["human"], EVENT_INDEX["tree"], EVENT_INDEX["grass"]
    event = np.array([h, h, g, h, g, t, t])
    collision = np.array([0, 0, 0, 0, 0, 0, 1])
    assert encounters(event, collision) == ((1, 1), (0, 0), (2, 0))  # tree, other_obstacle, human


@pytest.mark.slow
def test_exploration_chases_a_walking_human_where_they_will_be(empty_world_cfg):
    from sim.exploration import TARGET_KINDS, ExplorationPolicy
    from sim.layout import HumanPath, Layout, Road
    from sim.simulator import OffroadSim

    layout = Layout(
        80.0, (0.0, 0.0, 0.0), (35.0, 0.0), [Road(np.array([[-30.0, -30.0], [-30.0, -20.0]]), 2.0)], []
    )
    layout.humans = [
        HumanPath((12.0, -6.0), (12.0, 30.0), 1.2, 0.0, 1.7, 1)
    ]  # walks +y, its midpoint far off
    sim = OffroadSim(empty_world_cfg, "default")
    sim.add_world(5, layout)
    step = sim.reset(5, 0, start=(0.0, 0.0, 0.0))
    only_humans = {kind: 0.0 for kind in TARGET_KINDS if kind != "human"}
    policy = ExplorationPolicy(
        layout, np.random.default_rng(0), sim.control_dt, only_humans, clock=lambda: sim.time
    )
    closest = np.inf
    for _ in range(40):
        step = sim.step(policy.act(step.observation))
        hx, hy, _ = layout.humans[0].position(sim.time)
        closest = min(closest, float(np.hypot(step.observation.x - hx, step.observation.y - hy)))
        if step.done:
            break
    sim.close()
    assert closest < 2.0
