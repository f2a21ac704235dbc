"""GAE against a hand-computed case."""

import numpy as np
import pytest

from models.errors import ConfigError
from policy.buffers import compute_gae


def test_gae_matches_a_hand_computed_case_with_an_episode_end():
    # env 0 ends an episode at t=1; env 1 runs on and bootstraps from last value 0.
    rewards = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 1.0]])
    values = np.array([[0.5, 0.0], [1.0, 0.0], [1.5, 0.0]])
    dones = np.array([[False, False], [True, False], [False, False]])
    adv, ret = compute_gae(rewards, values, dones, np.array([2.0, 0.0]), gamma=0.9, lam=0.8)
    # env 0: A2 = 3 + .9*2 - 1.5 = 3.3; A1 = 2 - 1 = 1 (episode end); A0 = 1 + .9*1 - .5 + .72*1
    # env 1: A2 = 1; A1 = .72; A0 = .72**2
    expected = np.array([[2.12, 0.5184], [1.0, 0.72], [3.3, 1.0]])
    np.testing.assert_allclose(adv, expected, atol=1e-12)
    np.testing.assert_allclose(ret, expected + values, atol=1e-12)


def test_gae_with_lambda_one_is_the_discounted_return_minus_value():
    rewards = np.array([[1.0], [1.0], [1.0]])
    values = np.array([[0.3], [0.2], [0.1]])
    _, ret = compute_gae(rewards, values, np.zeros((3, 1), bool), np.array([0.0]), 0.5, 1.0)
    np.testing.assert_allclose(ret[:, 0], [1.75, 1.5, 1.0])


def test_gae_refuses_mismatched_shapes():
    with pytest.raises(ConfigError, match=r"one shape \(T, N\)"):
        compute_gae(np.zeros((3, 2)), np.zeros((3, 1)), np.zeros((3, 2), bool), np.zeros(2), 0.9, 0.9)
