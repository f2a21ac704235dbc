"""Rollout collection from a batched zone env: auto-reset, truncation bootstrap, trajectories."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from policy.buffers import RolloutBuffer

PolicyStep = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor, torch.Tensor]]
"""obs (N, D) -> (stored actions (N, W), log_prob (N,), value (N,)), evaluated without grad.

The stored actions' first ``act_dim`` columns are the unclipped process parameters; a mixture
policy appends the index of the component that drew them (policy.networks)."""
ValueFn = Callable[[torch.Tensor], torch.Tensor]
"""obs (B, D) -> value (B,), evaluated without grad."""


@dataclass
class Trajectory:
    """One finished episode: executed actions in [-1, 1] and the rewards they earned."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray

    @property
    def ret(self) -> float:
        """Undiscounted return O_n = r_1 + ... + r_T (Eq. 3)."""
        return float(np.sum(self.rewards))

    def __len__(self) -> int:
        return int(self.rewards.shape[0])


@dataclass
class RolloutResult:
    """What one call of ``Collector.collect`` produced besides the buffer."""

    trajectories: list[Trajectory] = field(default_factory=list)
    episodes: list[dict[str, Any]] = field(default_factory=list)


def reset_obs(env) -> np.ndarray:
    """``env.reset()`` as an (N, obs_dim) float32 array (accepts a gymnasium ``(obs, info)``)."""
    out = env.reset()
    if isinstance(out, tuple):
        out = out[0]
    return np.asarray(out, dtype=np.float32)


def _episode_row(info: dict, i: int) -> dict[str, Any]:
    """End-of-episode metrics of env ``i`` from ``info["episode"]`` (dict of arrays or list)."""
    ep = info.get("episode")
    if ep is None:
        return {}
    if isinstance(ep, dict):
        if "env" in ep:  # arrays over the done envs only, env ids in ep["env"]
            hit = np.flatnonzero(np.asarray(ep["env"]) == i)
            if hit.size == 0:
                return {}
            j = int(hit[0])
            return {k: v[j] for k, v in ep.items() if k != "env"}
        return {k: (v[i] if isinstance(v, np.ndarray | list | tuple) else v) for k, v in ep.items()}
    return dict(ep[i]) if ep[i] is not None else {}


class Collector:
    """Steps a batched env with a policy, keeping the open episodes between calls.

    The collector is picklable (env included), so a checkpoint can carry the exact state of
    the episodes in progress.

    Args:
        env: A batched env with the CONTRACT.md interface (``num_envs`` attribute optional).
        gamma: Discount used to fold a truncated episode's bootstrap value into its reward.
        act_dim: Width of the env's actions (the first columns of the stored actions).
    """

    def __init__(self, env, gamma: float, act_dim: int = 3) -> None:
        self.env = env
        self.gamma = float(gamma)
        self.act_dim = int(act_dim)
        self.obs = reset_obs(env)
        self.n_envs = int(self.obs.shape[0])
        self._open: list[list[tuple[np.ndarray, np.ndarray, float]]] = [[] for _ in range(self.n_envs)]

    def restart(self) -> None:
        """Reset every env and drop the episodes in progress (their partial trajectories are lost)."""
        self.obs = reset_obs(self.env)
        self._open = [[] for _ in range(self.n_envs)]

    def collect(self, policy_step: PolicyStep, value_fn: ValueFn, n_steps: int, lam: float):
        """Run ``n_steps`` steps of every env into a new buffer with GAE computed.

        Args:
            policy_step: Sampling policy, see ``PolicyStep``.
            value_fn: Critic for bootstrapping truncated episodes and the last step.
            n_steps: Steps per env.
            lam: GAE lambda.

        Returns:
            ``(buffer, RolloutResult)``.
        """
        buf: RolloutBuffer | None = None
        result = RolloutResult()
        for _ in range(n_steps):
            obs_t = torch.as_tensor(self.obs)
            raw, logp, value = policy_step(obs_t)
            raw_np = raw.numpy().astype(np.float32)
            if buf is None:
                buf = RolloutBuffer(n_steps, self.n_envs, self.obs.shape[1], raw_np.shape[1])
            act = np.clip(raw_np[:, : self.act_dim], -1.0, 1.0)
            next_obs, reward, terminated, truncated, info = self.env.step(act)
            env_reward = np.asarray(reward, dtype=np.float64)
            terminated = np.asarray(terminated, dtype=bool)
            truncated = np.asarray(truncated, dtype=bool)
            done = terminated | truncated
            reward = env_reward.copy()
            boot = truncated & ~terminated
            if boot.any():
                final = np.asarray(info["final_obs"], dtype=np.float32)[boot]
                reward[boot] += self.gamma * value_fn(torch.as_tensor(final)).numpy()
            buf.add(self.obs, raw_np, logp.numpy(), value.numpy(), reward, done)
            for i in range(self.n_envs):
                self._open[i].append((self.obs[i].copy(), act[i].copy(), float(env_reward[i])))
                if done[i]:
                    steps = self._open[i]
                    result.trajectories.append(
                        Trajectory(
                            np.stack([s[0] for s in steps]),
                            np.stack([s[1] for s in steps]),
                            np.array([s[2] for s in steps]),
                        )
                    )
                    row = _episode_row(info, i)
                    row.setdefault("return", result.trajectories[-1].ret)
                    row.setdefault("length", len(steps))
                    result.episodes.append(row)
                    self._open[i] = []
            self.obs = np.asarray(next_obs, dtype=np.float32)
        last_v = value_fn(torch.as_tensor(self.obs)).numpy()
        buf.finish(last_v, self.gamma, lam)
        return buf, result


def episode_stats(result: RolloutResult) -> dict:
    """Mean episode return and length (``charts/``) and env end-of-episode metrics (``process/``)."""
    if not result.episodes:
        return {}
    out = {
        "charts/episode_return": float(np.mean([e["return"] for e in result.episodes])),
        "charts/episode_length": float(np.mean([e["length"] for e in result.episodes])),
    }
    for key in result.episodes[0]:
        if key in ("return", "length", "task", "env"):
            continue
        vals = [
            float(np.mean(np.asarray(e[key], dtype=float)))
            for e in result.episodes
            if key in e and np.asarray(e[key]).dtype.kind in "biuf" and np.size(e[key]) > 0
        ]
        if vals:
            out[f"process/{key}"] = float(np.mean(vals))
    return out
