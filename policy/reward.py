"""Reward of the zone MDP: the paper's Eq. 14 made finite, as a dict of named unscaled terms.

Eq. 14 gives exp(1 / (Ha - H)) above the target, +inf at it and -exp(1 / (H - Ha)) below.
Made finite and safe here:
  * the exponent 1/d (d = Ha - H [mm], measured) is capped at ``kappa`` = 1 / (10 um): below
    10 um the gauge (5 um per reading) cannot tell deviations apart, and nothing overflows;
    inside the band the reward still grows towards the target, as Eq. 14 does (a cap at
    1 / band would make the whole band flat and let a policy stop at its top edge);
  * ``potential="eq14"`` keeps the exponential, scaled by exp(-kappa) into (0, 1];
    ``potential="log_eq14"`` uses its logarithm min(1/d, kappa) / kappa, also in (0, 1], which
    orders states the same way but is not flat far from the target;
  * the below-target branch of Eq. 14 shrinks as over-grinding grows (-exp(1/|d|)), which
    would reward grinding deeper once over; the ``overgrind`` term is instead
    -(1 + |d| / band), growing with the depth of the mistake;
  * ``mode="difference"`` pays phi(d_new) - phi(d_old) (potential-based shaping, Ng et al.,
    ICML 1999: same optimal policies, no gain from creeping towards the band in tiny
    passes); ``mode="per_step"`` pays phi(d_new) every pass as the paper literally does;
  * ``pass`` = -1 per pass, weighted by ``pass_cost``, so that fewer passes are preferred;
  * the weights: over-grinding is the worst outcome (DESIGN.md). A policy that lands a zone's
    lowest point at x with a Gaussian spread s earns most from this reward (Monte Carlo over
    its terms) at x* = 7-11 um with ``overgrind_weight`` w = 1, over-grinding 0.8-3.8 % of
    zones for s = 3-6 um; at the default w = 20, x* = 9-17 um and 0.11-0.29 %; at w = 30,
    0.07-0.17 %, but MAML-PPO-BE trained on that settled on never finishing a zone (tiny
    passes until the pass limit: a sure -1.5 against a chance of -31 under its own
    exploration noise). A pass costs 0.03; at 0.05 with w = 10 MAML-PPO-BE finished zones
    from 100 um in one bold pass and over-ground 1.7 % of the test zones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.errors import ConfigError

SCORES = ("points", "mean")
"""What a zone's reward may be scored on (module docstring)."""


@dataclass(frozen=True)
class RewardConfig:
    """Reward settings.

    Attributes:
        potential: ``"log_eq14"`` or ``"eq14"`` (see module docstring).
        mode: ``"difference"`` (shaped) or ``"per_step"`` (paper's literal form).
        kappa_per_mm: Cap of the exponent 1/d [1/mm]; 1 / (10 um) by default.
        overgrind_weight: Weight of the over-grinding term.
        pass_cost: Weight of the per-pass term.
        score: What a zone is scored on: ``"points"`` (its lowest estimated gauge point) or
            ``"mean"`` (its measured mean, the paper's).
    """

    potential: str = "log_eq14"
    mode: str = "difference"
    kappa_per_mm: float = 100.0
    overgrind_weight: float = 20.0
    pass_cost: float = 0.03
    score: str = "points"

    def __post_init__(self) -> None:
        if self.score not in SCORES:
            raise ConfigError(f"reward.score = {self.score!r}; allowed: {', '.join(SCORES)}")
        if self.potential not in ("log_eq14", "eq14"):
            raise ConfigError(f"reward.potential = {self.potential!r}; allowed: eq14, log_eq14")
        if self.mode not in ("difference", "per_step"):
            raise ConfigError(f"reward.mode = {self.mode!r}; allowed: difference, per_step")
        if not self.kappa_per_mm > 0:
            raise ConfigError(f"reward.kappa_per_mm = {self.kappa_per_mm!r} must be > 0")


def potential(d_mm: np.ndarray, cfg: RewardConfig) -> np.ndarray:
    """Finite Eq. 14 value of a deviation d >= 0 [mm], in (0, 1]; 0 for d < 0."""
    d = np.asarray(d_mm, dtype=float)
    inv = 1.0 / np.maximum(d, 1.0 / cfg.kappa_per_mm)
    if cfg.potential == "eq14":
        phi = np.exp(inv - cfg.kappa_per_mm)
    else:
        phi = inv / cfg.kappa_per_mm
    return np.where(d >= 0, phi, 0.0)


def reward_terms(d_old_mm, d_new_mm, band_mm: float, cfg: RewardConfig) -> dict[str, np.ndarray]:
    """Named, unscaled reward terms of one pass.

    Args:
        d_old_mm: Measured deviation Ha - H before the pass [mm], shape (N,).
        d_new_mm: Measured deviation after the pass [mm], shape (N,).
        band_mm: Tolerance band [mm].
        cfg: Reward settings.

    Returns:
        ``{"eq14": ..., "overgrind": ..., "pass": ...}``, each shape (N,).
    """
    d_new = np.asarray(d_new_mm, dtype=float)
    phi_new = potential(d_new, cfg)
    if cfg.mode == "difference":
        eq14 = phi_new - potential(d_old_mm, cfg)
    else:
        eq14 = phi_new
    over = np.where(d_new < 0, -(1.0 + np.abs(d_new) / band_mm), 0.0)
    return {"eq14": eq14, "overgrind": over, "pass": -np.ones_like(d_new)}


def total_reward(terms: dict[str, np.ndarray], cfg: RewardConfig) -> np.ndarray:
    """Weighted sum of the terms."""
    return terms["eq14"] + cfg.overgrind_weight * terms["overgrind"] + cfg.pass_cost * terms["pass"]


def scored_deviation(mean_dev_mm, point_dev_mm, cfg: RewardConfig) -> np.ndarray:
    """The deviation a zone is scored on [mm], (N,): its measured mean's or its lowest point's.

    Args:
        mean_dev_mm: Measured zone-mean deviation Ha - H [mm], (N,).
        point_dev_mm: Estimated deviation of every gauge point [mm], (N, P).
        cfg: Reward settings (``score``).
    """
    if cfg.score == "mean":
        return np.asarray(mean_dev_mm, dtype=float)
    return np.asarray(point_dev_mm, dtype=float).min(axis=1)
