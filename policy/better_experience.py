"""The better-experience pool P_BE (Eq. 3) and the training of the optimizing function O(phi) (Eq. 4).

Admission (Eq. 3): a finished trajectory enters the pool when its return
``O_n = r_1 + ... + r_T`` is at least the mean return of the trajectories already in the pool
(an empty pool admits anything). The pool holds at most ``m`` trajectories (Table 2: 50) and
at most ``max_transitions`` steps (Table 2: P_BE size 1000). When full, the paper discards the
*first* (oldest) trajectory, so ``evict="oldest"`` is the default; ``evict="worst"`` drops the
lowest-return trajectory instead and keeps the pool the m best seen.

Eq. 4: ``L_O(phi) = 1/N sum_t (O(phi)(s_t) - a_t)^2`` over the pool's (state, action) pairs.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import torch

from models.errors import ConfigError
from policy.networks import GuideNet
from policy.rollout import Trajectory

EVICTIONS = ("oldest", "worst")
"""Allowed eviction rules of a full pool."""


class BetterExperiencePool:
    """Pool of better trajectories with the running-mean admission rule of Eq. 3.

    Args:
        m: Maximum number of trajectories (Table 2: 50).
        max_transitions: Maximum number of stored steps (Table 2: 1000).
        evict: Which trajectory a full pool drops, one of ``EVICTIONS``.
    """

    def __init__(self, m: int = 50, max_transitions: int = 1000, evict: str = "oldest") -> None:
        if m < 1 or max_transitions < 1:
            raise ConfigError(f"pool needs m >= 1 and max_transitions >= 1; got {m}, {max_transitions}")
        if evict not in EVICTIONS:
            raise ConfigError(f"pool eviction {evict!r} is unknown; known: {', '.join(EVICTIONS)}")
        self.m, self.max_transitions, self.evict = int(m), int(max_transitions), evict
        self._items: deque[Trajectory] = deque()
        self.offered = 0
        self.admitted = 0

    def __len__(self) -> int:
        return len(self._items)

    @property
    def mean_return(self) -> float:
        """Mean return O_m of the pooled trajectories (NaN when empty)."""
        if not self._items:
            return float("nan")
        return float(np.mean([t.ret for t in self._items]))

    @property
    def returns(self) -> list[float]:
        """Returns of the pooled trajectories, oldest first."""
        return [t.ret for t in self._items]

    @property
    def n_transitions(self) -> int:
        """Number of stored steps."""
        return sum(len(t) for t in self._items)

    def offer(self, traj: Trajectory) -> bool:
        """Admit ``traj`` if its return is at least the pool mean (Eq. 3); evict if over size.

        Returns:
            Whether the trajectory entered the pool.
        """
        self.offered += 1
        if len(traj) == 0 or not np.isfinite(traj.ret):
            return False
        if self._items and traj.ret < self.mean_return:
            return False
        self._items.append(traj)
        self.admitted += 1
        while len(self._items) > self.m or (len(self._items) > 1 and self.n_transitions > self.max_transitions):
            self._drop()
        return True

    def _drop(self) -> None:
        # The newest trajectory is never the one dropped, so admission always takes effect.
        if self.evict == "oldest":
            self._items.popleft()
            return
        items = list(self._items)[:-1]
        worst = int(np.argmin([t.ret for t in items]))
        del self._items[worst]

    def transitions(self) -> tuple[np.ndarray, np.ndarray]:
        """All pooled (state, action) pairs as ``(obs (K, 3), actions (K, 3))`` float32."""
        if not self._items:
            return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
        obs = np.concatenate([t.obs for t in self._items]).astype(np.float32)
        act = np.concatenate([t.actions for t in self._items]).astype(np.float32)
        return obs, act


def fit_guide(
    guide: GuideNet,
    optimizer: torch.optim.Optimizer,
    pool: BetterExperiencePool,
    epochs: int,
    batch_size: int,
    generator: torch.Generator,
) -> float:
    """Fit O(phi) to the pool by minimising Eq. 4 for ``epochs`` passes of minibatches.

    Args:
        guide: The optimizing-function network.
        optimizer: Its optimiser.
        pool: The better-experience pool.
        epochs: Passes over the pool.
        batch_size: Minibatch size.
        generator: Torch generator for the shuffles.

    Returns:
        The mean Eq. 4 loss of the last epoch [normalised action^2] (NaN if the pool is empty).
    """
    obs, act = pool.transitions()
    if obs.shape[0] == 0:
        return float("nan")
    obs_t, act_t = torch.as_tensor(obs), torch.as_tensor(act)
    last = float("nan")
    for _ in range(epochs):
        perm = torch.randperm(obs_t.shape[0], generator=generator)
        losses = []
        for start in range(0, obs_t.shape[0], batch_size):
            idx = perm[start : start + batch_size]
            loss = torch.mean((guide(obs_t[idx]) - act_t[idx]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
        last = float(np.mean(losses))
    return last
