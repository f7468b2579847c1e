"""tools.label: time-interval event labels imported into recorded runs, a contact sheet per run, bad CSVs refused."""

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from planner_fixtures import write_synthetic_dataset
from programs import run_tool
from recorded_fixtures import write_recorded_dataset

from offroad_types import EVENT_CLASSES, EVENT_INDEX
from planner.learning.shards import DataError, load_dataset
from tools.recorder.intervals import LabelError
from tools.recorder.labelling import import_labels

ROOT = Path(__file__).resolve().parents[1]


def run_label(*args, cwd, fresh=False):
    """`python -m tools.label args` from cwd: inside this process, or with `fresh` in a process of its own."""
    if not fresh:
        return run_tool("tools.label", *args, cwd=cwd)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "tools.label", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def shard_hashes(root: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((root / "shards").iterdir())}


def read(root: Path, episode: int, name: str):
    with h5py.File(root / "shards" / f"episode_{episode:06d}.h5", "r") as f:
        return f[name][()] if name in f else json.loads(f.attrs[name])


@pytest.mark.slow
def test_one_run_gets_interval_labels_a_sheet_and_counts(tmp_path):
    data = write_recorded_dataset(tmp_path / "rec", episodes=1, frames=60)  # rows at 0.0, 0.2, ... 11.8 s
    labels = tmp_path / "run1.csv"
    labels.write_text("start,end,class\n1.0,3.0,mud\n3.0,4.1,human\n10.0,12.0,road\n")
    result = import_labels(data, labels)
    event, times = read(data, 0, "event"), read(data, 0, "timestamps")
    expected = np.full(60, -1)
    expected[(times >= 1.0) & (times < 3.0)] = EVENT_INDEX["mud"]
    expected[(times >= 3.0) & (times < 4.1)] = EVENT_INDEX["human"]
    expected[times >= 10.0] = EVENT_INDEX["road"]
    assert event.tolist() == expected.tolist()
    assert event[5] == EVENT_INDEX["mud"] and event[15] == EVENT_INDEX["human"] and event[4] == -1
    assert read(data, 0, "labels")["event"] == "imported:run1.csv"
    assert read(data, 0, "labels")["collision"] == "sensors"  # the other sources stay
    manifest = json.loads((data / "manifest.json").read_text())
    assert manifest["class_counts"]["mud"] == 10 and manifest["class_counts"]["human"] == 6
    assert manifest["class_counts"]["road"] == 10 and sum(manifest["class_counts"].values()) == 26
    assert manifest["unlabelled"] == 34 and manifest["source"] == "recorded"
    sheet = data / "labels" / "episode_000000.png"
    assert result["sheets"] == [sheet] and sheet.stat().st_size > 10_000
    assert sorted(p.name for p in (data / "shards").iterdir()) == ["episode_000000.h5"]  # no tmp left
    assert load_dataset(data).episodes[0].event.tolist() == expected.tolist()


@pytest.mark.slow
def test_default_class_and_reimport_replaces_labels(tmp_path):
    data = write_recorded_dataset(tmp_path / "rec", episodes=1, frames=60)
    labels = tmp_path / "a.csv"
    labels.write_text("start,end,class\n0,2,mud\n")
    import_labels(data, labels, default_class="grass")
    event = read(data, 0, "event")
    assert (event[:10] == EVENT_INDEX["mud"]).all() and (event[10:] == EVENT_INDEX["grass"]).all()
    labels.write_text("start,end,class\n2,4,tree\n")
    import_labels(data, labels)
    event = read(data, 0, "event")
    assert (
        (event[10:20] == EVENT_INDEX["tree"]).all() and (event[:10] == -1).all() and (event[20:] == -1).all()
    )


@pytest.mark.slow
def test_several_runs_need_the_episode_column(tmp_path):
    data = write_recorded_dataset(tmp_path / "rec", episodes=3, frames=40)
    labels = tmp_path / "runs.csv"
    labels.write_text("start,end,class\n0,1,mud\n")
    with pytest.raises(LabelError, match=r"line 2 .*3 runs .*add an episode column"):
        import_labels(data, labels)
    labels.write_text("start,end,class,episode\n0,1,mud,2\n0,7.9,road,0\n")
    import_labels(data, labels)
    assert (read(data, 2, "event")[:5] == EVENT_INDEX["mud"]).all() and (
        read(data, 2, "event")[5:] == -1
    ).all()
    assert (read(data, 0, "event") == EVENT_INDEX["road"]).all()
    assert (read(data, 1, "event") == -1).all() and read(data, 1, "labels")[
        "event"
    ] is None  # not named: untouched
    labels.write_text("start,end,class,episode\n0,1,mud,7\n")
    with pytest.raises(LabelError, match=r"line 2 .*episode 7 is not a run"):
        import_labels(data, labels)


