"""tools.study: tiny studies under the joblib and submitit_local launchers, shared and reused stages, a failing
sweep point, and a bad experiment or swept key refused in one line before any job starts."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from programs import run_tool

ROOT = Path(__file__).resolve().parents[1]
TINY = [
    "sim.max_episode_steps=10",
    "collect.episodes=4",
    "train.samples_per_epoch=16",
    "train.batch_size=8",
    "model.image_size=[24,40]",
    "model.conv_channels=[8,16,16]",
    "horizon=4",
    "strides=[1]",
    "train.split.val_fraction=0.25",
    "train.split.test_fraction=0.25",
]  # 4 episodes of 10 steps, 1 epoch
PURSUIT = ["stages=[evaluate_drive]", "planner=pursuit", "vehicle.sim_overrides={max_episode_steps: 12}"]


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    """Collections and trained runs shared by this module's studies."""
    return tmp_path_factory.mktemp("study_store")


def study(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    """Run python -m tools.study with its scratch files kept in tmp_path."""
    scratch = tmp_path / "tmp"
    scratch.mkdir(exist_ok=True)
    return subprocess.run(
        [sys.executable, "-m", "tools.study", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=400,
        env={**os.environ, "TMPDIR": str(scratch), "PYTHONPATH": str(ROOT)},
    )


def study_here(*args: str) -> subprocess.CompletedProcess:
    """study()'s command inside this process, for the refusals that end before any job starts."""
    return run_tool("tools.study", *args, cwd=ROOT)


def rows(sweep: Path) -> list[dict]:
    with open(sweep / "aggregate.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def job_logs(sweep: Path) -> dict[str, str]:
    return {
        d.name: (d / "study.log").read_text() for d in sorted(sweep.iterdir()) if (d / "study.log").is_file()
    }


@pytest.mark.slow
def test_joblib_runs_a_job_per_model_sharing_one_collection_and_a_rerun_reuses_every_stage(tmp_path, store):
    sweep = tmp_path / "mr"
    args = [
        "-m",
        *TINY,
        f"store={store}",
        f"hydra.sweep.dir={sweep}",
        "model=transformer,lstm",
        "hydra/launcher=joblib",
    ]
    result = study(tmp_path, *args)
    assert result.returncode == 0, result.stderr[-3000:]
    assert f"n_jobs={len(os.sched_getaffinity(0))}" in result.stdout + result.stderr  # one job per core
    table = {r["model"]: r for r in rows(sweep)}
    assert set(table) == {"transformer", "lstm"} and all(r["status"] == "ok" for r in table.values())
    assert all(r["horizon"] == "4" and float(r["macro_f1@0"]) >= 0 for r in table.values())
    assert "| 0 | transformer | ok |" in (sweep / "aggregate.md").read_text()
    assert (sweep / "per_step.png").stat().st_size > 10_000
    assert len([d for d in (store / "data").iterdir() if d.is_dir()]) == 1  # one collection for both jobs
    logs = job_logs(sweep)
    assert sum("collect: reusing" in text for text in logs.values()) >= 1  # the second waited for the first's
    metrics = {n: json.loads((sweep / n / "metrics.json").read_text()) for n in logs}
    for m in metrics.values():
        assert m["stages"]["train"] == "ran" and len(m["per_step"]["macro_f1"]) == 4

    again = study(tmp_path, *args)
    assert again.returncode == 0, again.stderr[-3000:]
    for name, text in job_logs(sweep).items():
        assert "collect: reusing" in text and "train: reusing" in text and "evaluate_model: reusing" in text
        rerun = json.loads((sweep / name / "metrics.json").read_text())
        assert rerun["stages"] == {"collect": "reused", "train": "reused", "evaluate_model": "reused"}
        assert rerun["scalars"] == metrics[name]["scalars"]


@pytest.mark.slow
def test_submitit_local_runs_seed_replicates_and_aggregates_their_interval(tmp_path, store):
    sweep = tmp_path / "mr"
    result = study(
        tmp_path,
        "-m",
        *TINY,
        f"store={store}",
        f"hydra.sweep.dir={sweep}",
        "seed=0,1",
        "hydra/launcher=submitit_local",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert list((sweep / ".submitit").iterdir())  # submitit ran the jobs
    table = rows(sweep)
    assert sorted(r["seed"] for r in table) == ["0", "1"] and all(r["status"] == "ok" for r in table)
    assert {r["val/total"] for r in table} != {table[0]["val/total"]}  # two seeds, two models
    markdown = (sweep / "aggregate.md").read_text()
    group = next(line for line in markdown.splitlines() if line.startswith("| all | 2 |"))
    assert "[" in group  # a 95% interval over the two replicates


@pytest.mark.slow
def test_a_failing_sweep_point_leaves_the_other_finished_and_is_named_with_its_error(tmp_path, store):
    sweep = tmp_path / "mr"
    result = study(
        tmp_path,
        "-m",
        *PURSUIT,
        "drive.worlds=1,0",
        f"store={store}",
        f"hydra.sweep.dir={sweep}",
        "hydra/launcher=joblib",
    )
    assert result.returncode == 1
    assert "tools.study: error: job 1 failed: drive.worlds must be at least 1, got 0" in result.stderr
    assert "Traceback" not in result.stderr
    table = {r["drive.worlds"]: r for r in rows(sweep)}
    assert table["1"]["status"] == "ok" and float(table["1"]["runs"]) == 1
    assert (
        table["0"]["status"] == "failed" and table["0"]["error"] == "drive.worlds must be at least 1, got 0"
    )
    assert (sweep / "0" / "evaluate_drive" / "closed_loop.json").is_file()
    assert "failed: drive.worlds must be at least 1, got 0" in (sweep / "aggregate.md").read_text()


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["+experiment=nope"],
            "experiment=nope: no such experiment; available: model, planner, sensitivity, speed",
        ),
        (["+experiment=model", "nope=1,2"], "nope=1: Could not override 'nope'"),
        (
            ["+experiment=sensitivity", "planner/optimizer=cmaes,nope"],
            "planner/optimizer=nope: In 'planner/hybrid': Could not find",
        ),
    ],
    ids=["experiment", "key", "group_option"],
)
@pytest.mark.slow
def test_a_bad_experiment_or_swept_key_is_one_line_before_any_job(tmp_path, args, message):
    sweep = tmp_path / "mr"
    result = study_here("-m", *args, f"hydra.sweep.dir={sweep}")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"tools.study: error: {message}"), result.stderr
    assert not sweep.exists()


