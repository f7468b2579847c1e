"""Schema-conformant synthetic shards (docs/dataset.md) with learnable content, for planner tests.

Each episode drives through segments of event classes. The lower half of an image is the
colour of the current class, the upper half the colour of the next segment's class (what
the camera sees ahead), so events are predictable from the image; position follows a
kinematic car from the actions, so displacement is predictable from the actions.
Episodes with `collision` end on a tree with collision = 1 in the last row.
"""

from __future__ import annotations

import atexit
import functools
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np
from filelock import FileLock
from programs import run_tool

from offroad_types import EVENT_CLASSES
from sim.config import load_group_config

PALETTE = np.array(
    [
        [20, 90, 20],
        [120, 120, 120],
        [230, 180, 150],
        [40, 60, 200],
        [110, 70, 30],
        [250, 250, 0],
        [60, 200, 60],
        [90, 90, 100],
        [200, 120, 40],
    ],
    dtype=np.uint8,
)
BUMPY_CLASSES = (4, 5, 8)  # mud, jump, wet_leaves


def write_episode(
    path: Path,
    index: int,
    frames: int,
    rng: np.random.Generator,
    image_shape,
    collision: bool,
    world_seed: int,
    palette: np.ndarray,
    dt: float = 0.2,
) -> np.ndarray:
    """Write one shard (via .tmp + rename as the contract says); returns its event labels."""
    surfaces = [3, 4, 5, 6, 7, 8, 6, 7, 1, 2]
    seg_len = rng.integers(10, 20, size=frames)
    event = np.empty(frames, dtype=np.int8)
    starts, classes, row = [], [], 0
    while row < frames:
        cls = int(rng.choice(surfaces))
        starts.append(row)
        classes.append(cls)
        event[row : row + seg_len[row]] = cls
        row += int(seg_len[row])
    if collision:
        event[-6:] = 0
        classes.append(0)
    h, w, _ = image_shape
    images = np.empty((frames, h, w, 3), dtype=np.uint8)
    seg_of_row = np.searchsorted(starts, np.arange(frames), side="right") - 1
    for t in range(frames):
        nxt = classes[min(seg_of_row[t] + 1, len(classes) - 1)]
        images[t, h // 2 :] = palette[event[t]]
        images[t, : h // 2] = palette[0 if collision and t >= frames - 12 else nxt]
    images = np.clip(images.astype(np.int16) + rng.integers(-12, 13, size=images.shape), 0, 255).astype(
        np.uint8
    )
    steer = np.clip(np.cumsum(rng.normal(0, 0.3, frames)), -1, 1).astype(np.float32)
    throttle = rng.uniform(0.2, 1.0, frames).astype(np.float32)
    actions = np.stack([steer, throttle], axis=1)
    actions[-1] = 0.0
    pose = np.zeros((frames, 5), dtype=np.float32)
    pose[0, :3] = rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-np.pi, np.pi)
    for t in range(1, frames):
        v = 2.0 * actions[t - 1, 1]
        x, y, yaw = pose[t - 1, :3]
        pose[t, 0] = x + v * np.cos(yaw) * dt
        pose[t, 1] = y + v * np.sin(yaw) * dt
        pose[t, 2] = yaw + 0.8 * actions[t - 1, 0] * v * dt
    coll = np.zeros(frames, dtype=np.uint8)
    if collision:
        coll[-1] = 1
    bumpy = np.isin(event, BUMPY_CLASSES).astype(np.uint8)
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs.update(
            {
                "episode_index": index,
                "episode_seed": index,
                "world_seed": world_seed,
                "world": "synthetic",
                "dt": dt,
                "goal_xy": np.zeros(2),
                "end_reason": "collision" if collision else "step_limit",
                "code_version": "test",
            }
        )
        f.create_dataset("images", data=images, chunks=(1, h, w, 3))
        f.create_dataset("actions", data=actions)
        f.create_dataset("timestamps", data=np.arange(frames) * dt)
        f.create_dataset("event", data=event)
        f.create_dataset("collision", data=coll)
        f.create_dataset("bumpiness", data=bumpy * 3.0 + rng.uniform(0, 0.5, frames).astype(np.float32))
        f.create_dataset("bumpy", data=bumpy)
        f.create_dataset("pose", data=pose)
        f.create_dataset("speed", data=2.0 * actions[:, 1])
        f.create_dataset("gps", data=np.zeros((frames, 2)))
        f.create_dataset("imu_accel", data=np.zeros((frames, 3), dtype=np.float32))
        f.create_dataset("imu_gyro", data=np.zeros((frames, 3), dtype=np.float32))
    tmp.rename(path)
    return event


def write_synthetic_dataset(
    root: str | Path,
    episodes: int = 8,
    frames: int = 60,
    seed: int = 0,
    image_shape=(72, 128, 3),
    ood: bool = False,
    worlds: int | None = None,
    camera: dict | None = None,
) -> Path:
    """Write `episodes` shards plus manifest.json into `root`; `ood` uses a shuffled palette.

    The manifest records `camera` as the collection camera (default: the sim's, conf/sim/default.yaml).
    """
    root = Path(root)
    (root / "shards").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    palette = PALETTE[::-1].copy() if ood else PALETTE
    counts = np.zeros(len(EVENT_CLASSES), dtype=np.int64)
    world_seeds = {}
    for i in range(episodes):
        world_seed = seed * 100 + (i % worlds if worlds else i)
        world_seeds[str(i)] = world_seed
        event = write_episode(
            root / "shards" / f"episode_{i:06d}.h5",
            i,
            frames,
            rng,
            image_shape,
            collision=i % 3 == 2,
            world_seed=world_seed,
            palette=palette,
        )
        counts += np.bincount(event, minlength=len(EVENT_CLASSES))
    manifest = {
        "samples": episodes * frames,
        "episodes": episodes,
        "class_counts": {name: int(c) for name, c in zip(EVENT_CLASSES, counts)},
        "frames_per_second": 5.0,
        "image_shape": list(image_shape),
        "dt": 0.2,
        "seed": seed,
        "world": "ood" if ood else "default",
        "world_seeds": world_seeds,
        "code_version": "test",
        "config": {
            "sim": {"sensors": {"camera": camera or dict(load_group_config("sim", "default").sensors.camera)}}
        },
        "complete": True,
    }
    (root / "manifest.json").write_text(json.dumps(manifest, indent=2))
    return root


# the folder of one test run, made by conftest.py before xdist starts the workers (they inherit it)
SHARED_ENV = "OFFROAD_TEST_SHARED"


def built_once(name: str, build) -> Path:
    """`build(folder)` once per test run however many processes ask (xdist workers): the first one builds it
    under a file lock, the others wait for it and reuse it. Returns the folder (with `build`'s relative path
    in it, when it returns one)."""
    if SHARED_ENV not in os.environ:  # imported outside pytest: a folder of this process
        os.environ[SHARED_ENV] = tempfile.mkdtemp(prefix="offroad_tests_")
        atexit.register(shutil.rmtree, os.environ[SHARED_ENV], ignore_errors=True)
    folder = Path(os.environ[SHARED_ENV]) / name
    done = folder.with_name(name + ".done")
    with FileLock(folder.with_name(name + ".lock")):
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)  # a build that died half way
            folder.mkdir(parents=True)
            inner = build(folder)
            done.write_text(str(Path(inner).relative_to(folder)) if inner is not None else ".")
    return folder / done.read_text()


