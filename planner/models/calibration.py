"""Post-hoc calibration of an ensemble's event, collision and bumpiness heads, and the in-distribution
quantiles of its epistemic uncertainty (what a planner thresholds).

Per prediction step h: the event logits of every member are divided by a temperature T_h
(softmax(z / T_h)); the collision and bumpiness logits go through Platt scaling,
sigmoid(a_h z + b_h) with a_h > 0. The map is applied to each member's logits before the
ensemble mean, so the mean probability and the mutual information are computed from the same
calibrated member distributions. The parameters are fitted by minimising the negative
log-likelihood of the ensemble-mean probability (what the planner reads) on held-out windows.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import torch

from planner.models.inductor_cache import use_private_inductor_cache

QUANTILE_LEVELS = (0.5, 0.9, 0.95, 0.99)
UNCERTAINTY_TERMS = ("event_mi", "collision_mi", "bumpy_mi", "kl_paide", "bhattacharyya_paide")
SUM_TERM = "event_mi+collision_mi"
MODES = ("calibrated", "uncalibrated")  # the quantiles of each: a planner may run either
FORMAT = "offroad-calibration"
VERSION = 1
PARAMETERS = ("event_temperature", "collision_scale", "collision_bias", "bumpy_scale", "bumpy_bias")
REGULARISATION = 1e-4  # pull toward the identity map: keeps a step without both outcomes finite


class CalibrationError(ValueError):
    """A calibration record that is malformed or does not match its model's heads or horizon."""


@dataclass(frozen=True)
class Calibration:
    """Per-step calibration maps of the three classification heads, with the uncertainty quantiles of the fit data."""

    event_temperature: torch.Tensor  # (H,) > 0
    collision_scale: torch.Tensor  # (H,) > 0
    collision_bias: torch.Tensor  # (H,)
    bumpy_scale: torch.Tensor  # (H,) > 0
    bumpy_bias: torch.Tensor  # (H,)
    quantiles: dict = field(default_factory=dict)  # mode -> {"levels": [...], term: [[q per level] per step]}
    fitted_on: dict = field(
        default_factory=dict
    )  # data (relative path, fingerprint, split, episodes), command, metrics
    _inverse_temperature: torch.Tensor = field(init=False, repr=False, compare=False)  # set by __post_init__

    def __post_init__(self) -> None:
        """Keep 1 / T as a (H, 1) column: the per-call work is then three fused ops."""
        object.__setattr__(self, "_inverse_temperature", (1.0 / self.event_temperature).unsqueeze(-1))

    @property
    def horizon(self) -> int:
        """Number of prediction steps the maps cover."""
        return int(self.event_temperature.shape[0])

    @classmethod
    def identity(cls, horizon: int) -> Calibration:
        """The map that changes nothing (T = 1, a = 1, b = 0 at every step)."""
        one, zero = torch.ones(horizon), torch.zeros(horizon)
        return cls(one.clone(), one.clone(), zero.clone(), one.clone(), zero.clone())

    def apply(self, raw: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Raw member outputs (M, N, H, ...) with calibrated event, collision and bumpiness logits."""
        z = raw["collision_logit"]
        params: tuple[torch.Tensor, ...] = (
            self._inverse_temperature,
            self.collision_scale,
            self.collision_bias,
            self.bumpy_scale,
            self.bumpy_bias,
        )
        if z.device != params[0].device or z.dtype != params[0].dtype:
            params = tuple(p.to(device=z.device, dtype=z.dtype) for p in params)
        inverse_t, c_scale, c_bias, b_scale, b_bias = params
        return {
            **raw,
            "event_logits": raw["event_logits"] * inverse_t,
            "collision_logit": torch.addcmul(c_bias, z, c_scale),
            "bumpy_logit": torch.addcmul(b_bias, raw["bumpy_logit"], b_scale),
        }

    def uncertainty_quantiles(self, calibrated: bool) -> dict | None:
        """A copy of the quantiles of the uncertainty of predictions made with (or without) the maps."""
        table = self.quantiles.get(MODES[0] if calibrated else MODES[1])
        return copy.deepcopy(table) if table else None

    def to_dict(self) -> dict:
        """Plain tensors, lists and strings: what the checkpoint stores (torch.load(weights_only=True) reads it)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            **{name: getattr(self, name).detach().float().cpu().clone() for name in PARAMETERS},
            "quantiles": copy.deepcopy(self.quantiles),
            "fitted_on": copy.deepcopy(self.fitted_on),
        }

    @classmethod
    def from_dict(cls, record: dict, horizon: int) -> Calibration:
        """Read a stored record; CalibrationError naming what differs from a model of `horizon` steps."""
        if not isinstance(record, dict) or record.get("format") != FORMAT:
            raise CalibrationError(f"the calibration record is not an {FORMAT} record")
        if record.get("version") != VERSION:
            raise CalibrationError(f"calibration version {record.get('version')}, this code reads {VERSION}")
        missing = [name for name in PARAMETERS if name not in record]
        if missing:
            raise CalibrationError(
                f"the calibration lacks {missing} (it calibrates the event, collision and bumpiness heads)"
            )
        for name in PARAMETERS:
            value = record[name]
            if not isinstance(value, torch.Tensor) or tuple(value.shape) != (horizon,):
                shape = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__
                raise CalibrationError(
                    f"calibration {name} has shape {shape}, the model's horizon needs ({horizon},)"
                )
            if not torch.isfinite(value).all():
                raise CalibrationError(f"calibration {name} holds non-finite values")
        for name in ("event_temperature", "collision_scale", "bumpy_scale"):
            if (record[name] <= 0).any():
                raise CalibrationError(f"calibration {name} must be positive")
        quantiles = record.get("quantiles", {})
        for mode, table in quantiles.items():
            check_quantiles(table, horizon, mode)
        return cls(
            event_temperature=record["event_temperature"].float().clone(),
            collision_scale=record["collision_scale"].float().clone(),
            collision_bias=record["collision_bias"].float().clone(),
            bumpy_scale=record["bumpy_scale"].float().clone(),
            bumpy_bias=record["bumpy_bias"].float().clone(),
            quantiles=copy.deepcopy(quantiles),
            fitted_on=copy.deepcopy(record.get("fitted_on", {})),
        )


