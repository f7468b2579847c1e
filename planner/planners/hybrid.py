"""`planner=hybrid`: the paper's hybrid planner, one control tick at a time.

    Observation -> MHE (state [X, Y, psi, V, phi] and drifting parameters)
                -> steering optimizer (CMA-ES by default) maximising the BADGR reward over the
                   ensemble's mean predictions less the risk-averse obstacle risk and the
                   uncertainty along each candidate, one batched call per generation
                -> throttle NMPC trading speed against the expected collision cost and the
                   ensemble's uncertainty along that steering, under a speed limit that falls with
                   the uncertainty and near a remembered person
                -> stop rule: a predicted obstacle within the stopping distance brakes the car
                -> backup recovery when the car stands blocked
                -> Command (first step of both plans, or the brake, or the backup) and diagnostics

The image is encoded once per tick and reused by every ensemble call of the tick. Any failure
of a stage, non-finite estimate or an overrun of the tick's deadline gives the safe command
(zero throttle, the last steering) and a logged reason, never an exception into the loop.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch

from offroad_types import Command, Observation
from planner.control.caution import UncertaintyCaution
from planner.control.dynamics import VehicleParams, load_dynamics
from planner.control.estimation import Measurement, StateEstimator
from planner.control.optimizers import TrajectoryOptimizer
from planner.control.reward import BadgrReward
from planner.control.safety import BackupRecovery, PersonMemory, RiskModel, StopRule
from planner.control.throttle import NMPCResult, ThrottlePlanner
from planner.models.ensemble import UNCERTAINTY_TERMS, EncodedImage, Prediction
from planner.planners.base import ThrottleTaper
from planner.planners.learned import FRAME_STEP_S, Candidates, EnsemblePlanner, Situation

log = logging.getLogger(__name__)

STANDING_MPS = 0.15  # below this forward speed a brake command would reverse: hold at neutral instead
THROTTLE_DEADBAND = 0.02  # a planned throttle below this is neutral, so the ESC's drag brake holds the car
SIGMA_FLOOR = 1e-4  # nats: the NMPC divides by sigma^2
T = TypeVar("T")


def _stage(name: str, stage: T, base: type[Any]) -> T:
    """A built stage, refused (TypeError naming the config key and the contract) unless it is a `base`.

    `base` is the stage's abstract base (`type[Any]`: mypy takes only a concrete class for a `type[T]`);
    `stage` has its factory's declared type, which the check makes true.
    """
    if not isinstance(stage, base):
        raise TypeError(
            f"planner.{name} must make a {base.__module__}.{base.__name__}, got {type(stage).__name__}"
        )
    return stage


class HybridPlanner(EnsemblePlanner):
    """MHE -> steering optimizer over the ensemble -> uncertainty-aware throttle NMPC."""

    def __init__(
        self,
        checkpoint: str | Path,
        optimizer: Callable[..., TrajectoryOptimizer],
        nmpc: Callable[..., ThrottlePlanner],
        estimator: Callable[..., StateEstimator],
        reward: BadgrReward,
        risk: RiskModel | None = None,
        caution: UncertaintyCaution | None = None,
        stop_rule: StopRule | None = None,
        person_memory: PersonMemory | None = None,
        recovery: BackupRecovery | None = None,
        risk_weight: float = 1.0,
        berth_m: float = 1.0,
        dynamics: str | Path | None = None,
        goal: list[float] | tuple[float, float] | None = None,
        goal_latlon: list[float] | tuple[float, float] | None = None,
        stride: int = 1,
        horizon: int | None = None,
        uncertainty: list[str] | tuple[str, ...] = ("event_mi", "collision_mi"),
        steering_throttle: float = 0.5,
        deadline_s: float | None = 0.15,
        nmpc_reserve_s: float = 0.02,
        taper: ThrottleTaper | Mapping | None = None,
        seed: int = 0,
        threads: int | None = 1,
        device: str = "cpu",
    ) -> None:
        """Build the stages from factories (Hydra `_partial_`) completed here with what they share.

        `seed` seeds the optimizer and the NMPC; `device` is where the ensemble runs
        (planner.models.device: cpu, cuda, cuda:N or auto).
        `dynamics` is a `tools.identify` file (None: the paper's initial parameters). `stride`
        k plans steps of k x 0.2 s (the model's 2x/3x speed); `horizon` must equal the
        checkpoint's (None: take it). `uncertainty` names the Prediction.uncertainty() terms
        summed into the NMPC's sigma. `steering_throttle` is the throttle the steering
        candidates are scored at before any NMPC plan exists (then the last plan, shifted).
        `deadline_s` bounds the tick (None: no bound, as lockstep evaluations use so that their
        results do not depend on the machine); the optimizer gets it less `nmpc_reserve_s`.
        The last layers (planner/control/safety.py, caution.py) are optional: `risk` (None: the
        ensemble mean, kappa 0), `caution`, `stop_rule`, `person_memory`, `recovery` (None: off).
        `risk_weight` weighs the summed risk in the steering cost; a candidate whose predicted path
        passes within `berth_m` of the chosen one lends it its person risk.
        """
        super().__init__(
            checkpoint,
            goal,
            goal_latlon,
            taper,
            threads,
            device,
        )
        if horizon is not None and int(horizon) != self.horizon:
            raise ValueError(
                f"planner.horizon is {horizon} but the checkpoint {checkpoint} predicts {self.horizon} steps"
            )
        if int(stride) not in range(1, self.max_stride + 1):
            raise ValueError(
                f"planner.stride must be in 1..{self.max_stride} (the checkpoint's strides), got {stride}"
            )
        unknown = sorted(set(uncertainty) - set(UNCERTAINTY_TERMS))
        if unknown or not uncertainty:
            raise ValueError(
                f"planner.uncertainty must name some of {list(UNCERTAINTY_TERMS)}, got {list(uncertainty)}"
            )
        if not 0.0 <= float(steering_throttle) <= 1.0:
            raise ValueError(f"planner.steering_throttle must be in [0, 1], got {steering_throttle}")
        if deadline_s is not None and not 0.0 < float(nmpc_reserve_s) < float(deadline_s):
            raise ValueError(
                f"planner needs 0 < nmpc_reserve_s < deadline_s, got {nmpc_reserve_s} and {deadline_s}"
            )
        self.params = load_dynamics(dynamics)[0] if dynamics is not None else VehicleParams()
        self.stride, self.dt = int(stride), FRAME_STEP_S * int(stride)
        self.optimizer = _stage("optimizer", optimizer(seed=int(seed)), TrajectoryOptimizer)
        self.reward = reward
        self.nmpc = _stage(
            "nmpc",
            nmpc(constants=self.params, horizon=self.horizon, dt=self.dt, seed=int(seed)),
            ThrottlePlanner,
        )
        self.estimator = _stage("estimator", estimator(params=self.params, dt=FRAME_STEP_S), StateEstimator)
        self.uncertainty = tuple(uncertainty)
        if not (math.isfinite(risk_weight) and risk_weight >= 0 and berth_m >= 0):
            raise ValueError(
                f"planner.risk_weight and planner.berth_m must be >= 0, got {risk_weight}, {berth_m}"
            )
        self.risk_model = risk if risk is not None else RiskModel(kappa=0.0, person_weight=1.0)
        self.risk_weight, self.berth_m = float(risk_weight), float(berth_m)
        self.caution, self.stop_rule, self.person_memory, self.recovery = (
            caution,
            stop_rule,
            person_memory,
            recovery,
        )
        if self.caution is not None:
            self.caution.bind(
                getattr(self.ensemble, "uncertainty_quantiles", None), self.uncertainty, self.horizon
            )
        self.steering_throttle = float(steering_throttle)
        self.deadline_s = None if deadline_s is None else float(deadline_s)
        self.nmpc_reserve_s = float(nmpc_reserve_s)
        self.reset()

    def reset(self) -> None:
        """Forget plans, estimates and the last command (a new run)."""
        super().reset()
        self.optimizer.reset()
        self.estimator.reset()
        self.nmpc.reset()
        for layer in (self.person_memory, self.recovery):
            if layer is not None:
                layer.reset()
        self.steering = np.zeros(self.horizon)
        self.throttle = np.full(self.horizon, self.steering_throttle)
        self.last_command = Command(0.0, 0.0)

    def plan(self, observation: Observation) -> tuple[Command, dict]:
        """One hybrid tick; every failure ends in the safe command with the reason logged."""
        started = time.perf_counter()
        self.last_candidates = None
        here = self.situation(observation)
        if not isinstance(here, Situation):
            self.last_command = here[0]
            return here
        try:
            command, diagnostics = self._tick(observation, here, started)
        except Exception as exc:  # the control loop must never see a planner exception
            log.warning("hybrid planner: safe command after %s: %s", type(exc).__name__, exc)
            command, diagnostics = self._safe(f"{type(exc).__name__}: {exc}", here, started)
        self.last_command = command
        return command, diagnostics

    def _safe(self, reason: str, here: Situation, started: float, **extra: Any) -> tuple[Command, dict]:
        """Zero throttle and the last steering (a sudden straight wheel is a manoeuvre too)."""
        return Command(self.last_command.steer, 0.0), {
            "status": "safe_stop",
            "reason": reason,
            **here.diagnostics(),
            **extra,
            "time_total_s": time.perf_counter() - started,
        }

    def _tick(self, observation: Observation, here: Situation, started: float) -> tuple[Command, dict]:
        times: dict[str, float] = {}
        clock = time.perf_counter()
        command, now = self.last_command, float(observation.timestamp)
        estimate = self.estimator.update(
            Measurement.from_observation(observation, command.steer, command.throttle)
        )
        times["time_estimator_s"] = time.perf_counter() - clock
        state, theta = np.asarray(estimate.state, dtype=float), np.asarray(estimate.theta, dtype=float)
        if not (np.isfinite(state).all() and np.isfinite(theta).all()):
            return self._safe("non-finite estimate", here, started, estimator_status=estimate.status, **times)
        if self.recovery is not None and self.recovery.backing(now):
            self.steering = np.full(self.horizon, -self.recovery.steer)  # plan on from the way out
            return Command(self.recovery.steer, self.recovery.throttle_at(observation.speed)), {
                "status": "recovering",
                **here.diagnostics(),
                **times,
                "recoveries": self.recovery.tries,
                "time_total_s": time.perf_counter() - started,
            }

        clock = time.perf_counter()
        encoded = self.ensemble.encode(
            observation.image,
            self.earlier_image(observation),
            observation.speed * self.stride / self.max_stride,
        )
        times["time_encode_s"] = time.perf_counter() - clock
        goal_local = self._goal_in_car_frame(here.goal, state)
        detour = 0.0 if self.recovery is None else self.recovery.detour_angle(now)
        if detour:
            cos_d, sin_d = math.cos(detour), math.sin(detour)
            goal_local = np.array(
                [cos_d * goal_local[0] - sin_d * goal_local[1], sin_d * goal_local[0] + cos_d * goal_local[1]]
            )
        throttle_plan = np.r_[self.throttle[1:], self.throttle[-1:]]
        scored: list[
            tuple[np.ndarray, np.ndarray]
        ] = []  # (paths, costs) of every generation, for keep_candidates
        best: dict = {"cost": math.inf}  # what the cheapest candidate so far predicts
        last: dict = {}  # the last generation's paths and risks, for the berth and the way out
        caution = self.caution if self.caution is not None and self.caution.active else None

        def steering_cost(population: np.ndarray) -> np.ndarray:
            prediction = self._predict(encoded, population, np.broadcast_to(throttle_plan, population.shape))
            mean = prediction.mean()
            risk = self.risk_model(prediction)
            sigma = self._sigma(prediction) if caution is not None else None
            cost = -self.reward(mean, goal_local) + self.risk_weight * risk.obstacle.sum(-1)
            if caution is not None and sigma is not None:
                cost = cost + caution.steering_cost(sigma)
            paths = mean["displacement"].numpy()
            i = int(np.argmin(cost))
            if cost[i] < best["cost"]:
                best.update(
                    cost=float(cost[i]),
                    steer=population[i].copy(),
                    risk=risk.obstacle[i],
                    collision=risk.collision[i],
                    obstacle_mean=risk.obstacle_mean[i],
                    person=risk.person[i],
                    displacement=paths[i],
                    sigma=None if sigma is None else sigma[i],
                )
            last.update(population=population, paths=paths, person=risk.person, obstacle=risk.obstacle)
            if self.keep_candidates:
                scored.append((paths, cost))
            return cost

        clock = time.perf_counter()
        budget = (
            None
            if self.deadline_s is None
            else max(self.deadline_s - self.nmpc_reserve_s - (clock - started), 0.0)
        )
        result = self.optimizer.optimize(
            steering_cost, np.r_[self.steering[1:], self.steering[-1:]], budget_s=budget
        )
        times["time_steering_s"] = time.perf_counter() - clock
        steering = np.clip(np.asarray(result.best, dtype=float), -1.0, 1.0)
        person = self._person_near_path(best, last)
        limits = {"caution": math.inf, "person": math.inf}
        if caution is not None:
            limits["caution"] = caution.speed_limit(best["sigma"])
        if self.person_memory is not None:
            self.person_memory.update(now, person)
            limits["person"] = self.person_memory.speed_limit(now)

        asked: list[tuple[np.ndarray, np.ndarray]] = []  # the NMPC's first query: risk by constant throttle

        def query(throttles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            prediction = self._predict(encoded, np.broadcast_to(steering, throttles.shape), throttles)
            sigma, risk = self._sigma(prediction), self.risk_model(prediction).obstacle
            if not asked:
                asked.append((throttles.mean(-1), risk.mean(-1)))
            return sigma, risk

        clock = time.perf_counter()
        speed_limit = min(limits.values())
        speed_plan = self.nmpc.solve(
            state, theta, steering, query, warm_start=throttle_plan, speed_limit=speed_limit
        )
        times["time_nmpc_s"] = time.perf_counter() - clock
        times["time_total_s"] = time.perf_counter() - started
        diagnostics = {
            **here.diagnostics(),
            **times,
            "estimator_status": estimate.status,
            "state": state,
            "theta": theta,
            "steering_iterations": result.iterations,
            "steering_evaluations": result.evaluations,
            "steering_stopped_by": result.stopped_by,
            "reward": -float(result.best_cost),
            "steering_plan": steering,
            "nmpc_status": speed_plan.status,
            "throttle_plan": speed_plan.throttle,
            "speed_plan": speed_plan.speed,
            "sigma_plan": speed_plan.sigma,
            "risk_plan": speed_plan.risk,
            "uncertainty": float(np.mean(speed_plan.sigma)),
            "steering_risk_plan": best["risk"],
            "person_risk": person,
            "speed_limit": speed_limit if math.isfinite(speed_limit) else None,
            "risk_by_throttle": np.stack(asked[0])
            if asked
            else None,  # (2, L): constant throttles, mean risk
            "detour_deg": math.degrees(detour),
            "speed_limited_by": min(limits, key=limits.__getitem__) if math.isfinite(speed_limit) else None,
        }
        if caution is not None:
            diagnostics["sigma_ratio"] = float(np.max(caution.ratio(best["sigma"])[: caution.steps]))
            # an old checkpoint without quantiles: the fallback reference, named in every tick and the summary
            diagnostics["sigma_reference"] = "checkpoint" if caution.calibrated else "fallback"
        if speed_plan.status != "ok":
            return self._safe(f"nmpc {speed_plan.status}", here, started, **diagnostics)
        if self.deadline_s is not None and times["time_total_s"] > self.deadline_s:
            return self._safe(f"deadline {self.deadline_s:.3f} s overrun", here, started, **diagnostics)
        self.steering, self.throttle = steering, np.asarray(speed_plan.throttle, dtype=float)
        if self.keep_candidates:
            self.last_candidates = self._candidates(encoded, scored)
        return self._last_layers(observation, here, now, best, last, speed_plan, diagnostics)

    def _last_layers(
        self,
        observation: Observation,
        here: Situation,
        now: float,
        best: dict,
        last: dict,
        speed_plan: NMPCResult,
        diagnostics: dict,
    ) -> tuple[Command, dict]:
        """The stop rule over the chosen plan, then the backup recovery; else the planned command, shaped."""
        steer = float(self.steering[0])
        blocked, creep = False, False
        if self.stop_rule is not None:
            moving = (
                observation.speed > self.stop_rule.creep_mps
            )  # obstacle events warn early, but also of a tree beside
            risk = np.maximum(best["collision"], best["obstacle_mean"]) if moving else best["collision"]
            decision = self.stop_rule.decide(observation.speed, risk, best["displacement"])
            blocked, creep = decision.brake, decision.creep
            diagnostics.update(
                stop_risk=decision.risk, stop_steps=decision.steps, stop_distance_m=decision.distance_m
            )
        if self.recovery is not None:
            way_out = self._way_out(last)
            person = self.person_memory is not None and self.person_memory.speed_limit(now) < math.inf
            if self.recovery.update(now, observation.speed, blocked, way_out, person):
                diagnostics.update(recoveries=self.recovery.tries, way_out=way_out)
                command = Command(self.recovery.steer, self.recovery.throttle_at(observation.speed))
                return command, {"status": "recovering", **diagnostics}
            diagnostics["recoveries"] = self.recovery.tries
        if blocked:
            brake = -1.0 if observation.speed > STANDING_MPS else 0.0
            return Command(steer, brake), {
                "status": "braking",
                "reason": "predicted obstacle within stopping distance",
                **diagnostics,
            }
        planned = float(self.throttle[0]) if self.throttle[0] >= THROTTLE_DEADBAND else 0.0
        if creep and self.stop_rule is not None and observation.speed >= self.stop_rule.creep_mps:
            planned = 0.0  # a risk just under the brake's: no faster than a crawl
        throttle, status = self.shaped_throttle(planned, observation, here)
        return Command(steer, throttle), {
            "status": "creeping" if creep and status == "driving" else status,
            **diagnostics,
        }

    def _person_near_path(self, best: dict, last: dict) -> float:
        """The largest person risk of the chosen plan or of any last-generation path within berth_m of it."""
        person = float(np.max(best["person"]))
        if self.berth_m > 0 and last:
            gap = np.linalg.norm(last["paths"] - best["displacement"][None], axis=-1).max(-1)
            near = gap <= self.berth_m
            if near.any():
                person = max(person, float(np.max(last["person"][near])))
        return person

    @staticmethod
    def _way_out(last: dict) -> float:
        """Mean steering over the first steps of the last generation's least risky candidate."""
        safest = int(np.argmin(last["obstacle"].sum(-1)))
        return float(np.mean(last["population"][safest][:3]))

    def _candidates(self, encoded: EncodedImage, scored: list[tuple[np.ndarray, np.ndarray]]) -> Candidates:
        """The tick's scored generations and one more ensemble call for what the driven plan predicts."""
        prediction = self._predict(encoded, self.steering[None], self.throttle[None])
        mean = prediction.mean()
        return Candidates(
            np.concatenate([paths for paths, _ in scored]),
            np.concatenate([costs for _, costs in scored]),
            mean["displacement"][0].numpy(),
            mean["event_probs"][0].numpy(),
            mean["collision"][0].numpy(),
            self._sigma(prediction)[0],
        )

    def _predict(self, encoded: EncodedImage, steering: np.ndarray, throttles: np.ndarray) -> Prediction:
        """Ensemble prediction of (P, H) steering and throttle sequences at this planner's stride."""
        features = throttles * self.stride / self.max_stride
        actions = torch.from_numpy(np.stack([steering, features], axis=-1).astype(np.float32))
        return self.ensemble.predict_encoded(encoded, actions)

    def _sigma(self, prediction: Prediction) -> np.ndarray:
        """(P, H) epistemic uncertainty: the configured MI terms summed, floored away from 0."""
        terms = list(prediction.uncertainty(self.uncertainty).values())  # at least one (checked in __init__)
        total = sum(terms[1:], terms[0])
        return np.maximum(total.numpy().astype(np.float64), SIGMA_FLOOR)

    @staticmethod
    def _goal_in_car_frame(goal: tuple[float, float], state: np.ndarray) -> np.ndarray:
        """The goal in the car's frame (x forward, y left) from the estimated pose."""
        dx, dy = goal[0] - state[0], goal[1] - state[1]
        c, s = math.cos(state[2]), math.sin(state[2])
        return np.array([c * dx + s * dy, -s * dx + c * dy])
