"""`vehicle=sim`: the PyBullet racecar in-process, behind the same Vehicle interface as the real car.

The only vehicle_link module that imports `sim`. The simulation is lockstep: each accepted
`command()` advances it by one control period, so the loop's pace never changes what happens.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

from config_settings import plain
from offroad_types import NEUTRAL, GeoOrigin, Observation
from vehicle_link.base import Vehicle, VehicleStatus
from vehicle_link.limits import CommandGate

if TYPE_CHECKING:
    from sim.simulator import OffroadSim, SimStep


class SimVehicle(Vehicle):
    """OffroadSim episode driven through the Vehicle interface; refused commands step it at neutral."""

    lockstep = True  # every command() steps the sim one control period; its timestamps are simulated time

    def __init__(
        self,
        world: str = "default",
        world_seed: int = 0,
        episode_seed: int = 0,
        throttle_cap: float = 1.0,
        sim_overrides: dict[str, Any] | None = None,
        bumper: bool = False,
    ) -> None:
        if not isinstance(bumper, bool):
            raise ValueError(f"bumper={bumper!r}: must be true or false")
        self.world, self.world_seed, self.episode_seed = world, int(world_seed), int(episode_seed)
        self.bumper = bumper
        self.sim_overrides = plain(sim_overrides) or {}
        self.gate = CommandGate(throttle_cap)
        self.sim: OffroadSim | None = None
        self._step: SimStep | None = None
        self._stopped = False
        self.steps = 0

    def start(self) -> None:
        """Build the sim and reset the episode."""
        from sim import make_sim

        self.sim = sim = make_sim(world=self.world, **self.sim_overrides)
        self._step = self._with_window(
            sim.reset(world_seed=self.world_seed, episode_seed=self.episode_seed), 0
        )
        self.origin = GeoOrigin(**plain(sim.cfg.sensors.gps.origin))

    def observe(self) -> Observation:
        """Observation of the latest step (rendered at that step: image_age 0), with the step's IMU window.

        extras gain the sim's own window stats of the step: `imu_vertical_rms` (its bumpiness label, the
        RMS of the world-vertical acceleration over the physics sub-steps), `imu_samples` (the sub-steps;
        0 at the reset frame), `telemetry_time` (the step's time) and `z` (the car's height, m). With bumper=true,
        `bumper` is whether the chassis touched an obstacle during the step (the sim's collision), as a bumper switch
        on the car would report it; the contact then does not end the episode (a real car drives on).
        """
        return self._running()[1].observation

    def _running(self) -> tuple[OffroadSim, SimStep]:
        """The sim and its latest step; RuntimeError before start() or after close()."""
        if self.sim is None or self._step is None:
            raise RuntimeError("the sim vehicle is not running: call start() first")
        return self.sim, self._step

    def _with_window(self, step: SimStep, samples: int) -> SimStep:
        """The step with its IMU-window extras and, with a bumper, the switch (see observe)."""
        obs = step.observation
        obs.extras.update(
            imu_vertical_rms=float(step.labels.bumpiness) if samples else float("nan"),
            imu_samples=samples,
            telemetry_time=obs.timestamp,
            z=float(step.pose[3]),
        )
        if self.bumper:
            obs.extras["bumper"] = bool(step.labels.collision)
            if (
                step.end_reason == "collision"
            ):  # the sim's other ends still apply while the car touches the obstacle
                sim = self._running()[0]
                reason = sim.end_reason(sim.car_state(), step.labels, collision_ends=False)
                step = replace(step, done=reason is not None, end_reason=reason)
        return step

    def command(self, steer: float, throttle: float) -> bool:
        """Advance one control period with the (clamped) command, or at neutral when refused."""
        sim, step = self._running()
        if self._stopped or step.done:
            return False
        cmd = self.gate.check(steer, throttle)
        self._step = self._with_window(sim.step(NEUTRAL if cmd is None else cmd), sim.substeps)
        self.steps += 1
        return cmd is not None

    def status(self) -> VehicleStatus:
        """Always linked; done when the episode ended (collision, flip, goal, ...); a collision names what was hit."""
        step = self._step
        done = step is not None and step.done
        state = "stopped" if self._stopped else ("done" if done else "ok")
        return VehicleStatus(
            connected=self.sim is not None,
            armed=not self._stopped,
            mode="SIM",
            link_healthy=True,
            watchdog=state,
            drive_allowed=state == "ok",
            reason=f"hit {step.hit}" if step is not None and done and step.hit else None,
            heartbeat_age=0.0,
            refused_commands=self.gate.refused,
            clamped_commands=self.gate.clamped,
            done=done,
            end_reason=step.end_reason if step is not None and done else None,
            contact=step.contact if step is not None and done else None,
        )

    def stop(self) -> None:
        """No further steps are taken."""
        self._stopped = True

    def close(self) -> None:
        """Release the PyBullet client."""
        self.stop()
        if self.sim is not None:
            self.sim.close()
            self.sim = None
