"""The hybrid planner built from its configs: it drives a hand-built scene, and every failure is the safe command."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from planner_fixtures import drive_scene
from programs import run_tool

from offroad_types import Command
from sim.layout import HumanPath, Layout, Obstacle, Road
from sim.simulator import OffroadSim

CONF = Path(__file__).resolve().parents[1] / "conf"
SHIPPED = Path(__file__).resolve().parents[1] / "models" / "transformer_h10.pt"


def planner_config(planner: str = "hybrid", *overrides: str):
    """The planner node of tools.drive's config, composed as the tool composes it."""
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return compose("drive", [f"planner={planner}", f"checkpoint={SHIPPED}", *overrides]).planner


def hybrid(*overrides: str):
    return instantiate(planner_config("hybrid", *overrides))


def crossing_scene() -> Layout:
    """Open grass to a goal 26 m east, a rock on the straight line to it, and a person walking across
    that line further on. (The generated worlds keep obstacles off the roads, so a rock on a trail
    would be a scene the model never saw.)"""
    far_trail = Road(np.array([[-30.0, -30.0], [-30.0, -20.0]]), 2.0)
    layout = Layout(80.0, (0.0, 0.0, 0.0), (26.0, 0.0), [far_trail], [])
    layout.obstacles = [Obstacle("other_obstacle", "rock", 9.0, 0.2, 0.0, (0.45, 0.45, 0.0), 3)]
    layout.humans = [HumanPath((17.0, -5.0), (17.0, 5.0), 0.8, 0.77, 1.75, 4)]
    return layout


def drive(sim: OffroadSim, planner, steps: int) -> tuple[str | None, str | None, list[dict]]:
    """Planner in the loop on the crossing scene until the episode ends; (end reason, what was hit, diagnostics).

    Each tick's diagnostics also get `human_m`: the distance from the car to the walking person.
    """
    human = sim.world_for(11)[0].humans[0]

    def record(obs, diagnostics: dict) -> dict:
        hx, hy, _ = human.position(obs.timestamp)
        return {**diagnostics, "human_m": float(np.hypot(hx - obs.x, hy - obs.y))}

    return drive_scene(sim, planner, 11, steps, record)


@pytest.mark.slow
def test_hybrid_passes_a_rock_and_a_walking_person_to_the_goal(empty_world_cfg):
    sim = OffroadSim(empty_world_cfg, "default")
    try:
        sim.add_world(11, crossing_scene())
        reason, hit, log = drive(
            sim, hybrid("deadline_s=null"), 250
        )  # lockstep: the machine's speed must not matter
    finally:
        sim.close()
    assert (reason, hit) in (("goal", None),), f"ended {reason}, hit {hit}"
    assert min(d["human_m"] for d in log) < 1.5  # the person crossed the car's way as it passed
    statuses = {d["status"] for d in log[:-1]}
    assert statuses <= {"driving", "braking", "creeping"}, (
        statuses
    )  # no safe stop; slowing for the person is fine
    driving = log[:-1]
    assert {"time_estimator_s", "time_steering_s", "time_nmpc_s", "speed_plan", "theta"} <= set(driving[0])
    assert driving[0]["sigma_reference"] == "checkpoint", (
        "the shipped model's own quantiles, not the fallback"
    )


def _observations(sim: OffroadSim, count: int) -> list:
    """The first `count` observations of the crossing scene at neutral (the MHE needs increasing times)."""
    sim.add_world(11, crossing_scene())
    steps = [sim.reset(11, 0, start=(0.0, 0.0, 0.0))]
    steps += [sim.step(Command(0.0, 0.0)) for _ in range(count - 1)]
    return [step.observation for step in steps]


@pytest.mark.slow
def test_a_failing_ensemble_call_gives_the_safe_command(empty_world_cfg):
    planner = hybrid()
    sim = OffroadSim(empty_world_cfg, "default")
    try:
        first_observation, observation = _observations(sim, 2)
        first, _ = planner.plan(first_observation)

        def broken(*_args, **_kwargs):
            raise RuntimeError("ensemble on fire")

        planner.ensemble.predict_encoded = broken
        command, diagnostics = planner.plan(observation)
    finally:
        sim.close()
    assert command == Command(first.steer, 0.0)
    assert diagnostics["status"] == "safe_stop" and "ensemble on fire" in diagnostics["reason"]


