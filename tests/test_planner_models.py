"""Members and the batched ensemble: shapes, causality, bounded variance, equivalence with a loop."""

import numpy as np
import pytest
import torch

from planner.models.config import ModelConfig
from planner.models.ensemble import Ensemble
from planner.models.images import to_model_input

torch.set_num_threads(2)
SMALL = dict(image_size=(24, 40), conv_channels=(8, 16, 16))


@pytest.mark.parametrize("kind", ["transformer", "lstm"])
@pytest.mark.parametrize("horizon", [10, 20, 40])
def test_output_shapes(kind, horizon):
    ens = Ensemble(ModelConfig(kind=kind, horizon=horizon, **SMALL), size=3)
    out = ens(torch.rand(4, 3, 24, 40), torch.rand(4, horizon, 2))
    assert out["event_logits"].shape == (3, 4, horizon, 9)
    assert out["collision_logit"].shape == out["bumpy_logit"].shape == (3, 4, horizon)
    assert out["disp_mean"].shape == out["disp_logvar"].shape == (3, 4, horizon, 2)


@pytest.mark.parametrize("kind,causal", [("transformer", True), ("lstm", True), ("transformer", False)])
def test_step_t_sees_only_actions_up_to_t_when_causal(kind, causal):
    ens = Ensemble(ModelConfig(kind=kind, horizon=10, causal=causal, **SMALL), size=2).eval()
    image = torch.rand(1, 3, 24, 40)
    actions = torch.rand(1, 10, 2)
    changed = actions.clone()
    changed[:, 6] = torch.tensor([-1.0, 0.0])
    with torch.no_grad():
        a, b = ens(image, actions)["event_logits"], ens(image, changed)["event_logits"]
    earlier_same = torch.allclose(a[:, :, :6], b[:, :, :6], atol=1e-6)
    assert earlier_same == causal
    assert not torch.allclose(a[:, :, 6:], b[:, :, 6:])


def test_log_variance_stays_inside_its_bounds():
    cfg = ModelConfig(horizon=5, **SMALL)
    ens = Ensemble(cfg, size=2)
    with torch.no_grad():
        for p in ens.weights:
            p.mul_(50.0)
        out = ens(torch.rand(3, 3, 24, 40) * 100, torch.rand(3, 5, 2) * 100)
    assert torch.isfinite(out["disp_logvar"]).all()
    assert out["disp_logvar"].min() >= cfg.logvar_min and out["disp_logvar"].max() <= cfg.logvar_max


@pytest.mark.parametrize("conv_depth", [0, 2])
def test_batched_predict_equals_a_loop_over_members_and_candidates(conv_depth):
    ens = Ensemble(ModelConfig(horizon=8, conv_depth=conv_depth, **SMALL), size=4, seed=3).eval()
    image = np.random.default_rng(0).integers(0, 256, (72, 128, 3), dtype=np.uint8)
    actions = torch.rand(6, 8, 2)
    pred = ens.predict(image, actions)
    x = (to_model_input(image, (24, 40))[None] - ens.image_mean) / ens.image_std
    with torch.no_grad():
        for m, member in enumerate(ens.unstack()):
            for c in range(6):
                out = member(x, actions[c : c + 1])
                assert torch.allclose(pred.event_probs[m, c], out["event_logits"][0].softmax(-1), atol=1e-5)
                assert torch.allclose(pred.disp_mean[m, c], out["disp_mean"][0] * ens.disp_scale, atol=1e-5)
                assert torch.allclose(pred.collision[m, c], out["collision_logit"][0].sigmoid(), atol=1e-5)


def test_two_frame_speed_model_batched_predict_equals_a_loop_and_uses_both_inputs():
    ens = Ensemble(ModelConfig(horizon=6, frames=2, speed_input=True, **SMALL), size=3, seed=2).eval()
    rng = np.random.default_rng(2)
    image, earlier = rng.integers(0, 256, (2, 72, 128, 3), dtype=np.uint8)
    actions = torch.rand(4, 6, 2)
    pred = ens.predict(image, actions, previous_image=earlier, speed=0.7)
    stacked = torch.cat([to_model_input(image, (24, 40)), to_model_input(earlier, (24, 40))])[None]
    x = (stacked - ens.image_mean.repeat(2, 1, 1)) / ens.image_std.repeat(2, 1, 1)
    with torch.no_grad():
        for m, member in enumerate(ens.unstack()):
            for c in range(4):
                out = member(x, actions[c : c + 1], torch.tensor([0.7]))
                assert torch.allclose(pred.event_probs[m, c], out["event_logits"][0].softmax(-1), atol=1e-5)
    # the speed and the earlier frame both change the prediction
    assert not torch.allclose(pred.event_probs, ens.predict(image, actions, earlier, speed=2.0).event_probs)
    assert not torch.allclose(pred.event_probs, ens.predict(image, actions, image, speed=0.7).event_probs)
    with pytest.raises(ValueError, match="previous step's image"):
        ens.predict(image, actions, speed=0.7)
    with pytest.raises(ValueError, match="speed"):
        ens.predict(image, actions, previous_image=earlier)
    with pytest.raises(ValueError, match="6 channels"):
        ens(torch.rand(1, 3, 24, 40), actions, torch.tensor([0.7]))
    with pytest.raises(ValueError, match="frame_gap_steps"):
        ModelConfig(frames=2, frame_gap_steps=0)


