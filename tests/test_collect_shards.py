"""A collection in K jobs (tools.collect shard=i shards=K): the parts hold the one-job collection's
files, read as that one dataset (same fingerprint, same training), and bad or mismatched input is
refused in one line."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
import torch
from hydra import compose, initialize_config_dir
from test_planner_training import tiny

from planner.learning.evaluation import evaluate_checkpoint
from planner.learning.shards import DataError, load_dataset
from planner.learning.training import SplitSpec, train
from planner.models.checkpoint import read_checkpoint
from sim.collection import CollectionError, validate

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
EPISODES = [
    "episodes=5",
    "workers=1",
    "seed=3",
    "episodes_per_world=2",
    "sim.max_episode_steps=10",
    "progress=false",
]
SUMMED = (
    "samples",
    "episodes",
    "episodes_requested",
    "complete",
    "class_counts",
    "end_reasons",
    "encounters",
    "world_seeds",
    "fingerprint",
    "seed",
    "world",
    "image_shape",
    "dt",
)


def collect(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(
        [sys.executable, "-m", "tools.collect", *args], cwd=ROOT, capture_output=True, text=True, timeout=400
    )
    if check:
        assert result.returncode == 0, result.stderr[-2000:]
    return result


@pytest.fixture(scope="module")
def collections(tmp_path_factory) -> tuple[Path, Path]:
    """The same 5 episodes collected by one job and by 2 jobs (a Hydra multirun over shard=0,1)."""
    tmp = tmp_path_factory.mktemp("collections")
    collect(f"out_dir={tmp / 'one'}", f"hydra.run.dir={tmp / 'one_hydra'}", *EPISODES)
    collect(
        "-m",
        f"out_dir={tmp / 'parts'}",
        f"hydra.sweep.dir={tmp / 'parts_hydra'}",
        "shard=0,1",
        "shards=2",
        *EPISODES,
    )
    return tmp / "one", tmp / "parts"


def contents(path: Path) -> dict:
    """Every dataset (dtype, shape, chunks, compression, bytes) and attribute of an episode file."""
    with h5py.File(path, "r") as f:
        data = {k: (f[k].dtype.str, f[k].shape, f[k].chunks, f[k].compression, f[k][()].tobytes()) for k in f}
        attrs = {k: v.tolist() if hasattr(v, "tolist") else v for k, v in f.attrs.items()}
    return {"datasets": data, "attrs": attrs}


def test_parts_hold_the_one_job_files_and_read_as_that_dataset(collections):
    one, parts = collections
    assert sorted(p.name for p in parts.iterdir()) == ["part_0", "part_1"]
    placed = {}
    for i in (0, 1):
        manifest = json.loads((parts / f"part_{i}" / "manifest.json").read_text())
        assert manifest["part"] == {"index": i, "count": 2, "dataset_episodes": 5} and manifest["complete"]
        placed.update({p.name: p for p in (parts / f"part_{i}" / "shards").glob("*.h5")})
    assert (
        sorted(p.parent.parent.name for p in placed.values()) == ["part_0"] * 3 + ["part_1"] * 2
    )  # index % 2
    reference = sorted((one / "shards").glob("*.h5"))
    assert [p.name for p in reference] == sorted(placed)
    for path in reference:
        mine, theirs = contents(placed[path.name]), contents(path)
        # code_version names the checkout's commit, which moves if a commit lands between the collections
        if mine["attrs"].pop("code_version") == theirs["attrs"].pop("code_version"):
            assert placed[path.name].read_bytes() == path.read_bytes(), path.name
        assert mine == theirs, path.name
    whole, merged = load_dataset(one), load_dataset(parts)
    assert merged.fingerprint() == whole.fingerprint()
    assert {k: merged.manifest[k] for k in SUMMED} == {k: whole.manifest[k] for k in SUMMED}
    assert [ep.path for ep in merged.episodes] == [
        placed[ep.path.name] for ep in whole.episodes
    ]  # read in place
    assert [p["episodes"] for p in merged.manifest["parts"]] == [3, 2]
    assert merged.camera() == whole.camera()


def test_training_on_the_parts_is_training_on_the_one_dataset(collections, tmp_path):
    one, parts = collections
    settings = {"epochs": 1, "samples_per_epoch": 16, "split": SplitSpec(val_fraction=0.2, test_fraction=0.2)}
    from_one = train(tiny(one, **settings), tmp_path / "one")
    from_parts = train(tiny(parts, **settings), tmp_path / "parts")
    a, b = read_checkpoint(from_one.checkpoint), read_checkpoint(from_parts.checkpoint)
    assert all(torch.equal(a["weights"][k], b["weights"][k]) for k in a["weights"])
    assert a["info"]["data"] == b["info"]["data"] and a["info"]["split"] == b["info"]["split"]
    assert evaluate_checkpoint(from_one.checkpoint, parts, "test")["per_step"]  # the provenance check passes


def config(*overrides: str):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        return compose("collect", list(overrides))


def test_bad_part_settings_and_mismatched_parts_are_refused(collections, tmp_path):
    one, parts = collections
    out = f"out_dir={tmp_path / 'new'}"
    for overrides, message in [
        (["shard=2", "shards=2"], "shard must be an integer in 0..shards-1 = 0..1, got 2"),
        (["shard=-1", "shards=2"], "shard must be an integer in 0..shards-1 = 0..1, got -1"),
        (["shards=0"], "shards must be a positive integer, got 0"),
        (["shards=6", "episodes=5"], "shards must be at most episodes (5)"),
        ([f"out_dir={one}", "shards=2"], "holds a one-job collection"),
        ([f"out_dir={parts}", "shards=1"], "holds a collection in parts (part_0, ...)"),
        ([f"out_dir={parts}", "shards=3", "episodes=5"], "in 2 parts, this job asks for shards=3"),
        ([f"out_dir={parts}", "shards=2", "episodes=5", "seed=4"], "different config or seed"),
    ]:
        with pytest.raises(CollectionError, match=re.escape(message)):
            validate(config(out, *overrides))
    assert not (tmp_path / "new").exists()
    refused = collect(out, "shard=2", "shards=2", f"hydra.run.dir={tmp_path / 'hydra'}", check=False)
    assert refused.returncode == 2
    assert (
        refused.stderr.strip()
        == "tools.collect: error: shard must be an integer in 0..shards-1 = 0..1, got 2"
    )


def test_reader_names_a_missing_incomplete_or_different_part(collections, tmp_path):
    _, parts = collections

    def refused(edit, message: str) -> None:
        root = tmp_path / "case"
        shutil.rmtree(root, ignore_errors=True)
        shutil.copytree(parts, root)
        edit(root)
        with pytest.raises(DataError, match=message):
            load_dataset(root)

    def set_manifest(root: Path, folder: str, **changes) -> None:
        path = root / folder / "manifest.json"
        path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))

    refused(
        lambda r: shutil.rmtree(r / "part_1"), r"part_1 of 2 parts missing; run their jobs \(shard=1 shards=2"
    )
    refused(
        lambda r: (
            (r / "part_0" / "shards" / "episode_000002.h5").unlink(),
            set_manifest(r, "part_0", complete=False),
        ),
        r"part_0 is incomplete: 2 of its 3 episodes; rerun its job \(shard=0 shards=2\)",
    )
    refused(
        lambda r: shutil.rmtree(r / "part_1" / "shards"),
        r"part_1 is incomplete: no manifest.json or no episodes",
    )
    refused(
        lambda r: set_manifest(r, "part_1", fingerprint="0123456789abcdef"),
        r"part_1 differs from .*part_0 in fingerprint \('0123456789abcdef' vs",
    )
    refused(
        lambda r: shutil.copy(r / "part_1" / "shards" / "episode_000001.h5", r / "part_0" / "shards"),
        r"part_0/shards/episode_000001.h5 holds episode 1, which belongs to part_1",
    )
    refused(lambda r: shutil.copy(r / "part_0" / "manifest.json", r), r"holds both a manifest.json and parts")
    refused(lambda r: (r / "part_b").mkdir(), r"part_b is not a part folder")
    refused(
        lambda r: set_manifest(r, "part_1", part={"index": 1, "count": 3, "dataset_episodes": 5}),
        r"part_1: its manifest's part .* does not match",
    )
