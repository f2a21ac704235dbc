"""Conventional MAML-RL (Finn et al., ICML 2017): MAML over a vanilla policy-gradient inner loop.

The meta machinery is MAML-PPO-BE's (policy.maml_ppo_be: per-task D_train / D_test, inner SGD
steps of Eqs. 10-11, first- or second-order meta-gradient of Eq. 13, few-shot ``adapt``); only
the loss and the experience handling differ. The loss is REINFORCE with a learned baseline:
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

import torch

from models.schema import Count, Real
from policy.buffers import Batch
from policy.losses import evaluate
from policy.maml_ppo_be import MAMLPPOBE, MAMLPPOBEConfig
from policy.rollout import RolloutResult


@dataclass
class MAMLVPGConfig(MAMLPPOBEConfig):
    """Hyperparameters of MAML with a REINFORCE-with-baseline inner loop."""

    gae_lambda: Real[0.0, 1.0] = 1.0
    """GAE lambda; 1 gives the Monte-Carlo return minus the baseline (REINFORCE)."""
    ent_coef: Real[0.0, 10.0] = 0.0
    """Entropy coefficient c2 (conventional MAML-RL has none)."""
    meta_epochs: Count[1, 1000] = 1
    """Outer steps per meta-iteration (one: the loss has no trust region)."""
    beta: Real[0.0, 1.0] = 0.0
    """Unused: no better-experience guidance (kept 0 so the PPO-BE ratio is never formed)."""


class MAMLVPG(MAMLPPOBE):
    """MAML meta-learned initialisation with vanilla policy-gradient inner steps.

    Args:
        config: Hyperparameters.
        seed: Seed of initialisation, task sampling, action sampling and shuffles.
        obs_dim: Observation width.
        act_dim: Action width.
    """

    name = "maml-vpg"
    Config = MAMLVPGConfig

    def loss(self, batch: Batch, params: dict | None = None):
        """REINFORCE-with-baseline loss (module docstring), with diagnostic statistics."""
        log_prob, entropy, values, _, _ = evaluate(self.model, batch.obs, batch.actions, params)
        adv = batch.advantages
        if self.cfg.normalize_advantage and adv.numel() > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        log_ratio = log_prob - batch.log_probs
        pg = -(torch.exp(log_ratio) * adv).mean()
        vl = ((values - batch.returns) ** 2).mean()
        ent = entropy.mean()
        loss = pg + self.cfg.vf_coef * vl - self.cfg.ent_coef * ent
        with torch.no_grad():
            kl = ((torch.exp(log_ratio) - 1) - log_ratio).mean()
        return loss, {"policy": pg.item(), "value": vl.item(), "entropy": ent.item(), "approx_kl": kl.item()}

    def after_rollout(self, result: RolloutResult) -> dict:
        """No better-experience pool: nothing to do after a rollout."""
        return {}
