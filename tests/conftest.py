"""Shared fixtures: a tiny stand-in zone env with the CONTRACT.md batched interface."""

from __future__ import annotations

import numpy as np
import pytest
import torch


class ToyZoneEnv:
    """Stand-in for policy.env.BatchedZoneEnv: one scalar thickness per zone, Preston-like passes.

    depth = 0.12 k (F/40) (Rs/350) (6/Ms) (1 + 0.08 eps), hidden k in [0.7, 1.3]; an episode
    ends in band (0 <= Ha - H <= 0.05 mm), when over-ground, or after ``max_passes``.
    """

    def __init__(self, tasks=None, num_envs: int = 4, seed: int = 0, max_passes: int = 8):
        self.num_envs = int(num_envs)
        self.rng = np.random.default_rng(seed)
        self.max_passes = max_passes
        n = self.num_envs
        self.H, self.Ha, self.k = np.zeros(n), np.zeros(n), np.zeros(n)
        self.passes = np.zeros(n, int)
        self.time_s = np.zeros(n)

    def _reset_rows(self, idx: np.ndarray) -> None:
        m = int(idx.sum()) if idx.dtype == bool else len(idx)
        self.H[idx] = self.rng.uniform(0.35, 1.2, m)
        self.Ha[idx] = self.H[idx] + self.rng.uniform(0.15, 0.8, m)
        self.k[idx] = self.rng.uniform(0.7, 1.3, m)
        self.passes[idx] = 0
        self.time_s[idx] = 0.0

    def _obs(self) -> np.ndarray:
        return np.stack([self.H / 0.8, self.Ha / 1.5, np.ones_like(self.H)], 1).astype(np.float32)

    def reset(self) -> np.ndarray:
        self._reset_rows(np.ones(self.num_envs, bool))
        return self._obs()

    def step(self, actions):
        a = np.clip(np.asarray(actions, dtype=float), -1, 1)
        f, rs, ms = 40 + 25 * a[:, 0], 350 + 250 * a[:, 1], 6 + 4 * a[:, 2]
        noise = 1 + 0.08 * self.rng.standard_normal(self.num_envs)
        depth = 0.12 * self.k * (f / 40) * (rs / 350) * (6 / ms) * noise
        self.Ha = self.Ha - depth
        self.passes += 1
        self.time_s += 100.0 / ms
        d = self.Ha - self.H
        over = d < 0
        in_band = (d >= 0) & (d <= 0.05)
        reward = np.where(over, -10.0, np.exp(-d / 0.1) + 10.0 * in_band)
        terminated = over | in_band
        truncated = ~terminated & (self.passes >= self.max_passes)
        done = terminated | truncated
        final_obs = self._obs()
        episode = {
            "in_band": in_band.astype(float),
            "overground": over.astype(float),
            "deviation_mm": d.copy(),
            "passes": self.passes.astype(float),
            "time_s": self.time_s.copy(),
        }
        if done.any():
            self._reset_rows(done)
        info = {"final_obs": final_obs, "episode": episode, "done": done}
        return self._obs(), reward, terminated, truncated, info


def toy_env_factory(tasks, num_envs, seed):
    """Env factory with the learners' signature (tasks, num_envs, seed) -> batched env."""
    return ToyZoneEnv(tasks, num_envs, seed)


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


@pytest.fixture
def env_factory():
    """The stand-in env factory."""
    return toy_env_factory


@pytest.fixture
def zone_factory():
    """The real zone MDP (policy.env.BatchedZoneEnv) with the learners' factory signature."""
    from policy.env import zone_env_factory

    return zone_env_factory()


@pytest.fixture
def few_tasks():
    """Three of the 24 training tasks (different coatings and grits)."""
    from policy.tasks import training_tasks

    return training_tasks()[::8]


class SlowToyEnv(ToyZoneEnv):
    """ToyZoneEnv that sleeps ``delay_s`` per step, so a test can kill a run mid-way."""

    def __init__(self, tasks=None, num_envs: int = 4, seed: int = 0, delay_s: float = 0.0):
        super().__init__(tasks, num_envs, seed)
        self.delay_s = delay_s

    def step(self, actions):
        import time

        time.sleep(self.delay_s)
        return super().step(actions)
