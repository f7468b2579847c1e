"""Safety watchdog logic (no threads): decides whether commands may reach the motors right now.

Planner stalls recover by themselves when commands come again. Link loss, faults and
geofence breaches latch: driving resumes only after the link has been healthy for
`resume_healthy_s` and the control loop calls `resume()` (geofence never resumes). A link loss
before the first command (the vehicle stalled while the link was still starting) is cleared by
`clear_before_driving()` on the same condition, so a run never starts latched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

OK = "ok"
WAITING = "waiting_for_command"
PLANNER_STALE = "planner_stale"
LINK_LOST = "link_lost"
AWAITING_RESUME = "awaiting_resume"
FAULT = "fault"
GEOFENCE = "geofence"
STOPPED = "stopped"


@dataclass(frozen=True)
class WatchdogState:
    """Outcome of one watchdog evaluation."""

    state: str
    drive_allowed: bool
    can_resume: bool
    reason: str | None
    link_healthy: bool


class Watchdog:
    """Tracks planner and heartbeat deadlines plus latched faults; times are monotonic seconds."""

    def __init__(
        self, planner_deadline_s: float = 0.5, heartbeat_timeout_s: float = 1.0, resume_healthy_s: float = 2.0
    ) -> None:
        self.planner_deadline_s = float(planner_deadline_s)
        self.heartbeat_timeout_s = float(heartbeat_timeout_s)
        self.resume_healthy_s = float(resume_healthy_s)
        self.last_command: float | None = None
        self.last_heartbeat: float | None = None
        self.healthy_since: float | None = None
        self.latched: str | None = None
        self.latched_detail: str | None = None
        self.trips = 0
        self.stopped = False

    def heartbeat(self, now: float) -> None:
        """Record a vehicle heartbeat."""
        if self.healthy_since is None or (
            self.last_heartbeat is not None and now - self.last_heartbeat > self.heartbeat_timeout_s
        ):
            self.healthy_since = now
        self.last_heartbeat = now

    def command(self, now: float) -> None:
        """Record a fresh planner command."""
        self.last_command = now

    def fault(self, kind: str, detail: str) -> None:
        """Latch a fault (FAULT or GEOFENCE): neutral until resumed (geofence: until restart)."""
        if self.latched is None:
            self.trips += 1
        if self.latched != GEOFENCE:
            self.latched, self.latched_detail = kind, detail

    def stop(self) -> None:
        """Mark the vehicle stopped: nothing drives any more."""
        self.stopped = True

    def link_healthy(self, now: float) -> bool:
        """True while the last heartbeat is younger than the heartbeat timeout."""
        return self.last_heartbeat is not None and now - self.last_heartbeat <= self.heartbeat_timeout_s

    def evaluate(self, now: float) -> WatchdogState:
        """Current state; latches LINK_LOST the moment the heartbeat deadline passes."""
        healthy = self.link_healthy(now)
        if self.stopped:
            return WatchdogState(STOPPED, False, False, "stopped", healthy)
        if not healthy:
            if self.latched is None:
                self.trips += 1
                self.latched, self.latched_detail = LINK_LOST, self._heartbeat_detail(now)
            self.healthy_since = None
            return WatchdogState(LINK_LOST, False, False, self.latched_detail, healthy)
        if self.latched is not None:
            can = self.latched != GEOFENCE and self._healthy_for(now) >= self.resume_healthy_s
            state = GEOFENCE if self.latched == GEOFENCE else AWAITING_RESUME
            return WatchdogState(state, False, can, f"{self.latched}: {self.latched_detail}", healthy)
        if self.last_command is None:
            return WatchdogState(WAITING, False, False, "no command yet", healthy)
        if now - self.last_command > self.planner_deadline_s:
            return WatchdogState(
                PLANNER_STALE,
                False,
                False,
                f"no planner command for {now - self.last_command:.2f} s",
                healthy,
            )
        return WatchdogState(OK, True, False, None, healthy)

    def resume(self, now: float) -> bool:
        """Clear a latched link loss or fault if the link has been healthy long enough; True on success."""
        if self.latched is None:
            return True
        if self.evaluate(now).can_resume:
            self.latched = self.latched_detail = None
            self.last_command = None  # a fresh command is needed before anything moves
            return True
        return False

    def clear_before_driving(self, now: float) -> bool:
        """Clear a link loss that came and went before any command was sent (nothing drove, so there is nothing to
        resume), once the link has been healthy for resume_healthy_s; True when nothing is latched any more."""
        if self.latched is None:
            return True
        if self.latched != LINK_LOST or self.last_command is not None:
            return False
        return self.resume(now)

    def _healthy_for(self, now: float) -> float:
        return 0.0 if self.healthy_since is None else now - self.healthy_since

    def _heartbeat_detail(self, now: float) -> str:
        if self.last_heartbeat is None:
            return "no vehicle heartbeat"
        age = now - self.last_heartbeat
        return (
            f"vehicle heartbeat lost ({age:.2f} s > {self.heartbeat_timeout_s:.2f} s)"
            if math.isfinite(age)
            else "heartbeat lost"
        )
