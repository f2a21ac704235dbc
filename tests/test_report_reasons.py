"""The report's statements beside the paper: the task draw that holds most over-ground zones, and
whether MAML-PPO-BE's lead holds on the generalisation set."""

import numpy as np

from policy.env import default_config
from policy.report_cli import task_rates
from policy.report_compare import generalisation_lines, reasons
from policy.tasks import test_tasks, training_tasks
from policy.zone_dynamics import ZoneDynamics, start_rates_mm

MEANS = {"points_in_band": 0.99, "zones_overground": 0.0, "aim_spread_mm": 0.005}


def rows(seed: int, over: dict[int, float]) -> list[dict]:
    """Per-task rows of seed ``seed`` with the over-ground shares ``over`` by task index, 100 zones each."""
    return [
        {"task": t.name, "zones_overground": over.get(i, 0.0), "zones": 100} for i, t in enumerate(test_tasks(seed))
    ]


def agg_of(per_seed: list[list[dict]], algo: str = "maml-ppo-be") -> dict:
    """An aggregate (policy.report_write.t7_aggregate's shape) of one decision maker with those rows."""
    over = [float(np.mean([r["zones_overground"] for r in s])) for s in per_seed]
    seeds = {k: [v] * len(per_seed) for k, v in MEANS.items()} | {"zones_overground": over}
    return {algo: {"seeds": seeds, "unfinished": 0.0, "signed_mean_mm": 0.02, "tasks": per_seed}}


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


def test_a_rule_based_decision_maker_is_not_set_against_training_tasks_it_never_saw():
    per_seed = [rows(0, {0: 0.01}), rows(1, {4: 0.25, 3: 0.02})]
    (line,) = reasons(agg_of(per_seed, "flc"), task_rates(None))
    rate = start_rates_mm([test_tasks(1)[4]], 12.0)[0] * 1000
    assert line.startswith("- FLC over-grinds") and f"it removes {rate:.0f} um a pass" in line
    assert "training tasks" not in line


def general(d_um: list[float], band: float, over: float) -> dict:
    """An aggregate entry with only generalisation-set figures, one value per seed."""
    n = len(d_um)
    figs = {"mean_abs_dev_mm": [d / 1000 for d in d_um], "points_in_band": [band] * n, "zones_overground": [over] * n}
    return {"general": figs}


def test_the_generalisation_lines_say_where_the_paper_s_ordering_holds_there():
    agg = {
        "maml-ppo-be": general([25.0, 26.0, 27.0], 0.97, 0.05),
        "maml-vpg": general([40.0, 41.0, 42.0], 0.99, 0.01),
        "sac": general([20.0, 21.0, 22.0], 0.99, 0.00),
        "flc": general([26.0, 27.0, 28.0], 0.96, 0.06),
        "model-based": general([22.0, 22.5, 23.0], 0.997, 0.003),
    }
    lines = generalisation_lines(agg)
    vpg = next(x for x in lines if "vs MAML (VPG)" in x)
    assert "26.0 vs 41.0 um (36.6 % lower)" in vpg and "holds (95 % intervals apart)" in vpg
    assert "though MAML-PPO-BE puts fewer points in band and over-grinds more zones" in vpg
    sac = next(x for x in lines if "vs SAC" in x)
    assert "23.8 % higher" in sac and "does not hold (95 % intervals apart)" in sac and "though" not in sac
    flc = next(x for x in lines if "vs FLC" in x)
    assert "holds (but the 95 % intervals overlap: not resolved)" in flc and "though" not in flc
    assert "best first: SAC, MAML-PPO-BE, FLC, MAML (VPG) (not the order of the paper's test ranking)" in lines[-2]
    assert lines[-1].startswith("- The model-based controller there: 22.5 um, 99.7 %")
    assert generalisation_lines({"maml-ppo-be": {"general": None}}) == []
