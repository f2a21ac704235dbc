"""Rollout storage and generalised advantage estimation (GAE), shared by every on-policy learner."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from models.errors import ConfigError


def compute_gae(
    rewards: np.ndarray,
    values: np.ndarray,
    dones: np.ndarray,
    last_values: np.ndarray,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation (Schulman et al. 2016) over a (T, N) rollout.

    ``delta_t = r_t + gamma V(s_{t+1}) (1 - done_t) - V(s_t)`` and
    ``A_t = delta_t + gamma lam (1 - done_t) A_{t+1}``; returns are ``A_t + V(s_t)``. A step
    with ``done_t`` ended its episode (terminated or truncated); a truncated step's bootstrap
    value must already be folded into its reward (``r += gamma V(final_obs)``).

    Args:
        rewards: Rewards r_t, shape (T, N).
        values: Critic values V(s_t), shape (T, N).
        dones: Whether step t ended the episode, shape (T, N).
        last_values: V of the observation after the last step, shape (N,).
        gamma: Discount factor.
        lam: GAE parameter lambda.

    Returns:
        ``(advantages, returns)``, each shape (T, N), float64.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    dones = np.asarray(dones, dtype=bool)
    if rewards.ndim != 2 or values.shape != rewards.shape or dones.shape != rewards.shape:
        raise ConfigError(
            f"GAE needs rewards, values and dones of one shape (T, N); got {rewards.shape}, "
            f"{values.shape}, {dones.shape}"
        )
    next_v = np.asarray(last_values, dtype=np.float64).reshape(rewards.shape[1])
    adv = np.zeros_like(rewards)
    running = np.zeros(rewards.shape[1])
    for t in range(rewards.shape[0] - 1, -1, -1):
        live = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_v * live - values[t]
        running = delta + gamma * lam * live * running
        adv[t] = running
        next_v = values[t]
    return adv, adv + values


class Batch(NamedTuple):
    """A flat batch of transitions for a loss computation (torch tensors, float32)."""

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    def select(self, idx: torch.Tensor | np.ndarray) -> Batch:
        """Rows ``idx`` of every field."""
        idx = torch.as_tensor(idx, dtype=torch.long)
        return Batch(*(f[idx] for f in self))


class RolloutBuffer:
    """Fixed-size (T steps x N envs) storage of one on-policy rollout.

    Args:
        n_steps: Steps per env T.
        n_envs: Parallel envs N.
        obs_dim: Observation width.
        act_dim: Action width.
    """

    def __init__(self, n_steps: int, n_envs: int, obs_dim: int = 3, act_dim: int = 3) -> None:
        if n_steps < 1 or n_envs < 1:
            raise ConfigError(f"rollout needs n_steps >= 1 and n_envs >= 1; got {n_steps}, {n_envs}")
        self.n_steps, self.n_envs = int(n_steps), int(n_envs)
        self.obs = np.zeros((n_steps, n_envs, obs_dim), np.float32)
        self.actions = np.zeros((n_steps, n_envs, act_dim), np.float32)
        self.log_probs = np.zeros((n_steps, n_envs), np.float32)
        self.values = np.zeros((n_steps, n_envs), np.float32)
        self.rewards = np.zeros((n_steps, n_envs), np.float64)
        self.dones = np.zeros((n_steps, n_envs), bool)
        self.advantages = np.zeros((n_steps, n_envs), np.float64)
        self.returns = np.zeros((n_steps, n_envs), np.float64)
        self.pos = 0

    def add(self, obs, actions, log_probs, values, rewards, dones) -> None:
        """Store one step of all envs (arrays of leading size N)."""
        if self.pos >= self.n_steps:
            raise ConfigError(f"rollout buffer is full ({self.n_steps} steps)")
        t = self.pos
        self.obs[t], self.actions[t] = obs, actions
        self.log_probs[t], self.values[t] = log_probs, values
        self.rewards[t], self.dones[t] = rewards, dones
        self.pos += 1

    def finish(self, last_values: np.ndarray, gamma: float, lam: float) -> None:
        """Compute advantages and returns once the buffer is full."""
        self.advantages, self.returns = compute_gae(self.rewards, self.values, self.dones, last_values, gamma, lam)

    def batch(self, limit: int | None = None) -> Batch:
        """All stored transitions, time-major flattened, optionally the first ``limit`` of them."""
        n = self.pos * self.n_envs if limit is None else min(limit, self.pos * self.n_envs)

        def flat(x: np.ndarray) -> torch.Tensor:
            x = x[: self.pos].reshape(self.pos * self.n_envs, *x.shape[2:])[:n]
            return torch.as_tensor(x, dtype=torch.float32)

        return Batch(
            flat(self.obs),
            flat(self.actions),
            flat(self.log_probs),
            flat(self.values),
            flat(self.advantages),
            flat(self.returns),
        )
