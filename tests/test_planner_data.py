"""Dataset contract: validation, windows and labels, strides, padding, splits, augmentation, workers."""

import json
import math

import h5py
import numpy as np
import pytest
import torch
from planner_fixtures import shared_dataset, write_synthetic_dataset
from torch.utils.data import DataLoader

from planner.learning.data import WindowDataset, WindowSpec
from planner.learning.shards import DataError, Episode, load_dataset
from planner.learning.splits import bootstrap_counts, split_episodes
from planner.learning.windows import make_window, valid_strides
from planner.models.images import to_model_input

torch.set_num_threads(2)


def straight_episode(rows=30, yaw=math.pi / 2, collision=False) -> Episode:
    """Car driving 1 m per row along heading `yaw`; actions encode the row number."""
    t = np.arange(rows, dtype=np.float32)
    pose = np.zeros((rows, 5), dtype=np.float32)
    pose[:, 0] = 10 + t * math.cos(yaw)
    pose[:, 1] = -5 + t * math.sin(yaw)
    pose[:, 2] = yaw
    actions = np.stack([t / 100, np.full(rows, 0.9)], 1).astype(np.float32)
    coll = np.zeros(rows, np.uint8)
    if collision:
        coll[-1] = 1
    return Episode(
        path=None,
        index=0,
        world_seed=0,
        actions=actions,
        event=(t % 9).astype(np.int64),
        collision=coll,
        bumpy=(t % 4 == 0).astype(np.uint8),
        pose=pose,
        speed=(0.1 * t).astype(np.float32),
    )


def test_window_targets_are_rows_t_plus_jk_in_start_frame():
    ep = straight_episode(yaw=math.pi / 2)
    w = make_window(ep, start=2, stride=2, horizon=4, max_stride=3, label_rule="last_frame")
    # heading north: forward is +y in the world, +x in the start frame
    assert np.allclose(w["displacement"], [[2, 0], [4, 0], [6, 0], [8, 0]], atol=1e-5)
    assert w["event"].tolist() == [4 % 9, 6 % 9, 8 % 9, 10 % 9]
    # step j's action is the mean of actions[t+(j-1)k : t+jk]; throttle scaled by k / max stride
    assert np.allclose(w["actions"][:, 0], [2.5 / 100, 4.5 / 100, 6.5 / 100, 8.5 / 100])
    assert np.allclose(w["actions"][:, 1], 0.9 * 2 / 3)
    # bumpy if any covered row is bumpy: rows (3,4), (5,6), (7,8), (9,10)
    assert w["bumpy"].tolist() == [1, 0, 1, 0]
    # the speed at the start row, scaled like the throttle
    assert np.isclose(w["speed"], 0.1 * 2 * 2 / 3)


def test_a_stride_takes_the_event_by_the_sims_priority_over_all_its_frames():
    from offroad_types import EVENT_INDEX as E

    ep = straight_episode(rows=30)
    # covered rows per step at stride 3 from row 0: (1,2,3), (4,5,6), (7,8,9), (10,11,12)
    event = np.full(30, E["grass"])
    event[[2, 3]] = [E["human"], E["tree"]]  # two obstacles met: the first one counts
    event[5] = E["jump"]  # a jump in the middle of the step
    event[9] = E["road"]  # only surfaces: the last frame's
    event[10] = E["other_obstacle"]  # an obstacle in the first frame, gone by the last
    ep = Episode(**{**ep.__dict__, "event": event})
    priority = make_window(ep, start=0, stride=3, horizon=4, max_stride=3)
    assert priority["event"].tolist() == [E["human"], E["jump"], E["road"], E["other_obstacle"]]
    last = make_window(ep, start=0, stride=3, horizon=4, max_stride=3, label_rule="last_frame")
    assert last["event"].tolist() == [E["tree"], E["grass"], E["road"], E["grass"]]
    assert (
        make_window(ep, start=0, stride=1, horizon=4, max_stride=3)["event"].tolist() == event[1:5].tolist()
    )


def test_an_unknown_label_rule_is_refused():
    with pytest.raises(ValueError, match="label_rule must be one of"):
        WindowDataset([straight_episode()], WindowSpec(horizon=4, label_rule="majority"))


def test_displacement_rotates_by_minus_start_yaw():
    ep = straight_episode(yaw=0.7)
    pose = ep.pose.copy()
    pose[5:, 2] = 0.7  # heading kept; then a lateral step of 1 m to the left of the start heading
    pose[8, 0] -= math.sin(0.7)
    pose[8, 1] += math.cos(0.7)
    ep = Episode(**{**ep.__dict__, "pose": pose})
    w = make_window(ep, start=5, stride=3, horizon=1, max_stride=3)
    assert np.allclose(w["displacement"][0], [3.0, 1.0], atol=1e-5)


