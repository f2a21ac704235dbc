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


def test_point_filter_states_its_lowest_point_honestly_on_a_nearly_even_coat():
    """A 4 um coat read with 5 um of noise: the lowest point's estimate is not overconfident.

    The spread estimated from the first ten readings is often below the truth; with a prior
    held at 1 um the filter shrank every offset to zero and read the lowest point too high,
    more than 2.88 of its stated std in 22 % of the zones at the first reading and 2-5 % after
    the passes (a calibrated estimate: 0.2 %; the lowest of ten estimates a little more).
    """
    rng = np.random.default_rng(3)
    n, p = 20000, 10
    truth = rng.normal(0.0, 0.004, (n, p))
    f = PointFilter(n, p, PointFilterConfig(gauge_sigma_mm=0.005, point_cv=0.01))
    f.start(truth + rng.normal(0.0, 0.005, truth.shape))
    tails = []
    for depth in (0.0, 0.2, 0.1, 0.05):
        if depth:
            truth = truth - depth * rng.normal(0.0, 0.01, truth.shape)  # the pass's per-point variation
            f.after_pass(truth + rng.normal(0.0, 0.005, truth.shape), depth_mm=depth)
        low, low_sd, _, _ = f.extremes()
        true_low = (truth - truth.mean(1, keepdims=True)).min(axis=1)
        tails.append(np.mean((low - true_low) / low_sd > 2.88))
    assert tails[0] < 0.02 and max(tails[1:]) < 0.006, tails


def test_point_filter_moves_the_offsets_by_a_planned_uneven_pass():
    f = PointFilter(1, 4, PointFilterConfig(point_cv=0.0, prior_sigma_mm=0.01))
    f.start([[1.0, 1.0, 1.0, 1.0]])
    f.predict(0.1, planned=[[1.5, 1.0, 1.0, 0.5]])  # the first point planned 50 % deeper, the last 50 % less
    np.testing.assert_allclose(f.offset[0], [-0.05, 0.0, 0.0, 0.05])


def test_folded_offsets_keep_the_lowest_points_margin_and_leave_a_state_in_range_alone():
    from policy.zone_state import GAUGE_FEATURES, OFFSET0_MM, fold_offsets

    ha0 = 2.0
    obs = np.zeros((3, len(GAUGE_FEATURES)), np.float32)
    obs[:, 1] = 1.2 / ha0  # zone mean 1.2 mm
    obs[:, 3] = [-1.0, -12.0, -2.5]  # lowest offsets: 10 um, 120 um, at the bound
    obs[:, 4] = [1.0, 9.0, 2.5]
    out = fold_offsets(obs, 2.5, ha0)
    np.testing.assert_array_equal(out[[0, 2]], obs[[0, 2]])  # within the bound: unchanged
    assert out[1, 3] == pytest.approx(-2.5) and out[1, 4] == pytest.approx(2.5)
    lowest = lambda o: o[1] * ha0 + o[3] * OFFSET0_MM  # noqa: E731  the lowest point's thickness [mm]
    assert lowest(out[1]) == pytest.approx(lowest(obs[1]), abs=1e-6)
    assert out[1, 1] < obs[1, 1]


def test_a_learned_decision_maker_sees_folded_offsets_and_the_model_based_controller_the_raw_ones():
    from cell.decision_bridge import LEARNED_OFFSET_BOUND, LearnedView
    from models.zone_pass import ZonePassModel

    region = RegionSpec("A", "TR-48", 1.5, 240, (2.1, 3.4), (-100.0, 0.0), (-100.0, 0.0))
    readings = 2.6 + np.linspace(-0.2, 0.2, 12)  # +-200 um: a cell zone before its first pass
    seen = {}
    for spec in ("model-based", "maml-ppo-be"):
        bridge = DecisionBridge(spec, ZonePassModel(12.0), 0.005)
        view = bridge.start_zone(region, readings, SandpaperState(240, 0.0, 0.0, 0.0))
        dm = bridge.maker(region, 1, readings.size)
        seen[spec] = (dm, view.observe(0.0))
        inner = dm.dm if isinstance(dm, LearnedView) else dm
        captured = []
        original = inner.act

        def spy(obs, info=None, _orig=original, _seen=captured):
            _seen.append(obs)
            return _orig(obs, info)

        inner.act = spy
        dm.act(seen[spec][1])
        seen[spec] += (captured[0],)
    mb, learned = seen["model-based"], seen["maml-ppo-be"]
    assert not isinstance(mb[0], LearnedView) and isinstance(learned[0], LearnedView)
    np.testing.assert_array_equal(mb[2], mb[1])  # the model-based controller reads the offsets as they are
    assert mb[1][0, 3] < -LEARNED_OFFSET_BOUND  # the raw lowest offset lies beyond the bound
    assert learned[2][0, 3] == pytest.approx(-LEARNED_OFFSET_BOUND)


def test_behind_the_shield_the_policy_sees_folded_offsets_and_the_shield_the_raw_ones():
    from cell.decision_bridge import LEARNED_OFFSET_BOUND, LearnedView
    from models.zone_pass import ZonePassModel
    from policy.shield import ShieldedPolicy

    region = RegionSpec("A", "TR-48", 1.5, 240, (2.1, 3.4), (-100.0, 0.0), (-100.0, 0.0))
    readings = 2.6 + np.linspace(-0.2, 0.2, 12)
    bridge = DecisionBridge("maml-ppo-be+shield", ZonePassModel(12.0), 0.005)
    obs = bridge.start_zone(region, readings, SandpaperState(240, 0.0, 0.0, 0.0)).observe(0.0)
    dm = bridge.maker(region, 1, readings.size)
    assert isinstance(dm, ShieldedPolicy) and isinstance(dm.learned, LearnedView)
    seen = {}
    for name, inner, method in (("policy", dm.learned.dm, "act"), ("shield", dm.shield.guard, "plan_mm")):
        original = getattr(inner, method)

        def spy(o, *rest, _orig=original, _name=name):
            seen[_name] = np.array(o)
            return _orig(o, *rest)

        setattr(inner, method, spy)
    action = dm.act(obs)
    assert action.shape == (1, 3) and np.all(np.abs(action) <= 1.0)
    np.testing.assert_array_equal(seen["shield"], obs)  # the shield's controller reads the offsets as they are
    assert seen["policy"][0, 3] == pytest.approx(-LEARNED_OFFSET_BOUND) and obs[0, 3] < -LEARNED_OFFSET_BOUND
