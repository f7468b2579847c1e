"""`python -m tools.collect out_dir=DIR episodes=N workers=W seed=S world=default [preview=true] [shard=i shards=K]`

Collects synthetic driving data from the procedural sim into HDF5 shards + manifest.json
(docs/dataset.md). Rerunning the same command resumes an interrupted collection. With
shards=K, job shard=i collects its part of the same dataset into DIR/part_i/.
"""

from __future__ import annotations

import signal
import sys

from omegaconf import DictConfig

from dataset_format import shard_paths
from sim.collection import CollectionError, class_table, collect, dataset_root
from sim.preview import write_preview
from tools.common.cli import check_folder, tool_main, user_errors


def _interrupt(signum, frame) -> None:
    """Treat SIGTERM like Ctrl-C so workers are stopped and temp shards removed."""
    raise KeyboardInterrupt


@tool_main("collect")
def main(cfg: DictConfig) -> None:
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        with user_errors("tools.collect", CollectionError, ValueError):
            if cfg.out_dir is not None:
                check_folder("out_dir", cfg.out_dir)
            manifest = collect(cfg)
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: complete shards are kept in {cfg.out_dir}; rerun the same command to resume",
            file=sys.stderr,
        )
        sys.exit(130)
    print(f"\n{class_table(manifest)}\n")
    root = dataset_root(cfg)
    part = f" (part {cfg.shard} of {cfg.shards})" if cfg.shards > 1 else ""
    print(
        f"{manifest['samples']} samples in {manifest['episodes']} episodes, "
        f"{manifest['frames_per_second']:.1f} labelled frames/s; dataset at {root}{part}"
    )
    if cfg.preview:
        out = write_preview(shard_paths(root), root / "preview.png", cfg.preview_frames, cfg.seed)
        print(f"preview written to {out}")


if __name__ == "__main__":
    main()
