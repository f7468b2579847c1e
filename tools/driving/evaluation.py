"""Closed-loop sim evaluation (tools.evaluate_drive, a study's evaluate_drive stage): one drive per world seed.

Drives the sim car once per world seed with the configured planner (tools.drive's loop, in
lockstep, flat out), each run in its own `world_<seed>/` folder, then writes
closed_loop.json (a score per world and the totals; per collision who ran into whom and the
riskiest prediction of the 2 s before it; warnings not acted on; recoveries), closed_loop.md,
trajectories.png and speed_sigma.png (speed over every tick against the plan's uncertainty) into
Hydra's output dir. `compare_to=DIR/closed_loop.json` pairs the worlds with another evaluation of
them (McNemar's exact test on goals and collisions, a paired bootstrap of the return). Worlds
already driven there are kept, so an interrupted evaluation resumes when rerun with the same
hydra.run.dir; a rerun with other driving settings (planner, vehicle, checkpoint, ...) is refused there.
"""

from __future__ import annotations

import json
from pathlib import Path

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from sim.config import load_group_config
from sim.layout import generate_layout
from tools.driving.loop import build_planner, drive_once
from tools.driving.metrics import timing_stats
from tools.driving.report import (
    ReturnWeights,
    aggregate,
    hit_approach,
    markdown,
    path_of,
    plot_runs,
    read_records,
    score_run,
    speeds_of,
)
from tools.driving.review import (
    lookback,
    paired_comparison,
    paired_markdown,
    plot_speed_against_sigma,
    risk_by_throttle,
    unheeded,
)

FINISHED = "summary.json"
CUT_SHORT = ("interrupted", "error")  # end reasons of a run that has to be driven again
SETTINGS = "evaluation_settings.json"  # what every world of a run dir was driven with
HIT_LOOKBACK_S = 1.0  # where a hit obstacle was this long before the collision
WARNING_LOOKBACK_S = 2.0  # the riskiest prediction this long before a collision
WARNING_RISK = 0.5  # a tick predicting at least this risk and still driving is a warning not acted on


def drive_world(cfg: DictConfig, seed: int, run_dir: Path) -> str:
    """One tools.drive run on world `seed` into run_dir; returns its end reason."""
    run_dir.mkdir(parents=True, exist_ok=True)
    vehicle = instantiate(cfg.vehicle, world_seed=seed)
    planner = build_planner(cfg)
    return drive_once(vehicle, planner, cfg, run_dir, interactive=False)["end_reason"]


def is_finished(run_dir: Path) -> bool:
    """A run counts once its summary exists and it was not cut short by an interrupt or an error."""
    path = run_dir / FINISHED
    try:
        return json.loads(path.read_text())["end_reason"] not in CUT_SHORT
    except (FileNotFoundError, json.JSONDecodeError, KeyError):  # none yet, or one left by an older, cut run
        return False


def driving_settings(cfg: DictConfig) -> dict:
    """The part of the config that changes how a world is driven (not which worlds or how they are reported)."""
    keys = (
        "vehicle",
        "planner",
        "checkpoint",
        "goal",
        "goal_latlon",
        "duration_s",
        "rate_hz",
        "stop_at_goal",
    )
    plain = OmegaConf.to_container(cfg, resolve=True)
    return json.loads(json.dumps({k: plain[k] for k in keys}))  # as it reads back from the JSON file


def check_settings(out_dir: Path, settings: dict) -> None:
    """Record the settings in a new run dir; refuse to resume one whose worlds were driven with others."""
    path = out_dir / SETTINGS
    if not path.is_file():
        path.write_text(json.dumps(settings, indent=2))
        return
    before = json.loads(path.read_text())
    changed = sorted(k for k in settings if settings[k] != before.get(k))
    if changed:
        raise ValueError(
            f"{out_dir} holds worlds driven with other settings ({', '.join(changed)} differ); "
            "use a new hydra.run.dir"
        )


