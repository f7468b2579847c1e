"""Per-step models of the ensemble's answers as smooth functions of speed, for the throttle NLP.

The NMPC asks the ensemble about a few constant throttle levels only. The speeds those levels
imply (a dynamics rollout each) and the answers give L points per planned step; a quadratic in
the normalised speed u = V / v_scale through them (ridge least squares, well posed even when
the levels imply nearly equal speeds) is a model the NLP can differentiate. It is fitted to
log sigma, so sigma stays positive, and to logit risk, so risk stays in (0, 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RISK_EPS = 1e-4  # risks are clipped to [RISK_EPS, 1 - RISK_EPS] before the logit
MIN_SPREAD = 0.01  # of u: below it the levels' speeds count as one and the ridge flattens the fit


def logit(p: np.ndarray) -> np.ndarray:
    """log(p / (1 - p)) of probabilities clipped away from 0 and 1."""
    p = np.clip(p, RISK_EPS, 1.0 - RISK_EPS)
    return np.log(p) - np.log1p(-p)


def quadratic(coefficients: np.ndarray, u: np.ndarray) -> np.ndarray:
    """c0 + c1 u + c2 u^2 per step: coefficients (H, 3), u (..., H) -> (..., H)."""
    return coefficients[:, 0] + coefficients[:, 1] * u + coefficients[:, 2] * u * u


def fit_quadratic(u: np.ndarray, y: np.ndarray, ridge: float) -> np.ndarray:
    """Per-step ridge least-squares quadratics y_t(u): u (L, H), y (K, L, H) -> coefficients (K, H, 3) in u.

    Each step is fitted in its standardised speed z = (u - mean) / spread, where u and u^2 are
    not nearly collinear, so the ridge (on slope and curvature only: a flat answer is fitted
    exactly) only matters when the levels imply nearly the same speed (spread < MIN_SPREAD).
    """
    centre = u.mean(axis=0)
    spread = np.maximum(u.std(axis=0), MIN_SPREAD)
    z = ((u - centre) / spread).T  # (H, L)
    basis = np.stack([np.ones_like(z), z, z * z], -1)  # (H, L, 3)
    normal = np.einsum("hli,hlj->hij", basis, basis) + ridge * np.diag([0.0, 1.0, 1.0])
    a, b, c = np.moveaxis(np.linalg.solve(normal, np.einsum("hli,klh->hik", basis, y)), 1, 0)  # each (H, K)
    m, r = centre[:, None], spread[:, None]
    return np.stack([a - b * m / r + c * m * m / r**2, b / r - 2.0 * c * m / r**2, c / r**2], -1).transpose(
        1, 0, 2
    )


@dataclass(frozen=True)
class SpeedSurrogate:
    """log sigma_t and logit risk_t as quadratics in u = V / v_scale, one per planned step."""

    log_sigma: np.ndarray  # (H, 3)
    risk_logit: np.ndarray  # (H, 3)
    v_scale: float

    @classmethod
    def fit(
        cls, speed: np.ndarray, sigma: np.ndarray, risk: np.ndarray, v_scale: float, ridge: float = 1e-3
    ) -> SpeedSurrogate:
        """Fit from L queried sequences: speed, sigma (> 0) and risk, each (L, H) at the same steps."""
        log_sigma, risk_logit = fit_quadratic(speed / v_scale, np.stack([np.log(sigma), logit(risk)]), ridge)
        return cls(log_sigma, risk_logit, v_scale)

    def sigma(self, speed: np.ndarray) -> np.ndarray:
        """Modelled sigma (..., H) at speeds (..., H)."""
        return np.exp(quadratic(self.log_sigma, speed / self.v_scale))

    def logit_risk(self, speed: np.ndarray) -> np.ndarray:
        """Modelled logit risk (..., H) at speeds (..., H)."""
        return quadratic(self.risk_logit, speed / self.v_scale)

    def risk(self, speed: np.ndarray) -> np.ndarray:
        """Modelled risk (..., H) in (0, 1) at speeds (..., H)."""
        return 1.0 / (1.0 + np.exp(-self.logit_risk(speed)))
