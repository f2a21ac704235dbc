"""Baselines train and evaluate at a tiny budget; the FLC is monotone; bootstrap CIs are right."""

import math
import tempfile

import numpy as np
import pytest
import torch

from policy import sb3_baselines
from policy.buffers import Batch
from policy.checkpoint import load_checkpoint
from policy.env import zone_env_factory
from policy.evaluate import evaluate
from policy.fuzzy import RULE_TABLE, FuzzyController, planned_removal, rules_text
from policy.maml_vpg import MAMLVPGConfig, make_maml_vpg
from policy.sb3_baselines import SACConfig, TRPOConfig, train_sb3
from policy.stats import bootstrap_ci
from policy.sweep.job import read_progress
from policy.tasks import test_tasks, training_tasks
from policy.train import load_learner, train

TINY_SB3 = {
    "trpo": TRPOConfig(total_steps=400, n_envs=4, n_steps=50, batch_size=50),
    "sac": SACConfig(total_steps=200, n_envs=4, learning_starts=40, batch_size=32),
}


def finite_metrics(rows) -> bool:
    return all(math.isfinite(getattr(r, k)) for r in rows for k in ("points_in_band", "mean_abs_dev_mm", "passes"))


@pytest.mark.parametrize("algo", sorted(TINY_SB3))
def test_sb3_baseline_trains_adapts_and_evaluates_without_nan(algo, tmp_path, monkeypatch):
    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))  # where SB3's default logger makes its folders
    dm, env = train_sb3(algo, TINY_SB3[algo], tmp_path, seed=3, tasks=training_tasks(3)[:2])
    assert env is not None and (tmp_path / "model.zip").is_file()
    assert all(torch.isfinite(p).all() for p in dm.model.policy.parameters())
    rows = evaluate(dm, test_tasks(3)[:1], zones=4, seed=3, adapt_samples=50)
    assert finite_metrics(rows) and rows[0].zones == 4
    again, reused_env = train_sb3(algo, TINY_SB3[algo], tmp_path, seed=3, tasks=training_tasks(3)[:2])
    obs = zone_env_factory()(test_tasks(3)[:1], 2, 4).reset()
    assert reused_env is None
    np.testing.assert_array_equal(again.act(obs), dm.act(obs))
    assert list(temp.glob("SB3-*")) == []  # training, adapting and loading left no logger folder behind


@pytest.mark.parametrize("algo", sorted(TINY_SB3))
def test_stopped_sb3_run_resumes_to_the_uninterrupted_result(algo, tmp_path, monkeypatch):
    cfg = TINY_SB3[algo]
    kw = {"seed": 2, "tasks": training_tasks(2)[:2], "checkpoint_every": 100}
    full, _ = train_sb3(algo, cfg, tmp_path / "full", **kw)
    whole, _ = train_sb3(algo, cfg, tmp_path / "whole", **{**kw, "checkpoint_every": 10**9})  # SB3's one learn call
    part, _ = train_sb3(algo, cfg, tmp_path / "part", stop_after=1, **kw)
    assert (tmp_path / "part" / "partial.pt").is_file() and not (tmp_path / "part" / "model.zip").exists()
    assert 0 < part.model.num_timesteps < cfg.total_steps
    note = read_progress(tmp_path / "part")
    assert (note["done"], note["total"]) == (part.model.num_timesteps, cfg.total_steps)
    torch.manual_seed(99)  # a new process's global RNGs
    np.random.seed(99)  # noqa: NPY002 - SB3 samples its replay buffer from the legacy global state
    monkeypatch.setattr(sb3_baselines, "build_model", lambda *a: pytest.fail("the stopped run started afresh"))
    first_s = load_checkpoint(tmp_path / "part" / "partial.pt")["train_s"]
    assert 0 < first_s <= part.train_s
    resumed, env = train_sb3(algo, cfg, tmp_path / "part", **kw)
    assert env is not None and resumed.model.num_timesteps == full.model.num_timesteps
    assert not (tmp_path / "part" / "partial.pt").exists()
    assert resumed.train_s > first_s  # the stopped part's training time is kept and added to
    loaded, _ = train_sb3(algo, cfg, tmp_path / "part", **kw)  # the finished run, only loaded
    assert loaded.train_s == resumed.train_s
    for other in (resumed, whole):
        a, b = full.model.policy.state_dict(), other.model.policy.state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a)
    obs = zone_env_factory()(test_tasks(2)[:1], 3, 5).reset()
    np.testing.assert_array_equal(resumed.act(obs), full.act(obs))