@pytest.mark.slow
def test_a_single_run_with_a_bad_stage_list_is_one_line_exit_2(tmp_path):
    result = study(tmp_path, "stages=[evaluate_model]", f"hydra.run.dir={tmp_path / 'run'}")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == ["tools.study: error: stages: evaluate_model needs train"]
    assert not (tmp_path / "run" / "metrics.json").exists()


def test_the_cluster_launcher_file_is_submitit_slurm_with_its_user_keys():
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(
            "study",
            overrides=["+experiment=model", "hydra/launcher=cluster", "hydra.launcher.partition=cpu"],
            return_hydra_config=True,
        )
    launcher = cfg.hydra.launcher
    assert launcher._target_ == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    assert (
        launcher.partition,
        launcher.timeout_min,
        launcher.cpus_per_task,
        launcher.gpus_per_node,
        launcher.mem_gb,
    ) == ("cpu", 240, 4, 0, 16)
    assert launcher.submitit_folder == f"{cfg.hydra.sweep.dir}/.submitit/%j"


@pytest.mark.parametrize(
    "planner, checkpoint, expected",
    [
        ("badgr", None, "models/lstm_h10.pt"),
        ("sampling", None, "models/transformer_h10.pt"),
        ("badgr", "/data/trained.pt", "/data/trained.pt"),
        ("hybrid", "/data/trained.pt", "/data/trained.pt"),
    ],
)
def test_each_planner_drives_its_own_model_unless_the_study_names_one(planner, checkpoint, expected):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from tools.studies.stages import drive_config

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose("study", overrides=["+experiment=planner", f"planner={planner}"])
    settings = drive_config(cfg, checkpoint)
    assert OmegaConf.to_container(settings, resolve=True)["planner"]["checkpoint"] == expected
