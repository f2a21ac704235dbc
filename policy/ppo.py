"""PPO (Eqs. 1-2): clipped surrogate, GAE, clipped value loss and entropy bonus; base of PPO-BE.

Paper-to-code notes. Table 2 gives learning rates eta_a = eta_c = 1e-3 (separate Adam
optimisers for the separate actor and critic networks), gamma 0.99, lambda 0.95, epsilon 0.2,
c1 = 1, c2 = 0.01 and an experience pool P_E of 5000 transitions (``n_envs * n_steps``). Its
"update step size" A_U = C_U = 1e-4 cannot be a number of update steps; we read the number of
update passes as ``n_epochs`` (10, the PPO default) and leave 1e-4 unused. Eq. 8 clips the
value "against the previous time step"; we clip against the value the critic gave the same
state at rollout time (PPO2 / SB3 ``clip_range_vf``), the only reading that is a trust region.
Eq. 9 keeps the *minimum* of the clipped and unclipped squared errors, PPO2 the maximum; the
choice is ``vf_clip_reduce`` ("max" for PPO, "min" is PPO-BE's paper default).

The reward learned from (``reward_margin_mm``). The MDP's reward (policy.reward, Eq. 14 made
finite) rises towards the target until d = Ha - H = 10 um and judges over-grinding by the
measured zone *mean*; under the realism floor (8 % pass variation, 4 um point spread) its
return-optimal aim is 8-13 um above the target, where 20-30 % of zones have a gauge point
below it (computed for a landing spread of 4-8 um; the goal is <= 0.1 %). The learners
therefore learn from the same reward code evaluated on the measured deviation less a safety
margin, d - margin, computed from the observations before and after each pass (never from
hidden task values): landing below the margin counts as over-grinding, and the reward is
flat on [margin, margin + 10 um]. The env, its reward and every metric are unchanged;
``reward_margin_mm=0`` learns from the env's reward exactly.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np
import torch

from models.errors import ConfigError
from models.schema import Count, Flag, Real, check_config
from policy.buffers import Batch
from policy.losses import clipped_surrogate, evaluate, sgd_steps, value_loss
from policy.networks import H0_MM, HA0_MM, ActorCritic, gaussian_log_prob
from policy.reward import RewardConfig, reward_terms, total_reward
from policy.rollout import Collector, RolloutResult, episode_stats


@dataclass
class PPOConfig:
    """Hyperparameters of PPO (paper Table 2 defaults where it gives one)."""

    total_steps: Count[1, 10**10] = 200_000
    """Environment steps of training (all envs together; rounded up to whole rollouts)."""
    n_envs: Count[1, 100_000] = 20
    """Parallel zone envs per rollout."""
    n_steps: Count[1, 1_000_000] = 250
    """Steps per env per rollout; n_envs * n_steps is the experience pool P_E (Table 2: 5000)."""
    n_epochs: Count[1, 1000] = 10
    """Passes over each rollout (Table 1 A_U, C_U)."""
    batch_size: Count[1, 10**8] = 250
    """Minibatch size n (Table 1)."""
    lr_actor: Real[0.0, 1.0] = 1e-3
    """Actor learning rate eta_a (Table 2)."""
    lr_critic: Real[0.0, 1.0] = 1e-3
    """Critic learning rate eta_c (Table 2)."""
    gamma: Real[0.0, 1.0] = 0.99
    """Discount factor gamma (Table 2)."""
    gae_lambda: Real[0.0, 1.0] = 0.95
    """GAE parameter lambda (Table 2)."""
    clip_eps: Real[0.001, 1.0] = 0.2
    """Ratio clip epsilon of Eq. 1 and value clip of Eq. 8 (Table 2)."""
    vf_coef: Real[0.0, 100.0] = 1.0
    """Value-loss coefficient c1 (Table 2)."""
    ent_coef: Real[0.0, 10.0] = 0.01
    """Entropy coefficient c2 (Table 2)."""
    clip_value: Flag = True
    """Clip the critic against its rollout-time value (Eq. 8)."""
    vf_clip_reduce: Literal["max", "min"] = "max"
    """Combine clipped/unclipped value errors by 'max' (PPO2) or 'min' (paper Eq. 9)."""
    normalize_advantage: Flag = True
    """Normalise advantages per minibatch (as SB3 and CleanRL)."""
    max_grad_norm: Real[1e-6, 1e6] = 0.5
    """Gradient-norm clip per network (SB3 default; the paper gives none)."""
    reward_scale: Real[1e-6, 1e6] = 1.0
    """Factor applied to env rewards before learning."""
    log_std_init: Real[-10.0, 2.0] = -1.0
    """Initial log standard deviation of the Gaussian policy [normalised action]."""
    actor_output: Literal["tanh", "softmax"] = "tanh"
    """Actor output: 'tanh' (default) or 'softmax' (Table 3 literally; see networks.py)."""
    features: Literal["allowance", "raw"] = "allowance"
    """Network inputs: 'allowance' (observation plus log allowance and log rate) or 'raw' (networks.py)."""
    reward_margin_mm: Real[0.0, 1.0] = 0.015
    """Safety margin of the learned-from reward above the target [mm]; 0: the env's reward (docstring)."""
    band_mm: Real[0.001, 1.0] = 0.05
    """Tolerance band of the learned-from reward [mm] (the MDP's)."""
    reward_pass_cost: Real[0.0, 10.0] = 0.02
    """Per-pass weight of the learned-from reward when the margin is > 0 (the MDP's default: 0.02)."""
    adapt_samples: Count[0, 50] = 50
    """Most transitions a few-shot adaptation to a new task may collect."""
    adapt_steps: Count[0, 1000] = 3
    """Gradient steps of a few-shot adaptation."""
    adapt_lr: Real[0.0, 1.0] = 1e-3
    """SGD step size of a few-shot adaptation."""


