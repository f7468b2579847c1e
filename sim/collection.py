"""Synthetic data collection: episodes in worker processes, one shard each, a manifest that
always matches the shards on disk, and resume by skipping episodes already written.

An episode depends only on (seed, episode index): its world seed and episode seed are
derived from them, and the simulator rebuilds its client at every reset, so the data is
the same whatever the number of workers or the order episodes ran in. The same holds
across jobs: job `shard` of `shards` collects the episodes with index % shards == shard into
out_dir/part_<shard>/, each file the same bytes as in a one-job collection.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from dataset_format import (
    PART_PREFIX,
    SHARD_DIR,
    SHARD_SUFFIX,
    TMP_SUFFIX,
    code_version,
    manifest_path,
    part_dir,
    read_manifest,
    shard_path,
)
from dataset_format import write_manifest as write_manifest_file
from offroad_types import EVENT_CLASSES, EVENT_INDEX, OBSTACLE_CLASSES
from sim import appearance, randomization
from sim.dataset_writer import EpisodeRecorder
from sim.exploration import ExplorationPolicy, target_probabilities
from sim.labels import near_distances
from sim.sensors import camera_record
from sim.simulator import OffroadSim


class CollectionError(ValueError):
    """Bad collection input, reported before any work starts."""


@dataclass(frozen=True)
class EpisodeSummary:
    """What the manifest needs of a written shard."""

    index: int
    samples: int
    class_counts: tuple[int, ...]
    world_seed: int
    end_reason: str
    encounters: tuple[tuple[int, int], ...]  # per obstacle class: (approaches, crashes)


def encounters(event: np.ndarray, collision: np.ndarray) -> tuple[tuple[int, int], ...]:
    """Per obstacle class, how often an episode came near one (runs of rows with that event) and hit one."""
    counts = []
    for name in OBSTACLE_CLASSES:
        on = event == EVENT_INDEX[name]
        approaches = int(on[0]) + int(np.sum(on[1:] & ~on[:-1])) if len(on) else 0
        crashes = int(np.sum(collision.astype(bool) & on))
        counts.append((approaches, crashes))
    return tuple(counts)


def episode_seeds(seed: int, index: int, episodes_per_world: int) -> tuple[int, int]:
    """(world seed, episode seed) of an episode: a pure function of the collection seed and index."""
    world = int(np.random.SeedSequence([seed, index // episodes_per_world, 0xA11D]).generate_state(1)[0])
    episode = int(np.random.SeedSequence([seed, index, 0xE9]).generate_state(1)[0])
    return world, episode


def _data_sim_config(sim_cfg: DictConfig) -> dict:
    """The sim config without the camera keys whose defaults change nothing (no calibration, no randomisation).

    So a collection made before those keys existed keeps its fingerprint, and resumes.
    """
    out = OmegaConf.to_container(sim_cfg, resolve=True)
    if not (out.get("randomization") or {}).get("factors"):
        out.pop("randomization", None)
    camera = out.get("sensors", {}).get("camera", {})
    if camera.get("calibration") is None:
        camera.pop("calibration", None)
    return out


def config_fingerprint(cfg: DictConfig) -> str:
    """Hash of everything that changes the data of an episode (not its count or workers)."""
    keyed = {
        "world": OmegaConf.to_container(cfg.world, resolve=True),
        "sim": _data_sim_config(cfg.sim),
        "seed": cfg.seed,
        "episodes_per_world": cfg.episodes_per_world,
        "exploration": OmegaConf.to_container(cfg.exploration, resolve=True),
    }
    return hashlib.sha256(json.dumps(keyed, sort_keys=True).encode()).hexdigest()[:16]


def run_episode(
    sim: OffroadSim,
    seed: int,
    index: int,
    episodes_per_world: int,
    root: Path,
    target_weights: dict | None = None,
) -> EpisodeSummary:
    """Drive one exploration episode and write its shard."""
    world_seed, episode_seed = episode_seeds(seed, index, episodes_per_world)
    step = sim.reset(world_seed, episode_seed)
    policy = ExplorationPolicy(
        sim.world.layout,
        np.random.default_rng(episode_seed),
        sim.control_dt,
        target_weights,
        clock=lambda: sim.time,
    )
    recorder = EpisodeRecorder()
    recorder.add(step)
    while not step.done:
        step = sim.step(policy.act(step.observation))
        recorder.add(step)
    attrs = {
        "episode_index": index,
        "episode_seed": episode_seed,
        "world_seed": world_seed,
        "world": str(sim.world_cfg.name),
        "dt": sim.control_dt,
        "goal_xy": np.array(sim.goal),
        "goal_latlon": np.array(sim.gps.origin.to_latlon(*sim.goal)),
        "end_reason": step.end_reason,
        "code_version": code_version(),
        "camera": json.dumps(camera_record(sim.cfg.sensors.camera)),
    }
    arrays = recorder.write(shard_path(root, index), attrs)
    counts = np.bincount(arrays["event"], minlength=len(EVENT_CLASSES))
    return EpisodeSummary(
        index,
        len(arrays["event"]),
        tuple(int(c) for c in counts),
        world_seed,
        step.end_reason,
        encounters(arrays["event"], arrays["collision"]),
    )


def read_summary(path: Path) -> EpisodeSummary:
    """Summary of an existing shard (for resume and manifest rebuilds)."""
    with h5py.File(path, "r") as f:
        event, collision = f["event"][:], f["collision"][:]
        counts = np.bincount(event, minlength=len(EVENT_CLASSES))
        return EpisodeSummary(
            int(f.attrs["episode_index"]),
            int(len(event)),
            tuple(int(c) for c in counts),
            int(f.attrs["world_seed"]),
            str(f.attrs["end_reason"]),
            encounters(event, collision),
        )


# ---- worker processes -------------------------------------------------------------------
_worker_sim: OffroadSim | None = None


def _init_worker(world_cfg: dict, sim_cfg: dict) -> None:
    signal.signal(signal.SIGTERM, _leave)  # Pool.terminate() sends SIGTERM: leave through the exit hooks
    _open_sim(world_cfg, sim_cfg)


def _open_sim(world_cfg: dict, sim_cfg: dict) -> None:
    """The sim `_work` drives: in a pool worker for its life, in the collecting process for one collection."""
    global _worker_sim
    _worker_sim = OffroadSim(OmegaConf.create(world_cfg), OmegaConf.create(sim_cfg))


def _close_sim() -> None:
    """Disconnect the collecting process's own sim (workers=1), so a collection leaves no PyBullet client behind."""
    global _worker_sim
    if _worker_sim is not None:
        _worker_sim.close()
        _worker_sim = None


