"""Conventional MAML-RL (Finn et al., ICML 2017): the MAML meta wrapper around the learner with a REINFORCE loss.

The meta machinery is MAML-PPO-BE's (policy.maml_ppo_be.MAML: per-task D_train / D_test, inner
SGD steps of Eqs. 10-11, first- or second-order meta-gradient of Eq. 13, few-shot ``adapt``)
and the learner is policy.learner's; only the loss differs, and it keeps no experience. The
loss is REINFORCE with a learned baseline:
``L = -mean(rho * A) + c1 * mean((V(s) - G)^2) - c2 * H``, with ``A = G - V(s)`` the
Monte-Carlo return G minus the critic's baseline (GAE with lambda = 1, bootstrapped only at
truncation), and ``rho = pi_theta(a|s) / pi_old(a|s)`` the likelihood ratio to the sampling
policy, which is 1 where the data were collected, so the gradient there is exactly
REINFORCE's ``-mean(grad log pi * A)``. There is no ratio clip, no value clip, no better-
experience pool and no O(phi). Finn et al. meta-update with TRPO; here the outer step is the
same policy-gradient loss on D_test with Adam (as learn2learn's MAML-A2C), once per
meta-iteration (``meta_epochs = 1``), since without a clip a second epoch would step off-policy
unchecked. Their inner step size 0.1 and one inner step are the defaults.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from models.schema import Count, Flag, Real
from policy.buffers import Batch
from policy.learner import OnPolicyConfig, OnPolicyLearner
from policy.losses import approx_kl, evaluate, normalised
from policy.maml_ppo_be import MAML, MetaConfig
from policy.ppo import PPOLoss


@dataclass
class MAMLVPGConfig(OnPolicyConfig, MetaConfig):
    """Hyperparameters of MAML with a REINFORCE-with-baseline inner loop."""

    total_steps: Count[1, 10**10] = 960_000
    """Environment steps of meta-training (MAML-PPO-BE's budget)."""
    gae_lambda: Real[0.0, 1.0] = 1.0
    """GAE lambda; 1 gives the Monte-Carlo return minus the baseline (REINFORCE)."""
    ent_coef: Real[0.0, 10.0] = 0.0
    """Entropy coefficient c2 (conventional MAML-RL has none)."""
    meta_epochs: Count[1, 1000] = 1
    """Outer steps per meta-iteration (one: the loss has no trust region)."""
    adapt_steps: Count[0, 1000] = 1
    """Gradient steps of the few-shot adaptation to a new task."""
    log_std_init: Real[-10.0, 2.0] = -2.0
    """Initial log std of the policy [normalised action] (MAML-PPO-BE's)."""
    clip_eps: Real[0.001, 1.0] = 0.2
    """Value clip of the shared critic's Eq. 9 fit (the meta wrapper's baseline)."""
    clip_value: Flag = True
    """Clip the shared critic against its rollout-time value (Eq. 8)."""
    vf_clip_reduce: Literal["max", "min"] = "min"
    """Combine clipped/unclipped value errors by 'max' or 'min' when clipping."""


class VPGLoss(PPOLoss):
    """REINFORCE with a learned baseline (module docstring); no ratio clip and no experience kept."""

    def __call__(self, model, batch: Batch, params: dict | None = None):
        """``(loss, stats)`` of ``batch`` under ``model`` (or its substituted ``params``)."""
        c = self.cfg
        ev = evaluate(model, batch.obs, batch.actions, params)
        adv = normalised(batch.advantages, c.normalize_advantage)
        log_ratio = ev.log_prob - batch.log_probs
        pg = -(log_ratio.exp() * adv).mean()
        vl = ((ev.value - batch.returns) ** 2).mean()
        ent = ev.entropy.mean()
        loss = pg + c.vf_coef * vl - c.ent_coef * ent
        return loss, {"policy": pg.item(), "value": vl.item(), "entropy": ent.item(), "approx_kl": approx_kl(log_ratio)}


def make_maml_vpg(config: MAMLVPGConfig | None = None, seed: int = 0, obs_dim=None, act_dim=3) -> MAML:
    """MAML (VPG): the meta wrapper around the on-policy learner with ``VPGLoss``."""
    cfg = config if config is not None else MAMLVPGConfig()
    learner = OnPolicyLearner("maml-vpg", VPGLoss, cfg, seed, obs_dim, act_dim)
    return MAML(learner, learner.cfg)