class PPO:
    """Proximal policy optimisation on a batched zone env; the base of PPO-BE and MAML-PPO-BE.

    Args:
        config: Hyperparameters.
        seed: Seed of network initialisation, action sampling and shuffles.
        obs_dim: Observation width.
        act_dim: Action width.
    """

    name = "ppo"
    Config = PPOConfig

    def __init__(self, config: PPOConfig | None = None, seed: int = 0, obs_dim=3, act_dim=3):
        self.cfg = check_config(config if config is not None else self.Config(), self.name)
        if self.cfg.vf_clip_reduce not in ("max", "min"):
            raise ConfigError(f"vf_clip_reduce {self.cfg.vf_clip_reduce!r} is unknown; known: max, min")
        self.seed = int(seed)
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        with torch.random.fork_rng():
            torch.manual_seed(self.seed)
            self.model = ActorCritic(
                obs_dim,
                act_dim,
                output=self.cfg.actor_output,
                log_std_init=self.cfg.log_std_init,
                features=self.cfg.features,
            )
            self._build_extra()
        self.gen = torch.Generator().manual_seed(self.seed + 1)
        self.rng = np.random.default_rng(self.seed + 2)
        self.opt_actor = torch.optim.Adam(self.model.actor_parameters(), lr=self.cfg.lr_actor)
        self.opt_critic = torch.optim.Adam(self.model.critic.parameters(), lr=self.cfg.lr_critic)
        self.num_timesteps = 0
        self.iteration = 0
        self.aim_mm: float | None = None

    def _build_extra(self) -> None:
        """Hook for subclasses to build more networks under the seeded RNG."""

    # -- acting ---------------------------------------------------------------------------
    @torch.no_grad()
    def policy_step(self, obs: torch.Tensor, params: dict | None = None):
        """Sample unclipped actions; returns ``(actions, log_prob, value)``."""
        _, _, value, mean, log_std = evaluate(self.model, obs, obs.new_zeros(obs.shape[0], 3), params)
        actions = mean + torch.exp(log_std) * torch.randn(mean.shape, generator=self.gen)
        return actions, gaussian_log_prob(actions, mean, log_std), value

    @torch.no_grad()
    def value_fn(self, obs: torch.Tensor, params: dict | None = None) -> torch.Tensor:
        """Critic values of ``obs``."""
        return evaluate(self.model, obs, obs.new_zeros(obs.shape[0], 3), params)[2]

    @torch.no_grad()
    def act(self, obs, info=None, deterministic: bool = True) -> np.ndarray:
        """Process parameters for a batch of observations (DecisionMaker.act).

        Args:
            obs: Observations (N, 3) or (3,).
            info: Ignored; learned policies see only the observation.
            deterministic: Use the policy mean rather than a sample.

        Returns:
            Normalised actions in [-1, 1], shape (N, 3).
        """
        obs_t = torch.as_tensor(np.atleast_2d(np.asarray(obs, dtype=np.float32)))
        a = self.model.mean(obs_t) if deterministic else self.policy_step(obs_t)[0]
        return np.clip(a.numpy(), -1.0, 1.0)

    def bind(self, env) -> None:
        """Learned policies need nothing from the env but its observations (DecisionMaker.bind)."""

    def observe(self, *args, **kwargs) -> None:
        """Learned policies keep no per-zone state (DecisionMaker.observe)."""

    # -- losses ---------------------------------------------------------------------------
    def loss_log_prob(self, out, batch: Batch) -> torch.Tensor:
        """Log-probability entering the ratio; PPO-BE overrides it with Eq. 5."""
        return out[0]

    def loss(self, batch: Batch, params: dict | None = None):
        """PPO objective of Eq. 2 as a loss (negated), with diagnostic statistics."""
        out = evaluate(self.model, batch.obs, batch.actions, params)
        adv = batch.advantages
        if self.cfg.normalize_advantage and adv.numel() > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        log_ratio = self.loss_log_prob(out, batch) - batch.log_probs
        pg = clipped_surrogate(log_ratio, adv, self.cfg.clip_eps)
        vl = value_loss(
            out[2],
            batch.values,
            batch.returns,
            self.cfg.clip_eps,
            self.cfg.clip_value,
            self.cfg.vf_clip_reduce,
        )
        ent = out[1].mean()
        loss = pg + self.cfg.vf_coef * vl - self.cfg.ent_coef * ent
        with torch.no_grad():
            kl = ((torch.exp(log_ratio) - 1) - log_ratio).mean()
        stats = {"policy": pg.item(), "value": vl.item(), "entropy": ent.item(), "approx_kl": kl.item()}
        return loss, stats

    # -- training -------------------------------------------------------------------------
    def init_workspace(self, env_factory, tasks) -> Collector:
        """The picklable training state outside the networks: here, a collector on all tasks."""
        env = env_factory(list(tasks), self.cfg.n_envs, int(self.rng.integers(2**31)))
        return Collector(env, self.cfg.gamma)

    def iterations_for(self, total_steps: int) -> int:
        """Number of ``iterate`` calls that spend ``total_steps`` env steps."""
        return max(1, -(-int(total_steps) // (self.cfg.n_envs * self.cfg.n_steps)))

    def learned_reward(self, obs: np.ndarray, post: np.ndarray, env_reward: np.ndarray) -> np.ndarray:
        """The reward learned from: policy.reward on the measured deviation less the margin (docstring).

        Args:
            obs: Observations before the pass (N, 3).
            post: Observations after it (N, 3), the episode's last one for finished envs.
            env_reward: The env's reward (N,), returned as is when the margin is 0.

        Returns:
            Rewards (N,).
        """
        m = self.cfg.reward_margin_mm
        if m == 0.0:
            return env_reward
        d_old = obs[:, 1].astype(float) * HA0_MM - obs[:, 0].astype(float) * H0_MM - m
        d_new = post[:, 1].astype(float) * HA0_MM - post[:, 0].astype(float) * H0_MM - m
        rcfg = RewardConfig(pass_cost=self.cfg.reward_pass_cost)
        return total_reward(reward_terms(d_old, d_new, self.cfg.band_mm, rcfg), rcfg)

    def collect(self, collector: Collector, n_steps: int, params: dict | None = None):
        """One rollout with the (optionally substituted) policy, rewards scaled."""
        buf, result = collector.collect(
            lambda o: self.policy_step(o, params),
            lambda o: self.value_fn(o, params),
            n_steps,
            self.cfg.gae_lambda,
            self.learned_reward if self.cfg.reward_margin_mm else None,
        )
        if self.cfg.reward_scale != 1.0:
            buf.rewards *= self.cfg.reward_scale
            buf.finish(
                self.value_fn(torch.as_tensor(collector.obs), params).numpy(), self.cfg.gamma, self.cfg.gae_lambda
            )
        self.num_timesteps += buf.pos * buf.n_envs
        return buf, result

    def after_rollout(self, result: RolloutResult) -> dict:
        """Hook run after each rollout (PPO-BE fills its pool here)."""
        return {}

    def update(self, batch: Batch) -> dict:
        """``n_epochs`` passes of minibatch Adam steps on the PPO loss."""
        stats: list[dict] = []
        n = len(batch)
        for _ in range(self.cfg.n_epochs):
            perm = torch.randperm(n, generator=self.gen)
            for start in range(0, n, self.cfg.batch_size):
                loss, st = self.loss(batch.select(perm[start : start + self.cfg.batch_size]))
                self.opt_actor.zero_grad()
                self.opt_critic.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.model.actor_parameters(), self.cfg.max_grad_norm)
                torch.nn.utils.clip_grad_norm_(self.model.critic.parameters(), self.cfg.max_grad_norm)
                self.opt_actor.step()
                self.opt_critic.step()
                stats.append(st)
        return {f"losses/{k}": float(np.mean([s[k] for s in stats])) for k in stats[0]}

    def iterate(self, workspace: Collector, env_factory=None) -> dict:
        """One rollout of ``n_steps`` and one update; returns logged statistics."""
        buf, result = self.collect(workspace, self.cfg.n_steps)
        stats = self.update(buf.batch())
        stats.update(self.after_rollout(result))  # Table 1: networks first, then P_BE and O(phi)
        self.iteration += 1
        stats.update(episode_stats(result))
        stats["charts/std"] = torch.exp(self.model.log_std).mean().item()
        return stats

    # -- few-shot adaptation ----------------------------------------------------------------
    def adapt(self, env, max_samples: int | None = None, steps: int | None = None) -> dict:
        """Fine-tune on a new task from at most ``max_samples`` transitions (DecisionMaker.adapt).

        Collects ``max_samples // num_envs`` steps of every env of ``env`` with the current
        policy and takes ``steps`` plain SGD steps on the full-batch loss (the MAML inner step
        of Eq. 10 and Eq. 11).

        Args:
            env: Batched env of the new task.
            max_samples: Transition budget (default ``adapt_samples``, at most 50 per DESIGN.md).
            steps: Gradient steps (default ``adapt_steps``).

        Returns:
            Statistics of the adaptation (samples used, last loss).
        """
        max_samples = self.cfg.adapt_samples if max_samples is None else int(max_samples)
        steps = self.cfg.adapt_steps if steps is None else int(steps)
        collector = Collector(env, self.cfg.gamma)
        n_steps = max_samples // collector.n_envs
        if n_steps < 1:
            raise ConfigError(
                f"adaptation budget of {max_samples} samples is below one step of {collector.n_envs} envs"
            )
        buf, result = self.collect(collector, n_steps)
        params = {k: v.detach().clone().requires_grad_(True) for k, v in self.model.named_parameters()}
        batch = buf.batch()
        params, loss = self.inner_steps(params, batch, steps, self.adapt_lr, create_graph=False)
        self.after_rollout(result)
        with torch.no_grad():
            for k, p in self.model.named_parameters():
                p.copy_(params[k])
        return {"samples": buf.pos * buf.n_envs, "loss": loss}

    @property
    def adapt_lr(self) -> float:
        """SGD step size of ``adapt``."""
        return self.cfg.adapt_lr

    def inner_steps(self, params: dict, batch: Batch, steps: int, lr: float, create_graph: bool):
        """``steps`` SGD steps of Eqs. 10-11 on this learner's loss over ``batch``."""
        return sgd_steps(lambda p: self.loss(batch, p)[0], params, steps, lr, create_graph, self.cfg.max_grad_norm)

    # -- checkpoints ------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything needed to continue training bit-identically (networks, optimisers, RNGs)."""
        return {
            "model": self.model.state_dict(),
            "opt_actor": self.opt_actor.state_dict(),
            "opt_critic": self.opt_critic.state_dict(),
            "gen": self.gen.get_state(),
            "rng": copy.deepcopy(self.rng.bit_generator.state),
            "num_timesteps": self.num_timesteps,
            "iteration": self.iteration,
            "config": asdict(self.cfg),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore ``state_dict()`` output."""
        self.model.load_state_dict(state["model"])
        self.opt_actor.load_state_dict(state["opt_actor"])
        self.opt_critic.load_state_dict(state["opt_critic"])
        self.gen.set_state(state["gen"])
        self.rng.bit_generator.state = state["rng"]
        self.num_timesteps = int(state["num_timesteps"])
        self.iteration = int(state["iteration"])