def test_a_batch_of_camera_frames_gives_each_frame_its_own_prediction():
    # uint8 frames come out of the resize channels-last: the encoder must not assume contiguity
    ens = Ensemble(ModelConfig(horizon=8, **SMALL), size=3, seed=1).eval()
    frames = np.random.default_rng(1).integers(0, 256, (5, 72, 128, 3), dtype=np.uint8)
    actions = torch.rand(5, 8, 2)
    batched = ens.predict_batch(to_model_input(frames, (24, 40)), actions)
    for i in range(5):
        single = ens.predict(frames[i], actions[i : i + 1])
        assert torch.allclose(batched.event_probs[:, i], single.event_probs[:, 0], atol=1e-5)


def test_members_are_independent_and_image_is_encoded_once_per_member():
    ens = Ensemble(ModelConfig(horizon=8, **SMALL), size=5).eval()
    seen = []
    encode = ens.base.encoder.stacked_forward

    def recording(params, image, speed=None):
        out = encode(params, image, speed)
        seen.append((tuple(image.shape), tuple(out.shape)))
        return out

    ens.base.encoder.stacked_forward = recording
    pred = ens.predict(np.zeros((72, 128, 3), np.uint8), torch.rand(64, 8, 2))
    # one encoder call on one image for all 5 members, shared by the 64 candidates
    assert seen == [((1, 3, 24, 40), (5, 1, 32))]
    probs = pred.event_probs[:, 0]
    assert all(not torch.allclose(probs[0], probs[m]) for m in range(1, 5))
    assert (pred.uncertainty()["event_mi"] > 0).all()


def test_same_seed_same_weights_other_seed_other_weights():
    a = Ensemble(ModelConfig(horizon=5, **SMALL), size=2, seed=1).stacked_state()
    b = Ensemble(ModelConfig(horizon=5, **SMALL), size=2, seed=1).stacked_state()
    c = Ensemble(ModelConfig(horizon=5, **SMALL), size=2, seed=2).stacked_state()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_predict_rejects_wrong_action_shape():
    ens = Ensemble(ModelConfig(horizon=5, **SMALL), size=2)
    with pytest.raises(ValueError, match="actions must be"):
        ens.predict(np.zeros((72, 128, 3), np.uint8), torch.rand(4, 6, 2))


def test_lstm_initial_state_depends_on_the_embedding_direction_not_its_magnitude():
    """Image embeddings are unnormalised (about 10 in magnitude on trained sim models); an
    un-normalised tanh initial state saturated on them and the LSTM stopped seeing the image."""
    from planner.models.members import ActionDecoder

    torch.manual_seed(0)
    decoder = ActionDecoder(ModelConfig(kind="lstm", horizon=5))
    state = torch.randn(16, decoder.cfg.embed_dim)
    actions = torch.full((16, 5, 2), 0.5)
    small, large = decoder(state, actions)["event_logits"], decoder(40.0 * state, actions)["event_logits"]
    assert torch.allclose(small, large, atol=1e-4)
    assert small[:, 0].std(dim=0).mean() > 0.01  # and different images still give different outputs


def test_state_tokens_widen_the_image_path_and_keep_the_causal_mask():
    cfg = ModelConfig(horizon=6, state_tokens=4, **SMALL)
    ens = Ensemble(cfg, size=2, seed=0).eval()
    image, actions = torch.rand(1, 3, 24, 40), torch.rand(1, 6, 2)
    later = actions.clone()
    later[:, 3:] += 1.0
    with torch.no_grad():
        a, b = ens(image, actions), ens(image, later)
        other_image = ens(torch.rand(1, 3, 24, 40), actions)
    assert torch.equal(a["event_logits"][:, :, :3], b["event_logits"][:, :, :3])
    assert not torch.allclose(a["event_logits"][:, :, 3:], b["event_logits"][:, :, 3:])
    assert not torch.allclose(a["event_logits"][:, :, 0], other_image["event_logits"][:, :, 0])
    assert ens.base.encoder.proj.out_features == 4 * cfg.embed_dim


def test_conv_depth_deepens_the_encoder_and_keeps_the_feature_map():
    shallow = Ensemble(ModelConfig(horizon=6, **SMALL), size=3, seed=5)
    deep = Ensemble(ModelConfig(horizon=6, conv_depth=2, **SMALL), size=3, seed=5)
    convs = [m for m in deep.base.encoder.conv if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == 3 * len(SMALL["conv_channels"])
    assert [c.stride[0] for c in convs] == [2, 1, 1] * len(SMALL["conv_channels"])
    assert (
        deep.base.encoder.proj.in_features == shallow.base.encoder.proj.in_features
    )  # same feature map size


def test_conv_depth_blocks_are_residual_so_zeroed_ones_leave_the_shallow_encoder():
    shallow = Ensemble(ModelConfig(horizon=6, **SMALL), size=2, seed=5).eval()
    deep = Ensemble(ModelConfig(horizon=6, conv_depth=1, **SMALL), size=2, seed=5).eval()
    strided = [m for m in shallow.base.encoder.conv if isinstance(m, torch.nn.Conv2d)]
    with torch.no_grad():
        for conv in deep.base.encoder.conv:
            if isinstance(conv, torch.nn.Conv2d):
                conv.weight.zero_(), conv.bias.zero_()
                if conv.stride == (2, 2):
                    source = strided.pop(0)
                    conv.weight.copy_(source.weight), conv.bias.copy_(source.bias)
        deep.base.encoder.proj.load_state_dict(shallow.base.encoder.proj.state_dict())
        image = torch.rand(3, 3, 24, 40)
        assert torch.allclose(deep.base.encoder(image), shallow.base.encoder(image), atol=1e-6)


def test_negative_conv_depth_is_refused():
    with pytest.raises(ValueError, match="conv_depth"):
        ModelConfig(conv_depth=-1)
