"""The cell's decision bridge builds the zone MDP's state: the same observations on a recorded zone."""

import numpy as np
import pytest

from cell.decision_bridge import DecisionBridge
from cell.episode_config import RegionSpec
from models.point_filter import PointFilter, PointFilterConfig
from models.sandpaper import SandpaperState
from policy.env import BatchedZoneEnv
from policy.model_based import ModelBasedController
from policy.tasks import test_tasks
from policy.zone_dynamics import action_to_process


def record_zone(task, seed: int = 4) -> dict:
    """Grind one MDP zone with the model-based controller; keep what the cell would have seen."""
    env = BatchedZoneEnv([task], 1, seed=seed)
    dm = ModelBasedController()
    dm.bind(env)
    obs = env.reset()
    rec = {"obs": [obs[0]], "readings": [env.dyn.readings[0].copy()], "ma": [env.dyn.ma[0]], "process": []}
    rec["paper"] = [paper_of(env, task)]
    for _ in range(env.config.max_passes):
        a = dm.act(obs)
        obs, _, term, trunc, info = env.step(a)
        dm.observe(a, obs, term, trunc, info)
        rec["process"].append(action_to_process(a)[0])
        done = bool(term[0] or trunc[0])
        rec["obs"].append(info["final_obs"][0])
        if done:
            break
        rec["readings"].append(env.dyn.readings[0].copy())
        rec["ma"].append(env.dyn.ma[0])
        rec["paper"].append(paper_of(env, task))
    return rec


def paper_of(env, task) -> SandpaperState:
    """The MDP zone's paper as the cell tracks it (usage, abrasion work, removed volume)."""
    d = env.dyn
    return SandpaperState(task.grit, float(d.usage[0]), float(d.work[0]), float(d.loaded[0]))


def test_bridge_state_equals_the_mdp_state_on_a_recorded_zone():
    task = test_tasks()[0]
    rec = record_zone(task)
    assert len(rec["process"]) >= 3  # a zone of several passes
    env = BatchedZoneEnv([task], 1, seed=0)
    region = RegionSpec("A", task.coating, task.target_mm, task.grit, task.thickness_mm, (0, 100), (0, 100))
    bridge = DecisionBridge("model-based", env.dyn.model, env.config.gauge_sigma_mm)
    papers = rec["paper"]
    view = bridge.start_zone(region, rec["readings"][0], SandpaperState.used(task.grit, task.usage_s))
    assert view.ma == pytest.approx(rec["ma"][0], rel=1e-9)
    np.testing.assert_allclose(view.observe(papers[0].usage_s)[0], rec["obs"][0], rtol=1e-6)
    for k in range(1, len(rec["readings"])):
        view.after_pass(rec["readings"][k], rec["process"][k - 1], papers[k - 1], papers[k])
        assert view.ma == pytest.approx(rec["ma"][k], rel=1e-9)
        np.testing.assert_allclose(view.observe(papers[k].usage_s)[0], rec["obs"][k], rtol=1e-6)


def test_point_filter_knows_a_persistent_offset_better_than_one_reading():
    rng = np.random.default_rng(0)
    truth = rng.normal(0.0, 0.008, (2000, 10))
    f = PointFilter(2000, 10, PointFilterConfig(gauge_sigma_mm=0.005, point_cv=0.0))
    f.start(truth + rng.normal(0.0, 0.005, truth.shape))
    one = np.sqrt(np.mean((f.offset - (truth - truth.mean(1, keepdims=True))) ** 2))
    for _ in range(4):
        f.after_pass(truth + rng.normal(0.0, 0.005, truth.shape), depth_mm=0.1)
    err = f.offset - (truth - truth.mean(1, keepdims=True))
    rms = np.sqrt(np.mean(err**2))
    assert rms < 0.55 * one  # five readings of a persistent offset
    assert np.sqrt(np.mean(f.var)) == pytest.approx(rms, rel=0.1)  # and the filter knows how well


def test_point_filter_moves_the_offsets_by_a_planned_uneven_pass():
    f = PointFilter(1, 4, PointFilterConfig(point_cv=0.0, prior_sigma_mm=0.01))
    f.start([[1.0, 1.0, 1.0, 1.0]])
    f.predict(0.1, planned=[[1.5, 1.0, 1.0, 0.5]])  # the first point planned 50 % deeper, the last 50 % less
    np.testing.assert_allclose(f.offset[0], [-0.05, 0.0, 0.0, 0.05])