def _leave(signum: int, frame) -> None:
    """Exit a worker as SystemExit, so multiprocessing runs its finalizers (the sim's scratch folder goes too)."""
    raise SystemExit(128 + signum)


def _work(args: tuple[int, int, int, str, dict]) -> EpisodeSummary:
    seed, index, per_world, root, target_weights = args
    return run_episode(_worker_sim, seed, index, per_world, Path(root), target_weights)


# ---- orchestration ----------------------------------------------------------------------
def job_part(cfg: DictConfig) -> tuple[int, int]:
    """(shard, shards) of this job; (0, 1), one job for the whole dataset, when the config has no such keys."""
    return cfg.get("shard", 0), cfg.get("shards", 1)


def part_episodes(cfg: DictConfig) -> list[int]:
    """The episode indices this job collects: every one, or those with index % shards == shard."""
    shard, shards = job_part(cfg)
    return list(range(shard, int(cfg.episodes), shards))


def dataset_root(cfg: DictConfig) -> Path:
    """Where this job writes: out_dir itself, or out_dir/part_<shard> when the collection has several jobs."""
    shard, shards = job_part(cfg)
    return Path(cfg.out_dir) if shards == 1 else part_dir(cfg.out_dir, shard)


def validate(cfg: DictConfig) -> Path:
    """Check counts and the output directory before any work starts; return the dataset root."""
    shard, shards = job_part(cfg)
    for key, value in (
        ("episodes", cfg.episodes),
        ("workers", cfg.workers),
        ("episodes_per_world", cfg.episodes_per_world),
        ("shards", shards),
    ):
        if not isinstance(value, int) or value <= 0:
            raise CollectionError(f"{key} must be a positive integer, got {value!r}")
    if not isinstance(shard, int) or not 0 <= shard < shards:
        raise CollectionError(f"shard must be an integer in 0..shards-1 = 0..{shards - 1}, got {shard!r}")
    if shards > cfg.episodes:
        raise CollectionError(
            f"shards must be at most episodes ({cfg.episodes}) so every job has an episode, got {shards}"
        )
    if cfg.out_dir is None or str(cfg.out_dir).strip() == "":
        raise CollectionError("out_dir is required, e.g. out_dir=data/run1")
    try:
        camera_record(cfg.sim.sensors.camera)  # a bad calibration file
        appearance.check(cfg.world.appearance)
        randomization.check(cfg.sim.get("randomization"))
        near_distances(cfg.sim.labels.near_distance_m)
        target_probabilities(OmegaConf.to_container(cfg.exploration.target_weights))
    except ValueError as err:
        raise CollectionError(str(err)) from None
    _check_layout(cfg)
    root = dataset_root(cfg)
    if manifest_path(root).exists() and not cfg.overwrite:
        old = read_manifest(root)
        if old.get("fingerprint") != config_fingerprint(cfg):
            raise CollectionError(
                f"{root} holds a dataset made with a different config or seed "
                f"(fingerprint {old.get('fingerprint')}); pass overwrite=true to replace it"
            )
    elif root.exists() and not cfg.overwrite and any((root / SHARD_DIR).glob(f"*{SHARD_SUFFIX}")):
        raise CollectionError(f"{root} holds shards but no manifest; pass overwrite=true to replace them")
    return root


