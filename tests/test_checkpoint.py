"""Checkpoints: atomic files, run identity, and kill-and-resume equality with an uninterrupted run."""

import dataclasses
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import torch

from models.errors import CheckpointError
from policy.checkpoint import load_checkpoint, save_checkpoint
from policy.maml_ppo_be import MAMLPPOBEConfig
from policy.ppo_be import PPOBEConfig
from policy.sweep.job import read_progress
from policy.train import train

TESTS = Path(__file__).parent
BE = PPOBEConfig(n_envs=2, n_steps=10, batch_size=10, n_epochs=2, guide_epochs=1, total_steps=160)
MAML = MAMLPPOBEConfig(
    n_envs=2,
    n_steps=10,
    batch_size=10,
    n_epochs=1,
    guide_epochs=1,
    total_steps=240,
    meta_batch_tasks=2,
    task_samples=10,
    test_samples=10,
    task_envs=2,
    meta_epochs=2,
)


def same_state(a, b) -> bool:
    sa, sb = a.model.state_dict(), b.model.state_dict()
    return all(torch.equal(sa[k], sb[k]) for k in sa)


@pytest.mark.parametrize(("algo", "cfg"), [("ppo-be", BE), ("maml-ppo-be", MAML)])
def test_interrupted_and_resumed_run_equals_an_uninterrupted_one(algo, cfg, tmp_path, zone_factory, few_tasks):
    kw = {"seed": 3, "tasks": few_tasks, "env_factory": zone_factory, "progress": False}
    full = train(algo, cfg, tmp_path / "full", **kw)
    part = train(algo, cfg, tmp_path / "part", stop_after=3, **kw)
    assert not part.finished and part.iterations == 3
    note = read_progress(tmp_path / "part")  # what a sweep's bar shows of the stopped run
    assert (note["done"], note["total"], note["unit"]) == (3, full.iterations, "iterations")
    first_s = load_checkpoint(tmp_path / "part" / "checkpoint.pt")["train_s"]
    assert 0 < first_s <= part.train_s
    resumed = train(algo, cfg, tmp_path / "part", **kw)
    assert resumed.finished and resumed.iterations == full.iterations
    assert same_state(full.learner, resumed.learner)
    assert resumed.train_s == first_s + resumed.train_s_here and resumed.train_s_here > 0  # both parts' time
    loaded = train(algo, cfg, tmp_path / "part", **kw)  # the finished run, only loaded: the time it took
    assert (
        loaded.train_s_here == 0 and loaded.train_s == load_checkpoint(tmp_path / "part" / "checkpoint.pt")["train_s"]
    )
    for name in ("charts.csv", "losses.csv"):
        assert (tmp_path / "full" / name).read_text() == (tmp_path / "part" / name).read_text()


CHILD = textwrap.dedent(
    """
    import sys, torch
    sys.path[:0] = [{root!r}, {tests!r}]
    torch.set_num_threads(1)
    from conftest import SlowToyEnv
    from policy.ppo_be import PPOBEConfig
    from policy.train import train
    cfg = PPOBEConfig(n_envs=2, n_steps=10, batch_size=10, n_epochs=2, guide_epochs=1, total_steps=400, obs="paper")
    train("ppo-be", cfg, {out!r}, seed=5, tasks=["a"], progress=False,
          env_factory=lambda t, n, s: SlowToyEnv(t, n, s, delay_s=0.02))
    """
)


def test_run_killed_with_sigkill_resumes_to_the_uninterrupted_result(tmp_path):
    from conftest import SlowToyEnv

    out = tmp_path / "killed"
    code = CHILD.format(root=str(TESTS.parent), tests=str(TESTS), out=str(out))
    child = subprocess.Popen([sys.executable, "-c", code])
    ckpt = out / "checkpoint.pt"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if ckpt.exists() and load_checkpoint(ckpt)["iteration"] >= 3:
                break
            assert child.poll() is None, "child finished before it could be killed"
            time.sleep(0.05)
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert child.returncode == -signal.SIGKILL
    assert load_checkpoint(ckpt)["iteration"] < 20
    cfg = PPOBEConfig(n_envs=2, n_steps=10, batch_size=10, n_epochs=2, guide_epochs=1, total_steps=400, obs="paper")
    kw = {"seed": 5, "tasks": ["a"], "progress": False, "env_factory": lambda t, n, s: SlowToyEnv(t, n, s, delay_s=0.0)}
    resumed = train("ppo-be", cfg, out, **kw)
    full = train("ppo-be", cfg, tmp_path / "full", **kw)
    assert resumed.finished and same_state(full.learner, resumed.learner)