def check_quantiles(table: dict, horizon: int, mode: str) -> None:
    """A quantile table has its levels and, per term, one row of len(levels) values per step."""
    levels = table.get("levels")
    if not isinstance(levels, list) or not levels:
        raise CalibrationError(f"calibration quantiles ({mode}) lack their levels")
    for term in (*UNCERTAINTY_TERMS, SUM_TERM):
        rows = table.get(term)
        if not isinstance(rows, list) or len(rows) != horizon or any(len(r) != len(levels) for r in rows):
            raise CalibrationError(
                f"calibration quantiles ({mode}) of {term} must be {horizon} steps x "
                f"{len(levels)} levels, the model's horizon"
            )


def quantile_table(uncertainty: dict[str, np.ndarray], levels: tuple[float, ...] = QUANTILE_LEVELS) -> dict:
    """{"levels": [...], term: [[q per level] per step]} of (N, H) uncertainty arrays, plus event_mi + collision_mi."""
    values = {term: np.asarray(uncertainty[term], dtype=np.float64) for term in UNCERTAINTY_TERMS}
    values[SUM_TERM] = values["event_mi"] + values["collision_mi"]
    table: dict = {"levels": [float(q) for q in levels]}
    for term, v in values.items():
        table[term] = np.quantile(v, levels, axis=0).T.round(6).tolist()  # (H, L)
    return table


def _logmeanexp(x: torch.Tensor, dim: int = 0) -> torch.Tensor:
    """log(mean(exp(x))) along `dim`, stable."""
    return torch.logsumexp(x, dim) - np.log(x.shape[dim])


