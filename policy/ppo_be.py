"""PPO-BE: PPO guided by the better-experience optimizing function O(phi) (paper Eqs. 3-9), as a loss.

The guided ratio of Eq. 5 is ``r = (pi_theta(a|s) + beta (O(phi) - pi_theta(a|s))) / pi_old(a|s)``.
O(phi) is a deterministic action, not a probability, so it has to become one. The default,
``guide_mode="mixture"``, reads O(phi) as the density of the current policy's Gaussian moved
onto the guiding action, ``p_O(a|s) = N(a; O(phi)(s), sigma_theta)``, which makes the guided
target policy the mixture ``(1 - beta) pi_theta + beta p_O`` (computed in log space). The
alternative one flag away, ``guide_mode="mean_shift"``, moves the Gaussian's mean instead:
``N(a; mu + beta (O(phi)(s) - mu), sigma_theta)``. Both give exactly PPO's ratio at beta = 0.
With a mixture policy head (policy.networks) O(phi) guides the process parameters a; the
choice of component k keeps its own probability: ``pi(k|s) [(1 - beta) N(a; mu_k, sigma_k) +
beta N(a; O(phi), sigma_k)]``.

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
from policy.learner import OnPolicyLearner
from policy.networks import GuideNet, PolicyEval, draw, gaussian_log_prob, judge
from policy.ppo import PPOConfig, PPOLoss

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


def guided_log_prob(ev: PolicyEval, guide_action, actions, beta: float, mode: str = "mixture") -> torch.Tensor:
    """Log of the numerator of Eq. 5, ``log(pi + beta (O - pi))``, for stored actions.

    Args:
        ev: The policy's evaluation of ``actions``.
        guide_action: O(phi)(s), shape (B, A), without gradient.
        actions: Stored actions (B, A [+1]); the process parameters are the first A columns.
        beta: Optimization factor in [0, 1).
        mode: One of ``GUIDE_MODES``.

    Returns:
        The guided log-probability, shape (B,); equal to ``ev.log_prob`` when beta is 0.
    """
    if beta == 0.0:
        return ev.log_prob
    a = actions[:, : guide_action.shape[1]]
    if mode in ("mixture", "behaviour"):
        own = ev.log_prob - ev.log_pk
        log_guide = gaussian_log_prob(a, guide_action, ev.log_std)
        return ev.log_pk + torch.logaddexp(math.log1p(-beta) + own, math.log(beta) + log_guide)
    return ev.log_pk + gaussian_log_prob(a, ev.mean + beta * (guide_action - ev.mean), ev.log_std)


@dataclass
class BetterExperience:
    """What PPO-BE keeps of one task's experience: the pool P_BE and the O(phi) fitted on it."""

    guide: GuideNet
    pool: BetterExperiencePool
    lr: float
    _opt: torch.optim.Optimizer | None = None

    @property
    def opt(self) -> torch.optim.Optimizer:
        """Adam on O(phi), made on its first fit."""
        if self._opt is None:
            self._opt = torch.optim.Adam(self.guide.parameters(), lr=self.lr)
        return self._opt


class PPOBELoss(PPOLoss):
    """PPO's loss with the guided ratio of Eq. 5, and the pool and O(phi) that guide it (Fig. 2).

    Args:
        config: Hyperparameters (``PPOBEConfig`` or an extension of it).
    """

    def __init__(self, config: PPOBEConfig) -> None:
        super().__init__(config)
        if not 0.0 <= config.beta < 1.0:
            raise ConfigError(f"beta = {config.beta!r} is out of range; allowed [0, 1)")
        self.task: BetterExperience | None = None

    @property
    def guide(self) -> GuideNet:
        """The current task's O(phi)."""
        return self.task.guide

    @property
    def pool(self) -> BetterExperiencePool:
        """The current task's pool P_BE."""
        return self.task.pool

    def bind(self, model, obs_dim: int, act_dim: int, gen: torch.Generator) -> None:
        """Build the first O(phi) (under the learner's seeded RNG) and an empty pool."""
        self.dims = (obs_dim, act_dim)
        self.task = self.new_task(model)

    def new_task(self, model) -> BetterExperience:
        """A fresh experience: an empty pool and an O(phi) that starts as the policy's mean."""
        c = self.cfg
        guide = GuideNet(*self.dims, output=c.actor_output, features=c.features).start_from(model)
        return BetterExperience(guide, BetterExperiencePool(c.pool_m, c.pool_transitions, c.pool_evict), c.guide_lr)

    def use(self, task: BetterExperience | None) -> None:
        """Switch to another task's experience (MAML keeps one per training task)."""
        if task is not None:
            self.task = task

    def ratio_log_prob(self, ev: PolicyEval, batch: Batch) -> torch.Tensor:
        """The guided log-probability of Eq. 5 for the ratio of Eqs. 6-7."""
        if self.cfg.beta == 0.0:
            return ev.log_prob
        with torch.no_grad():
            guide_action = self.guide(batch.obs)
        return guided_log_prob(ev, guide_action, batch.actions, self.cfg.beta, self.cfg.guide_mode)

    @torch.no_grad()
    def behaviour(self, model, obs, heads, params, gen):
        """In ``behaviour`` mode, draw from the guided mixture and store its log density."""
        if self.cfg.guide_mode != "behaviour" or self.cfg.beta == 0.0:
            return None
        guide_action = self.guide(obs)
        actions = draw(heads, gen, guide_action, self.cfg.beta)
        mix = guided_log_prob(judge(heads, actions), guide_action, actions, self.cfg.beta, "mixture")
        return actions, mix, heads.value

    def after_rollout(self, result, gen) -> dict:
        """Offer finished trajectories to P_BE (Eq. 3) and refit O(phi) on it (Eq. 4)."""
        admitted = sum(self.pool.offer(t) for t in result.trajectories)
        stats = {"charts/pool_size": float(len(self.pool)), "charts/pool_admitted": float(admitted)}
        if len(self.pool):
            c = self.cfg
            stats["charts/pool_mean_return"] = self.pool.mean_return
            stats["losses/guide"] = fit_guide(
                self.guide, self.task.opt, self.pool, c.guide_epochs, c.guide_batch_size, gen
            )
        return stats

    def task_state(self, task: BetterExperience, experience: bool = True) -> dict:
        """A task's experience as plain state (O(phi); its optimiser and the pool only when ``experience``)."""
        out = {"guide": task.guide.state_dict()}
        if experience:
            out.update(opt=task.opt.state_dict(), pool=task.pool)
        return out

    def load_task(self, task: BetterExperience, state: dict) -> BetterExperience:
        """Restore ``task_state`` output into ``task``."""
        task.guide.load_state_dict(state["guide"])
        if "opt" in state:
            task.opt.load_state_dict(state["opt"])
        if "pool" in state:
            task.pool = state["pool"]
        return task

    def state_dict(self, experience: bool = True) -> dict:
        """The current task's O(phi), its optimiser and (with ``experience``) its pool."""
        return self.task_state(self.task, experience)

    def load_state_dict(self, state: dict) -> None:
        """Restore ``state_dict()`` output."""
        self.load_task(self.task, state)


def make_ppo_be(config: PPOBEConfig | None = None, seed: int = 0, obs_dim=None, act_dim=3) -> OnPolicyLearner:
    """A PPO-BE learner: the on-policy learner with ``PPOBELoss``."""
    return OnPolicyLearner("ppo-be", PPOBELoss, config if config is not None else PPOBEConfig(), seed, obs_dim, act_dim)