def test_checkpoint_of_another_seed_is_refused(tmp_path, env_factory):
    kw = {"tasks": ["a"], "env_factory": env_factory, "progress": False}
    cfg = dataclasses.replace(BE, obs="paper")
    train("ppo-be", cfg, tmp_path, seed=1, stop_after=1, **kw)
    with pytest.raises(CheckpointError, match="checkpoint has seed 1; requested 2"):
        train("ppo-be", cfg, tmp_path, seed=2, **kw)


def test_checkpoint_from_before_a_setting_existed_resumes_at_its_default_only(tmp_path, env_factory):
    kw = {"tasks": ["a"], "env_factory": env_factory, "progress": False, "seed": 1}
    cfg = dataclasses.replace(BE, obs="paper")
    train("ppo-be", cfg, tmp_path, stop_after=1, **kw)
    saved = load_checkpoint(tmp_path / "checkpoint.pt")
    del saved["config"]["stop_guard_mm"]  # as written before the setting was added
    save_checkpoint(tmp_path / "checkpoint.pt", saved)
    with pytest.raises(CheckpointError, match=r"checkpoint config stop_guard_mm = None differs from requested 0\.01"):
        train("ppo-be", dataclasses.replace(cfg, stop_guard_mm=0.01), tmp_path, **kw)
    resumed = train("ppo-be", cfg, tmp_path, **kw)
    full = train("ppo-be", cfg, tmp_path / "full", **kw)
    assert resumed.finished and same_state(full.learner, resumed.learner)


def test_checkpoint_holds_config_seed_and_code_version(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", {"algo": "x", "seed": 4, "config": {"a": 1}})
    data = load_checkpoint(path)
    assert data["seed"] == 4 and data["config"] == {"a": 1}
    assert set(data["code_version"]) == {"package", "source_sha256"}
    assert [p.name for p in tmp_path.iterdir()] == ["c.pt"]  # no temporary left behind


def test_torn_checkpoint_is_reported(tmp_path):
    bad = tmp_path / "checkpoint.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="is unreadable"):
        load_checkpoint(bad)


def test_exported_policy_is_small_and_acts_like_its_checkpoint(tmp_path, zone_factory, few_tasks):
    import numpy as np

    from policy.train import export_policy, load_learner

    run = train(
        "maml-ppo-be", MAML, tmp_path / "run", seed=3, tasks=few_tasks, env_factory=zone_factory, progress=False
    )
    small = export_policy(run.checkpoint, tmp_path / "policy.pt")
    assert small.stat().st_size < run.checkpoint.stat().st_size
    obs = zone_factory(few_tasks, 4, 9).reset()
    np.testing.assert_array_equal(load_learner(small).act(obs), run.learner.act(obs))


def test_checkpoint_of_the_older_layout_is_refused_with_what_to_do(tmp_path):
    old = save_checkpoint(tmp_path / "old.pt", {"algo": "ppo", "seed": 0, "config": {"reward_margin_mm": 0.015}})
    from policy.train import load_learner

    with pytest.raises(CheckpointError, match=r"older grindcell .*train it again with `grindcell train`"):
        load_learner(old)


def test_paper_state_still_trains_resumes_and_evaluates(tmp_path, zone_factory, few_tasks):
    """``--obs paper``: the learner's networks take the paper's three columns and the env builds them."""
    from policy.evaluate import evaluate
    from policy.tasks import test_tasks
    from policy.train import load_learner

    cfg = dataclasses.replace(MAML, obs="paper")
    part = train("maml-ppo-be", cfg, tmp_path, seed=2, tasks=few_tasks, stop_after=2, progress=False)
    assert part.learner.obs_dim == 3 and not part.finished
    run = train("maml-ppo-be", cfg, tmp_path, seed=2, tasks=few_tasks, progress=False)
    assert run.finished
    learner = load_learner(run.checkpoint)
    rows = evaluate(learner, test_tasks()[:1], zones=4, seed=1, adapt_samples=20)
    assert rows[0].zones == 4 and 0.0 <= rows[0].points_in_band <= 1.0


def test_shipped_checkpoint_loads_by_name_and_acts():
    """``--decision maml-ppo-be`` names the checkpoint in assets/policies (at most 5 MB); it acts on the gauge state."""
    import numpy as np

    from policy.decision import SHIPPED, load_decision_maker
    from policy.env import zone_env_factory
    from policy.tasks import test_tasks

    path = SHIPPED["maml-ppo-be"]
    assert path.is_file() and path.stat().st_size <= 5 * 2**20
    dm = load_decision_maker("maml-ppo-be")
    assert dm.name == "maml-ppo-be" and load_checkpoint(path)["algo"] == "maml-ppo-be"
    obs = zone_env_factory(obs=dm.cfg.obs)(test_tasks()[:1], 8, 0).reset()
    a = dm.act(obs)
    assert a.shape == (8, 3) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
