"""The planning fast path: `encode` once, `predict_encoded` per candidate batch, equal to the plain path."""

from pathlib import Path

import numpy as np
import pytest
import torch

from planner.models.checkpoint import load_checkpoint
from planner.models.config import ModelConfig
from planner.models.ensemble import Ensemble, Prediction
from planner.models.images import to_model_input
from planner.models.members import Member
from tools.bench_suites import models as bench_models

torch.set_num_threads(2)
SMALL = dict(image_size=(24, 40), conv_channels=(8, 16, 16))
SHIPPED = Path(__file__).resolve().parents[1] / "models" / "transformer_h10.pt"
FIELDS = ("event_probs", "collision", "bumpy", "disp_mean", "disp_var")


def camera(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (72, 128, 3), dtype=np.uint8)


def plain(ens: Ensemble, image: np.ndarray, actions: torch.Tensor, previous=None, speed=None) -> Prediction:
    """The full-sequence path (`forward`, as training runs it) on the same inputs as `predict`."""
    frames = [image] + ([previous] if ens.cfg.frames == 2 else [])
    images = torch.cat([to_model_input(f, ens.cfg.image_size) for f in frames])[None]
    return ens.predict_batch(images, actions, None if speed is None else torch.tensor([speed]))


def assert_same(a: Prediction, b: Prediction) -> None:
    for name in FIELDS:
        torch.testing.assert_close(getattr(a, name), getattr(b, name), rtol=1e-5, atol=1e-5, msg=name)


@pytest.mark.parametrize("kind", ["transformer", "lstm"])
@pytest.mark.parametrize("frames,speed_input", [(1, False), (2, False), (1, True), (2, True)])
@pytest.mark.parametrize("state_tokens", [1, 4])
def test_predict_through_the_encoded_image_equals_the_plain_path(kind, frames, speed_input, state_tokens):
    cfg = ModelConfig(
        kind=kind, horizon=7, frames=frames, speed_input=speed_input, state_tokens=state_tokens, **SMALL
    )
    ens = Ensemble(cfg, size=3, seed=2).eval()
    image, previous = camera(0), camera(1) if frames == 2 else None
    speed = 0.6 if speed_input else None
    actions = torch.rand(9, 7, 2, generator=torch.Generator().manual_seed(0))
    expected = plain(ens, image, actions, previous, speed)
    encoded = ens.encode(image, previous, speed)
    assert_same(ens.predict_encoded(encoded, actions), expected)
    assert_same(ens.predict(image, actions, previous, speed), expected)


def test_the_shipped_checkpoint_predicts_as_the_plain_path():
    ens, _ = load_checkpoint(SHIPPED)
    actions = torch.from_numpy(
        np.random.default_rng(3).uniform([-1, 0], [1, 1], (64, ens.cfg.horizon, 2))
    ).float()
    assert_same(ens.predict(camera(2), actions), plain(ens, camera(2), actions))


def test_causal_transformer_caches_every_layers_image_keys_and_values_once():
    cfg = ModelConfig(horizon=6, state_tokens=4, num_layers=3, **SMALL)
    ens = Ensemble(cfg, size=2, seed=1).eval()
    encoded = ens.encode(camera(0))
    heads, dh = cfg.num_heads, cfg.embed_dim // cfg.num_heads
    assert [tuple(t.shape) for t in encoded.prepared] == [(2, heads, 4, dh)] * (2 * cfg.num_layers)
    # one encoding serves batches of any size, and is not changed by them
    before = [t.clone() for t in encoded.prepared]
    gen = torch.Generator().manual_seed(1)
    few, many = torch.rand(3, 6, 2, generator=gen), torch.rand(40, 6, 2, generator=gen)
    assert_same(ens.predict_encoded(encoded, few), plain(ens, camera(0), few))
    assert_same(ens.predict_encoded(encoded, many), plain(ens, camera(0), many))
    assert all(torch.equal(a, b) for a, b in zip(before, encoded.prepared))


def test_a_non_causal_transformer_falls_back_to_the_full_sequence():
    ens = Ensemble(ModelConfig(horizon=6, causal=False, state_tokens=2, **SMALL), size=2, seed=1).eval()
    encoded = ens.encode(camera(0))
    assert len(encoded.prepared) == 1 and torch.equal(encoded.prepared[0], encoded.embedding)
    actions = torch.rand(5, 6, 2, generator=torch.Generator().manual_seed(2))
    assert_same(ens.predict_encoded(encoded, actions), plain(ens, camera(0), actions))


@pytest.mark.parametrize("kind", ["transformer", "lstm"])
def test_one_member_with_plain_weights_decodes_the_same_way(kind):
    torch.manual_seed(0)
    member = Member(ModelConfig(kind=kind, horizon=5, state_tokens=4, **SMALL)).eval()
    state = member.encoder(torch.rand(1, 3, 24, 40))
    actions = torch.rand(6, 5, 2)
    with torch.no_grad():
        full = member.decoder(state.expand(6, -1), actions)
        split = member.decoder.decode(
            member.decoder.prepare(state[None]), actions[None]
        )  # a group of one member
    for name in full:
        torch.testing.assert_close(split[name][0], full[name], rtol=1e-5, atol=1e-5)


def test_the_stacked_members_train_and_load_the_ensembles_own_weights():
    cfg = ModelConfig(horizon=5, **SMALL)
    ens, other = Ensemble(cfg, size=2, seed=1), Ensemble(cfg, size=2, seed=7).eval()
    out = ens(torch.rand(3, 3, 24, 40), torch.rand(3, 5, 2))
    sum(v.sum() for v in out.values()).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in ens.weights)
    ens.load_stacked_state(other.stacked_state())
    actions = torch.rand(4, 5, 2, generator=torch.Generator().manual_seed(3))
    assert_same(ens.eval().predict(camera(0), actions), other.predict(camera(0), actions))


def test_predict_encoded_rejects_actions_of_another_horizon():
    ens = Ensemble(ModelConfig(horizon=5, **SMALL), size=2).eval()
    with pytest.raises(ValueError, match="actions must be"):
        ens.predict_encoded(ens.encode(camera(0)), torch.rand(4, 6, 2))


@pytest.mark.slow
def test_the_bench_suite_reports_the_fast_path_rows():
    rows = bench_models.run(
        {
            "kinds": [],
            "members": 2,
            "repeats": 1,
            "rounds": 1,
            "threads": 2,
            "fast_path": {"horizons": [10, 6], "candidates": [4, 8], "threads": [1], "matmul_size": 64},
        }
    )
    by_name = {r["name"]: r for r in rows}
    for h in (10, 6):
        prefix = f"fast_path/H{h}/threads1"
        for n in (4, 8):
            plain, cached = (
                by_name[f"{prefix}/plain_predict/N{n}"],
                by_name[f"{prefix}/encode_and_predict_encoded/N{n}"],
            )
            assert by_name[f"{prefix}/cache_speedup/N{n}"]["value"] == plain["value"] / cached["value"]
        flops = [by_name[f"{prefix}/predict_encoded_flop_rate/N{n}"]["mflop_per_call"] for n in (4, 8)]
        assert flops[1] == pytest.approx(
            2 * flops[0], rel=1e-6
        )  # the decoder's work is linear in the candidates
        assert f"{prefix}/encode" in by_name and f"{prefix}/attention_sdpa_vs_cached/N8" in by_name
    assert "H10 checkpoint" in by_name["fast_path/H10/threads1/encode"]["setup"]
    assert not any("compile" in name for name in by_name)
    assert all(np.isfinite(r["value"]) and r["value"] > 0 for r in rows)
    assert torch.get_num_threads() == 2
