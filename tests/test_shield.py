"""The model-based shield: it replaces only the passes it cannot show safe, in training, adaptation and the cell."""

import numpy as np
import pytest

from models.errors import ConfigError
from policy.decision import check_decision, load_decision_maker, resolve_decision
from policy.env import learner_env_config, zone_env_factory
from policy.evaluate import run_zones
from policy.shield import ShieldedEnv, ShieldedPolicy
from policy.tasks import test_tasks

FULL_POWER = np.array([1.0, 1.0, -1.0], np.float32)
"""Hardest force and spindle speed, slowest feed: the deepest pass there is."""


class Reckless:
    """A stand-in learned policy that always makes the deepest pass."""

    name, aim_mm = "reckless", None

    def act(self, obs, info=None):
        return np.tile(FULL_POWER, (np.asarray(obs).shape[0], 1))

    def observe(self, *args) -> None:
        pass


def overground(dm, task, zones=60):
    env = zone_env_factory()([task], zones, 11)
    return float(np.mean([bool(z["overground"]) for z in run_zones(dm, env)]))


def test_the_shield_stops_a_reckless_policy_from_over_grinding():
    task = test_tasks(0)[4]  # TR-52 on P180: a full-power pass takes off hundreds of um
    assert overground(Reckless(), task) > 0.9
    shielded = ShieldedPolicy(Reckless())
    assert overground(shielded, task) <= 1 / 60
    assert 0.0 < shielded.intervention_rate < 1.0  # early passes far from target stay the policy's


def test_the_shield_lets_safe_passes_through_unchanged():
    env = zone_env_factory()([test_tasks(0)[0]], 8, 3)
    gentle = np.tile(np.array([-1.0, -1.0, 1.0], np.float32), (8, 1))  # the shallowest pass there is
    shielded = ShieldedPolicy(Reckless())
    shielded.learned.act = lambda obs, info=None: gentle
    shielded.bind(env)
    obs = env.reset()
    for _ in range(3):
        a = shielded.act(obs)
        np.testing.assert_array_equal(a, gentle)
        obs, _, term, trunc, info = env.step(a)
        shielded.observe(a, obs, term, trunc, info)
    assert shielded.intervention_rate == 0.0


def test_a_replaced_pass_is_planned_to_the_safe_depth():
    env = ShieldedEnv(zone_env_factory()([test_tasks(0)[4]], 32, 4))  # TR-52 on P180
    env.reset()
    replaced = 0
    for _ in range(6):
        obs = env.observe()
        made, unsafe = env.shield.filter(obs, np.tile(FULL_POWER, (32, 1)))
        guard, safe = env.shield.guard, env.shield.guard.safe_depth_mm()
        replaced += unsafe.sum()
        pred = guard.predicted_depth_mm(made)
        reach = unsafe & (safe > 0.05)  # depths the controller hits to its grid and feed range (2-10 mm/s)
        assert np.all(pred[reach] <= safe[reach] * 1.01) and np.all(pred[reach] >= 0.9 * safe[reach])
        assert np.all(pred[~unsafe] <= safe[~unsafe])
        env.shield.guard.act(obs)  # the step's own filter call plans again on the same observation
        _, _, _, _, info = env.step(np.tile(FULL_POWER, (32, 1)))
        np.testing.assert_array_equal(info["shielded"], unsafe)
    assert replaced > 32  # most zones meet the shield within a few full-power passes


def test_decision_specs_name_the_shield():
    assert check_decision("maml-ppo-be+shield") == "maml-ppo-be+shield"
    assert resolve_decision("maml-ppo-be+shield").endswith("maml-ppo-be.pt+shield")
    with pytest.raises(ConfigError, match=r"'model-based\+shield'.*'maml-ppo-be\+shield'"):
        check_decision("model-based+shield")
    with pytest.raises(ConfigError, match=r"no-such\.pt"):
        check_decision("no-such.pt+shield")
    dm = load_decision_maker("maml-ppo-be+shield")
    assert isinstance(dm, ShieldedPolicy) and dm.name.endswith("+shield")
    assert not isinstance(load_decision_maker("maml-ppo-be"), ShieldedPolicy)


def test_the_shielded_policy_adapts_behind_its_shield_within_fifty_samples():
    dm = load_decision_maker("maml-ppo-be+shield")
    seen = []
    inner = dm.learned.adapt

    def adapt(env, max_samples, steps):
        seen.append(env)
        return inner(env, max_samples, steps)

    dm.learned.adapt = adapt
    stats = dm.adapt(zone_env_factory(learner_env_config(dm.cfg))([test_tasks(0)[2]], 10, 5), 50, 1)
    assert stats["samples"] <= 50
    assert isinstance(seen[0], ShieldedEnv) and seen[0].shield.passes == stats["samples"]
