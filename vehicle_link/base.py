"""The Vehicle interface every backend (sim, MAVLink, SITL) implements, and the status it reports."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, field

from offroad_types import GeoOrigin, Observation


@dataclass
class VehicleStatus:
    """Snapshot of link and safety state; ages in seconds (inf = never seen)."""

    connected: bool
    armed: bool
    mode: str
    link_healthy: bool
    watchdog: str
    drive_allowed: bool
    can_resume: bool = False
    reason: str | None = None
    heartbeat_age: float = float("inf")
    message_ages: dict[str, float] = field(default_factory=dict)
    refused_commands: int = 0
    clamped_commands: int = 0
    watchdog_trips: int = 0
    done: bool = False
    end_reason: str | None = None
    contact: dict | None = (
        None  # how a collision happened, where the vehicle can tell (the sim: sim.simulator.contact_record)
    )

    def as_dict(self) -> dict:
        """JSON-ready dict (infinite ages become None)."""
        out = asdict(self)
        out["heartbeat_age"] = _finite(self.heartbeat_age)
        out["message_ages"] = {k: _finite(v) for k, v in self.message_ages.items()}
        return out


def _finite(value: float) -> float | None:
    return None if value == float("inf") else round(value, 4)


class Vehicle(ABC):
    """A car the control loop drives: start, observe, command, stop, close.

    `command()` takes steer in [-1, 1] (positive = left) and throttle in [-1, 1] (negative brakes, then
    reverses); anything else is clamped or, when not finite, refused and counted. A vehicle never moves unless
    it has a fresh command and its watchdog allows it.
    """

    origin: GeoOrigin | None = None
    # True when the vehicle's time moves only as it is commanded (the in-process sim: each command() steps it one
    # control period, its observations carry its own clock); the drive loop then runs on that clock, not the wall's.
    # False (the default) for anything that runs in real time: a car, ArduPilot SITL.
    lockstep: bool = False

    @abstractmethod
    def start(self) -> None:
        """Connect and get ready to drive (arming only where the config says so)."""

    @abstractmethod
    def observe(self) -> Observation:
        """Newest observation in local ENU."""

    @abstractmethod
    def command(self, steer: float, throttle: float) -> bool:
        """Send a drive command; False when it was refused or the watchdog holds the car at neutral."""

    @abstractmethod
    def status(self) -> VehicleStatus:
        """Current link and safety state."""

    @abstractmethod
    def stop(self) -> None:
        """Safe state: neutral, controls released, disarmed if this link armed it."""

    @abstractmethod
    def close(self) -> None:
        """Stop (if not yet) and release every resource; threads end."""

    def resume(self) -> bool:
        """Ask to drive again after a latched watchdog trip; True when allowed."""
        return True

    def __enter__(self) -> Vehicle:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
