"""The report's "Why, from our data" names the one task draw that holds most over-ground zones."""

import numpy as np

from policy.env import default_config
from policy.report_cli import task_rates
from policy.report_compare import reasons
from policy.tasks import test_tasks, training_tasks
from policy.zone_dynamics import ZoneDynamics, start_rates_mm

MEANS = {"points_in_band": 0.99, "zones_overground": 0.0, "aim_spread_mm": 0.005}


def rows(seed: int, over: dict[int, float]) -> list[dict]:
    """Per-task rows of seed ``seed`` with the over-ground shares ``over`` by task index, 100 zones each."""
    return [
        {"task": t.name, "zones_overground": over.get(i, 0.0), "zones": 100} for i, t in enumerate(test_tasks(seed))
    ]


def agg_of(per_seed: list[list[dict]]) -> dict:
    """An aggregate (policy.report_write.t7_aggregate's shape) of one learner with those rows."""
    over = [float(np.mean([r["zones_overground"] for r in s])) for s in per_seed]
    seeds = {k: [v] * len(per_seed) for k, v in MEANS.items()} | {"zones_overground": over}
    return {"maml-ppo-be": {"seeds": seeds, "unfinished": 0.0, "signed_mean_mm": 0.02, "tasks": per_seed}}


def test_the_task_draw_that_holds_most_over_ground_zones_is_named_with_its_rate():
    per_seed = [rows(0, {0: 0.01}), rows(1, {4: 0.25, 3: 0.02})]
    (line,) = reasons(agg_of(per_seed), task_rates(None))
    task = test_tasks(1)[4]
    rate = start_rates_mm([task], 12.0)[0] * 1000
    train = start_rates_mm(training_tasks(1), 12.0) * 1000
    where = "above" if rate > train.max() else "below" if rate < train.min() else "inside"
    assert f"89 % of them on one task draw ({task.name} of seed 1: 25 % of its zones" in line
    assert f"hidden removal factor {task.k_factor:.2f}" in line
    assert f"it removes {rate:.0f} um a pass" in line and f"{where} the range of that seed's 24 training tasks" in line
    assert "rate" not in reasons(agg_of(per_seed), None)[0].split("wear factor")[1]


def test_over_grinding_spread_over_the_tasks_names_none():
    per_seed = [rows(0, {0: 0.03, 1: 0.03}), rows(1, {2: 0.03, 3: 0.03})]
    (line,) = reasons(agg_of(per_seed), task_rates(None))
    assert "over-grinds 1.2 % of zones." in line and "task draw" not in line


def test_start_rates_are_the_first_pass_s_mean_removal_at_the_reference_point():
    tasks = test_tasks(1)
    cfg = default_config(pass_cv=0.0, point_cv=0.0, point_spread_mm=0.0)
    dyn = ZoneDynamics(tasks, len(tasks), cfg, seed=0)
    dyn.reset(np.ones(len(tasks), dtype=bool))
    before = dyn.true.mean(axis=1)
    dyn.grind(np.tile([40.0, 350.0, 6.0], (len(tasks), 1)))
    removed = before - dyn.true.mean(axis=1)
    np.testing.assert_allclose(removed, start_rates_mm(tasks, cfg.line_spacing_mm), rtol=1e-12)
