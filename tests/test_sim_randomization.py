"""Domain randomisation: off by default and then nothing changes; seeded per episode; only the images
change; each factor's draw is its own; bad settings are refused; tools.collect makes a randomised dataset."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from omegaconf import OmegaConf

from offroad_types import Command
from sim.collection import config_fingerprint
from sim.config import load_group_config
from sim.randomization import FACTORS, Randomization, check
from sim.simulator import OffroadSim

ROOT = Path(__file__).resolve().parents[1]
STEPS = 3


def sim_config(factors: list[str] | None, **randomization):
    """conf/sim/default.yaml with these randomisation factors (None: the key removed, as before it existed)."""
    cfg = load_group_config("sim", "default")
    if factors is None:
        cfg.pop("randomization")
    else:
        cfg.randomization = OmegaConf.merge(cfg.randomization, {"factors": factors, **randomization})
    return cfg


def drive(sim: OffroadSim, world_seed: int, episode_seed: int) -> tuple[np.ndarray, np.ndarray, list]:
    """Images, poses and labels of a short drive."""
    step = sim.reset(world_seed, episode_seed)
    steps = [step] + [sim.step(Command(0.3, 0.7)) for _ in range(STEPS)]
    return (
        np.stack([s.observation.image for s in steps]),
        np.stack([s.pose for s in steps]),
        [(s.labels, s.observation.accel.tolist(), s.observation.lat) for s in steps],
    )


def run(factors, episodes=((3, 7),), **randomization) -> list:
    sim = OffroadSim("default", sim_config(factors, **randomization))
    try:
        return [drive(sim, *e) for e in episodes]
    finally:
        sim.close()


def test_none_is_the_default_and_renders_as_without_randomisation():
    assert list(load_group_config("sim", "default").randomization.factors) == []
    ((plain, _, _),) = run(None)
    ((none, _, _),) = run([])
    assert np.array_equal(plain, none)


@pytest.mark.slow
def test_the_same_seed_gives_the_same_data_and_only_the_images_change():
    first, second = (
        run(list(FACTORS), episodes=((3, 7), (3, 8))),
        run(list(FACTORS), episodes=((3, 7), (3, 8))),
    )
    plain = run([], episodes=((3, 7), (3, 8)))
    for a, b, c in zip(first, second, plain):
        assert np.array_equal(a[0], b[0])  # same seed, same images
        assert not np.array_equal(a[0], c[0])  # randomised
        assert np.array_equal(a[1], c[1]) and a[2] == c[2]  # same drive, labels and sensor noise
    assert (
        np.abs(first[0][0].astype(int) - first[1][0]).mean()
        > np.abs(plain[0][0].astype(int) - plain[1][0]).mean()
    )


@pytest.mark.slow
def test_a_reused_world_looks_as_a_fresh_build_of_it():
    """The second episode of a world (static bodies kept, colours drawn again) equals that episode in a new sim."""
    (_, _, _), (reused, _, _) = run(["appearance"], episodes=((3, 7), (3, 8)))
    ((fresh, _, _),) = run(["appearance"], episodes=((3, 8),))
    assert np.array_equal(reused, fresh)


@pytest.mark.slow
def test_a_factors_draw_does_not_depend_on_the_other_factors():
    all_on = Randomization(sim_config(list(FACTORS), **{"jpeg": {"probability": 1.0}}).randomization)
    sim = OffroadSim("default", sim_config([]))
    try:
        sim.reset(3, 7)
        full = all_on.episode(sim.client, sim.world, 3, 7, sim.car.body)
    finally:
        sim.close()
    for factor, field in (
        ("blur", "blur_sigma"),
        ("noise", "noise_std"),
        ("exposure", "exposure"),
        ("jpeg", "jpeg_quality"),
    ):
        alone = Randomization(sim_config([factor], **{"jpeg": {"probability": 1.0}}).randomization).episode(
            None, None, 3, 7, -1
        )
        assert getattr(alone, field) == getattr(full, field)
    light = Randomization(sim_config(["light"]).randomization).episode(None, None, 3, 7, -1)
    assert light.light_direction == full.light_direction and light.light_coeffs == full.light_coeffs


def test_no_randomisation_keeps_a_collections_fingerprint():
    def fingerprint(sim):
        return config_fingerprint(
            OmegaConf.create(
                {
                    "world": load_group_config("world", "default"),
                    "sim": sim,
                    "seed": 0,
                    "episodes_per_world": 4,
                    "exploration": {"target_weights": {}},
                }
            )
        )

    before = sim_config(None)
    before.sensors.camera.pop("calibration")
    assert fingerprint(sim_config([])) == fingerprint(before)
    assert fingerprint(sim_config(["blur"])) != fingerprint(before)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"factors": ["blur", "fog"]}, "sim.randomization.factors: unknown factor 'fog'"),
        (
            {"factors": ["blur"], "blur": {"sigma_px": [2.0, 1.0]}},
            "sim.randomization.blur.sigma_px must be [low, high]",
        ),
        (
            {"factors": ["exposure"], "exposure": {"gain": [-1.0, 1.0]}},
            "sim.randomization.exposure.gain must be [low, high]",
        ),
        (
            {"factors": ["jpeg"], "jpeg": {"probability": 2.0}},
            "sim.randomization.jpeg.probability must be a number in [0, 1]",
        ),
    ],
)
def test_bad_settings_are_refused_naming_the_key(changes, message):
    cfg = OmegaConf.merge(load_group_config("sim/randomization", "default"), changes)
    with pytest.raises(ValueError) as err:
        check(cfg)
    assert message in str(err.value)


@pytest.mark.slow
def test_collect_refuses_a_bad_setting_in_one_line(tmp_path):
    run_ = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.collect",
            f"out_dir={tmp_path / 'out'}",
            f"hydra.run.dir={tmp_path / 'hydra'}",  # not the repo's outputs/
            "sim/randomization=default",
            "sim.randomization.blur.sigma_px=[2,1]",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert run_.returncode == 2
    lines = run_.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tools.collect: error: sim.randomization.blur.sigma_px"), (
        run_.stderr
    )


@pytest.mark.slow
def test_collect_makes_a_randomised_dataset_of_the_same_drives(tmp_path):
    def collect(name: str, *extra: str) -> Path:
        out = tmp_path / name
        subprocess.run(
            [
                sys.executable,
                "-m",
                "tools.collect",
                f"out_dir={out}",
                "episodes=2",
                "workers=1",
                "seed=3",
                "sim.max_episode_steps=4",
                "progress=false",
                f"hydra.run.dir={tmp_path / 'hydra'}",
                *extra,
            ],
            cwd=ROOT,
            check=True,
            capture_output=True,
        )
        return out

    plain, randomised = collect("plain"), collect("dr", "sim/randomization=default")
    for name in ("episode_000000.h5", "episode_000001.h5"):
        with h5py.File(plain / "shards" / name) as a, h5py.File(randomised / "shards" / name) as b:
            assert not np.array_equal(a["images"][:], b["images"][:])
            for key in ("pose", "event", "actions", "imu_accel"):
                assert np.array_equal(a[key][:], b[key][:])
            assert json.loads(b.attrs["camera"]) == {
                "width": 128,
                "height": 72,
                "fov_h_deg": 100.0,
                "intrinsics": None,
            }
    manifest = json.loads((randomised / "manifest.json").read_text())
    assert list(manifest["config"]["sim"]["randomization"]["factors"]) == list(FACTORS)
    assert manifest["camera"]["intrinsics"] is None
    assert manifest["fingerprint"] != json.loads((plain / "manifest.json").read_text())["fingerprint"]