BAD = [
    ("0,1,mud\n2,3,lava\n", 3, "unknown class 'lava'"),
    ("0,2,mud\n1.5,3,road\n", 3, r"overlaps line 2 \('0,2,mud'\)"),
    ("0,1,mud\n3,3,road\n", 3, "start 3 s is not before end 3 s"),
    ("0,1,mud\n11,13,road\n", 3, r"outside episode 0's run \(0 to 12 s\)"),
    ("-1,1,mud\n", 2, "outside episode 0's run"),
    ("0,one,mud\n", 2, "must be numbers"),
]


@pytest.mark.parametrize(
    "body, line, what", BAD, ids=["class", "overlap", "empty", "after_end", "before_start", "nan"]
)
def test_bad_labels_name_the_line_and_write_nothing(tmp_path, body, line, what):
    data = write_recorded_dataset(tmp_path / "rec", episodes=1, frames=60)
    before, manifest = shard_hashes(data), (data / "manifest.json").read_text()
    labels = tmp_path / "bad.csv"
    labels.write_text("start,end,class\n" + body)
    with pytest.raises(LabelError) as err:
        import_labels(data, labels)
    message = str(err.value)
    assert message.startswith(f"labels=bad.csv line {line} ({body.splitlines()[line - 2]!r}): ")
    assert re.search(what, message) and "\n" not in message, message
    assert shard_hashes(data) == before and (data / "manifest.json").read_text() == manifest
    assert not (data / "labels").exists()


@pytest.mark.slow
def test_cli_bad_labels_are_one_line_exit_2(tmp_path):
    data = write_recorded_dataset(tmp_path / "rec", episodes=1, frames=60)
    before = shard_hashes(data)
    labels = tmp_path / "bad.csv"
    labels.write_text("start,end,class\n0,2,mud\n1.5,3,road\n")
    proc = run_label(
        f"data_dir={data}", f"labels={labels}", f"hydra.run.dir={tmp_path / 'out'}", cwd=tmp_path, fresh=True
    )
    assert proc.returncode == 2 and proc.stderr.strip() == (
        "tools.label: error: labels=bad.csv line 3 ('1.5,3,road'): overlaps line 2 ('0,2,mud') in episode 0"
    )
    assert shard_hashes(data) == before and not (data / "labels").exists()


@pytest.mark.slow
def test_cli_imports_and_refuses_a_bad_header_and_an_unknown_default(tmp_path):
    data = write_recorded_dataset(tmp_path / "rec", episodes=1, frames=30)
    labels = tmp_path / "ok.csv"
    labels.write_text("start,end,class\n0,2,mud\n")
    proc = run_label(
        f"data_dir={data}", f"labels={labels}", f"hydra.run.dir={tmp_path / 'out'}", cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert "episode 0: 10 rows labelled" in proc.stdout and "labels/episode_000000.png" in proc.stdout
    proc = run_label(
        f"data_dir={data}",
        f"labels={labels}",
        "default_class=lava",
        f"hydra.run.dir={tmp_path / 'o2'}",
        cwd=tmp_path,
    )
    assert proc.returncode == 2 and proc.stderr.strip() == (
        f"tools.label: error: default_class=lava is not an event class; one of {', '.join(EVENT_CLASSES)}"
    )
    labels.write_text("begin,end,class\n0,2,mud\n")
    with pytest.raises(LabelError, match=r"line 1 \('begin,end,class'\): the header must be start,end,class"):
        import_labels(data, labels)


def test_a_sim_collection_is_not_relabelled(tmp_path):
    data = write_synthetic_dataset(tmp_path / "sim", episodes=1, frames=20)
    labels = tmp_path / "a.csv"
    labels.write_text("start,end,class\n0,1,mud\n")
    with pytest.raises(
        DataError, match="is a tools.collect dataset .*tools.label imports labels into recorded runs"
    ):
        import_labels(data, labels)
