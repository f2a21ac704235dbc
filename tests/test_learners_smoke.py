"""Each learner trains a few hundred steps on the zone MDP without NaN and writes its files."""

import math

import numpy as np
import pytest
import torch

from policy.maml_ppo_be import MAMLPPOBEConfig
from policy.ppo import PPOConfig
from policy.ppo_be import PPOBEConfig
from policy.train import load_learner, train

SMALL = {"n_envs": 4, "n_steps": 50, "batch_size": 50, "n_epochs": 2, "total_steps": 400, "obs": "paper"}
"""Tiny budgets on the stand-in env, whose observation is the paper's three columns."""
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
def test_learner_adapts_from_at_most_fifty_samples(algo):
    from dataclasses import replace

    from policy.env import zone_env_factory
    from policy.tasks import test_tasks
    from policy.train import make_learner

    learner = make_learner(algo, replace(CONFIGS[algo], obs="gauge"), seed=2)
    env = zone_env_factory()([test_tasks()[0]], 10, 5)
    obs = env.reset()[:1]
    before = learner.act(obs)
    stats = learner.adapt(env, max_samples=50, steps=2)
    assert stats["samples"] <= 50 and math.isfinite(stats["loss"])
    assert finite_params(learner)
    assert not np.array_equal(before, learner.act(obs))


def test_allowance_features_come_from_the_observation_alone():
    from policy.networks import obs_features

    obs = torch.tensor([[1.0, 0.6, 0.5], [0.35, 1.0, 2.0]])
    f = obs_features(obs, "allowance")
    allowance_mm = obs[:, 1] * 2.0 - obs[:, 0] * 1.0  # Ha0 = 2 mm, H0 = 1 mm (zone MDP defaults)
    torch.testing.assert_close(f[:, :3], obs)
    torch.testing.assert_close(f[:, 3], torch.log(allowance_mm / 0.1))
    torch.testing.assert_close(f[:, 4], torch.log(obs[:, 2]))
    assert torch.equal(obs_features(obs, "raw"), obs)


def test_gauge_features_add_the_lowest_points_allowance():
    from policy.networks import feature_dim, obs_features

    obs = torch.tensor([[1.0, 0.56, 0.5, -1.2, 0.9, 0.3, 0.3, 0.2, 0.3, 0.45, 0.6]])  # 120 um above, low -12 um
    f = obs_features(obs, "allowance")
    assert f.shape == (1, feature_dim(11, "allowance")) == (1, 15)
    torch.testing.assert_close(f[0, 13], torch.log(torch.tensor(0.108 / 0.1)))
    torch.testing.assert_close(f[0, 14], torch.log(torch.tensor(0.45)))


@pytest.mark.parametrize(("head", "std"), [("mixture", "state"), ("gaussian", "param"), ("mixture", "param")])
def test_policy_head_log_prob_is_the_component_choice_times_its_gaussian(head, std):
    from policy.networks import ActorCritic, gaussian_log_prob

    torch.manual_seed(0)
    model = ActorCritic(11, 3, head=head, std=std, log_std_init=-1.5)
    obs = torch.rand(64, 11) + 0.5
    actions = model.sample(obs, torch.Generator().manual_seed(1))
    assert actions.shape == (64, model.action_width)
    ev = model(obs, actions)
    h = model(obs)
    k = actions[:, 3].long() if head == "mixture" else torch.zeros(64, dtype=torch.long)
    rows = torch.arange(64)
    expected = h.log_w[rows, k] + gaussian_log_prob(actions[:, :3], h.means[rows, k], h.log_std[rows, k])
    torch.testing.assert_close(ev.log_prob, expected)
    assert torch.allclose(torch.exp(h.log_w).sum(-1), torch.ones(64))
    best = h.means[rows, torch.argmax(h.log_w, -1)]
    torch.testing.assert_close(model.mean(obs), best)  # acting takes the most probable component's mean
