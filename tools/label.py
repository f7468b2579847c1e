"""`python -m tools.label data_dir=DIR labels=FILE [default_class=NAME]`: import time-interval event labels.

What the import does and checks: tools/recorder/labelling.py.
"""

from __future__ import annotations

from omegaconf import DictConfig

from planner.learning.shards import DataError
from tools.common.cli import tool_main, user_errors
from tools.recorder.labelling import import_labels


@tool_main("label")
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