def test_windows_never_cross_the_end_without_collision():
    ep = straight_episode(rows=30)
    starts, counts = valid_strides(ep, horizon=5, strides=(1, 2, 3))
    assert starts.max() == 29 - 5
    for s, c in zip(starts, counts):
        assert s + 5 * (1, 2, 3)[c - 1] <= 29
        assert c == 3 or s + 5 * (1, 2, 3)[c] > 29


def test_collision_episode_is_padded_with_collision():
    ep = straight_episode(rows=30, collision=True)
    starts, counts = valid_strides(ep, horizon=5, strides=(1, 2, 3))
    assert starts.max() == 28 and (counts == 3).all()
    w = make_window(ep, start=25, stride=2, horizon=5, max_stride=3)
    assert w["collision"].tolist() == [0, 1, 1, 1, 1]  # rows 26-27, then past the end at row 29
    assert np.allclose(w["displacement"][1:, 0], 4.0)  # the car stays where it crashed
    assert np.allclose(w["actions"][2:, 0], 28 / 100)  # last applied action repeated


def test_dataset_items_match_windows_and_respect_episode(tmp_path):
    root = write_synthetic_dataset(tmp_path, episodes=3, frames=40)
    info = load_dataset(root)
    ds = WindowDataset(list(info.episodes), WindowSpec(horizon=6))
    for i in range(0, len(ds), 7):
        item = ds[i]
        pos, start, _ = ds.index[i]
        ep = info.episodes[pos]
        ref = make_window(ep, int(start), int(item["stride"]), 6, 3)
        assert torch.equal(item["actions"], torch.from_numpy(ref["actions"]))
        assert torch.equal(item["event"], torch.from_numpy(ref["event"]))
        if not ep.ends_in_collision:
            assert start + 6 * int(item["stride"]) < ep.length
    strides = {int(ds[i]["stride"]) for i in range(len(ds))}
    assert strides == {1, 2, 3}


@pytest.mark.parametrize("gap", [1, 3])
def test_two_frames_stack_the_image_gap_strides_earlier_and_share_the_jitter(gap):
    info = load_dataset(shared_dataset())
    plain = WindowDataset(list(info.episodes), WindowSpec(horizon=5, frames=2, frame_gap=gap))
    jittered = WindowDataset(list(info.episodes), WindowSpec(horizon=5, frames=2, frame_gap=gap, jitter=0.3))
    for i in (0, 1, 2, 5, 30, 31):
        item = plain[i]
        pos, start, _ = (int(v) for v in plain.index[i])
        stride = int(item["stride"])
        with h5py.File(info.episodes[pos].path) as f:
            now, earlier = (
                to_model_input(f["images"][row], (48, 80)) for row in (start, max(start - gap * stride, 0))
            )
        assert torch.equal(item["image"], torch.cat([now, earlier]))
        assert np.isclose(float(item["speed"]), info.episodes[pos].speed[start] * stride / 3)
    # window 0 starts at row 0: its earlier frame is the image itself, and jitter keeps the two equal
    same = jittered[0]["image"]
    assert not torch.equal(same, plain[0]["image"])
    assert torch.equal(same[:3], same[3:])


@pytest.mark.slow
def test_flip_mirrors_image_steer_and_lateral_only():
    info = load_dataset(shared_dataset())
    plain = WindowDataset(list(info.episodes), WindowSpec(horizon=5))
    aug = WindowDataset(list(info.episodes), WindowSpec(horizon=5, flip=True))
    flipped = 0
    for i in range(0, len(plain), 5):
        a, b = plain[i], aug[i]
        assert torch.equal(a["event"], b["event"]) and torch.equal(a["collision"], b["collision"])
        assert torch.equal(a["bumpy"], b["bumpy"]) and a["stride"] == b["stride"]
        assert torch.equal(a["actions"][:, 1], b["actions"][:, 1])
        assert torch.equal(a["displacement"][:, 0], b["displacement"][:, 0])
        if torch.equal(a["image"], b["image"]):
            assert torch.equal(a["actions"], b["actions"])
            continue
        flipped += 1
        assert torch.equal(b["image"], a["image"].flip(-1))
        assert torch.equal(b["actions"][:, 0], -a["actions"][:, 0])
        assert torch.equal(b["displacement"][:, 1], -a["displacement"][:, 1])
    assert 0.3 < flipped / len(range(0, len(plain), 5)) < 0.7


