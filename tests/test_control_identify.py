"""Vehicle model identification: recovery of known parameters, the rows it refuses, and tools.identify
end to end on sim data (it beats the paper's parameters and writes a loadable dynamics file)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from programs import run_tool
from recorded_fixtures import write_recorded_dataset

from offroad_types import EVENT_CLASSES
from planner.control.dynamics import PARAMETERS, VehicleParams, load_dynamics, rk4_step
from planner.control.identification import (
    SURFACES,
    IdentifySettings,
    Track,
    cut_segments,
    fit_parameters,
    open_loop_errors,
    predict,
    track_from_episode,
)
from planner.learning.shards import Episode, load_dataset

ROOT = Path(__file__).resolve().parents[1]
DT = 0.2
TRUE = VehicleParams(C1=0.3, C2=2.0, Cm1=8.0, Cm2=2.2, Cr2=0.3, Cr0=0.5)
MUD = {"Cr0": 2.0, "Cr2": 0.9}


def synthetic_track(rng: np.random.Generator, rows: int, on_mud: bool, episode: int) -> Track:
    """Rows driven by the model itself (TRUE, MUD overrides on mud rows) under smooth random commands, plus noise."""
    steer = np.clip(np.cumsum(rng.normal(0, 0.35, rows)), -1, 1)
    throttle = np.clip(0.5 + np.cumsum(rng.normal(0, 0.15, rows)), 0, 1)
    controls = np.stack([steer, throttle], 1)
    pitch = 0.08 * np.sin(np.arange(rows) * 0.07 + rng.uniform(0, 6))
    surface = np.where(on_mud & (np.arange(rows) % 40 >= 20), SURFACES.index("mud"), SURFACES.index("road"))
    mud = VehicleParams(**{**TRUE.to_dict(), **MUD})
    states = np.zeros((rows, 5))
    states[0] = [0, 0, rng.uniform(-3, 3), rng.uniform(0, 2), pitch[0]]
    for t in range(rows - 1):
        theta = (mud if surface[t] == SURFACES.index("mud") else TRUE).vector()
        start = np.concatenate([states[t, :4], [pitch[t]]])
        states[t + 1] = rk4_step(start, controls[t], theta, DT, TRUE)
    states[:, 4] = pitch
    noise = rng.normal(0, 1, states.shape) * np.array([0.02, 0.02, 0.005, 0.02, 0.0])
    return Track(states + noise, controls, surface, np.ones(rows, bool), episode)


@pytest.mark.slow
def test_fit_recovers_known_parameters_and_mud_overrides():
    rng = np.random.default_rng(0)
    tracks = [synthetic_track(rng, 120, on_mud=i % 2 == 1, episode=i) for i in range(12)]
    segments = cut_segments(tracks, 5)
    fit = fit_parameters(
        segments, VehicleParams(), DT, surfaces=("mud",), per_surface=("Cr0", "Cr2"), max_nfev=60
    )
    np.testing.assert_allclose(fit.params.vector(), TRUE.vector(), rtol=0.04)
    assert fit.overrides() == {"mud": pytest.approx(MUD, rel=0.04)}
    blind = fit_parameters(segments, VehicleParams(), DT, max_nfev=60)  # one set for road and mud
    assert blind.surfaces == {}
    mud_start = segments.take(segments.surface[:, 0] == SURFACES.index("mud"))
    errors = [
        open_loop_errors(mud_start, predict(mud_start, f.params, f.surfaces, DT))["overall"]["speed_rel"]
        for f in (fit, blind)
    ]
    assert errors[0] < 0.5 * errors[1]


@pytest.mark.slow
def test_with_every_surface_listed_the_global_set_is_the_surface_blind_fit():
    rng = np.random.default_rng(1)
    segments = cut_segments([synthetic_track(rng, 120, on_mud=i % 2 == 1, episode=i) for i in range(12)], 5)
    fit = fit_parameters(
        segments, VehicleParams(), DT, surfaces=SURFACES, per_surface=("Cr0", "Cr2"), max_nfev=60
    )
    blind = fit_parameters(segments, VehicleParams(), DT, max_nfev=60)
    assert fit.too_little_data == ("grass", "wet_leaves", "waterhole")  # the data has only road and mud
    assert fit.overrides() == {
        "road": pytest.approx({k: getattr(TRUE, k) for k in MUD}, rel=0.04),
        "mud": pytest.approx(MUD, rel=0.04),
    }

    def error(p):
        return open_loop_errors(segments, predict(segments, p, {}, DT))["overall"]["speed_rel"]

    assert error(fit.params) < 1.1 * error(blind.params)
    assert TRUE.Cr0 + 0.1 < fit.params.Cr0 < MUD["Cr0"] - 0.1  # rolling resistance between road's and mud's


def episode(
    event: list[str], speed: list[float], throttle: float = 0.8, collision_at: int | None = None
) -> Episode:
    rows = len(event)
    collision = np.zeros(rows, np.uint8)
    if collision_at is not None:
        collision[collision_at] = 1
    pose = np.zeros((rows, 5), np.float32)
    pose[:, 0] = np.arange(rows)  # x = row number: shows which rows a segment starts on
    actions = np.tile([0.0, throttle], (rows, 1)).astype(np.float32)
    return Episode(
        path=Path("x.h5"),
        index=3,
        world_seed=0,
        actions=actions,
        event=np.array([EVENT_CLASSES.index(e) for e in event]),
        collision=collision,
        bumpy=np.zeros(rows, np.uint8),
        pose=pose,
        speed=np.array(speed, np.float32),
    )


def test_rows_after_a_collision_jump_rows_and_stalls_never_enter_a_segment():
    track = track_from_episode(
        episode(["road"] * 6 + ["jump"] + ["mud"] * 5 + ["tree"] * 3, [1.0] * 15, collision_at=13)
    )
    assert track.usable.tolist() == [True] * 6 + [False] + [True] * 5 + [True] + [False] * 2
    assert track.surface.tolist() == [0] * 6 + [-1] + [2] * 5 + [-1] * 3
    segments = cut_segments([track], 3)
    assert segments.states[:, 0, 0].tolist() == [0, 1, 2, 7, 8, 9]
    stuck = track_from_episode(episode(["grass"] * 12, [1.0, 1.0] + [0.02] * 6 + [0.5, 1.0, 1.0, 1.0]))
    assert stuck.usable.tolist() == [True, True] + [False] * 6 + [True] * 4
    slow_start = track_from_episode(episode(["grass"] * 12, [0.02] * 6 + [1.0] * 6, throttle=0.1))
    assert slow_start.usable.all()  # standing still without throttle is no stall


def test_settings_name_the_bad_key():
    for kwargs, key in [
        ({"data_dir": ""}, "data_dir"),
        ({"per_surface": ("Cr0", "Cx")}, "per_surface"),
        ({"surfaces": ("gravel",)}, "surfaces"),
        ({"episodes": 0}, "episodes"),
        ({"check_fraction": 1.0}, "check_fraction"),
        ({"horizons_s": ()}, "horizons_s"),
        ({"loss": "l2"}, "loss"),
        ({"segment_steps": 0}, "segment_steps"),
    ]:
        with pytest.raises(ValueError, match=f"^{key}: "):
            IdentifySettings(**{"data_dir": "data", **kwargs})


def run_identify(
    tmp_path: Path, *args: str, progress: bool = False, fresh: bool = False
) -> subprocess.CompletedProcess:
    """`python -m tools.identify` into tmp_path/out: inside this process, or with `fresh` in a process of its own."""
    argv = [f"hydra.run.dir={tmp_path / 'out'}", f"progress={str(progress).lower()}", *args]
    if fresh:
        return subprocess.run(
            [sys.executable, "-m", "tools.identify", *argv],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=300,
        )
    return run_tool("tools.identify", *argv, cwd=ROOT)


@pytest.fixture(scope="module")
def sim_data(tmp_path_factory) -> Path:
    """Three 50-step sim episodes (seed 2: road, grass, wet leaves, waterhole and mud rows, no collision)."""
    root = tmp_path_factory.mktemp("ident")
    cmd = [
        sys.executable,
        "-m",
        "tools.collect",
        f"out_dir={root / 'data'}",
        f"hydra.run.dir={root / 'collect'}",
        "episodes=3",
        "workers=1",
        "seed=2",
        "sim.max_episode_steps=50",
        "progress=false",
    ]
    result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=400)
    assert result.returncode == 0, result.stderr[-2000:]
    return root / "data"


@pytest.mark.slow
def test_identify_on_sim_data_beats_the_paper_parameters_and_writes_a_loadable_file(sim_data, tmp_path):
    result = run_identify(
        tmp_path, f"data_dir={sim_data}", "check_fraction=0.34", "per_surface=[Cr0]", "max_nfev=30"
    )
    assert result.returncode == 0, result.stderr[-2000:]
    out = tmp_path / "out"
    params, surfaces = load_dynamics(out / "dynamics.yaml")
    assert set(surfaces) <= set(SURFACES) and surfaces
    assert all(
        getattr(s, k) == getattr(params, k) for s in surfaces.values() for k in PARAMETERS if k != "Cr0"
    )
    report = json.loads((out / "fit.json").read_text())
    assert len(report["check_episodes"]) == 1 and len(report["fit_episodes"]) == 2
    for horizon in ("1s", "3s"):
        initial, fitted = (report["fit"]["metrics"][m][horizon]["overall"] for m in ("initial", "fitted"))
        assert fitted["speed_rel"] < initial["speed_rel"] and fitted["position_m"] < initial["position_m"]
    assert "| overall |" in (out / "fit.md").read_text()
    assert (out / "fit.png").stat().st_size > 20_000
    assert str(out / "dynamics.yaml") in result.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        ([], "data_dir: required"),
        (["data_dir={empty}"], "has no manifest.json"),
        (
            ["data_dir={empty}", "per_surface=[Cr0,Crr]"],
            "per_surface: unknown ['Crr']",
        ),  # checked before the data
    ],
)
@pytest.mark.slow
def test_bad_input_exits_2_with_one_line(args, message, tmp_path):
    (tmp_path / "empty").mkdir()
    result = run_identify(
        tmp_path,
        *(a.format(empty=tmp_path / "empty") for a in args),
        progress=True,  # no bar either
        fresh=not args,  # the first case through a real `python -m`
    )
    assert result.returncode == 2
    assert result.stderr.startswith("tools.identify: error: ") and result.stderr.count("\n") == 1
    assert message in result.stderr
    assert not (tmp_path / "out" / "dynamics.yaml").exists()


def test_a_recorded_run_without_event_labels_fits_the_global_set_and_unknown_collisions_are_not_hits(
    tmp_path,
):
    root = write_recorded_dataset(tmp_path / "runs", episodes=1, frames=40)
    with h5py.File(root / "shards" / "episode_000000.h5", "r+") as f:
        f["collision"][...] = 255  # no collision label at all
        f["event"][:20] = EVENT_CLASSES.index("mud")  # the first half imported as mud
    (episode,) = load_dataset(root).episodes
    track = track_from_episode(episode)
    assert (track.surface[:20] == SURFACES.index("mud")).all() and (track.surface[20:] == -1).all()
    assert track.usable[20:].any()  # unknown collision labels do not end the usable rows