def test_sb3_adaptation_spends_at_most_fifty_samples():
    dm, _ = train_sb3("trpo", TINY_SB3["trpo"], None, seed=1, tasks=training_tasks(1)[:1])
    stats = dm.adapt(zone_env_factory()(test_tasks(1)[:1], 10, 7), max_samples=50, steps=2)
    assert stats == {"samples": 50, "updates": 2}


def test_maml_vpg_trains_resumes_and_evaluates_without_nan(tmp_path):
    cfg = MAMLVPGConfig(total_steps=480, meta_batch_tasks=2, task_samples=20, test_samples=20, task_envs=4)
    run = train("maml-vpg", cfg, tmp_path, seed=2, tasks=training_tasks(2)[:3], progress=False)
    assert run.finished and all(torch.isfinite(p).all() for p in run.learner.model.parameters())
    learner = load_learner(run.checkpoint)
    assert learner.name == "maml-vpg"
    assert learner.experience == [None] * 3 and not hasattr(learner.loss_fn, "guide")  # no pool, no O(phi)
    rows = evaluate(learner, test_tasks(2)[:1], zones=4, seed=2, adapt_samples=40)
    assert finite_metrics(rows)


def test_maml_vpg_policy_gradient_is_reinforce_at_the_sampling_policy():
    learner = make_maml_vpg(MAMLVPGConfig(normalize_advantage=False, vf_coef=0.0), seed=0)
    gen = torch.Generator().manual_seed(0)
    obs = torch.rand(16, learner.obs_dim, generator=gen) + 0.5
    actions, log_probs, values = learner.policy_step(obs)
    adv = torch.randn(16, generator=gen)
    batch = Batch(obs, actions, log_probs, values, adv, adv + values)
    params = dict(learner.model.named_parameters())
    loss, _ = learner.loss(batch, params)
    wrt = "actor.4.bias"  # the policy head's output layer
    grads = torch.autograd.grad(loss, [params[wrt]])
    logp = learner.model(obs, actions).log_prob
    (expected,) = torch.autograd.grad(-(logp * adv).mean(), [dict(learner.model.named_parameters())[wrt]])
    torch.testing.assert_close(grads[0], expected)


@pytest.mark.parametrize("rate_mm", [0.002, 0.01, 0.02, 0.035, 0.05, 0.07, 0.1])
def test_fuzzy_planned_removal_is_monotone_in_the_remaining_allowance(rate_mm):
    allowance = np.linspace(0.0, 2.5, 251)
    removal = planned_removal(FuzzyController(), allowance, rate_mm)
    assert np.all(np.diff(removal) >= -1e-12)
    assert removal[-1] > 2 * removal[0] > 0  # from a fine pass to a heavy one
    assert np.all(removal[allowance > 0.05] < allowance[allowance > 0.05])  # never plans to over-grind


def test_fuzzy_rules_are_written_out_one_line_each():
    lines = rules_text().splitlines()
    assert len(lines) == sum(len(v) for v in RULE_TABLE.values()) == 20
    assert lines[0] == (
        "IF allowance is very small AND rate is very low THEN level 3: F is 52.5 N, Rs is 475 rpm, Ms is 4 mm/s"
    )


def test_fuzzy_controller_grinds_zones_without_nan():
    rows = evaluate(FuzzyController(), test_tasks(0)[:1], zones=4, seed=0)
    assert finite_metrics(rows) and rows[0].zones == 4


def test_bootstrap_ci_matches_the_hand_computed_binomial_case():
    # resample mean of [0, 0, 0, 1] is K / 4, K ~ Binomial(4, 1/4): P(K <= 0) = 81/256 > 2.5 %,
    # P(K <= 2) = 243/256 = 94.9 % < 97.5 % <= P(K <= 3) = 255/256, so the 95 % CI is [0, 0.75]
    ci = bootstrap_ci([0.0, 0.0, 0.0, 1.0], seed=1)
    assert (ci.estimate, ci.low, ci.high) == (0.25, 0.0, 0.75)


def test_bootstrap_ci_of_a_large_sample_matches_the_normal_interval():
    x = np.random.default_rng(5).normal(2.0, 0.5, 400)
    ci = bootstrap_ci(x, seed=2)
    half = 1.959964 * x.std() / math.sqrt(x.size)
    assert ci.low == pytest.approx(x.mean() - half, abs=0.1 * half)
    assert ci.high == pytest.approx(x.mean() + half, abs=0.1 * half)


def test_bootstrap_ci_is_seeded_and_undefined_for_one_value():
    x = [0.91, 0.97, 0.99, 0.95, 0.93]
    assert bootstrap_ci(x, seed=4) == bootstrap_ci(x, seed=4)
    one = bootstrap_ci([0.5])
    assert one.estimate == 0.5 and math.isnan(one.low) and one.format(".2f") == "0.50 [n/a]"
