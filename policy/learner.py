"""The one on-policy learner: rollouts, GAE, minibatch updates and few-shot adaptation, with a loss plugged in.

PPO, PPO-BE and REINFORCE (the MAML baseline's inner loop) differ only in their loss and in
what they keep of their experience, so each is a *loss* object plugged into this learner
(policy.ppo.PPOLoss, policy.ppo_be.PPOBELoss, policy.maml_vpg.VPGLoss), and MAML wraps the
learner (policy.maml_ppo_be.MAML). A loss is called as ``loss(model, batch, params)`` and
returns ``(scalar, stats)``; its experience hooks (no-ops for PPO and VPG) are:
    ``bind(model, obs_dim, act_dim, gen)``  build its own networks (under the learner's seed)
    ``behaviour(model, obs, heads, params, gen)``  draw rollout actions itself, or return None
    ``after_rollout(result, gen)``          learn from the finished trajectories (PPO-BE's pool)
    ``new_task(model)`` / ``use(task)``     a fresh per-task experience / switch to one
    ``state_dict()`` / ``load_state_dict()``

Paper-to-code notes. Table 2 gives learning rates eta_a = eta_c = 1e-3 (separate Adam
optimisers for the separate actor and critic networks), gamma 0.99, lambda 0.95, c1 = 1,
c2 = 0.01 and an experience pool P_E of 5000 transitions (``n_envs * n_steps``). Its "update
step size" A_U = C_U = 1e-4 cannot be a number of update steps; we read the number of update
passes as ``n_epochs`` (10, the PPO default) and leave 1e-4 unused.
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
from policy.losses import evaluate, sgd_steps
from policy.networks import ActorCritic, draw, judge
from policy.rollout import Collector, RolloutResult, episode_stats
from policy.zone_dynamics import HIGH, LOW, REFERENCE_ACTION, process_to_action
from policy.zone_state import obs_dim as obs_width

FULL_POWER = np.array([HIGH[0], HIGH[1], LOW[2]])
"""The process of the deepest pass: full force and spindle speed, slowest feed (F [N], Rs [rpm], Ms [mm/s])."""


@dataclass
class OnPolicyConfig:
    """Settings every on-policy learner shares (paper Table 2 defaults where it gives one)."""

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
    vf_coef: Real[0.0, 100.0] = 1.0
    """Value-loss coefficient c1 (Table 2)."""
    ent_coef: Real[0.0, 10.0] = 0.01
    """Entropy coefficient c2 (Table 2)."""
    normalize_advantage: Flag = True
    """Normalise advantages per minibatch (as SB3 and CleanRL)."""
    max_grad_norm: Real[1e-6, 1e6] = 0.5
    """Gradient-norm clip per network (SB3 default; the paper gives none)."""
    reward_scale: Real[1e-6, 1e6] = 1.0
    """Factor applied to env rewards before learning."""
    anneal_lr: Flag = True
    """Anneal the learning rates linearly to zero over the run (CleanRL's PPO default)."""
    log_std_init: Real[-10.0, 2.0] = -1.0
    """Initial log standard deviation of the Gaussian policy [normalised action]."""
    actor_output: Literal["tanh", "softmax"] = "tanh"
    """Actor output: 'tanh' (default) or 'softmax' (Table 3 literally; see networks.py)."""
    features: Literal["allowance", "raw"] = "allowance"
    """Network inputs: 'allowance' (observation plus log allowances and log rate) or 'raw' (networks.py)."""
    obs: Literal["gauge", "paper"] = "gauge"
    """State: 'gauge' (the paper's plus the gauge's filtered points) or 'paper' (H, Ha, Ma; zone_state.py)."""
    reward: Literal["points", "paper"] = "points"
    """Reward learned from: 'points' (Eq. 14 on the lowest estimated point) or 'paper' (Eq. 14 per pass on the mean)."""
    overgrind_weight: Real[0.0, 10_000.0] = 20.0
    """Weight of the over-grinding term of the reward learned from (policy.reward's default)."""
    pass_cost: Real[0.0, 10.0] = 0.03
    """Weight of the per-pass term of the reward learned from (policy.reward's default)."""
    stop_guard_mm: Real[0.0, 0.02] = 0.0
    """Guard of the stop rule of the zone MDP trained on [mm] (models.stop_rule): 0 the band alone, 0.01 the cell's."""
    head: Literal["mixture", "gaussian"] = "mixture"
    """Policy head: 'mixture' (a discrete choice of Gaussians) or 'gaussian' (networks.py)."""
    components: Count[1, 16] = 2
    """Gaussians of a mixture head."""
    std: Literal["state", "param"] = "state"
    """Policy std: 'state' (an actor output) or 'param' (a learned constant; networks.py)."""
    mean_reach: Real[0.1, 10.0] = 1.1
    """Largest |mean| of the policy [normalised action]; > 1 lets it reach the box's edge (networks.py)."""
    component_init: Literal["reference-full", "spread"] = "reference-full"
    """A 2-component head's initial means: 'reference-full' (the reference process and full power) or 'spread'."""
    adapt_samples: Count[0, 50] = 50
    """Most transitions a few-shot adaptation to a new task may collect."""
    adapt_steps: Count[0, 1000] = 3
    """Gradient steps of a few-shot adaptation."""
    adapt_lr: Real[0.0, 1.0] = 1e-3
    """SGD step size of a few-shot adaptation."""


def initial_means(config: OnPolicyConfig, act_dim: int):
    """Initial component means of a mixture head [normalised action], or None to spread them.

    ``reference-full`` starts one component at the reference process (40 N, 350 rpm, 6 mm/s),
    where a finishing pass's depth is set by the feed alone, and one at full removal power
    (65 N, 600 rpm, 2 mm/s), where the approach passes of a thick zone belong: a process
    engineer's two starting points, which the learner moves from. It applies to a two-component
    head on the zone MDP's three process parameters; anything else is spread.
    """
    if config.component_init == "spread" or config.head != "mixture" or config.components != 2 or act_dim != 3:
        return None
    return np.stack([process_to_action(REFERENCE_ACTION), process_to_action(FULL_POWER)])


class OnPolicyLearner:
    """An on-policy actor-critic learner on a batched zone env with a pluggable loss (module docstring).

    Args:
        name: The learner's name (``policy.train.ALGORITHMS``).
        loss: The loss class (or any callable from the checked config to the loss object).
        config: Hyperparameters (``OnPolicyConfig`` or a dataclass extending it); every field
            is checked against its type and range before anything is built (ConfigError).
        seed: Seed of network initialisation, action sampling and shuffles.
        obs_dim: Observation width; that of ``config.obs`` when None.
        act_dim: Action width.
    """

    def __init__(self, name: str, loss, config: OnPolicyConfig, seed: int = 0, obs_dim=None, act_dim=3):
        self.name = name
        self.cfg = check_config(config, name)
        self.loss_fn = loss(self.cfg)
        self.seed = int(seed)
        self.obs_dim = obs_width(config.obs) if obs_dim is None else int(obs_dim)
        self.act_dim = int(act_dim)
        with torch.random.fork_rng():
            torch.manual_seed(self.seed)
            self.model = ActorCritic(
                self.obs_dim,
                self.act_dim,
                output=config.actor_output,
                log_std_init=config.log_std_init,
                features=config.features,
                head=config.head,
                components=config.components,
                std=config.std,
                mean_reach=config.mean_reach,
                init_means=initial_means(config, self.act_dim),
            )
            self.gen = torch.Generator().manual_seed(self.seed + 1)
            self.loss_fn.bind(self.model, self.obs_dim, self.act_dim, self.gen)
        self.rng = np.random.default_rng(self.seed + 2)
        self._opt: dict[str, torch.optim.Optimizer] = {}
        self.num_timesteps = 0
        self.iteration = 0
        self.aim_mm: float | None = None

    @property
    def opt_actor(self) -> torch.optim.Optimizer:
        """Adam on the actor (and a parameter log std), made on first use."""
        if "actor" not in self._opt:
            self._opt["actor"] = torch.optim.Adam(self.model.actor_parameters(), lr=self.cfg.lr_actor)
        return self._opt["actor"]

    @property
    def opt_critic(self) -> torch.optim.Optimizer:
        """Adam on the critic, made on first use (a policy that only acts never makes one)."""
        if "critic" not in self._opt:
            self._opt["critic"] = torch.optim.Adam(self.model.critic.parameters(), lr=self.cfg.lr_critic)
        return self._opt["critic"]

    # -- acting ---------------------------------------------------------------------------
    @torch.no_grad()
    def policy_step(self, obs: torch.Tensor, params: dict | None = None):
        """Draw stored actions (the loss's behaviour policy if it has one); ``(actions, log_prob, value)``."""
        heads = evaluate(self.model, obs, None, params)
        drawn = self.loss_fn.behaviour(self.model, obs, heads, params, self.gen)
        if drawn is not None:
            return drawn
        actions = draw(heads, self.gen)
        return actions, judge(heads, actions).log_prob, heads.value

    @torch.no_grad()
    def value_fn(self, obs: torch.Tensor, params: dict | None = None) -> torch.Tensor:
        """Critic values of ``obs``."""
        return self.model.value(obs) if params is None else evaluate(self.model, obs, None, params).value

    @torch.no_grad()
    def act(self, obs, info=None, deterministic: bool = True) -> np.ndarray:
        """Process parameters for a batch of observations (DecisionMaker.act).

        Args:
            obs: Observations (N, obs_dim) or (obs_dim,).
            info: Ignored; learned policies see only the observation.
            deterministic: Use the most probable component's mean rather than a sample.

        Returns:
            Normalised actions in [-1, 1], shape (N, act_dim).
        """
        obs_t = torch.as_tensor(np.atleast_2d(np.asarray(obs, dtype=np.float32)))
        a = self.model.mean(obs_t) if deterministic else self.model.sample(obs_t, self.gen)[:, : self.act_dim]
        return np.clip(a.numpy(), -1.0, 1.0)

    def bind(self, env) -> None:
        """Learned policies need nothing from the env but its observations (DecisionMaker.bind)."""

    def observe(self, *args, **kwargs) -> None:
        """Learned policies keep no per-zone state (DecisionMaker.observe)."""

    # -- training -------------------------------------------------------------------------
    def loss(self, batch: Batch, params: dict | None = None):
        """The plugged-in loss of ``batch`` at the model's (or the substituted) parameters."""
        return self.loss_fn(self.model, batch, params)

    def init_workspace(self, env_factory, tasks) -> Collector:
        """The picklable training state outside the networks: here, a collector on all tasks."""
        env = env_factory(list(tasks), self.cfg.n_envs, int(self.rng.integers(2**31)))
        return Collector(env, self.cfg.gamma, self.act_dim)

    def iterations_for(self, total_steps: int) -> int:
        """Number of ``iterate`` calls that spend ``total_steps`` env steps."""
        return max(1, -(-int(total_steps) // (self.cfg.n_envs * self.cfg.n_steps)))

    def collect(self, collector: Collector, n_steps: int, params: dict | None = None):
        """One rollout of ``n_steps`` per env with the (optionally substituted) policy, rewards scaled."""
        buf, result = collector.collect(
            lambda o: self.policy_step(o, params), lambda o: self.value_fn(o, params), n_steps, self.cfg.gae_lambda
        )
        if self.cfg.reward_scale != 1.0:
            buf.rewards *= self.cfg.reward_scale
            last = self.value_fn(torch.as_tensor(collector.obs), params).numpy()
            buf.finish(last, self.cfg.gamma, self.cfg.gae_lambda)
        self.num_timesteps += buf.pos * buf.n_envs
        return buf, result

    def after_rollout(self, result: RolloutResult) -> dict:
        """Let the loss learn from the finished trajectories (PPO-BE: pool and O(phi))."""
        return self.loss_fn.after_rollout(result, self.gen)

    def update(self, batch: Batch) -> dict:
        """``n_epochs`` passes of minibatch Adam steps on the loss."""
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

    def anneal(self, optimizers, rates, n_iter: int) -> None:
        """Set each optimiser's learning rate to its base rate times the run's remaining share (``anneal_lr``)."""
        if not self.cfg.anneal_lr:
            return
        left = max(0.0, 1.0 - self.iteration / max(1, n_iter))
        for opt, lr in zip(optimizers, rates):
            for group in opt.param_groups:
                group["lr"] = lr * left

    def iterate(self, workspace: Collector, env_factory=None) -> dict:
        """One rollout and one update; returns logged statistics."""
        c = self.cfg
        self.anneal((self.opt_actor, self.opt_critic), (c.lr_actor, c.lr_critic), self.iterations_for(c.total_steps))
        buf, result = self.collect(workspace, self.cfg.n_steps)
        stats = self.update(buf.batch())
        stats.update(self.after_rollout(result))  # Table 1: networks first, then P_BE and O(phi)
        self.iteration += 1
        stats.update(episode_stats(result))
        stats.update(self.std_stats())
        return stats

    @torch.no_grad()
    def std_stats(self) -> dict:
        """Mean policy std at the last rollout's start states (``charts/std``)."""
        if self.model.log_std is not None:
            return {"charts/std": torch.exp(self.model.log_std).mean().item()}
        return {}

    # -- few-shot adaptation ----------------------------------------------------------------
    def adapt(self, env, max_samples: int | None = None, steps: int | None = None, lr: float | None = None) -> dict:
        """Fine-tune on a new task from at most ``max_samples`` transitions (DecisionMaker.adapt).

        The loss starts a fresh experience for the task (PPO-BE: an empty pool and an O(phi) at
        the policy's mean); ``max_samples // num_envs`` steps of every env of ``env`` are
        collected with the current policy and ``steps`` plain SGD steps are taken on the
        full-batch loss (the MAML inner step of Eqs. 10 and 11).

        Args:
            env: Batched env of the new task.
            max_samples: Transition budget (default ``adapt_samples``, at most 50 per DESIGN.md).
            steps: Gradient steps (default ``adapt_steps``).
            lr: SGD step size (default ``adapt_lr``; MAML passes its inner step size).

        Returns:
            Statistics of the adaptation (samples used, last loss).
        """
        max_samples = self.cfg.adapt_samples if max_samples is None else int(max_samples)
        steps = self.cfg.adapt_steps if steps is None else int(steps)
        lr = self.cfg.adapt_lr if lr is None else float(lr)
        self.loss_fn.use(self.loss_fn.new_task(self.model))
        collector = Collector(env, self.cfg.gamma, self.act_dim)
        n_steps = max_samples // collector.n_envs
        if n_steps < 1:
            raise ConfigError(
                f"adaptation budget of {max_samples} samples is below one step of {collector.n_envs} envs"
            )
        buf, _ = self.collect(collector, n_steps)
        params = {k: v.detach().clone().requires_grad_(True) for k, v in self.model.named_parameters()}
        params, loss = self.inner_steps(params, buf.batch(), steps, lr, create_graph=False)
        with torch.no_grad():
            for k, p in self.model.named_parameters():
                p.copy_(params[k])
        return {"samples": buf.pos * buf.n_envs, "loss": loss}

    def inner_steps(self, params: dict, batch: Batch, steps: int, lr: float, create_graph: bool):
        """``steps`` SGD steps of Eqs. 10-11 on the loss over ``batch``."""
        return sgd_steps(lambda p: self.loss(batch, p)[0], params, steps, lr, create_graph, self.cfg.max_grad_norm)

    # -- checkpoints ------------------------------------------------------------------------
    def state_dict(self, experience: bool = True) -> dict:
        """Everything needed to continue training bit-identically (networks, optimisers, RNGs, loss).

        Args:
            experience: Include the optimisers' states and what the loss has kept of its
                experience (PPO-BE's pool); a shipped policy, which only acts and adapts by
                SGD, leaves them out.
        """
        return {
            "model": self.model.state_dict(),
            "opt_actor": self.opt_actor.state_dict() if experience else None,
            "opt_critic": self.opt_critic.state_dict() if experience else None,
            "gen": self.gen.get_state(),
            "rng": copy.deepcopy(self.rng.bit_generator.state),
            "num_timesteps": self.num_timesteps,
            "iteration": self.iteration,
            "config": asdict(self.cfg),
            "loss": self.loss_fn.state_dict(experience),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore ``state_dict()`` output."""
        self.model.load_state_dict(state["model"])
        for name in ("opt_actor", "opt_critic"):
            if state[name] is not None:
                getattr(self, name).load_state_dict(state[name])
        self.gen.set_state(state["gen"])
        self.rng.bit_generator.state = state["rng"]
        self.num_timesteps = int(state["num_timesteps"])
        self.iteration = int(state["iteration"])
        self.loss_fn.load_state_dict(state["loss"])
