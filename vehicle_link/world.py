"""The mission a simulator publishes next to its camera (`/world.json` of sim.ardupilot_json): goal, start, origin.

On SITL the drive tool cannot know the simulated world's goal; the bridge serves it as a real
mission would give it, and the link hands it to the planner as the observation's goal.
"""

from __future__ import annotations

import json
import math
import urllib.error
import urllib.request
from dataclasses import dataclass

from offroad_types import GeoOrigin
from vehicle_link.errors import LinkError


@dataclass(frozen=True)
class WorldInfo:
    """Goal and car pose in the sim's local ENU metres, and the GPS origin of that frame."""

    goal: tuple[float, float]
    car: tuple[float, float]
    origin: GeoOrigin
    source: str


def fetch_world(url: str, timeout_s: float = 3.0) -> WorldInfo:
    """Read and check the bridge's world document; LinkError saying how to fix a missing or bad one."""
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as reply:
            doc = json.loads(reply.read().decode("utf-8"))
    except (urllib.error.URLError, OSError, ValueError) as err:
        reason = getattr(err, "reason", err)
        raise LinkError(
            f"cannot read the world from {url} ({reason}): start python -m sim.ardupilot_json "
            f"(its HTTP server, --camera-port, serves it), or set goal=[x,y] and vehicle.world_url=null"
        ) from None
    try:
        goal = (float(doc["goal"]["x"]), float(doc["goal"]["y"]))
        car = (float(doc["car"]["x"]), float(doc["car"]["y"]))
        origin = GeoOrigin(
            float(doc["origin"]["lat"]), float(doc["origin"]["lon"]), float(doc["origin"]["alt"])
        )
    except (KeyError, TypeError, ValueError) as err:
        raise LinkError(
            f"{url} is not a world document (missing or bad {err}): is that port the bridge's?"
        ) from None
    if not all(math.isfinite(v) for v in (*goal, *car)):
        raise LinkError(f"{url} has a non-finite goal or car position: restart the bridge")
    return WorldInfo(goal, car, origin, url)


def origin_offset_m(a: GeoOrigin, b: GeoOrigin) -> float:
    """Horizontal distance between two origins in metres."""
    return math.hypot(*a.to_local(b.lat, b.lon))
