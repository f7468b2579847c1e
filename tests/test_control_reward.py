"""The BADGR reward on hand-made predictions whose ranking is known."""

import math

import numpy as np
import pytest
import torch

from offroad_types import EVENT_CLASSES, EVENT_INDEX
from planner.control.reward import BadgrReward, goal_angle
from planner.models.ensemble import Prediction

H = 5
GOAL = np.array([10.0, 0.0])  # straight ahead


def predictions(displacements, collision=0.0, bumpy=0.0, event="grass"):
    """Mean predictions for candidates driving straight along the given unit directions (N, 2)."""
    directions = np.asarray(displacements, dtype=np.float64)
    n = len(directions)
    steps = 0.5 * np.arange(1, H + 1)[None, :, None]
    events = np.zeros((n, H, len(EVENT_CLASSES)))
    events[..., EVENT_INDEX[event]] = 1.0
    return {
        "event_probs": events,
        "collision": np.broadcast_to(collision, (n, H)).astype(np.float64),
        "bumpy": np.broadcast_to(bumpy, (n, H)).astype(np.float64),
        "displacement": steps * directions[:, None, :],
    }


def test_heading_for_the_goal_beats_heading_across_and_away():
    mean = predictions([[1, 0], [0, 1], [-1, 0]])
    reward = BadgrReward(position_weight=1.0)
    terms = reward.terms(mean, GOAL)
    assert np.allclose(terms["position"], [0.0, H / 2, H])  # angle 0, pi/2, pi per step
    r = reward(mean, GOAL)
    assert r[0] > r[1] > r[2]


def test_the_angle_is_between_displacement_and_goal_from_the_current_position():
    """BADGR's angle: between the displacement and the goal vectors, both taken from the current position."""
    assert goal_angle(np.array([[3.0, 3.0]]), np.array([0.0, 5.0]))[0] == pytest.approx(math.pi / 4)
    assert goal_angle(np.array([[1.0, -1.0]]), np.array([1.0, 1.0]))[0] == pytest.approx(math.pi / 2)


def test_a_standing_car_uses_its_heading():
    mean = predictions([[0, 0]] * 3)
    terms = BadgrReward(position_weight=1.0).terms(mean, GOAL)
    assert terms["position"][0] == 0.0
    behind = BadgrReward(position_weight=1.0).terms(mean, np.array([-4.0, 0.0]))["position"]
    left = BadgrReward(position_weight=1.0).terms(mean, np.array([0.0, 4.0]))["position"]
    assert behind[0] == pytest.approx(H) and left[0] == pytest.approx(H / 2)


def test_a_colliding_candidate_is_worst_whatever_its_heading():
    colliding = predictions([[1, 0], [-1, 0]], collision=1.0)
    safe_but_bad = predictions([[-1, 0]], bumpy=1.0)  # heading away over bumps, but no collision
    reward = BadgrReward()
    assert reward(colliding, GOAL).max() < reward(safe_but_bad, GOAL)[0]
    terms = reward.terms(colliding, GOAL)
    assert np.allclose(
        terms["position"], reward.position_weight * H
    )  # a collision makes both terms their worst
    assert np.allclose(terms["bumpiness"], reward.bumpiness_weight * H)


def test_one_step_by_hand():
    mean = predictions([[0, 1]], collision=0.5, bumpy=0.2, event="road")
    reward = BadgrReward(position_weight=1.0, bumpiness_weight=0.5, scored_steps=1)
    # e_coll 0.5; R_pos = 0.5 * (pi/2)/pi + 0.5 = 0.75; R_bum = 0.5 * 0.2 + 0.5 = 0.6; road weight -0.2
    assert reward(mean, GOAL)[0] == pytest.approx(-(0.5 + 0.75 + 0.5 * 0.6 - 0.2))


def test_default_event_weights_prefer_road_over_mud_over_waterhole():
    reward = BadgrReward()
    r = [reward(predictions([[1, 0]], event=e), GOAL)[0] for e in ("road", "mud", "waterhole")]
    assert r[0] > r[1] > r[2]
    assert reward(predictions([[1, 0]], event="human"), GOAL)[0] < r[2]


def test_given_event_weights_replace_the_defaults():
    reward = BadgrReward(event_weights={"mud": 1.0})
    assert reward.terms(predictions([[1, 0]], event="human"), GOAL)["events"][0] == 0.0
    assert reward.terms(predictions([[1, 0]], event="mud"), GOAL)["events"][0] == pytest.approx(H)


def test_the_discount_weighs_early_steps_more():
    mean = predictions([[1, 0], [1, 0]])
    mean["collision"] = np.zeros((2, H))
    mean["collision"][0, 0] = 0.5  # early risk
    mean["collision"][1, -1] = 0.5  # the same risk at the last step
    early, late = BadgrReward(discount=0.9)(mean, GOAL)
    assert early < late
    early, late = BadgrReward(discount=1.0)(mean, GOAL)
    assert early == pytest.approx(late)


def test_scored_steps_ignores_what_comes_after():
    mean = predictions([[1, 0], [1, 0]])
    mean["collision"] = np.zeros((2, H))
    mean["collision"][1, -1] = 1.0
    clear, late_hit = BadgrReward(scored_steps=H - 1)(mean, GOAL)
    assert clear == late_hit
    clear, late_hit = BadgrReward()(mean, GOAL)
    assert late_hit < clear


def test_an_ensembles_mean_prediction_is_scored_as_numpy_would_be():
    """Prediction.mean() gives torch tensors; the reward equals that of the same values in numpy."""
    g = torch.Generator().manual_seed(0)
    m, n = 3, 4
    logits = torch.randn(m, n, H, len(EVENT_CLASSES), generator=g)
    prediction = Prediction(
        logits.softmax(-1),
        torch.rand(m, n, H, generator=g),
        torch.rand(m, n, H, generator=g),
        torch.randn(m, n, H, 2, generator=g).cumsum(2),
        torch.ones(m, n, H, 2),
    )
    mean = prediction.mean()
    reward = BadgrReward(discount=0.95)
    as_numpy = {k: v.numpy().astype(np.float64) for k, v in mean.items()}
    r = reward(mean, GOAL)
    assert r.shape == (n,) and r.dtype == np.float64
    assert np.allclose(r, reward(as_numpy, GOAL))


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"event_weights": {"lava": 1.0, "road": -1.0}}, "lava"),
        ({"discount": 0.0}, "discount"),
        ({"discount": 1.5}, "discount"),
        ({"scored_steps": 0}, "scored_steps"),
        ({"position_weight": math.nan}, "position_weight"),
    ],
)
def test_bad_settings_are_refused_by_name(kwargs, key):
    with pytest.raises(ValueError, match=key):
        BadgrReward(**kwargs)


def test_bad_predictions_are_refused_by_name():
    mean = predictions([[1, 0]])
    with pytest.raises(ValueError, match="scored_steps"):
        BadgrReward(scored_steps=H + 1)(mean, GOAL)
    with pytest.raises(ValueError, match="event_probs"):
        BadgrReward()({**mean, "event_probs": mean["event_probs"][..., :4]}, GOAL)
    with pytest.raises(ValueError, match="goal_xy"):
        BadgrReward()(mean, np.zeros(3))
    with pytest.raises(ValueError, match="collision"):
        BadgrReward()({**mean, "collision": np.zeros(H)}, GOAL)