def binary_nll(
    logits: torch.Tensor, target: torch.Tensor, log_scale: torch.Tensor, bias: torch.Tensor
) -> torch.Tensor:
    """Sum over steps of the mean NLL of the ensemble-mean probability sigmoid(a z + b) (labelled terms only).

    logits (M, N, H); target (N, H) in {0, 1} or NaN (no label).
    """
    z = logits * log_scale.exp() + bias
    labelled = ~torch.isnan(target)
    y = torch.nan_to_num(target)
    log_p = _logmeanexp(torch.nn.functional.logsigmoid(z))  # (N, H)
    log_q = _logmeanexp(torch.nn.functional.logsigmoid(-z))
    terms = -(y * log_p + (1 - y) * log_q) * labelled
    return (terms.sum(0) / labelled.sum(0).clamp(min=1)).sum()


def event_nll(logits: torch.Tensor, target: torch.Tensor, log_temperature: torch.Tensor) -> torch.Tensor:
    """Sum over steps of the mean NLL of the ensemble-mean softmax(z / T) (labelled terms only).

    logits (M, N, H, C); target (N, H) class index or -1 (no label).
    """
    log_probs = torch.log_softmax(logits / log_temperature.exp().unsqueeze(-1), dim=-1)
    log_mean = _logmeanexp(log_probs)  # (N, H, C)
    labelled = target >= 0
    picked = log_mean.gather(-1, target.clamp(min=0).unsqueeze(-1)).squeeze(-1)
    terms = -picked * labelled
    return (terms.sum(0) / labelled.sum(0).clamp(min=1)).sum()


def _minimise(loss_fn: Callable[[], torch.Tensor], params: list[torch.Tensor], max_iter: int) -> None:
    """L-BFGS (strong Wolfe) on `params` in place, with a small pull toward 0 (the identity map)."""
    use_private_inductor_cache()
    optimizer = torch.optim.LBFGS(
        params,
        lr=1.0,
        max_iter=max_iter,
        line_search_fn="strong_wolfe",
        tolerance_grad=1e-9,
        tolerance_change=1e-12,
    )

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = loss_fn() + REGULARISATION * sum(p.square().sum() for p in params)
        loss.backward()
        return loss

    optimizer.step(closure)


def fit_calibration(
    raw: dict[str, torch.Tensor], targets: dict[str, torch.Tensor], max_iter: int = 200
) -> Calibration:
    """Fit the per-step maps to member logits `raw` (event_logits (M,N,H,C), collision_logit and bumpy_logit
    (M,N,H)) and `targets` (event (N,H) int, -1 unlabelled; collision and bumpy (N,H) float, NaN unlabelled).

    Deterministic: L-BFGS from the identity map, in float64.
    """
    horizon = raw["collision_logit"].shape[-1]
    fitted = {}
    with torch.enable_grad():
        log_t = torch.zeros(horizon, dtype=torch.float64, requires_grad=True)
        event_logits, event_target = raw["event_logits"].double(), targets["event"].long()
        _minimise(partial(event_nll, event_logits, event_target, log_t), [log_t], max_iter)
        fitted["event_temperature"] = log_t.detach().exp()
        for head in ("collision", "bumpy"):
            log_a = torch.zeros(horizon, dtype=torch.float64, requires_grad=True)
            b = torch.zeros(horizon, dtype=torch.float64, requires_grad=True)
            z, y = raw[f"{head}_logit"].double(), targets[head].double()
            _minimise(partial(binary_nll, z, y, log_a, b), [log_a, b], max_iter)
            fitted[f"{head}_scale"], fitted[f"{head}_bias"] = log_a.detach().exp(), b.detach()
    return Calibration(
        event_temperature=fitted["event_temperature"].float(),
        collision_scale=fitted["collision_scale"].float(),
        collision_bias=fitted["collision_bias"].float(),
        bumpy_scale=fitted["bumpy_scale"].float(),
        bumpy_bias=fitted["bumpy_bias"].float(),
    )
