"""The dataset format's one home (docs/dataset.md): file names, shard naming, the manifest read and written.

A dataset folder holds `manifest.json` and `shards/episode_NNNNNN.h5`, or, collected by K jobs,
`part_0/ ... part_<K-1>/`, each such a folder. Every file is written under a temporary name and
renamed into place. The sim's collection and the recorder write datasets, the planner's shard
reader and the tools read them, all through the names below. Imports only the standard library.
"""

from __future__ import annotations

import json
import os
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path

MANIFEST = "manifest.json"
SHARD_DIR = "shards"
SHARD_PREFIX = "episode_"
SHARD_SUFFIX = ".h5"
SHARD_GLOB = f"{SHARD_PREFIX}*{SHARD_SUFFIX}"  # the shards of a folder's SHARD_DIR
PART_PREFIX = "part_"  # the folder of part i of a collection in K jobs: part_<i>
TMP_SUFFIX = ".tmp"  # a file being written; renamed when complete


def shard_stem(index: int) -> str:
    """File stem of episode `index`: episode_NNNNNN."""
    return f"{SHARD_PREFIX}{index:06d}"


def shard_path(root: str | Path, index: int) -> Path:
    """Where episode `index` lives under a dataset root."""
    return Path(root) / SHARD_DIR / (shard_stem(index) + SHARD_SUFFIX)


def shard_paths(root: str | Path) -> list[Path]:
    """The shards of a dataset root, sorted by name (that is, by episode index)."""
    return sorted((Path(root) / SHARD_DIR).glob(SHARD_GLOB))


def shard_index(name: str) -> int | None:
    """The episode index a name under SHARD_DIR starts with (episode_NNNNNN...), None for any other name."""
    digits = name[len(SHARD_PREFIX) : len(SHARD_PREFIX) + 6]
    return int(digits) if name.startswith(SHARD_PREFIX) and digits.isdigit() else None


def part_dir(root: str | Path, index: int) -> Path:
    """The folder of part `index` of a collection in several jobs."""
    return Path(root) / f"{PART_PREFIX}{index}"


def manifest_path(root: str | Path) -> Path:
    """The manifest of a dataset root."""
    return Path(root) / MANIFEST


def read_manifest(root: str | Path) -> dict:
    """A dataset root's manifest; FileNotFoundError without one, json.JSONDecodeError (a ValueError) when broken."""
    return json.loads(manifest_path(root).read_text())


def write_manifest(root: str | Path, manifest: dict, tag: str = "") -> Path:
    """Write the manifest as indented JSON under a temporary name and rename it into place; its path.

    `tag` makes the temporary name unique to one writer (several recorders may share a folder).
    """
    path = manifest_path(root)
    tmp = path.with_name(f"{MANIFEST}.{tag}{TMP_SUFFIX}" if tag else f"{MANIFEST}{TMP_SUFFIX}")
    tmp.write_text(json.dumps(manifest, indent=2))
    os.replace(tmp, path)
    return path


@lru_cache(maxsize=1)
def code_version() -> str:
    """Package version plus the git commit of the checkout (when there is one): stamped on shards and manifests."""
    try:
        version = metadata.version("offroad-testbed")
    except metadata.PackageNotFoundError:
        version = "0+unknown"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"{version}+{commit}" if commit else version
