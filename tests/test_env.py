"""Zone MDP: gymnasium compliance, termination, seeding, hidden parameters, batching."""

import dataclasses

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from policy.env import BatchedZoneEnv, ZoneEnv, default_config
from policy.reward import RewardConfig, potential, reward_terms
from policy.tasks import test_tasks, training_tasks
from policy.zone_dynamics import action_to_process, process_to_action


def test_single_env_passes_gymnasium_checker():
    check_env(ZoneEnv(seed=3), skip_render_check=True)


def test_action_map_covers_the_process_ranges():
    np.testing.assert_allclose(action_to_process([[-1, -1, -1], [1, 1, 1]]), [[15, 100, 2], [65, 600, 10]])
    np.testing.assert_allclose(process_to_action(action_to_process([0.3, -0.2, 0.9])), [0.3, -0.2, 0.9])


def test_same_seed_gives_identical_trajectories_and_other_seed_differs():
    def run(seed):
        env = BatchedZoneEnv(num_envs=64, seed=seed)
        obs = [env.reset()]
        rng = np.random.default_rng(7)
        for _ in range(20):
            obs.append(env.step(rng.uniform(-1, 1, (64, 3)))[0])
        return np.stack(obs)

    assert np.array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


def test_hidden_task_parameters_never_reach_the_observation():
    env = BatchedZoneEnv(test_tasks(), 5, seed=0)
    env.dyn.arr.k_factor[:] = np.nan  # a leak of a hidden factor would show as NaN
    env.dyn.arr.wear_factor[:] = np.nan
    obs = env.reset()
    assert np.all(np.isfinite(obs))
    a = BatchedZoneEnv([dataclasses.replace(t, k_factor=0.7) for t in test_tasks()], 5, seed=1).reset()
    b = BatchedZoneEnv([dataclasses.replace(t, k_factor=1.3) for t in test_tasks()], 5, seed=1).reset()
    np.testing.assert_array_equal(a, b)
    assert obs.shape == (5, 3)


def test_gentle_passes_end_in_band_and_aggressive_ones_overgrind():
    task = [t for t in training_tasks() if t.name == "TR-48/H0.8/P400"]
    env = BatchedZoneEnv(task, 256, config=default_config(max_passes=2000), seed=0)
    env.reset()
    gentle = np.tile([-1.0, -1.0, 1.0], (256, 1))  # a few micrometres a pass
    for _ in range(2000):
        info = env.step(gentle)[4]
        if "episode" in info:
            break
    ends = info["episode"]
    assert ends["success"].all() and not ends["overground"].any()
    assert np.all((ends["mean_deviation_mm"] > 0.03) & (ends["mean_deviation_mm"] < 0.06))  # stops at the top
    env = BatchedZoneEnv(task, 256, seed=0)
    env.reset()
    hard = np.tile([1.0, 1.0, -1.0], (256, 1))
    infos = [env.step(hard)[4] for _ in range(10)]
    over = sum(info["episode"]["overground"].sum() for info in infos if "episode" in info)
    assert over > 0


def test_overgrinding_stops_the_episode_with_a_penalty():
    terms = reward_terms(np.array([0.2]), np.array([-0.01]), 0.05, RewardConfig())
    assert terms["overgrind"][0] == pytest.approx(-1.2)
    env = BatchedZoneEnv(training_tasks()[:1], 1, seed=0)
    env.reset()
    env.dyn.true[:] = env.dyn.arr.target[0] + 0.01
    env.dyn.meas[:] = env.dyn.arr.target[0] + 0.3
    _, r, term, _, info = env.step([[1.0, 1.0, -1.0]])
    assert term[0] and info["episode"]["overground"][0] and r[0] < -1.0


def test_eq14_potential_is_finite_and_capped_in_band():
    cfg = RewardConfig(potential="eq14", mode="per_step", kappa_per_mm=20.0)
    d = np.array([0.0, 0.01, 0.05, 0.1, 1.0, 3.0])
    phi = potential(d, cfg)
    assert np.all(np.isfinite(phi)) and phi[0] == phi[1] == phi[2] == 1.0
    assert np.all(np.diff(phi[2:]) < 0)
    assert potential(d, RewardConfig())[3] == pytest.approx(0.1)  # 1/d / kappa at d = 0.1 mm
    assert potential(np.array([0.005, 0.02]), RewardConfig()).tolist() == pytest.approx([1.0, 0.5])


def test_batched_env_matches_single_env_transition_code():
    cfg = default_config()
    single = ZoneEnv(training_tasks()[:1], cfg, seed=0)
    single._batch.dyn.rng = np.random.default_rng(11)
    single._batch.reset()
    batch = BatchedZoneEnv(training_tasks()[:1], 1, cfg, seed=0)
    batch.dyn.rng = np.random.default_rng(11)
    batch.reset()
    for a in np.random.default_rng(2).uniform(-1, 1, (3, 3)):
        o1, r1, *_ = single.step(a.astype(np.float32))
        o2, r2, *_ = batch.step(a[None].astype(np.float32))
        np.testing.assert_allclose(o1, o2[0], rtol=1e-6)
        assert r1 == pytest.approx(r2[0])
