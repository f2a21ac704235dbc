"""MAML-PPO-BE (paper section 2.2, Table 1): the MAML meta wrapper around the on-policy learner with PPO-BE's loss.

A reader follows MAML-PPO-BE here (the outer loop, ``MAML.iterate``) and in policy.ppo_be (the
loss and its better experience); the rollouts, GAE and SGD steps are policy.learner's. The
same wrapper around the learner with the REINFORCE loss is conventional MAML
(policy.maml_vpg).

One meta-iteration samples ``meta_batch_tasks`` of the training tasks. For each task T_i it
collects D_train (``task_samples`` transitions) with the meta-parameters phi, adapts
``theta_i = phi - alpha grad L_i(phi)`` for ``inner_steps`` SGD steps (Eqs. 10-11) on the PPO-BE
loss of D_train, collects D_test with theta_i and evaluates the PPO-BE loss of D_test at
theta_i; the meta-update (Eq. 13) moves phi by Adam with step size delta along the mean of
those losses' gradients; the actor (phi_a) always, the critic (phi_c) when asked. Each task
keeps its own better-experience pool and O(phi) (task-specific experience; a task's O(phi)
starts as the policy mean). Adaptation to a new task (``adapt``) is the inner loop itself from
at most ``adapt_samples`` (50) transitions with ``adapt_steps`` steps.

D_train is collected from fresh zones (``fresh_train_zones``): ``adapt`` on a new task starts
its envs, so its 50 samples are the first 5 passes of 10 zones; D_train collected by
persistent collectors mid-episode would hold final passes the adaptation never sees, and the
adaptation step would then move finishing passes it has no data on. D_test continues
those zones, so the outer loss sees their finishing passes. ``--no-fresh-train-zones`` keeps
the persistent collectors.

Exploration noise (``log_std_init``). The deterministic mean acts at evaluation, but it is
trained under the Gaussian's noise, and a policy that hedges against its own noise under-
grinds once the noise is gone, so the default starts from a smaller std than PPO's -1
(reports/maml_ppo_be_choices.md gives the measurements).

Precision of the finishing pass. A zone's over-grinding is decided by a few per cent of the
last pass's depth, and the policy acts deterministically but learns under its own noise: the
std is an actor output (policy.networks, ``std="state"``), and the meta step size anneals
linearly to zero (``anneal_lr``), so that the run ends on a policy, not on one swing of the
meta-updates between timid and bold.

Choices the paper leaves open, each a config field: D_test holds ``test_samples`` (200)
transitions, since the 50-sample limit is the few-shot budget of D_train and of ``adapt``;
each meta-iteration takes ``meta_epochs`` ratio-clipped outer steps on the same data (a PPO-
style outer loop, as in ProMP); inner gradients are norm-clipped like the outer ones. By
default the critic is a shared baseline fitted by Eq. 9 on every task's data of the iteration
(MAML-TRPO and ProMP fit their baselines rather than meta-learn them): the critic only feeds
advantages, which are computed before the inner step, so adapting it buys nothing, and one
meta step per iteration trains it far less than a regression on all the data. ``meta_critic=
True`` meta-learns the critic as the paper describes. O(phi) guides the rollouts
(``guide_mode="behaviour"``, see policy.ppo_be): with the literal Eq. 5 ratio the meta-policy
drifts to full removal power, with guided sampling it does not (reports/maml_ppo_be_choices.md).

First-order is the default (``second_order=False``): the meta-gradient is the gradient of the
D_test loss at theta_i, applied to phi (FOMAML, Finn et al. 2017; Nichol et al. 2018).
``second_order=True`` keeps the graph through the inner SGD steps (``create_graph``), so the
meta-gradient carries the products of Hessians ``prod (I - alpha H_k)``; it is exact for the
loss as a function of phi *with the collected samples held fixed*. Three reasons make first-
order the default: (1) the dependence of D_train's sampling distribution on phi is dropped
in both modes (correcting it needs DiCE/ProMP-style estimators), so the extra Hessian term
does not make the estimator unbiased; (2) where the PPO clip is active the surrogate is
flat and its Hessian term is zero, and the outer loop here takes several clipped epochs;
(3) it costs memory and time that grow with the inner steps. On this small network time is
not the argument: rollouts dominate, and 5 meta-iterations on the 24 tasks took 1.25-1.74 s
each second-order against 1.28-1.29 s first-order (1 and 3 inner steps, shared 2-core
machine, noisy).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

from models.errors import ConfigError
from models.schema import Count, Flag, Real
from policy.buffers import Batch
from policy.learner import OnPolicyLearner
from policy.losses import sgd_steps, value_loss
from policy.ppo_be import PPOBEConfig, PPOBELoss
from policy.rollout import Collector, RolloutResult, episode_stats

LossFn = Callable[[dict], torch.Tensor]


@dataclass
class MetaConfig:
    """Settings of the MAML meta wrapper (Tables 1, 2 and 6 where they give one)."""

    meta_batch_tasks: Count[1, 10_000] = 12
    """Tasks T_A sampled per meta-iteration (of the 24 training tasks)."""
    task_samples: Count[1, 50] = 50
    """Transitions per task for D_train (paper: 50 samples per task; the few-shot budget)."""
    task_envs: Count[1, 10_000] = 10
    """Parallel envs per task rollout (task_samples must be a multiple of it)."""
    test_samples: Count[1, 10**7] = 200
    """Transitions per task for D_test, the outer (meta) loss's data (a multiple of task_envs)."""
    meta_epochs: Count[1, 1000] = 4
    """Outer steps per meta-iteration on the same D_train/D_test (PPO-style, ratio-clipped)."""
    inner_lr: Real[0.0, 10.0] = 0.1
    """Inner SGD step size alpha of Eqs. 10-11 (inner gradients clipped to max_grad_norm)."""
    inner_steps: Count[1, 100] = 1
    """Inner SGD steps per task during meta-training."""
    meta_lr: Real[0.0, 1.0] = 1e-3
    """Meta step size delta of Eq. 13 (Adam; Table 2 learning rate)."""
    second_order: Flag = False
    """Differentiate through the inner steps (see the module docstring)."""
    meta_critic: Flag = False
    """Meta-learn the critic too (paper); default: fit it as a shared baseline (docstring)."""
    fresh_train_zones: Flag = True
    """Collect D_train from fresh zones, as ``adapt`` does on a new task (module docstring)."""


