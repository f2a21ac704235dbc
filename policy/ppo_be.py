"""PPO-BE: PPO guided by the better-experience optimizing function O(phi) (paper Eqs. 3-9).

The guided ratio of Eq. 5 is ``r = (pi_theta(a|s) + beta (O(phi) - pi_theta(a|s))) / pi_old(a|s)``.
O(phi) is a deterministic action, not a probability, so it has to become one. The default,
``guide_mode="mixture"``, reads O(phi) as the density of the current policy's Gaussian moved
onto the guiding action, ``p_O(a|s) = N(a; O(phi)(s), sigma_theta)``, which makes the guided
target policy the mixture ``(1 - beta) pi_theta + beta p_O`` (computed in log space). The
alternative one flag away, ``guide_mode="mean_shift"``, moves the Gaussian's mean instead:
``N(a; mu + beta (O(phi)(s) - mu), sigma_theta)``. Both give exactly PPO's ratio at beta = 0.

Caveat, measured and derived: with either literal reading the ratio already differs from 1 at
theta = theta_old, larger for actions towards O(phi); PPO's clip then stops the gradient of
guide-ward actions with positive advantage early and keeps it for those with negative
advantage, which on balance pushes the policy *away* from the guide. ``guide_mode=
"behaviour"`` follows the paper's text instead ("with a certain probability it selects
actions ... guided by O(phi)"): rollouts sample from the guided mixture
``(1 - beta) pi_old + beta p_O`` and the ratio is ``mixture_theta / mixture_old``, a proper
importance weight (1 at theta_old), so the better experience steers exploration.
O(phi) is fitted by Eq. 4 on the pool of Eq. 3 after every update (Table 1: the networks are
updated with the O(phi) that guided the rollout, then the pool and O(phi)) and enters the
actor loss without gradient. The critic loss is Eq. 9 with the paper's minimum (``vf_clip_reduce="min"``).
Rollouts sample from pi_old, whose probabilities the denominator of Eq. 5 holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch

from models.errors import ConfigError
from models.schema import Count, Real
from policy.better_experience import BetterExperiencePool, fit_guide
from policy.buffers import Batch
from policy.losses import evaluate
from policy.networks import GuideNet, gaussian_log_prob
from policy.ppo import PPO, PPOConfig
from policy.rollout import RolloutResult

GUIDE_MODES = ("mixture", "mean_shift", "behaviour")
"""Allowed readings of O(phi) in Eq. 5 (see the module docstring)."""


@dataclass
class PPOBEConfig(PPOConfig):
    """Hyperparameters of PPO-BE (paper Table 2 defaults)."""

    beta: Real[0.0, 1.0] = 0.2
    """Optimization factor beta of Eq. 5, in [0, 1) (Table 2: 0.2)."""
    pool_m: Count[1, 100_000] = 50
    """Trajectories m in the better-experience pool (Table 2: 50)."""
    pool_transitions: Count[1, 10**8] = 1000
    """Transitions the better-experience pool holds at most (Table 2 P_BE: 1000)."""
    pool_evict: Literal["oldest", "worst"] = "oldest"
    """Trajectory a full pool drops: 'oldest' (paper) or 'worst'."""
    guide_mode: Literal["mixture", "mean_shift", "behaviour"] = "mixture"
    """How O(phi) enters Eq. 5: 'mixture', 'mean_shift' or 'behaviour' (module docstring)."""
    guide_lr: Real[0.0, 1.0] = 1e-3
    """Adam learning rate of O(phi) (the paper gives none; eta_a used)."""
    guide_epochs: Count[1, 1000] = 5
    """Passes over the pool per fit of O(phi) by Eq. 4."""
    guide_batch_size: Count[1, 10**8] = 250
    """Minibatch size of the Eq. 4 fit."""
    vf_clip_reduce: Literal["max", "min"] = "min"
    """Combine clipped/unclipped value errors by 'max' (PPO2) or 'min' (paper Eq. 9)."""


def guided_log_prob(
    log_prob: torch.Tensor,
    mean: torch.Tensor,
    log_std: torch.Tensor,
    guide_action: torch.Tensor,
    actions: torch.Tensor,
    beta: float,
    mode: str = "mixture",
) -> torch.Tensor:
    """Log of the numerator of Eq. 5, ``log(pi + beta (O - pi))``.

    Args:
        log_prob: log pi_theta(a|s), shape (B,).
        mean: Policy mean, shape (B, A).
        log_std: Policy log std, shape (A,).
        guide_action: O(phi)(s), shape (B, A), without gradient.
        actions: Sampled actions a, shape (B, A).
        beta: Optimization factor in [0, 1).
        mode: One of ``GUIDE_MODES``.

    Returns:
        The guided log-probability, shape (B,); equal to ``log_prob`` when beta is 0.
    """
    if beta == 0.0:
        return log_prob
    if mode in ("mixture", "behaviour"):
        log_guide = gaussian_log_prob(actions, guide_action, log_std)
        return torch.logaddexp(math.log1p(-beta) + log_prob, math.log(beta) + log_guide)
    return gaussian_log_prob(actions, mean + beta * (guide_action - mean), log_std)


class PPOBE(PPO):
    """PPO with better experience (Fig. 2): pool P_BE, optimizing function O(phi), guided ratio.

    Args:
        config: Hyperparameters.
        seed: Seed of initialisation, sampling and shuffles.
        obs_dim: Observation width.
        act_dim: Action width.
    """

    name = "ppo-be"
    Config = PPOBEConfig

    def __init__(self, config: PPOBEConfig | None = None, seed: int = 0, obs_dim=3, act_dim=3):
        super().__init__(config, seed, obs_dim, act_dim)
        cfg = self.cfg
        if not 0.0 <= cfg.beta < 1.0:
            raise ConfigError(f"beta = {cfg.beta!r} is out of range; allowed [0, 1)")
        if cfg.guide_mode not in GUIDE_MODES:
            raise ConfigError(f"guide_mode {cfg.guide_mode!r} is unknown; known: {', '.join(GUIDE_MODES)}")
        self.opt_guide = torch.optim.Adam(self.guide.parameters(), lr=cfg.guide_lr)
        self.pool = self.new_pool()

    def _build_extra(self) -> None:
        self.guide = self.new_guide()

    def new_guide(self) -> GuideNet:
        """An O(phi) network that starts as the current policy mean (same shape as the actor)."""
        guide = GuideNet(self.obs_dim, self.act_dim, output=self.cfg.actor_output, features=self.cfg.features)
        guide.body.load_state_dict(self.model.actor.state_dict())
        return guide

    def new_pool(self) -> BetterExperiencePool:
        """An empty better-experience pool with the configured size."""
        return BetterExperiencePool(self.cfg.pool_m, self.cfg.pool_transitions, self.cfg.pool_evict)

    def loss_log_prob(self, out, batch: Batch) -> torch.Tensor:
        """The guided log-probability of Eq. 5 for the ratio of Eqs. 6-7."""
        log_prob, _, _, mean, log_std = out
        if self.cfg.beta == 0.0:
            return log_prob
        with torch.no_grad():
            guide_action = self.guide(batch.obs)
        return guided_log_prob(log_prob, mean, log_std, guide_action, batch.actions, self.cfg.beta, self.cfg.guide_mode)

    @torch.no_grad()
    def policy_step(self, obs: torch.Tensor, params: dict | None = None):
        """Sample actions; in ``behaviour`` mode from the guided mixture, storing its log density."""
        if self.cfg.guide_mode != "behaviour" or self.cfg.beta == 0.0:
            return super().policy_step(obs, params)
        _, _, value, mean, log_std = evaluate(self.model, obs, obs.new_zeros(obs.shape[0], 3), params)
        guide_action = self.guide(obs)
        pick = torch.rand(obs.shape[0], 1, generator=self.gen) < self.cfg.beta
        centre = torch.where(pick, guide_action, mean)
        actions = centre + torch.exp(log_std) * torch.randn(mean.shape, generator=self.gen)
        log_prob = gaussian_log_prob(actions, mean, log_std)
        mix = guided_log_prob(log_prob, mean, log_std, guide_action, actions, self.cfg.beta, "mixture")
        return actions, mix, value

    def after_rollout(self, result: RolloutResult) -> dict:
        """Offer finished trajectories to P_BE (Eq. 3) and refit O(phi) on it (Eq. 4)."""
        admitted = sum(self.pool.offer(t) for t in result.trajectories)
        stats = {"charts/pool_size": float(len(self.pool)), "charts/pool_admitted": float(admitted)}
        if len(self.pool):
            stats["charts/pool_mean_return"] = self.pool.mean_return
            stats["losses/guide"] = fit_guide(
                self.guide,
                self.opt_guide,
                self.pool,
                self.cfg.guide_epochs,
                self.cfg.guide_batch_size,
                self.gen,
            )
        return stats

    def adapt(self, env, max_samples: int | None = None, steps: int | None = None) -> dict:
        """Few-shot adaptation (see ``PPO.adapt``) with a fresh pool for the new task."""
        self.pool = self.new_pool()
        return super().adapt(env, max_samples, steps)

    def state_dict(self) -> dict:
        """PPO's state plus O(phi), its optimiser and the pool."""
        state = super().state_dict()
        state.update(guide=self.guide.state_dict(), opt_guide=self.opt_guide.state_dict(), pool=self.pool)
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore ``state_dict()`` output."""
        super().load_state_dict(state)
        self.guide.load_state_dict(state["guide"])
        self.opt_guide.load_state_dict(state["opt_guide"])
        self.pool = state["pool"]
