"""`python -m tools.label data_dir=DIR labels=FILE [default_class=NAME]`: import time-interval event labels.

FILE is a CSV `start,end,class` (seconds since the run start; a 4th column `episode` names the
run when DIR holds several). Each run the file names gets new event labels (rows outside every
interval: -1, no label, or `default_class`), its `labels` attribute says `event: imported:<FILE
name>`, and a contact sheet `DIR/labels/episode_NNNNNN.png` shows frames along the run captioned
with time and label. Everything is checked before anything is written; each shard is rewritten
as a copy and renamed over the old one, then the manifest is rebuilt from the shards as the
recorder does (see docs/dataset.md).
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from planner.learning.shards import DataError
from tools.common.cli import user_errors
from tools.recorder.labelling import import_labels


@hydra.main(version_base=None, config_path="../conf", config_name="label")
def main(cfg: DictConfig) -> None:
    """Import the labels and print per run how many rows got a label and where the contact sheets are."""
    with user_errors("tools.label", DataError, ValueError):
        result = import_labels(
            cfg.data_dir, cfg.labels, cfg.default_class, cfg.sheet_frames, cfg.sheet_columns
        )
    for episode, count in sorted(result["labelled"].items()):
        print(f"episode {episode}: {count} rows labelled")
    print("class_counts: " + ", ".join(f"{k}={v}" for k, v in result["class_counts"].items()))
    print("contact sheets: " + ", ".join(str(p) for p in result["sheets"]))


if __name__ == "__main__":
    main()