def check_reference(cfg: DictConfig) -> None:
    """compare_to, when given, must be another evaluation's closed_loop.json (ValueError naming the key)."""
    path = cfg.get("compare_to")
    if not path:
        return
    try:
        worlds = json.loads(Path(path).read_text())["worlds"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(
            f"compare_to={path}: not a closed_loop.json of tools.evaluate_drive ({exc})"
        ) from None
    if not isinstance(worlds, dict):
        raise ValueError(f"compare_to={path}: its worlds are not a mapping of world seed to score")


def world_seeds(cfg: DictConfig) -> list[int]:
    """The world seeds an evaluation drives: first_world .. first_world + worlds - 1."""
    return list(range(int(cfg.first_world), int(cfg.first_world) + int(cfg.worlds)))


def drive_worlds(cfg: DictConfig, out_dir: Path) -> None:
    """Drive every world not yet finished in out_dir; KeyboardInterrupt when a run is interrupted."""
    for seed in tqdm(world_seeds(cfg), desc="worlds", unit="world", disable=not cfg.progress):
        run_dir = out_dir / f"world_{seed}"
        if not is_finished(run_dir) and drive_world(cfg, seed, run_dir) in CUT_SHORT:
            raise KeyboardInterrupt  # an error is re-raised by drive_once; only an interrupt gets here


def score_worlds(cfg: DictConfig, out_dir: Path) -> tuple[dict, str, Path]:
    """Score the driven worlds; write closed_loop.json, .md and trajectories.png; return (result, table, figure)."""
    seeds = world_seeds(cfg)
    sim_cfg = load_group_config("sim", "default", cfg.vehicle.sim_overrides)
    world_cfg = load_group_config("world", cfg.vehicle.world)
    layouts = {seed: generate_layout(world_cfg, seed) for seed in seeds}
    weights = ReturnWeights(
        int(sim_cfg.max_episode_steps), float(cfg.score.position_weight), float(cfg.score.bumpiness_weight)
    )
    scores = {
        seed: score_run(out_dir / f"world_{seed}", float(sim_cfg.control_dt), weights) for seed in seeds
    }
    for seed, score in scores.items():
        if score["hit"]:
            score["hit_approach"] = hit_approach(
                out_dir / f"world_{seed}",
                layouts[seed],
                score["hit"],
                HIT_LOOKBACK_S,
                float(sim_cfg.control_dt),
                sim_cfg.sensors.camera,
            )
    records = {seed: read_records(out_dir / f"world_{seed}" / "drive.jsonl") for seed in seeds}
    control_dt = float(sim_cfg.control_dt)
    for seed, score in scores.items():
        score["unheeded_warnings"] = unheeded(records[seed], WARNING_RISK)
        if score["outcome"] == "collision":
            score["warning_before"] = lookback(records[seed], WARNING_LOOKBACK_S, control_dt)
    totals = aggregate(scores)
    totals["planning_ms"] = timing_stats([record for seed in seeds for record in records[seed]])
    totals["risk_by_throttle"] = risk_by_throttle(records)
    # the model the planner drove (planner=badgr names its own; pursuit has none), not the top-level default
    result = {
        "planner": cfg.planner._target_,
        "checkpoint": cfg.planner.get("checkpoint"),
        "world": cfg.vehicle.world,
        "totals": totals,
        "worlds": {str(s): r for s, r in scores.items()},
    }
    table = markdown(scores, totals)
    if cfg.get("compare_to"):
        reference = json.loads(Path(cfg.compare_to).read_text())["worlds"]
        result["paired"] = paired_comparison(scores, {int(k): v for k, v in reference.items()})
        result["paired"]["reference"] = str(cfg.compare_to)
        table += "\n\n" + paired_markdown(result["paired"], str(cfg.compare_to))
    (out_dir / "closed_loop.json").write_text(json.dumps(result, indent=2))
    (out_dir / "closed_loop.md").write_text(table + "\n")
    plot_speed_against_sigma(records, out_dir / "speed_sigma.png")
    runs = {
        seed: (*path_of(records[seed]), scores[seed], layouts[seed], speeds_of(records[seed]))
        for seed in seeds
    }
    return result, table, plot_runs(runs, out_dir / "trajectories.png")