@functools.cache
def shared_dataset(kind: str = "default") -> Path:
    """A synthetic dataset written once per test run, shared by its xdist workers (kind: default, ood)."""
    if kind == "ood":
        return built_once(
            "planner_ood",
            lambda root: write_synthetic_dataset(root, episodes=4, frames=50, seed=99, ood=True),
        )
    return built_once(
        "planner_default", lambda root: write_synthetic_dataset(root, episodes=12, frames=60, seed=1)
    )


SMALL_MODEL = {"image_size": (24, 40), "conv_channels": (8, 16, 16)}


@functools.cache
def trained_checkpoint(kind: str = "transformer", horizon: int = 4, motion: bool = False) -> Path:
    """A small ensemble trained once per test run (shared by its xdist workers) on `shared_dataset()`; returns
    its checkpoint.

    `motion` builds the two-frame model (the earlier frame two steps back) that also takes the car's speed.
    """
    from planner.learning.training import TrainSettings, train
    from planner.models.config import ModelConfig

    motion_inputs = {"frames": 2, "frame_gap_steps": 2, "speed_input": True} if motion else {}
    settings = TrainSettings(
        data_dir=str(shared_dataset()),
        model=ModelConfig(kind=kind, horizon=horizon, **motion_inputs, **SMALL_MODEL),
        ensemble_size=3,
        epochs=8,
        batch_size=16,
        lr=3e-3,
        num_workers=0,
        threads=1,
        progress=False,
    )
    return built_once(
        f"planner_run_{kind}_{horizon}_{int(motion)}", lambda out: train(settings, out).checkpoint
    )


def evaluate_model_tool(run_dir: Path, *overrides: str, fresh: bool = True) -> subprocess.CompletedProcess:
    """`python -m tools.evaluate_model` on the shared trained checkpoint and dataset, one thread, into run_dir:
    in a process of its own, or with `fresh=False` inside this one (tests/programs.py)."""
    root = Path(__file__).resolve().parents[1]
    args = [
        f"checkpoint={trained_checkpoint()}",
        f"data_dir={shared_dataset()}",
        "threads=1",
        "num_workers=0",
        f"hydra.run.dir={run_dir}",
        *overrides,
    ]
    if not fresh:
        return run_tool("tools.evaluate_model", *args, cwd=root)
    return subprocess.run(
        [sys.executable, "-m", "tools.evaluate_model", *args],
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(root)},
        capture_output=True,
        text=True,
        timeout=300,
    )


def drive_scene(sim, planner, world_seed: int, steps: int, record) -> tuple[str | None, str | None, list]:
    """A planner in the loop on a hand-built scene from (0, 0) facing east until it ends: (end reason, what
    was hit, `record(observation, diagnostics)` of every tick). At the goal the planner's own status ends it."""
    step = sim.reset(world_seed, 0, start=(0.0, 0.0, 0.0))
    log = []
    for _ in range(steps):
        command, diagnostics = planner.plan(step.observation)
        log.append(record(step.observation, diagnostics))
        if diagnostics["status"] == "at_goal":
            return "goal", None, log
        step = sim.step(command)
        if step.done:
            return step.end_reason, step.hit, log
    return None, None, log
