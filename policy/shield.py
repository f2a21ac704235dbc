"""A learned decision maker behind a shield: the model-based controller's safe depth caps its passes.

Safe reinforcement learning by shielding (Alshiekh et al., "Safe Reinforcement Learning via
Shielding", AAAI 2018): the learned policy chooses every pass, and a shield, which holds a
model of the process, lets through every pass it can show to be safe and replaces only the
others. The shield here is the model-based controller (policy.model_based) run beside the
policy on the same observations and pass outcomes. Its Kalman filter on log removal predicts
the mean depth of the pass the policy chose (``predicted_depth_mm``); where that is deeper than
the largest depth that keeps the zone's lowest gauge point at or above target at the
controller's over-grinding bound ``p_over`` (``safe_depth_mm``), the pass is replaced by the
controller's own pass of that depth (as near as its grid of settings and the feed's 2-10 mm/s
reach). Every other pass, and so the aim, the staging and the number of passes, stays the
policy's.

A checkpoint trained as usual is put behind the shield at deployment: ``maml-ppo-be+shield``
names the shipped policy behind it, ``CHECKPOINT+shield`` any other. The policy's few-shot
adaptation runs behind the shield too (``ShieldedEnv``), on its own at most 50 samples; the
controller inside the shield reads no hidden task parameter: it learns each task's removal from
the passes it watches, as it does on its own, and spends no samples of its own. Report the
shielded and the pure policy side by side: the share of passes the shield replaced
(``intervention_rate``) says how much of the result is the controller's.

Training behind the shield (the shield as part of the MDP) was tried and is not offered: the
learner then settles on the full-power pass everywhere and leaves every decision to the
shield, which is the controller with its staging taken away, not a learned decision maker.
"""

from __future__ import annotations

import numpy as np

from policy.model_based import ModelBasedConfig, ModelBasedController

SUFFIX = "+shield"
"""Suffix of a decision spec that puts the learned decision maker behind the shield."""


class Shield:
    """The model-based controller as a shield on a batch of zones: filters actions, learns from passes.

    Args:
        config: Settings of the controller (its ``p_over`` is the shield's bound).
    """

    def __init__(self, config: ModelBasedConfig | None = None) -> None:
        self.guard = ModelBasedController(config)
        self.passes = 0
        self.interventions = 0

    def bind(self, env) -> None:
        """Attach to a batched env (or the cell's zone context); zones in progress start again."""
        self.guard.bind(env)

    def filter(self, obs, actions) -> tuple[np.ndarray, np.ndarray]:
        """``(actions, unsafe)``: the actions with those the shield cannot show safe replaced, and which."""
        actions = np.array(actions, dtype=np.float32)
        self.guard.plan_mm(obs)
        safe = self.guard.safe_depth_mm()
        unsafe = self.guard.predicted_depth_mm(actions) > safe
        if unsafe.any():
            actions[unsafe] = self.guard.action_for_depth(safe)[unsafe]
        self.passes += unsafe.size
        self.interventions += int(unsafe.sum())
        return actions, unsafe

    def observe(self, actions, next_obs, terminated, truncated, info) -> None:
        """Learn the removal from the pass that was made (the controller's Kalman update)."""
        self.guard.observe(actions, next_obs, terminated, truncated, info)

    @property
    def intervention_rate(self) -> float:
        """Share of the passes the shield replaced [-]."""
        return self.interventions / max(self.passes, 1)


class ShieldedEnv:
    """A batched zone env with the shield in it: what a shielded policy adapts on.

    ``step`` filters the actions through the shield before the env makes the pass; the info
    carries the mask of the replaced ones (``shielded``). Everything else is the env's own.

    Args:
        env: A batched zone env (policy.env.BatchedZoneEnv).
        config: Settings of the shield's controller.
    """

    def __init__(self, env, config: ModelBasedConfig | None = None) -> None:
        self.env = env
        self.shield = Shield(config)
        self.shield.bind(env)
        self.obs = None

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset the env; the shield's zones start again (its memory of each task is kept)."""
        self.obs = np.asarray(self.env.reset(seed=seed))
        self.shield.bind(self.env)
        return self.obs

    def step(self, actions):
        """One pass of every env with the shielded actions (gymnasium's five outputs)."""
        if self.obs is None:
            self.obs = np.asarray(self.env.observe())
        made, unsafe = self.shield.filter(self.obs, actions)
        next_obs, reward, terminated, truncated, info = self.env.step(made)
        self.shield.observe(made, next_obs, terminated, truncated, info)
        self.obs = np.asarray(next_obs)
        info = dict(info)
        info["shielded"] = unsafe
        return next_obs, reward, terminated, truncated, info

    def __getattr__(self, name):
        if name in ("env", "shield", "obs"):  # not set yet (a copy or unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.env, name)


class ShieldedPolicy:
    """A learned decision maker whose passes are held within the model-based safe depth (DecisionMaker).

    Args:
        learned: The learned decision maker (a trained learner, policy.train.load_learner).
        config: Settings of the model-based controller that is the shield (its ``p_over`` is
            the shield's bound).
    """

    def __init__(self, learned, config: ModelBasedConfig | None = None) -> None:
        self.learned = learned
        self.config = config
        self.shield = Shield(config)
        self.name = f"{getattr(learned, 'name', 'learned')}{SUFFIX}"
        self.aim_mm = getattr(learned, "aim_mm", None)

    @property
    def cfg(self):
        """The learned decision maker's config (its MDP: state, reward; policy.evaluate reads it)."""
        return self.learned.cfg

    def bind(self, env) -> None:
        """Bind the learned policy and the shield to the same env."""
        if hasattr(self.learned, "bind"):
            self.learned.bind(env)
        self.shield.bind(env)

    def adapt(self, env, max_samples: int | None = 50, steps: int | None = None) -> dict:
        """The learned policy's own few-shot adaptation, on ``env`` behind a shield of its own."""
        return self.learned.adapt(ShieldedEnv(env, self.config), max_samples, steps)

    def act(self, obs, info=None) -> np.ndarray:
        """The learned policy's actions, those the shield cannot show safe replaced by its safe pass."""
        return self.shield.filter(obs, self.learned.act(obs, info))[0]

    def observe(self, actions, next_obs, terminated, truncated, info) -> None:
        """Both see the pass that was made (the shield's filter learns the removal from it)."""
        self.learned.observe(actions, next_obs, terminated, truncated, info)
        self.shield.observe(actions, next_obs, terminated, truncated, info)

    @property
    def intervention_rate(self) -> float:
        """Share of the passes the shield replaced [-]."""
        return self.shield.intervention_rate
