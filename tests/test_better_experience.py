"""The better-experience pool: Eq. 3 admission, size limits, and the Eq. 4 fit of O(phi)."""

import numpy as np
import pytest
import torch

from models.errors import ConfigError
from policy.better_experience import BetterExperiencePool, fit_guide
from policy.networks import GuideNet
from policy.rollout import Trajectory


def traj(ret: float, length: int = 2) -> Trajectory:
    obs = np.zeros((length, 3), np.float32)
    return Trajectory(obs, np.full((length, 3), 0.5, np.float32), np.full(length, ret / length))


def test_an_empty_pool_admits_the_first_trajectory():
    pool = BetterExperiencePool(m=3)
    assert pool.offer(traj(-5.0))
    assert len(pool) == 1


def test_pool_admits_only_trajectories_at_or_above_its_mean_return():
    pool = BetterExperiencePool(m=10)
    for r in (1.0, 3.0):
        pool.offer(traj(r))
    assert pool.mean_return == pytest.approx(2.0)
    assert not pool.offer(traj(1.9))
    assert pool.offer(traj(2.0))  # Eq. 3 uses >=
    assert pool.offer(traj(5.0))
    assert pool.returns == pytest.approx([1.0, 3.0, 2.0, 5.0])
    assert pool.offered == 5 and pool.admitted == 4


def test_full_pool_keeps_at_most_m_and_drops_the_oldest():
    pool = BetterExperiencePool(m=3)
    for r in (1.0, 2.0, 3.0, 4.0, 5.0):
        assert pool.offer(traj(r))
    assert len(pool) == 3
    assert pool.returns == pytest.approx([3.0, 4.0, 5.0])


def test_worst_eviction_keeps_the_best_returns():
    pool = BetterExperiencePool(m=2, evict="worst")
    for r in (5.0, 1.0, 6.0):
        pool.offer(traj(r))
    assert pool.returns == pytest.approx([5.0, 6.0])


def test_pool_respects_its_transition_limit():
    pool = BetterExperiencePool(m=50, max_transitions=5)
    for r in (1.0, 2.0, 3.0):
        pool.offer(traj(r, length=2))
    assert pool.n_transitions <= 5 and pool.returns == pytest.approx([2.0, 3.0])


def test_pool_refuses_an_unknown_eviction_rule():
    with pytest.raises(ConfigError, match="pool eviction 'random' is unknown; known: oldest, worst"):
        BetterExperiencePool(evict="random")


def test_fit_guide_regresses_the_pooled_actions():
    torch.manual_seed(0)
    pool = BetterExperiencePool(m=5)
    pool.offer(traj(1.0, length=20))
    guide = GuideNet()
    opt = torch.optim.Adam(guide.parameters(), lr=1e-2)
    loss = fit_guide(guide, opt, pool, epochs=100, batch_size=10, generator=torch.Generator().manual_seed(0))
    assert loss < 1e-3
    np.testing.assert_allclose(guide(torch.zeros(1, 3)).detach().numpy(), 0.5, atol=0.03)
