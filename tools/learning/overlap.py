"""Does evaluation data overlap what a checkpoint trained on? Scores on training episodes or worlds are not held out.

An episode is fixed by its collection's seed, world config and index (tools.collect), so data of
the checkpoint's collection seed and world holds its training episodes under the same indices.
World seeds come from the manifests: the training data's (the checkpoint's `data_dir`, when it is
still there), else the evaluated data's own.
"""

from __future__ import annotations

import json
from pathlib import Path

import dataset_format


def read_manifest(data_dir: str | Path) -> dict | None:
    """manifest.json of a dataset, None when it is missing or unreadable."""
    try:
        return dataset_format.read_manifest(data_dir)
    except (OSError, json.JSONDecodeError):
        return None


def training_overlap(saved: dict, data_dir: str | Path, evaluated: list[int]) -> dict | None:
    """Of the `evaluated` episode indices of data_dir: how many, and how many of their worlds, the checkpoint saw.

    `saved` is the checkpoint's info (its data fingerprint and split). None when the data is not
    from the checkpoint's collection (other seed or world) or the checkpoint records no split.
    """
    manifest = read_manifest(data_dir)
    data, train = saved.get("data") or {}, (saved.get("split") or {}).get("train")
    if (
        manifest is None
        or not train
        or (manifest.get("seed"), manifest.get("world")) != (data.get("seed"), data.get("world"))
    ):
        return None
    train = {int(i) for i in train}
    training = read_manifest(saved["data_dir"]) if saved.get("data_dir") else None
    if training is None or (training.get("seed"), training.get("world")) != (
        data.get("seed"),
        data.get("world"),
    ):
        training = manifest
    train_worlds = {int(w) for i, w in (training.get("world_seeds") or {}).items() if int(i) in train}
    worlds_of = {int(i): int(w) for i, w in (manifest.get("world_seeds") or {}).items()}
    worlds = {worlds_of[i] for i in evaluated if i in worlds_of}
    return {
        "episodes": len(train & set(evaluated)),
        "of_episodes": len(set(evaluated)),
        "worlds": len(worlds & train_worlds),
        "of_worlds": len(worlds),
    }


def overlap_warning(checkpoint: str, key: str, data_dir: str, overlap: dict | None) -> str | None:
    """One warning line when the overlap is not empty, else None."""
    if not overlap or not (overlap["episodes"] or overlap["worlds"]):
        return None
    return (
        f"warning: {key}={data_dir}: {overlap['episodes']} of its {overlap['of_episodes']} evaluated episodes and "
        f"{overlap['worlds']} of their {overlap['of_worlds']} worlds are ones {checkpoint} trained on; "
        "these scores are not held out"
    )
