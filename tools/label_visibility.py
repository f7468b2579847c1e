"""`python -m tools.label_visibility data_dir=DIR`: can the camera see the obstacle behind a step-0 label?

For every window start and stride, when the step-0 label is an obstacle class, the nearest
obstacle of that class (at the target row) is located in the camera view of the start row,
with the camera and world config the data was collected with. Prints a table per class and
writes visibility.json into Hydra's output dir.
"""

from __future__ import annotations

import json
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from planner.learning.shards import DataError, load_dataset
from tools.common.cli import fail, tool_main, user_errors
from tools.learning.visibility import TOOL, dataset_visibility, table


@tool_main("label_visibility")
def main(cfg: DictConfig) -> None:
    with user_errors(TOOL, DataError):
        info = load_dataset(cfg.data_dir)
    if "world" not in info.manifest.get("config", {}):
        fail(
            TOOL,
            f"data_dir: {cfg.data_dir} holds recorded runs; label_visibility rebuilds each episode's "
            "world and needs a tools.collect dataset",
        )
    counts = dataset_visibility(info, list(cfg.strides))
    out = Path(HydraConfig.get().runtime.output_dir) / "visibility.json"
    out.write_text(
        json.dumps(
            {
                "data_dir": str(cfg.data_dir),
                "strides": list(cfg.strides),
                "counts": {k: dict(v) for k, v in counts.items()},
            },
            indent=2,
        )
    )
    print(table(counts))
    print(f"written to {out}")


if __name__ == "__main__":
    main()
