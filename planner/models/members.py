"""One ensemble member: image encoder, per-step action embedding, sequence core, output heads.

The same modules run one member (plain weights, inputs (B, ...)) or all members at once:
with weights stacked to (M, ...) and inputs carrying a leading member axis (M, B, ...),
every `Linear` becomes one batched matmul over members and every other op broadcasts
over the extra axis. The encoder's convs have their own grouped-convolution path
(`ImageEncoder.stacked_forward`). For planning on one image, `ActionDecoder.prepare` runs
the part of the decoder that depends only on the image once and `ActionDecoder.decode`
the rest for N candidate action sequences.
Outputs per future step: 9 event logits, collision logit, bumpiness logit, and a
Gaussian over the normalised planar displacement (mean, bounded log-variance).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast

import torch
import torch.nn as nn
import torch.nn.functional as F

from planner.models.config import ModelConfig

# ATen's CPU softmax along the last axis falls back to a scalar loop for rows shorter than its
# vector width (16 floats with AVX-512), several times slower per row
SOFTMAX_MIN_ROW = 16


def layer_norm(x: torch.Tensor, eps: float) -> torch.Tensor:
    """LayerNorm over the last axis without affine parameters (as the blocks' norms), written
    out: on CPU about twice as fast as the fused kernel for rows of a few dozen features."""
    centred = x - x.mean(-1, keepdim=True)
    return centred * (centred.square().mean(-1, keepdim=True) + eps).rsqrt()


class Linear(nn.Linear):
    """nn.Linear that also accepts member-stacked weights: weight (M, out, in), input (M, ..., in)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Plain F.linear for one member; one baddbmm over members for stacked weights."""
        if self.weight.dim() == 2:
            return F.linear(x, self.weight, self.bias)
        flat = x.reshape(self.weight.shape[0], -1, x.shape[-1])
        if self.bias is None:
            out = torch.bmm(flat, self.weight.transpose(1, 2))
        else:
            out = torch.baddbmm(self.bias.unsqueeze(1), flat, self.weight.transpose(1, 2))
        return out.view(*x.shape[:-1], out.shape[-1])


class ImageEncoder(nn.Module):
    """Small strided conv net (BADGR-like) -> one embedding per image, spatial layout kept."""

    def __init__(self, cfg: ModelConfig) -> None:
        """Conv(5x5, s2) then 3x3 stride-2 convs, each followed by `conv_depth` residual 3x3
        stride-1 convs (x + relu(conv(x))), all with ReLU; flatten; linear to embed_dim.

        The stride-1 convs deepen the image path at a few weights each (the flat projection
        holds most of them); the skip keeps the deeper net as easy to train as the shallow
        one (without it, depth 1 trained visibly slower). No per-image normalisation layer:
        it would erase the absolute colour and brightness that tell water from mud.
        """
        super().__init__()
        layers: list[nn.Module] = []
        channels = 3 * cfg.frames
        for i, out in enumerate(cfg.conv_channels):
            kernel = 5 if i == 0 else 3
            layers += [nn.Conv2d(channels, out, kernel, stride=2, padding=kernel // 2), nn.ReLU()]
            layers += [
                module
                for _ in range(cfg.conv_depth)
                for module in (nn.Conv2d(out, out, 3, padding=1), nn.ReLU())
            ]
            channels = out
        self.conv = nn.Sequential(*layers)
        h, w = cfg.image_size
        for _ in cfg.conv_channels:
            h, w = (h + 1) // 2, (w + 1) // 2
        self.proj = Linear(channels * h * w, cfg.embed_dim * cfg.state_tokens)
        self.speed_scale = cfg.speed_scale
        self.speed = Linear(1, cfg.embed_dim * cfg.state_tokens, bias=False) if cfg.speed_input else None

    def forward(self, image: torch.Tensor, speed: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 3 x frames, h, w) normalised image(s), speed (B,) m/s -> (B, state_tokens * embed_dim)."""
        x = image
        for layer in self.conv:
            if isinstance(layer, nn.Conv2d):
                y = F.relu(layer(x))
                x = x + y if layer.stride == (1, 1) else y  # the stride-1 (conv_depth) convs are residual
        x = self.proj(x.flatten(1))
        if self.speed is not None:
            x = x + self.speed(self._speed_feature(speed, x.shape[0]))
        return F.relu(x)

    def _speed_feature(self, speed: torch.Tensor | None, batch: int) -> torch.Tensor:
        """(B, 1) scaled speed; a model built with speed_input refuses to run without it."""
        if speed is None:
            raise ValueError("this model takes the car's speed as input (speed_input=true); none was given")
        return (torch.as_tensor(speed, dtype=torch.float32).reshape(-1, 1) / self.speed_scale).expand(
            batch, 1
        )

    def stacked_forward(
        self, params: dict[str, torch.Tensor], image: torch.Tensor, speed: torch.Tensor | None = None
    ) -> torch.Tensor:
        """All members at once from weights stacked to (M, ...):
        (B, 3 x frames, h, w) -> (M, B, state_tokens * embed_dim).

        The image is shared, so the first conv is one conv with M x C output channels and the
        others are grouped convs (groups = M); twice as fast as torch.func.vmap, which copies
        the input per member.
        """
        x = image
        members = params["proj.weight"].shape[0]
        convs = [(index, layer) for index, layer in enumerate(self.conv) if isinstance(layer, nn.Conv2d)]
        for n, (index, layer) in enumerate(convs):
            weight, bias = params[f"conv.{index}.weight"], params[f"conv.{index}.bias"]
            y = F.relu(
                F.conv2d(
                    x,
                    weight.flatten(0, 1),
                    bias.flatten(),
                    stride=layer.stride,
                    padding=layer.padding,
                    groups=1 if n == 0 else members,
                )
            )
            x = x + y if layer.stride == (1, 1) else y
        x = x.reshape(x.shape[0], members, -1).transpose(0, 1)  # member m's channels are contiguous
        x = torch.baddbmm(params["proj.bias"].unsqueeze(1), x, params["proj.weight"].transpose(1, 2))
        if self.speed is not None:
            x = x + self._speed_feature(speed, x.shape[1]) * params["speed.weight"].transpose(
                1, 2
            )  # (M, B, 1) * (M, 1, D)
        return F.relu(x)


class SelfAttention(nn.Module):
    """Multi-head self-attention with an additive mask (0 = may attend, -inf = may not)."""

    def __init__(self, dim: int, heads: int) -> None:
        """Fused q/k/v projection and output projection."""
        super().__init__()
        self.heads = heads
        self.qkv = Linear(dim, 3 * dim)
        self.out = Linear(dim, dim)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(..., L, D) -> (..., L, D); `mask` is (L, L)."""
        *lead, length, dim = x.shape
        b = math.prod(lead)
        dh = dim // self.heads
        q, k, v = (
            self.qkv(x)
            .view(b, length, 3, self.heads, dh)
            .permute(2, 0, 3, 1, 4)
            .reshape(3, b * self.heads, length, dh)
        )
        scores = torch.baddbmm(mask, q, k.transpose(-1, -2), alpha=1.0 / math.sqrt(dh))
        out = torch.bmm(scores.softmax(-1), v).view(b, self.heads, length, dh)
        return self.out(out.transpose(1, 2).reshape(*lead, length, dim))

    def keys_values(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Keys (scaled by 1/sqrt(D / heads), as scores use them) and values of the tokens (G, P, D),
        each (G, heads, P, D / heads): what later tokens attend to."""
        groups, length, dim = x.shape
        dh = dim // self.heads
        _, k, v = self.qkv(x).view(groups, length, 3, self.heads, dh).unbind(2)
        return k.transpose(1, 2) / math.sqrt(dh), v.transpose(1, 2).contiguous()

    def attend_cached(
        self, x: torch.Tensor, past: tuple[torch.Tensor, torch.Tensor], mask: torch.Tensor
    ) -> torch.Tensor:
        """N sequences of L tokens (G, N, L, D) attending to P cached tokens that all of them see, and to themselves.

        `past` is `keys_values` of the shared tokens, `mask` (L, L) the additive mask among
        the L tokens. Each query's scores are one row [P shared | L own], padded with -inf
        (weight 0) to at least SOFTMAX_MIN_ROW keys for the fast softmax.
        """
        groups, n, length, dim = x.shape
        dh = dim // self.heads
        shared = past[0].shape[-2]
        qkv = self.qkv(x).view(groups, n, length, 3, self.heads, dh)
        pad = max(SOFTMAX_MIN_ROW - shared - length, 0)
        heads = []
        for h in range(self.heads):
            q, k, v = (qkv[:, :, :, i, h].reshape(groups * n, length, dh) for i in range(3))  # views
            to_past = torch.bmm(q.view(groups, n * length, dh), past[0][:, h].transpose(1, 2))  # (G, N*L, P)
            to_own = torch.baddbmm(mask, q, k.transpose(1, 2), alpha=1.0 / math.sqrt(dh))  # (G*N, L, L)
            padding = to_own.new_full((1, 1, 1), -math.inf).expand(groups * n, length, pad)
            weights = torch.cat([to_past.view(groups * n, length, shared), to_own, padding], -1).softmax(-1)
            out = torch.bmm(weights[..., :shared].reshape(groups, n * length, shared), past[1][:, h])
            heads.append(out.view(groups * n, length, dh).baddbmm_(weights[..., shared : shared + length], v))
        return self.out(torch.cat(heads, -1).view(groups, n, length, dim))


class TransformerBlock(nn.Module):
    """Pre-norm transformer encoder block.

    The norms have no affine parameters: each feeds a linear layer that absorbs them, and
    without per-member norm weights layer_norm stays one fused kernel for all members.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        """Attention and a GELU feed-forward, each with a residual connection."""
        super().__init__()
        self.norm1 = nn.LayerNorm(cfg.embed_dim, elementwise_affine=False)
        self.attn = SelfAttention(cfg.embed_dim, cfg.num_heads)
        self.norm2 = nn.LayerNorm(cfg.embed_dim, elementwise_affine=False)
        self.ff = nn.Sequential(
            Linear(cfg.embed_dim, cfg.ff_dim), nn.GELU(), Linear(cfg.ff_dim, cfg.embed_dim)
        )
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(..., L, D) -> (..., L, D)."""
        x = x + self.drop(self.attn(self.norm1(x), mask))
        return x + self.drop(self.ff(self.norm2(x)))

    def forward_cached(
        self, x: torch.Tensor, past: tuple[torch.Tensor, torch.Tensor], mask: torch.Tensor
    ) -> torch.Tensor:
        """`forward` for the later tokens (G, N, L, D) only, the shared earlier ones (seen by all) given by
        their keys and values."""
        x = x + self.drop(self.attn.attend_cached(layer_norm(x, self.norm1.eps), past, mask))
        return x + self.drop(self.ff(layer_norm(x, self.norm2.eps)))


class TransformerCore(nn.Module):
    """K state tokens from the image, then H action tokens with learned positions; causal by default.

    More than one state token widens the image's path into the sequence (K x embed_dim)
    while every token stays embed_dim wide: K = 4 costs 3 tokens more per candidate, a
    wider embed_dim costs every token quadratically.
    """

    mask: torch.Tensor  # (L, L) additive attention mask, a buffer

    def __init__(self, cfg: ModelConfig) -> None:
        """Blocks plus a final LayerNorm; the mask lets action token j see the image and actions 1..j."""
        super().__init__()
        k = self.state_tokens = cfg.state_tokens
        self.causal = cfg.causal
        self.position = nn.Parameter(torch.randn(cfg.horizon + k, cfg.embed_dim) * 0.02)
        self.blocks = nn.ModuleList(TransformerBlock(cfg) for _ in range(cfg.num_layers))
        self.norm = nn.LayerNorm(cfg.embed_dim, elementwise_affine=False)
        length = cfg.horizon + k
        allowed = torch.ones(length, length, dtype=torch.bool)
        if cfg.causal:
            allowed = allowed.tril()
            allowed[:, :k] = True  # every token sees the whole image
            allowed[:k, k:] = False  # the image tokens never see an action
        mask = torch.zeros(length, length).masked_fill(~allowed, float("-inf"))
        self.register_buffer("mask", mask, persistent=False)

    def forward(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """state (..., K*D), embedded actions (..., H, D) -> per-step features (..., H, D)."""
        tokens = state.unflatten(-1, (self.state_tokens, actions.shape[-1]))
        x = torch.cat([tokens, actions], dim=-2) + self.position.unsqueeze(-3)
        for block in self.blocks:
            x = block(x, self.mask)
        return self.norm(x[..., self.state_tokens :, :])

    def prepare(self, state: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """What `decode` needs of one image's state (G, 1, K*D), G = members (or 1 for one member).

        Causal: the image tokens never attend to actions, so their keys and values in every
        layer are the same for all candidates; they are computed here once (k, v per layer,
        each (G, heads, K, D / heads)). Not causal: the state itself, for the full sequence.
        """
        if not self.causal:
            return (state,)
        k = self.state_tokens
        x = state[:, 0].unflatten(-1, (k, state.shape[-1] // k)) + self.position[..., :k, :]
        past: list[torch.Tensor] = []
        for index, block in enumerate(cast(Sequence[TransformerBlock], self.blocks)):
            past += block.attn.keys_values(block.norm1(x))
            if index + 1 < len(self.blocks):
                x = block(x, self.mask[:k, :k])
        return tuple(past)

    def decode(self, prepared: tuple[torch.Tensor, ...], actions: torch.Tensor) -> torch.Tensor:
        """`forward` from `prepare`'s output for N candidates: embedded actions (G, N, H, D) -> features (G,
        N, H, D)."""
        if not self.causal:
            (state,) = prepared
            return self(state.expand(-1, actions.shape[1], -1), actions)
        k = self.state_tokens
        x = actions + self.position[..., k:, :].unsqueeze(-3)
        for index, block in enumerate(cast(Sequence[TransformerBlock], self.blocks)):
            x = block.forward_cached(x, (prepared[2 * index], prepared[2 * index + 1]), self.mask[k:, k:])
        return layer_norm(x, self.norm.eps)


class LSTMCore(nn.Module):
    """BADGR's core: the image embedding sets the LSTM state, the actions are its inputs."""

    def __init__(self, cfg: ModelConfig) -> None:
        """One LSTM layer per `num_layers`, written out so it runs over stacked members."""
        super().__init__()
        dim = cfg.embed_dim
        # the image embedding is not normalised (its scale carries colour); without this norm
        # its magnitude (~10) saturates the tanh below and the image never reaches the LSTM
        self.norm = nn.LayerNorm(dim * cfg.state_tokens, elementwise_affine=False)
        self.init_state = Linear(dim * cfg.state_tokens, 2 * dim * cfg.num_layers)
        self.inputs = nn.ModuleList(Linear(dim, 4 * dim) for _ in range(cfg.num_layers))
        self.recurrent = nn.ModuleList(Linear(dim, 4 * dim, bias=False) for _ in range(cfg.num_layers))

    def forward(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """state (..., K*D), embedded actions (..., H, D) -> per-step hidden states (..., H, D)."""
        return self.decode(self.prepare(state), actions)

    def prepare(self, state: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The initial (h, c) of every layer from the image state (..., K*D), computed once for all candidates."""
        return torch.tanh(self.init_state(self.norm(state))).chunk(2 * len(self.inputs), dim=-1)

    def decode(self, prepared: tuple[torch.Tensor, ...], actions: torch.Tensor) -> torch.Tensor:
        """Run the layers from `prepare`'s initial states (broadcast over candidates) on embedded actions
        (..., H, D)."""
        x = actions
        for layer, (inp, rec) in enumerate(zip(self.inputs, self.recurrent)):
            h, c = prepared[2 * layer], prepared[2 * layer + 1]
            gates_in = inp(x)  # (..., H, 4D), the input part for all steps at once
            outputs = []
            for t in range(x.shape[-2]):
                i, f, g, o = (gates_in[..., t, :] + rec(h)).chunk(4, dim=-1)
                c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
                h = torch.sigmoid(o) * torch.tanh(c)
                outputs.append(h)
            x = torch.stack(outputs, dim=-2)
        return x


class ActionDecoder(nn.Module):
    """Everything after the image: linear action embedding, sequence core, per-step heads."""

    def __init__(self, cfg: ModelConfig) -> None:
        """Heads output 9 + 1 + 1 + 2 + 2 numbers per step."""
        super().__init__()
        self.cfg = cfg
        self.action_embed = Linear(cfg.action_dim, cfg.embed_dim)
        self.core = TransformerCore(cfg) if cfg.kind == "transformer" else LSTMCore(cfg)
        self.head = Linear(cfg.embed_dim, cfg.num_classes + 6)

    def forward(self, state: torch.Tensor, actions: torch.Tensor) -> dict[str, torch.Tensor]:
        """state (..., D), actions (..., H, 2) -> dict of per-step outputs, each (..., H, ...)."""
        return self.outputs(self.head(self.core(state, self.action_embed(actions))))

    def prepare(self, state: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The part of the decoder that depends only on one image's state (G, 1, K*D) (see the core's `prepare`)."""
        return self.core.prepare(state)

    def decode(self, prepared: tuple[torch.Tensor, ...], actions: torch.Tensor) -> dict[str, torch.Tensor]:
        """`forward` for N candidates (G, N, H, 2) on the image `prepare` was given; outputs (G, N, H, ...)."""
        return self.outputs(self.head(self.core.decode(prepared, self.action_embed(actions))))

    def outputs(self, out: torch.Tensor) -> dict[str, torch.Tensor]:
        """Split the head's (..., H, C + 6) numbers into named outputs, bounding the log-variance."""
        c = self.cfg.num_classes
        span = self.cfg.logvar_max - self.cfg.logvar_min
        return {
            "event_logits": out[..., :c],
            "collision_logit": out[..., c],
            "bumpy_logit": out[..., c + 1],
            "disp_mean": out[..., c + 2 : c + 4],
            # bounded log-variance: cannot explode or collapse, gradient never vanishes abruptly
            "disp_logvar": self.cfg.logvar_min + span * torch.sigmoid(out[..., c + 4 : c + 6]),
        }


class Member(nn.Module):
    """One predictive model: `encoder` (image -> state) and `decoder` (state, actions -> outputs)."""

    def __init__(self, cfg: ModelConfig) -> None:
        """Build encoder and decoder from one config."""
        super().__init__()
        self.encoder = ImageEncoder(cfg)
        self.decoder = ActionDecoder(cfg)

    def forward(
        self, image: torch.Tensor, actions: torch.Tensor, speed: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        """image (B, 3 x frames, h, w) normalised, actions (B, H, 2), speed (B,) -> per-step outputs (B, H, ...)."""
        return self.decoder(self.encoder(image, speed), actions)