@dataclass
class MAMLPPOBEConfig(PPOBEConfig, MetaConfig):
    """Hyperparameters of MAML-PPO-BE: the learner's, PPO-BE's and the meta wrapper's."""

    total_steps: Count[1, 10**10] = 960_000
    """Environment steps of meta-training (all tasks, D_train and D_test together)."""
    adapt_steps: Count[0, 1000] = 1
    """Gradient steps of the few-shot adaptation to a new task."""
    log_std_init: Real[-10.0, 2.0] = -2.0
    """Initial log std of the policy (0.14) [normalised action]; smaller than PPO's -1 (module docstring)."""
    guide_mode: Literal["mixture", "mean_shift", "behaviour"] = "behaviour"
    """How O(phi) enters Eq. 5; 'behaviour' here, see the module docstring."""


def meta_gradient(
    phi: dict[str, torch.Tensor],
    tasks: Sequence[tuple[LossFn, Callable[[dict], torch.Tensor]]],
    inner_lr: float,
    inner_steps: int,
    second_order: bool,
    max_norm: float | None = None,
) -> tuple[dict[str, torch.Tensor], list[float]]:
    """Mean MAML meta-gradient over tasks (Eqs. 10-13).

    Args:
        phi: Meta-parameters by name (leaf tensors requiring grad).
        tasks: Per task ``(inner_loss, outer_loss)``; each maps a parameter dict to a scalar.
            ``outer_loss`` may sample new data with the adapted parameters it receives.
        inner_lr: alpha.
        inner_steps: Inner SGD steps.
        second_order: Differentiate through the inner steps to phi; else first-order.
        max_norm: Inner-step gradient clip (see ``sgd_steps``); None for none.

    Returns:
        ``(gradient dict like phi, outer loss per task)``.
    """
    names = list(phi)
    total = {k: torch.zeros_like(v) for k, v in phi.items()}
    outer_losses = []
    for inner, outer in tasks:
        start = phi if second_order else {k: v.detach().clone().requires_grad_(True) for k, v in phi.items()}
        adapted, _ = sgd_steps(inner, start, inner_steps, inner_lr, second_order, max_norm)
        loss = outer(adapted)
        wrt = [phi[k] for k in names] if second_order else [adapted[k] for k in names]
        grads = torch.autograd.grad(loss, wrt, allow_unused=True)
        for k, g in zip(names, grads):
            if g is not None:
                total[k] += g.detach()
        outer_losses.append(loss.item())
    n = max(1, len(tasks))
    return {k: v / n for k, v in total.items()}, outer_losses


