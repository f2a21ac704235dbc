"""Each learner trains a few hundred steps on the zone MDP without NaN and writes its files."""

import math

import numpy as np
import pytest
import torch

from policy.maml_ppo_be import MAMLPPOBEConfig
from policy.ppo import PPOConfig
from policy.ppo_be import PPOBEConfig
from policy.train import load_learner, train

SMALL = {"n_envs": 4, "n_steps": 50, "batch_size": 50, "n_epochs": 2, "total_steps": 400}
CONFIGS = {
    "ppo": PPOConfig(**SMALL),
    "ppo-be": PPOBEConfig(**SMALL, guide_epochs=2),
    "maml-ppo-be": MAMLPPOBEConfig(
        **SMALL, meta_batch_tasks=2, task_samples=20, test_samples=20, task_envs=4, meta_epochs=2
    ),
}


def finite_params(learner) -> bool:
    return all(torch.isfinite(p).all() for p in learner.model.parameters())


@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_learner_trains_a_few_hundred_steps_without_nan(algo, tmp_path, env_factory):
    run = train(algo, CONFIGS[algo], tmp_path, seed=1, tasks=["a", "b", "c"], env_factory=env_factory, progress=False)
    assert run.finished and run.learner.num_timesteps >= 400
    assert finite_params(run.learner)
    for name in ("checkpoint.pt", "charts.csv", "losses.csv", "process.csv", "run.json"):
        assert (tmp_path / name).is_file()
    losses = (tmp_path / "losses.csv").read_text().splitlines()
    assert len(losses) == run.iterations + 1
    values = [float(x) for line in losses[1:] for x in line.split(",") if x]
    assert all(math.isfinite(v) for v in values)
    learner = load_learner(run.checkpoint)
    obs = np.array([[1.0, 1.2, 1.0], [0.5, 0.9, 0.8]], np.float32)
    np.testing.assert_array_equal(learner.act(obs), run.learner.act(obs))


@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_learner_adapts_from_at_most_fifty_samples(algo, zone_factory):
    from policy.tasks import test_tasks
    from policy.train import make_learner

    learner = make_learner(algo, CONFIGS[algo], seed=2)
    before = learner.act(np.array([[1.2, 1.0, 1.0]], np.float32))
    stats = learner.adapt(zone_factory([test_tasks()[0]], 10, 5), max_samples=50, steps=2)
    assert stats["samples"] <= 50 and math.isfinite(stats["loss"])
    assert finite_params(learner)
    assert not np.array_equal(before, learner.act(np.array([[1.2, 1.0, 1.0]], np.float32)))


def test_allowance_features_come_from_the_observation_alone():
    from policy.networks import obs_features

    obs = torch.tensor([[1.0, 0.6, 0.5], [0.35, 1.0, 2.0]])
    f = obs_features(obs, "allowance")
    allowance_mm = obs[:, 1] * 2.0 - obs[:, 0] * 1.0  # Ha0 = 2 mm, H0 = 1 mm (zone MDP defaults)
    torch.testing.assert_close(f[:, :3], obs)
    torch.testing.assert_close(f[:, 3], torch.log(allowance_mm / 0.1))
    torch.testing.assert_close(f[:, 4], torch.log(obs[:, 2]))
    assert torch.equal(obs_features(obs, "raw"), obs)


def test_learned_reward_is_the_env_reward_at_zero_margin_and_penalises_landing_below_the_margin():
    from policy.ppo import PPO
    from policy.reward import RewardConfig, reward_terms, total_reward

    before = np.array([[1.0, 0.56, 1.0], [1.0, 0.56, 1.0]], np.float32)  # 120 um above a 1 mm target
    after = np.array([[1.0, 0.5100, 1.0], [1.0, 0.5040, 1.0]], np.float32)  # lands at 20 um and at 8 um
    env_reward = np.array([0.3, 0.7])
    plain = PPO(PPOConfig(reward_margin_mm=0.0))
    np.testing.assert_array_equal(plain.learned_reward(before, after, env_reward), env_reward)
    safe = PPO(PPOConfig(reward_margin_mm=0.015))
    r = safe.learned_reward(before, after, env_reward)
    d_old = before[:, 1].astype(float) * 2 - 1 - 0.015
    d_new = after[:, 1].astype(float) * 2 - 1 - 0.015
    np.testing.assert_allclose(r, total_reward(reward_terms(d_old, d_new, 0.05, RewardConfig()), RewardConfig()))
    assert r[0] > 0.5 > 0.0 > r[1]