def test_no_augmentation_without_flags_and_reproducible():
    info = load_dataset(shared_dataset())
    ds = WindowDataset(list(info.episodes), WindowSpec(horizon=5))
    pos, start, _ = ds.index[3]
    with h5py.File(info.episodes[pos].path) as f:
        raw = to_model_input(f["images"][start], (48, 80))
    first = ds[3]
    assert torch.equal(first["image"], raw)
    assert all(torch.equal(v, ds[3][k]) for k, v in first.items())
    jitter = WindowDataset(list(info.episodes), WindowSpec(horizon=5, jitter=0.3))
    assert not torch.equal(jitter[3]["image"], raw)


@pytest.mark.slow
def test_workers_open_files_themselves_and_give_identical_batches():
    info = load_dataset(shared_dataset())
    ds = WindowDataset(list(info.episodes), WindowSpec(horizon=5, flip=True, jitter=0.2, seed=3))
    ds[0]  # opens a handle in this process; it must not travel to the workers
    one = list(DataLoader(ds, batch_size=16, num_workers=0))
    two = list(DataLoader(ds, batch_size=16, num_workers=2))
    assert len(one) == len(two)
    for a, b in zip(one, two):
        for key in a:
            assert torch.equal(a[key], b[key])


def test_split_by_episode_and_by_world_seed_are_disjoint(tmp_path):
    root = write_synthetic_dataset(tmp_path, episodes=12, frames=20, worlds=4)
    info = load_dataset(root)
    split = split_episodes(info.episodes, "episode", 0.2, 0.2, seed=0)
    assert sorted(sum(split.values(), [])) == list(range(12))
    assert all(split[k] for k in ("train", "val", "test"))
    assert split == split_episodes(info.episodes, "episode", 0.2, 0.2, seed=0)
    by_world = split_episodes(info.episodes, "world_seed", 0.25, 0.25, seed=0)
    worlds = {k: {info.episodes[i].world_seed for i in v} for k, v in by_world.items()}
    assert not (worlds["train"] & worlds["val"]) and not (worlds["train"] & worlds["test"])
    assert not (worlds["val"] & worlds["test"])


def test_bootstrap_counts_are_resamples():
    counts = bootstrap_counts(20, 5, seed=0)
    assert counts.shape == (5, 20) and (counts.sum(1) == 20).all()
    assert (counts == 0).any(1).all()  # each member leaves some episodes out
    assert len({tuple(row) for row in counts}) == 5
    assert np.array_equal(counts, bootstrap_counts(20, 5, seed=0))
    assert (bootstrap_counts(20, 5, seed=0, enabled=False) == 1).all()


def test_refuses_missing_empty_and_malformed_data(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        load_dataset(tmp_path / "nope")
    with pytest.raises(DataError, match="no manifest.json"):
        load_dataset(tmp_path)
    root = write_synthetic_dataset(tmp_path / "d", episodes=2, frames=20)
    manifest = json.loads((root / "manifest.json").read_text())
    for shard in (root / "shards").glob("*.h5"):
        shard.unlink()
    with pytest.raises(DataError, match="no shards"):
        load_dataset(root)
    root = write_synthetic_dataset(tmp_path / "e", episodes=2, frames=20)
    bad = dict(manifest, class_counts=dict(reversed(list(manifest["class_counts"].items()))))
    (root / "manifest.json").write_text(json.dumps(bad))
    with pytest.raises(DataError, match="expected \\['tree'"):
        load_dataset(root)
    root = write_synthetic_dataset(tmp_path / "f", episodes=2, frames=20)
    (root / "manifest.json").write_text(json.dumps(dict(manifest, image_shape=[64, 64, 3])))
    with pytest.raises(DataError, match="image_shape"):
        load_dataset(root)
    root = write_synthetic_dataset(tmp_path / "g", episodes=2, frames=20)
    with h5py.File(root / "shards" / "episode_000001.h5", "a") as f:
        del f["pose"]
    with pytest.raises(DataError, match="missing datasets \\['pose'\\]"):
        load_dataset(root)


def test_refuses_a_horizon_no_episode_fits(tmp_path):
    root = write_synthetic_dataset(tmp_path, episodes=2, frames=20)
    episodes = [ep for ep in load_dataset(root).episodes if not ep.ends_in_collision]
    with pytest.raises(DataError, match="no window of horizon 40"):
        WindowDataset(episodes, WindowSpec(horizon=40))
