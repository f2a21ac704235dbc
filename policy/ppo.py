"""PPO (Eqs. 1-2): clipped surrogate, clipped value loss and entropy bonus, as a loss of the on-policy learner.

Paper-to-code notes. Eq. 8 clips the value "against the previous time step"; we clip against
the value the critic gave the same state at rollout time (PPO2 / SB3 ``clip_range_vf``), the
only reading that is a trust region. Eq. 9 keeps the *minimum* of the clipped and unclipped
squared errors, PPO2 the maximum; the choice is ``vf_clip_reduce`` ("max" for PPO, "min" is
PPO-BE's paper default). The learner around the loss (rollouts, GAE, minibatches, adaptation)
is policy.learner.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch

from models.schema import Flag, Real
from policy.buffers import Batch
from policy.learner import OnPolicyConfig, OnPolicyLearner
from policy.losses import approx_kl, clipped_surrogate, evaluate, normalised, value_loss
from policy.networks import PolicyEval


@dataclass
class PPOConfig(OnPolicyConfig):
    """Hyperparameters of PPO (paper Table 2 defaults where it gives one)."""

    clip_eps: Real[0.001, 1.0] = 0.2
    """Ratio clip epsilon of Eq. 1 and value clip of Eq. 8 (Table 2)."""
    clip_value: Flag = True
    """Clip the critic against its rollout-time value (Eq. 8)."""
    vf_clip_reduce: Literal["max", "min"] = "max"
    """Combine clipped/unclipped value errors by 'max' (PPO2) or 'min' (paper Eq. 9)."""


class PPOLoss:
    """The PPO objective of Eq. 2 as a loss (negated); no experience kept beyond the rollout.

    Args:
        config: The learner's hyperparameters (``PPOConfig`` or an extension of it).
    """

    def __init__(self, config: PPOConfig) -> None:
        self.cfg = config

    def ratio_log_prob(self, ev: PolicyEval, batch: Batch) -> torch.Tensor:
        """Log-probability in the ratio's numerator; PPO-BE replaces it with Eq. 5."""
        return ev.log_prob

    def __call__(self, model, batch: Batch, params: dict | None = None):
        """``(loss, stats)`` of ``batch`` under ``model`` (or its substituted ``params``)."""
        c = self.cfg
        ev = evaluate(model, batch.obs, batch.actions, params)
        adv = normalised(batch.advantages, c.normalize_advantage)
        log_ratio = self.ratio_log_prob(ev, batch) - batch.log_probs
        pg = clipped_surrogate(log_ratio, adv, c.clip_eps)
        vl = value_loss(ev.value, batch.values, batch.returns, c.clip_eps, c.clip_value, c.vf_clip_reduce)
        ent = ev.entropy.mean()
        loss = pg + c.vf_coef * vl - c.ent_coef * ent
        stats = {"policy": pg.item(), "value": vl.item(), "entropy": ent.item(), "approx_kl": approx_kl(log_ratio)}
        return loss, stats

    # -- experience hooks: PPO keeps nothing beyond the rollout ------------------------------
    def bind(self, model, obs_dim: int, act_dim: int, gen: torch.Generator) -> None:
        """No networks of its own."""

    def behaviour(self, model, obs, heads, params, gen):
        """Rollouts sample from the policy itself."""
        return None

    def after_rollout(self, result, gen) -> dict:
        """Nothing to learn beyond the update."""
        return {}

    def new_task(self, model):
        """No per-task experience."""
        return None

    def use(self, task) -> None:
        """No per-task experience to switch to."""

    def task_state(self, task, experience: bool = True) -> dict:
        """No per-task experience."""
        return {}

    def load_task(self, task, state: dict):
        """No per-task experience."""
        return task

    def state_dict(self, experience: bool = True) -> dict:
        """No state."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        """No state."""


def make_ppo(config: PPOConfig | None = None, seed: int = 0, obs_dim=None, act_dim=3) -> OnPolicyLearner:
    """A PPO learner: the on-policy learner with ``PPOLoss``."""
    return OnPolicyLearner("ppo", PPOLoss, config if config is not None else PPOConfig(), seed, obs_dim, act_dim)
