"""Zone MDP: gymnasium compliance, termination, seeding, hidden parameters, batching."""

import dataclasses

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from policy.env import BatchedZoneEnv, ZoneEnv, default_config, learner_env_config
from policy.ppo_be import PPOBEConfig
from policy.reward import RewardConfig, potential, reward_terms
from policy.tasks import test_tasks, training_tasks
from policy.zone_dynamics import action_to_process, process_to_action
from policy.zone_state import GAUGE_FEATURES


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
    assert obs.shape == (5, len(GAUGE_FEATURES))
    paper = BatchedZoneEnv(test_tasks(), 5, config=default_config(obs="paper"), seed=0).reset()
    np.testing.assert_array_equal(paper, obs[:, :3])  # --obs paper: the paper's (H, Ha, Ma) alone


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
    # the cell's rule stops at the first pass with every reading in band: near the band's top
    assert np.all((ends["mean_deviation_mm"] > 0.025) & (ends["mean_deviation_mm"] < 0.05))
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
    _, r, term, _, info = env.step([[1.0, 1.0, -1.0]])
    assert term[0] and info["episode"]["overground"][0] and r[0] < -1.0


def test_zone_ends_by_the_cells_rule_in_band_below_target_or_held():
    quiet = default_config(gauge_sigma_mm=1e-6, point_cv=0.0, stop_guard_mm=0.01)
    env = BatchedZoneEnv(training_tasks()[:1], 5, config=quiet, seed=0)
    env.reset()
    h = env.dyn.arr.target[0]
    env.dyn.true[:] = h + 0.2
    env.dyn.true[0, :] = h + 0.01 + np.linspace(0.0, 0.025, 10)  # every point in band, below its guard
    env.dyn.true[1, 0] = h + 0.0005  # one point just above the target: a pass takes it below
    env.dyn.true[2, 0] = h + 0.01  # the lowest comes within the guard, the others stay above the band: held
    env.dyn.true[3, 0] = h + 0.03  # the lowest stays clear of the guard: grind on
    env.dyn.true[4, :] = h + 0.015 + np.linspace(0.0, 0.03, 10)  # in band, the top within the guard: one more pass
    gentle = np.tile([-1.0, -1.0, 1.0], (5, 1))  # about 1-2 um
    start = env.dyn.true.copy()
    _, _, term, _, info = env.step(gentle)
    assert term.tolist() == [True, True, True, False, False]
    assert info["episode"]["success"].tolist() == [True, False, False]
    assert info["episode"]["overground"].tolist() == [False, True, False]
    bare = BatchedZoneEnv(training_tasks()[:1], 5, config=dataclasses.replace(quiet, stop_guard_mm=0.0), seed=0)
    bare.reset()
    bare.dyn.true[:] = start
    _, _, term, _, info = bare.step(gentle)  # no guard: the band alone, no hold
    assert term.tolist() == [True, True, False, False, True]
    assert info["episode"]["success"].tolist() == [True, False, True]
    paper = BatchedZoneEnv(training_tasks()[:1], 1, config=default_config(stop_rule="mean"), seed=0)
    paper.reset()
    paper.dyn.true[:] = h + 0.03 + np.linspace(-0.03, 0.03, 10)  # mean in band, points on both sides
    assert paper.step(gentle[:1])[2][0]  # the paper's rule: the measured mean in band ends the zone


def test_reward_scores_the_zones_lowest_estimated_point():
    env = BatchedZoneEnv(training_tasks()[:1], 1, config=default_config(gauge_sigma_mm=1e-4), seed=0)
    env.reset()
    h = env.dyn.arr.target[0]
    env.dyn.true[:] = h + 0.2 + np.linspace(-0.02, 0.02, 10)
    env.state.start(env.dyn.true, env.dyn.ma)
    d = env.state.point_deviation(np.array([h]))
    np.testing.assert_allclose(d[0], env.dyn.true[0] - h, atol=2e-4)
    lowest = env._scored(np.array([h]))
    assert lowest[0] == pytest.approx(0.18, abs=2e-4)
    cfg = dataclasses.replace(env.config, reward=RewardConfig(score="mean"))
    mean = BatchedZoneEnv(training_tasks()[:1], 1, config=cfg, seed=0)
    mean.reset()
    mean.dyn.true[:] = env.dyn.true
    mean.state.start(env.dyn.true, mean.dyn.ma)
    assert mean._scored(np.array([h]))[0] == pytest.approx(0.2, abs=2e-4)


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


def test_a_learner_trains_on_the_stop_rule_guard_of_its_config():
    assert learner_env_config(PPOBEConfig()).stop_guard_mm == 0.0  # the MDP's own rule by default
    assert learner_env_config(PPOBEConfig(stop_guard_mm=0.01)).stop_guard_mm == 0.01