@pytest.mark.slow
def test_an_overrun_of_the_deadline_gives_the_safe_command(empty_world_cfg):
    planner = hybrid("planner.deadline_s=0.1", "planner.nmpc_reserve_s=0.02")
    sim = OffroadSim(empty_world_cfg, "default")
    try:
        first_observation, observation = _observations(sim, 2)
        planner.plan(first_observation)
        real = planner.ensemble.predict_encoded

        def slow(*args, **kwargs):
            time.sleep(0.06)
            return real(*args, **kwargs)

        planner.ensemble.predict_encoded = slow
        command, diagnostics = planner.plan(observation)
    finally:
        sim.close()
    assert command.throttle == 0.0 and diagnostics["status"] == "safe_stop"
    assert "deadline" in diagnostics["reason"]


@pytest.mark.parametrize(
    "override, message",
    [
        ("planner.horizon=20", "predicts 10 steps"),
        ("planner.stride=4", "planner.stride must be in 1..3"),
        ("planner.uncertainty=[entropy]", "planner.uncertainty must name"),
        ("planner.dynamics=/nonexistent/dynamics.yaml", "not found"),
        ("planner.optimizer._target_=planner.control.optimizers.NoSuchOptimizer", "NoSuchOptimizer"),
        (
            "planner.estimator._target_=builtins.dict",
            "planner.estimator must make a planner.control.estimation",
        ),
    ],
)
@pytest.mark.slow
def test_bad_planner_configs_are_refused_before_driving(override, message):
    with pytest.raises(Exception) as info:
        hybrid(override)
    assert message in str(info.value)


def test_badgr_and_no_uncertainty_swap_boxes_by_config():
    badgr = planner_config("badgr")
    assert badgr.optimizer._target_.endswith("MPPI") and badgr.nmpc._target_.endswith("FixedThrottle")
    assert badgr.estimator._target_.endswith("MeasuredState")
    assert planner_config("hybrid_no_uncertainty").nmpc.beta_sigma == 0.0


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_badgr_drives_the_shipped_lstm_on_its_defaults(tmp_path):
    """planner=badgr out of the box: BADGR's LSTM ensemble from models/, planning every tick of a short sim drive."""
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        planner = instantiate(compose("drive", ["planner=badgr"]).planner)
    assert planner.ensemble.cfg.kind == "lstm" and planner.horizon == 10 and planner.ensemble.size == 5
    proc = run_tool(
        "tools.drive",
        "planner=badgr",
        "pace=false",
        "print_every_s=0",
        "deadline_s=null",  # lockstep: a loaded machine must not turn ticks into safe stops
        "vehicle.sim_overrides={max_episode_steps: 10}",
        f"hydra.run.dir={tmp_path}",
        cwd=CONF.parent,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = [json.loads(line) for line in (tmp_path / "drive.jsonl").read_text().splitlines()]
    driving = [r for r in rows if r["diagnostics"]["status"] == "driving"]
    assert len(driving) >= 8 and all(r["diagnostics"]["steering_evaluations"] > 0 for r in driving)
    assert any(r["command"]["throttle"] > 0 for r in driving)


@pytest.mark.parametrize(
    "override, message",
    [
        ("planner.horizon=20", "tools.drive: error: planner: planner.horizon is 20 but the checkpoint"),
        (
            "planner.optimizer._target_=planner.control.optimizers.Nope",
            "tools.drive: error: planner: Error locating target",
        ),
        ("planner.nmpc.beta_sigma=-1", "tools.drive: error: planner: nmpc beta_sigma must be >= 0"),
        (
            "planner.stop_rule.threshold=1.5",
            "tools.drive: error: planner: planner.safety.stop_threshold must be in (0, 1)",
        ),
        ("planner.risk.kappa=-1", "tools.drive: error: planner: planner.safety.kappa must be >= 0"),
        (
            "planner.stop_rule.brake_decel_mps2=0",
            "tools.drive: error: planner: planner.safety.brake_decel_mps2 must be > 0",
        ),
    ],
)
@pytest.mark.slow
def test_tools_drive_refuses_a_bad_hybrid_config_in_one_line(tmp_path, override, message):
    proc = run_tool("tools.drive", "planner=hybrid", override, f"hydra.run.dir={tmp_path}", cwd=CONF.parent)
    assert proc.returncode == 2, proc.stderr[-1500:]
    errors = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(errors) == 1 and message in errors[0], errors  # one line, no traceback
    assert not (tmp_path / "drive.jsonl").exists()  # refused before the car moved
