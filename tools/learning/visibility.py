"""Can the camera see the obstacle behind a step-0 label? The counts tools.label_visibility prints.

For every window start and stride, when the step-0 label is an obstacle class, the nearest
obstacle of that class (at the target row) is located in the camera view of the start row,
with the camera and world config the data was collected with. Prints a table per class and
writes visibility.json into Hydra's output dir.
"""

from __future__ import annotations

from collections import Counter

from omegaconf import OmegaConf

from planner.learning.shards import DatasetInfo
from sim.layout import Layout, generate_layout
from sim.visibility import OBSTACLE_CLASSES, CameraFootprint, step0_obstacle_places

TOOL = "tools.label_visibility"

PLACES = ("in_view", "under_view", "outside_fov")


def dataset_visibility(info: DatasetInfo, strides: list[int]) -> dict[str, Counter]:
    """Counts of sim.visibility.step0_obstacle_places summed over a dataset, with its own world and camera config."""
    config = OmegaConf.create(info.manifest["config"])
    footprint = CameraFootprint.from_config(config.sim.sensors.camera)
    total = {name: Counter() for name in OBSTACLE_CLASSES}
    layouts: dict[int, Layout] = {}  # episodes share worlds (episodes_per_world)
    for episode in info.episodes:
        if episode.world_seed not in layouts:
            layouts[episode.world_seed] = generate_layout(config.world, episode.world_seed)
        layout = layouts[episode.world_seed]
        places = step0_obstacle_places(
            layout, episode.event, episode.pose, float(info.manifest["dt"]), strides, footprint
        )
        for name, c in places.items():
            total[name].update(c)
    return total


def table(counts: dict[str, Counter]) -> str:
    """Markdown table of the shares per class."""
    lines = ["| class | windows | " + " | ".join(PLACES) + " |", "|---|---:|" + "---:|" * len(PLACES)]
    for name, c in counts.items():
        n = sum(c.values())
        lines.append(f"| {name} | {n} | " + " | ".join(f"{c[p] / max(n, 1):.2f}" for p in PLACES) + " |")
    return "\n".join(lines)
