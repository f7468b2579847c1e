"""The hybrid planner's last layers: risk-averse risk, the stop rule, the person memory, the backup, the caution."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from offroad_types import EVENT_INDEX
from planner.control.caution import UncertaintyCaution
from planner.control.dynamics import VehicleParams, rk4_step
from planner.control.safety import BackupRecovery, PersonMemory, RiskModel, StopRule
from planner.models.ensemble import Prediction

H = 10


def prediction(collision: list[float], human: list[float] | None = None) -> Prediction:
    """One sequence, M members: per-member constant collision probability and person probability."""
    m = len(collision)
    events = torch.zeros(m, 1, H, 9)
    events[..., EVENT_INDEX["road"]] = 1.0
    if human is not None:
        for i, p in enumerate(human):
            events[i, ..., EVENT_INDEX["human"]] = p
            events[i, ..., EVENT_INDEX["road"]] = 1.0 - p
    coll = torch.tensor(collision, dtype=torch.float32)[:, None, None].expand(m, 1, H).clone()
    zeros = torch.zeros(m, 1, H)
    return Prediction(events, coll, zeros, torch.zeros(m, 1, H, 2), torch.ones(m, 1, H, 2))


def test_risk_is_risk_averse_over_members_and_weighs_people_first():
    agreeing, disagreeing = prediction([0.3] * 5), prediction([0.0, 0.0, 0.0, 0.75, 0.75])
    mean_only, averse = RiskModel(kappa=0.0), RiskModel(kappa=1.0)
    assert mean_only(agreeing).obstacle[0, 0] == pytest.approx(0.3)
    assert mean_only(disagreeing).obstacle[0, 0] == pytest.approx(0.3)  # same mean...
    assert averse(disagreeing).obstacle[0, 0] == pytest.approx(0.3 + np.std([0, 0, 0, 0.75, 0.75]), rel=1e-5)
    assert averse(agreeing).obstacle[0, 0] == pytest.approx(0.3, rel=1e-5)  # ...only the disagreement adds
    assert averse(disagreeing).collision[0, 0] == pytest.approx(0.3), "the stop rule's mean stays the mean"
    person = prediction([0.0] * 5, human=[0.4] * 5)
    weighted = RiskModel(kappa=0.0, person_weight=1.5)(person)
    assert weighted.obstacle[0, 0] == pytest.approx(0.6) and weighted.person[0, 0] == pytest.approx(0.4)
    assert weighted.collision[0, 0] == pytest.approx(0.4), "the stop rule: collision or a person, unweighted"
    assert RiskModel(kappa=5.0)(prediction([0.0, 1.0])).obstacle.max() == 1.0  # clipped to a probability


def test_stop_rule_looks_as_far_as_the_car_needs_to_stop():
    rule = StopRule(
        threshold=0.5, creep_risk=0.35, reaction_s=0.3, brake_decel_mps2=5.0, margin_m=0.3, min_steps=2
    )
    assert rule.stopping_distance(2.0) == pytest.approx(2.0 * 0.3 + 4.0 / 10.0 + 0.3)
    path = np.stack([0.4 * np.arange(1, H + 1), np.zeros(H)], -1)  # 0.4 m a step (2 m/s)
    risk_far = np.zeros(H)
    risk_far[5] = 0.9  # 2.4 m ahead
    assert not rule.decide(2.0, risk_far, path).brake  # beyond 1.3 m: steer, don't brake yet
    assert rule.decide(3.5, risk_far, path).brake  # at 3.5 m/s the car needs 2.5 m: brake
    risk_near = np.zeros(H)
    risk_near[1] = 0.6
    standing = rule.decide(0.0, risk_near, path)
    assert standing.brake and standing.steps == 2  # a standing car still checks its first steps
    assert (
        rule.decide(0.0, risk_far, np.zeros((H, 2))).steps == H
    )  # a plan that does not move: all of it is near
    edging = rule.decide(0.0, np.full(H, 0.45), path)
    assert not edging.brake and edging.creep, "just under the threshold: crawl on, do not stand"
    free = rule.decide(0.0, np.full(H, 0.3), path)
    assert not free.brake and not free.creep


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"threshold": 0.0}, "stop_threshold"),
        ({"threshold": 1.0}, "stop_threshold"),
        ({"brake_decel_mps2": 0.0}, "brake_decel_mps2"),
        ({"brake_decel_mps2": -2.0}, "brake_decel_mps2"),
    ],
)
def test_stop_rule_refuses_bad_settings_by_name(kwargs, key):
    with pytest.raises(ValueError, match=f"planner.safety.{key}"):
        StopRule(**kwargs)


def test_risk_model_refuses_a_negative_kappa():
    with pytest.raises(ValueError, match="planner.safety.kappa must be >= 0"):
        RiskModel(kappa=-0.1)


def test_person_memory_holds_then_fades_and_limits_speed_meanwhile():
    memory = PersonMemory(threshold=0.5, hold_s=2.0, speed_mps=1.2)
    assert memory.speed_limit(0.0) == math.inf
    memory.update(1.0, 0.8)
    assert memory.update(2.0, 0.1) == pytest.approx(0.8)  # a lower risk does not overwrite the memory
    assert memory.speed_limit(2.9) == pytest.approx(1.2 * 0.4)  # 0.8: surer than the threshold, slower
    assert memory.update(3.0, 0.5) == pytest.approx(
        0.8
    )  # still held: the person may still walk into the path
    assert memory.remembered(4.0) == pytest.approx(0.4)  # fading over the second hold
    assert memory.speed_limit(4.0) == math.inf and memory.remembered(5.0) == 0.0
    memory.reset()
    assert memory.remembered(1.5) == 0.0


def test_backup_starts_after_a_blocked_standstill_turns_the_nose_to_the_way_out_and_is_bounded():
    backup = BackupRecovery(stuck_s=1.0, backup_s=1.2, throttle=-0.6, max_tries=2, cooldown_s=1.0)
    assert not backup.update(0.0, 0.0, True, 0.5)
    assert not backup.update(0.6, 1.0, True, 0.5)  # still rolling: not stuck, the clock restarts
    assert not backup.update(0.8, 0.0, True, 0.5)
    assert backup.update(1.8, 0.0, True, 0.5) and backup.backing(2.5) and not backup.backing(3.0)
    assert backup.steer == -1.0  # reversing with the wheel right turns the nose left, toward +0.5
    assert backup.detour_angle(2.5) == 0.0 and backup.detour_angle(3.5) == pytest.approx(math.radians(60))
    assert backup.detour_angle(6.1) == 0.0, (
        "the detour (aim left of the goal) lasts detour_s after the backup"
    )
    assert not backup.update(3.5, 0.0, True, -0.5)  # cooldown after the backup
    assert not backup.update(4.0, 0.0, True, -0.5) and backup.update(5.0, 0.0, True, -0.5)
    assert backup.steer == 1.0 and backup.tries == 2
    assert not backup.update(8.0, 0.0, True, 0.5) and not backup.update(10.0, 0.0, True, 0.5)  # no tries left
    with pytest.raises(ValueError, match="backup_throttle"):
        BackupRecovery(throttle=0.2)
    assert (
        backup.throttle_at(0.0) == -0.6 and backup.throttle_at(-0.6) == 0.0
    )  # backing slowly: it cannot see behind
    waiting = BackupRecovery(stuck_s=1.0, person_wait_s=4.0)
    assert not waiting.update(0.0, 0.0, True, 0.0, person=True) and not waiting.update(
        2.0, 0.0, True, 0.0, person=True
    )
    assert waiting.update(4.0, 0.0, True, 0.0, person=True), "a person walks on: wait longer before backing"


def test_caution_is_calibrated_on_the_checkpoint_quantiles_or_falls_back_and_says_so():
    quantiles = {"levels": [0.5, 0.9, 0.95, 0.99], "event_mi+collision_mi": [[0.01, 0.02, 0.05, 0.1]] * H}
    caution = UncertaintyCaution(weight=0.5, level=0.95, v_max=2.0, v_min=1.0, high_ratio=8.0, steps=3)
    caution.bind(quantiles, ("event_mi", "collision_mi"), H)
    assert caution.calibrated and caution.sigma_ref == pytest.approx(np.full(H, 0.05))
    assert caution.speed_limit(np.full(H, 0.04)) == math.inf
    assert caution.speed_limit(np.full(H, 0.4)) == pytest.approx(1.0)  # 8 x the reference
    middle = caution.speed_limit(np.full(H, 0.05 * math.sqrt(8)))
    assert middle == pytest.approx(1.5)  # log-linear in between
    cost = caution.steering_cost(np.stack([np.full(H, 0.05), np.full(H, 0.1)]))
    assert cost == pytest.approx([0.5 * H, 1.0 * H])  # the path over known ground costs less
    fallback = UncertaintyCaution(fallback_sigma=0.1)
    fallback.bind(None, ("event_mi", "collision_mi"), H)
    assert not fallback.calibrated and fallback.sigma_ref == pytest.approx(np.full(H, 0.1))
    off = UncertaintyCaution(weight=0.0, speed_limit=False)
    assert not off.active and off.speed_limit(np.full(H, 9.0)) == math.inf


def test_the_vehicle_model_brakes_on_a_negative_throttle_and_reverses_once_standing():
    params = VehicleParams()
    theta = params.vector()

    def after(v0: float, duty: float, seconds: float) -> float:
        state = np.array([0.0, 0.0, 0.0, v0, 0.0])
        for _ in range(round(seconds / 0.1)):
            state = rk4_step(state, np.array([0.0, duty]), theta, 0.1, params)
        return float(state[3])

    assert after(2.0, -1.0, 0.2) < after(2.0, 0.0, 0.2) - 0.8  # brake_decel 5 m/s^2 on top of the resistances
    backing = after(0.0, -1.0, 4.0)
    top = params.reverse_fraction * params.Cm1 / params.Cm2
    assert -top < backing < -0.5 * top  # backwards, slower than forward
    assert after(0.0, 0.0, 1.0) == pytest.approx(0.0, abs=1e-6)
