"""The model-based controller: no hidden parameters, learning the removal, safe approach."""

import dataclasses

import numpy as np
import pytest

from models.errors import ConfigError
from policy.env import BatchedZoneEnv
from policy.evaluate import evaluate, run_zones
from policy.model_based import ModelBasedController
from policy.tasks import test_tasks
from policy.zone_state import GAUGE_FEATURES

HIDDEN = ("k_factor", "wear_factor")


class GuardedTask:
    """A task whose hidden fields raise when read."""

    def __init__(self, task):
        self._task = task

    def __getattr__(self, name):
        if name in HIDDEN:
            raise AssertionError(f"controller read hidden task field {name}")
        return getattr(self._task, name)


class PublicView:
    """What the controller may see of an env: tasks with guarded hidden fields."""

    def __init__(self, env):
        self.tasks = [GuardedTask(t) for t in env.tasks]
        self.config, self.num_envs, self.m0 = env.config, env.num_envs, env.m0


def test_controller_never_reads_hidden_task_parameters():
    env = BatchedZoneEnv(test_tasks()[:2], 8, seed=1)
    dm = ModelBasedController()
    obs = env.reset()
    dm.bind(PublicView(env))
    for _ in range(10):
        a = dm.act(obs)
        obs, _, term, trunc, info = env.step(a)
        dm.observe(a, obs, term, trunc, info)
    assert np.all(np.abs(a) <= 1)


def test_observations_at_reset_do_not_depend_on_hidden_parameters():
    base = test_tasks()[0]
    other = dataclasses.replace(base, k_factor=0.7, wear_factor=1.5)
    o1 = BatchedZoneEnv([base], 16, seed=4).reset()
    o2 = BatchedZoneEnv([other], 16, seed=4).reset()
    assert o1.shape == (16, len(GAUGE_FEATURES))
    np.testing.assert_array_equal(o1, o2)


def test_filter_learns_the_hidden_removal_factor_from_fifty_passes():
    base = test_tasks()[3]
    learned = []
    for k in (0.7, 1.3):
        task = dataclasses.replace(base, name=f"k{k}", k_factor=k)
        dm = ModelBasedController()
        dm.adapt(BatchedZoneEnv([task], 10, seed=2), max_samples=50)
        learned.append(dm.memory[task.name][0])
    assert learned[1] - learned[0] == pytest.approx(np.log(1.3 / 0.7), abs=0.12)


def test_controller_approaches_the_band_without_over_grinding():
    rows = evaluate(ModelBasedController(), [test_tasks()[3]], zones=200, seed=0)
    r = rows[0]
    assert r.zones == 200
    assert r.zones_overground <= 0.01
    assert r.points_in_band >= 0.97
    assert r.aim_spread_mm <= 0.01
    assert r.passes <= 9


def test_first_zone_finishes_within_the_pass_limit_on_a_coarse_paper():
    env = BatchedZoneEnv([test_tasks()[4]], 50, seed=9)
    zones = run_zones(ModelBasedController(), env)
    assert len(zones) == 50
    assert max(z["passes"] for z in zones) < env.config.max_passes  # every zone stopped by the rule
    assert np.mean([z["points_in_band"] for z in zones]) >= 0.97 and not any(z["overground"] for z in zones)


def test_unbound_controller_says_what_to_do():
    with pytest.raises(ConfigError, match=r"not bound to an env; call bind\(env\) first"):
        ModelBasedController().act(np.zeros((1, 3)))