class MAML:
    """The meta wrapper: a meta-learned initialisation of an on-policy learner over training tasks (Fig. 3).

    Acting, adaptation and the rest of the learner's interface are the wrapped learner's
    (``adapt`` takes the meta-trained inner step size); ``iterate`` is the outer loop.

    Args:
        learner: The on-policy learner whose parameters are meta-learned.
        config: Its hyperparameters, with the ``MetaConfig`` fields.
    """

    def __init__(self, learner: OnPolicyLearner, config) -> None:
        self.learner = learner
        self.cfg = config
        for name in ("task_samples", "test_samples"):
            n = getattr(config, name)
            if n % config.task_envs or n < config.task_envs:
                raise ConfigError(f"{name} = {n} must be a positive multiple of task_envs = {config.task_envs}")
        self._opt_meta: torch.optim.Optimizer | None = None
        self.experience: list = []
        """Each training task's own experience (PPO-BE: its pool and O(phi)), in task order."""

    def __getattr__(self, name: str):
        if name in ("learner", "_opt_meta"):  # not set yet (unpickling): do not recurse
            raise AttributeError(name)
        return getattr(self.learner, name)

    @property
    def opt_meta(self) -> torch.optim.Optimizer:
        """Adam of the meta-update (Eq. 13) on all of the learner's parameters, made on first use."""
        if self._opt_meta is None:
            self._opt_meta = torch.optim.Adam(self.learner.model.parameters(), lr=self.cfg.meta_lr)
        return self._opt_meta

    def adapt(self, env, max_samples: int | None = None, steps: int | None = None) -> dict:
        """Few-shot adaptation: the inner loop itself on the new task, at the inner step size alpha."""
        return self.learner.adapt(env, max_samples, steps, lr=self.cfg.inner_lr)

    def init_workspace(self, env_factory, tasks) -> list[Collector]:
        """One persistent collector (and experience) per training task."""
        ln = self.learner
        cols = []
        for task in tasks:
            env = env_factory([task], self.cfg.task_envs, int(ln.rng.integers(2**31)))
            cols.append(Collector(env, self.cfg.gamma, ln.act_dim))
            self.experience.append(ln.loss_fn.new_task(ln.model))
        return cols

    def iterations_for(self, total_steps: int) -> int:
        """Meta-iterations that spend ``total_steps`` env steps."""
        per = self.cfg.meta_batch_tasks * (self.cfg.task_samples + self.cfg.test_samples)
        return max(1, -(-int(total_steps) // per))

    def _use_task(self, i: int) -> None:
        self.learner.loss_fn.use(self.experience[i])

    def iterate(self, workspace: list[Collector], env_factory=None) -> dict:
        """One meta-iteration over ``meta_batch_tasks`` sampled tasks; returns statistics."""
        cfg, ln = self.cfg, self.learner
        ln.anneal((self.opt_meta, ln.opt_critic), (cfg.meta_lr, cfg.lr_critic), self.iterations_for(cfg.total_steps))
        k = min(cfg.meta_batch_tasks, len(workspace))
        chosen = [int(i) for i in ln.rng.choice(len(workspace), size=k, replace=False)]
        results = []
        phi = dict(ln.model.named_parameters())
        test_cache: dict[int, object] = {}
        batches: list = []

        def task_fns(i: int):
            self._use_task(i)
            if cfg.fresh_train_zones:
                workspace[i].restart()
            buf, res = ln.collect(workspace[i], cfg.task_samples // cfg.task_envs)
            results.append((i, res))
            train_batch = buf.batch()
            batches.append(train_batch)

            def inner(params: dict) -> torch.Tensor:
                self._use_task(i)
                return ln.loss(train_batch, params)[0]

            def outer(params: dict) -> torch.Tensor:
                self._use_task(i)
                if i not in test_cache:  # D_test is sampled once, by the first adapted policy
                    test_params = {key: v.detach() for key, v in params.items()}
                    buf_t, res_t = ln.collect(workspace[i], cfg.test_samples // cfg.task_envs, test_params)
                    results.append((i, res_t))
                    test_cache[i] = buf_t.batch()
                return ln.loss(test_cache[i], params)[0]

            return inner, outer

        fns = [task_fns(i) for i in chosen]
        outer_losses: list[float] = []
        for _ in range(cfg.meta_epochs):
            grads, outer_losses = meta_gradient(
                phi, fns, cfg.inner_lr, cfg.inner_steps, cfg.second_order, cfg.max_grad_norm
            )
            self.opt_meta.zero_grad()
            for key, p in ln.model.named_parameters():
                p.grad = None if (key.startswith("critic") and not cfg.meta_critic) else grads[key].clone()
            # clip actor and critic separately, so that large value errors do not mute the policy
            torch.nn.utils.clip_grad_norm_(ln.model.actor_parameters(), cfg.max_grad_norm)
            torch.nn.utils.clip_grad_norm_(ln.model.critic.parameters(), cfg.max_grad_norm)
            self.opt_meta.step()
        stats: dict = {}
        if not cfg.meta_critic:
            stats["losses/value"] = self.fit_critic(batches + list(test_cache.values()))
        merged = RolloutResult()
        per_task: dict[int, RolloutResult] = {}
        for i, r in results:  # D_train and D_test of a task, in collection order
            both = per_task.setdefault(i, RolloutResult())
            both.trajectories += r.trajectories
            both.episodes += r.episodes
        for i, r in per_task.items():  # Table 1 order: networks first, then P_BE admission and one O(phi) fit
            self._use_task(i)
            ln.after_rollout(r)
            merged.trajectories += r.trajectories
            merged.episodes += r.episodes
        ln.iteration += 1
        stats.update(episode_stats(merged))
        stats["losses/meta_outer"] = float(np.mean(outer_losses))
        stats.update(ln.std_stats())
        return stats

    def fit_critic(self, batches: list) -> float:
        """Fit the shared critic on all of a meta-iteration's data by Eq. 9 (n_epochs, Adam)."""
        ln, c = self.learner, self.cfg
        data = Batch(*(torch.cat(cols) for cols in zip(*batches)))
        losses = []
        for _ in range(c.n_epochs):
            perm = torch.randperm(len(data), generator=ln.gen)
            for start in range(0, len(data), c.batch_size):
                mb = data.select(perm[start : start + c.batch_size])
                vl = value_loss(
                    ln.model.value(mb.obs), mb.values, mb.returns, c.clip_eps, c.clip_value, c.vf_clip_reduce
                )
                ln.opt_critic.zero_grad()
                vl.backward()
                torch.nn.utils.clip_grad_norm_(ln.model.critic.parameters(), c.max_grad_norm)
                ln.opt_critic.step()
                losses.append(vl.item())
        return float(np.mean(losses))

    def state_dict(self, experience: bool = True) -> dict:
        """The learner's state, the meta optimiser and (with ``experience``) every training task's experience."""
        loss = self.learner.loss_fn
        tasks = [loss.task_state(t) for t in self.experience] if experience else []
        meta = self.opt_meta.state_dict() if experience else None
        return {"learner": self.learner.state_dict(experience), "opt_meta": meta, "tasks": tasks}

    def load_state_dict(self, state: dict) -> None:
        """Restore ``state_dict()`` output, building the training tasks' experiences if needed."""
        ln = self.learner
        ln.load_state_dict(state["learner"])
        if state["opt_meta"] is not None:
            self.opt_meta.load_state_dict(state["opt_meta"])
        while len(self.experience) < len(state["tasks"]):
            self.experience.append(ln.loss_fn.new_task(ln.model))
        self.experience = [ln.loss_fn.load_task(t, s) for t, s in zip(self.experience, state["tasks"])]


def make_maml_ppo_be(config: MAMLPPOBEConfig | None = None, seed: int = 0, obs_dim=None, act_dim=3) -> MAML:
    """MAML-PPO-BE: the meta wrapper around the on-policy learner with PPO-BE's loss."""
    cfg = config if config is not None else MAMLPPOBEConfig()
    learner = OnPolicyLearner("maml-ppo-be", PPOBELoss, cfg, seed, obs_dim, act_dim)
    return MAML(learner, learner.cfg)
