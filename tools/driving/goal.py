"""Refuse a goal the car cannot drive to, before it moves: wrong shape, not finite, off the map or outside the geofence.

On the sim the map is `size_m` square around the origin and an episode ends `out_of_map`
`MAP_EDGE_MARGIN_M` inside its edge (sim/simulator.py), so a goal must lie inside that. On a
MAVLink vehicle a goal must lie inside `vehicle.geofence_radius_m` around the origin when both
are configured; otherwise only the shape is checked.
"""

from __future__ import annotations

import math

from omegaconf import DictConfig, ListConfig, OmegaConf

from offroad_types import GeoOrigin
from sim.config import load_group_config

MAP_EDGE_MARGIN_M = 1.0  # the sim ends an episode out_of_map this far inside the map's edge


def goal_pair(key: str, value) -> tuple[float, float] | None:
    """`value` as two finite floats (None stays None); ValueError naming `key` otherwise."""
    if value is None:
        return None
    plain = OmegaConf.to_container(value) if isinstance(value, ListConfig) else value
    if not isinstance(plain, (list, tuple)) or len(plain) != 2:
        count = f"{len(plain)} values" if isinstance(plain, (list, tuple)) else repr(plain)
        raise ValueError(f"{key}={plain}: expected two numbers, got {count}")
    try:
        pair = float(plain[0]), float(plain[1])
    except (TypeError, ValueError):
        raise ValueError(f"{key}={plain}: expected two numbers") from None
    if not all(math.isfinite(v) for v in pair):
        raise ValueError(f"{key}={plain}: both values must be finite")
    return pair


def check_goal(cfg: DictConfig) -> None:
    """Check `goal` ([x, y] local metres) and `goal_latlon` ([lat, lon] degrees) against the configured vehicle."""
    goal = goal_pair("goal", cfg.get("goal"))
    latlon = goal_pair("goal_latlon", cfg.get("goal_latlon"))
    if latlon is not None and not (-90.0 <= latlon[0] <= 90.0 and -180.0 <= latlon[1] <= 180.0):
        raise ValueError(
            f"goal_latlon={list(latlon)}: latitude must be in [-90, 90] and longitude in [-180, 180]"
        )
    vehicle = cfg.vehicle
    if "world" in vehicle:  # the sim: the map's bounds
        check_in_map(goal, latlon, vehicle)
    elif vehicle.get("geofence_radius_m") is not None:
        origin = vehicle.get("origin")
        local = (
            goal
            if goal is not None
            else (
                None
                if latlon is None or origin is None
                else GeoOrigin(**OmegaConf.to_container(origin)).to_local(*latlon)
            )
        )
        if local is not None and math.hypot(*local) > float(vehicle.geofence_radius_m):
            key = "goal" if goal is not None else "goal_latlon"
            raise ValueError(
                f"{key} is {math.hypot(*local):.1f} m from the origin, outside the geofence "
                f"(vehicle.geofence_radius_m={float(vehicle.geofence_radius_m):g})"
            )


def check_in_map(
    goal: tuple[float, float] | None, latlon: tuple[float, float] | None, vehicle: DictConfig
) -> None:
    """A sim goal must lie where an episode can reach it: |x| and |y| at most size_m / 2 - MAP_EDGE_MARGIN_M."""
    if goal is None and latlon is None:
        return
    try:
        world = load_group_config("world", vehicle.world)
    except ValueError as exc:
        raise ValueError(f"vehicle.world: {exc}") from None
    limit = float(world.size_m) / 2 - MAP_EDGE_MARGIN_M
    if goal is not None:
        local, given = goal, f"goal=[{goal[0]:g}, {goal[1]:g}]"
    else:
        sim_cfg = load_group_config("sim", "default", vehicle.get("sim_overrides"))
        local = GeoOrigin(**OmegaConf.to_container(sim_cfg.sensors.gps.origin)).to_local(*latlon)
        given = f"goal_latlon=[{latlon[0]:g}, {latlon[1]:g}] (x {local[0]:.1f} m, y {local[1]:.1f} m)"
    if max(abs(local[0]), abs(local[1])) > limit:
        raise ValueError(
            f"{given} is outside the map of world '{vehicle.world}': "
            f"x and y must be within [{-limit:g}, {limit:g}] m ({float(world.size_m):g} m square, "
            f"{MAP_EDGE_MARGIN_M:g} m edge margin)"
        )