def _check_layout(cfg: DictConfig) -> None:
    """Refuse to mix a one-job collection with parts in out_dir, or parts of another collection."""
    out, shards = Path(cfg.out_dir), job_part(cfg)[1]
    parts = sorted(out.glob(f"{PART_PREFIX}*")) if out.is_dir() else []
    if shards == 1:
        if parts:
            raise CollectionError(
                f"out_dir {out} holds a collection in parts ({parts[0].name}, ...); "
                "collect into it with the same shards=K, or use another out_dir"
            )
        return
    if manifest_path(out).exists():
        raise CollectionError(
            f"out_dir {out} holds a one-job collection (manifest.json); "
            "collect the parts into another out_dir"
        )
    if cfg.overwrite:
        return
    fingerprint = config_fingerprint(cfg)
    for part in parts:
        if not manifest_path(part).is_file():
            continue
        other = read_manifest(part)
        count = other.get("part", {}).get("count")
        if count != shards:
            raise CollectionError(
                f"{part} is part of a collection in {count} parts, this job asks for "
                f"shards={shards}; use the same shards=K or another out_dir"
            )
        if other.get("fingerprint") != fingerprint:
            raise CollectionError(
                f"{part} was collected with a different config or seed; every part of a "
                "collection needs the same one (or pass overwrite=true)"
            )


def write_manifest(root: Path, cfg: DictConfig, summaries: dict[int, EpisodeSummary], fps: float) -> dict:
    """Write manifest.json (atomically) describing exactly the shards in `summaries` (of this job's episodes)."""
    owned = part_episodes(cfg)
    camera = camera_record(cfg.sim.sensors.camera)
    counts = (
        np.sum([s.class_counts for s in summaries.values()], axis=0)
        if summaries
        else np.zeros(len(EVENT_CLASSES))
    )
    manifest = {
        "samples": int(sum(s.samples for s in summaries.values())),
        "episodes": len(summaries),
        "episodes_requested": len(owned),
        "complete": all(i in summaries for i in owned),
        "class_counts": {name: int(c) for name, c in zip(EVENT_CLASSES, counts)},
        "end_reasons": {
            r: sum(1 for s in summaries.values() if s.end_reason == r)
            for r in sorted({s.end_reason for s in summaries.values()})
        },
        "encounters": {
            name: {
                "approaches": int(sum(s.encounters[i][0] for s in summaries.values())),
                "crashes": int(sum(s.encounters[i][1] for s in summaries.values())),
            }
            for i, name in enumerate(OBSTACLE_CLASSES)
        },
        "frames_per_second": round(fps, 2),
        "image_shape": [camera["height"], camera["width"], 3],
        "camera": camera,
        "dt": cfg.sim.control_dt,
        "seed": int(cfg.seed),
        "world": str(cfg.world.name),
        "world_seeds": {str(i): s.world_seed for i, s in sorted(summaries.items())},
        "fingerprint": config_fingerprint(cfg),
        "code_version": code_version(),
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    shard, shards = job_part(cfg)
    if shards > 1:
        manifest["part"] = {"index": shard, "count": shards, "dataset_episodes": int(cfg.episodes)}
    write_manifest_file(root, manifest)
    return manifest


def collect(cfg: DictConfig) -> dict:
    """Collect the requested episodes (skipping those already on disk); returns the manifest."""
    root = validate(cfg)
    shards = root / SHARD_DIR
    if cfg.overwrite and shards.exists():
        for old in shards.glob(f"*{SHARD_SUFFIX}"):
            old.unlink()
    shards.mkdir(parents=True, exist_ok=True)
    for stale in shards.glob(f"*{TMP_SUFFIX}"):  # left by an interrupted run: never complete
        stale.unlink()
    owned = set(part_episodes(cfg))
    summaries = {
        s.index: s for s in map(read_summary, sorted(shards.glob(f"*{SHARD_SUFFIX}"))) if s.index in owned
    }
    todo = [i for i in part_episodes(cfg) if i not in summaries]
    write_manifest(root, cfg, summaries, 0.0)
    started, written = time.perf_counter(), 0
    weights = OmegaConf.to_container(cfg.exploration.target_weights)
    jobs = [(int(cfg.seed), i, int(cfg.episodes_per_world), str(root), weights) for i in todo]
    world_cfg = OmegaConf.to_container(cfg.world, resolve=True)
    sim_cfg = OmegaConf.to_container(cfg.sim, resolve=True)
    bar = tqdm(total=len(owned), initial=len(summaries), unit="ep", desc="collect", disable=not cfg.progress)
    pool, finished = None, False
    try:
        if cfg.workers == 1:
            _open_sim(world_cfg, sim_cfg)  # the process keeps its own SIGTERM handling
            results = map(_work, jobs)
        else:
            pool = mp.get_context("spawn").Pool(cfg.workers, _init_worker, (world_cfg, sim_cfg))
            # a world's episodes (of this job) go to one worker together, so each worker builds each world once
            chunk = -(-int(cfg.episodes_per_world) // job_part(cfg)[1])
            results = pool.imap_unordered(_work, jobs, chunksize=chunk)
        for summary in results:
            summaries[summary.index] = summary
            written += summary.samples
            fps = written / (time.perf_counter() - started)
            write_manifest(root, cfg, summaries, fps)
            bar.update(1)
            bar.set_postfix(samples=sum(s.samples for s in summaries.values()), fps=f"{fps:.0f}")
        finished = True
    finally:
        bar.close()
        _close_sim()
        if pool is not None:
            if finished:  # idle workers leave normally, running their exit hooks (sim.config.scratch_dir)
                pool.close()
            else:
                pool.terminate()
            pool.join()
        for stale in shards.glob(f"*{TMP_SUFFIX}"):
            stale.unlink()
        # a worker may have finished a shard the loop had not yet seen: the manifest lists it too
        for path in shards.glob(f"*{SHARD_SUFFIX}"):
            summary = read_summary(path)
            if summary.index in owned and summary.index not in summaries:
                summaries[summary.index] = summary
                written += summary.samples
        fps = written / max(time.perf_counter() - started, 1e-9) if written else 0.0
        manifest = write_manifest(root, cfg, summaries, fps)
    return manifest


def class_table(manifest: dict) -> str:
    """The class distribution as a Markdown table (like the paper's Table II)."""
    total = max(manifest["samples"], 1)
    rows = ["| class | samples | share |", "|---|---:|---:|"]
    rows += [
        f"| {name} | {count} | {100 * count / total:.1f}% |"
        for name, count in manifest["class_counts"].items()
    ]
    rows.append(f"| total | {manifest['samples']} | 100% |")
    return "\n".join(rows)
