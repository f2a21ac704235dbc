"""The report's section that sets our figures beside the paper's and says where the ordering holds."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from policy.report import GRADIENT_ALGOS, LABELS
from policy.report_write import MAX_PASSES, PAPER_REDUCTION, PAPER_T5, PAPER_T7
from policy.stats import bootstrap_ci
from policy.tasks import Task, test_tasks, training_tasks

Rates = Callable[[list[Task]], np.ndarray]
"""Tasks -> their true removal rates as a zone starts [mm per pass at the reference point]
(policy.zone_dynamics.start_rates_mm with the catalogue the results were made with)."""


def _separated(a, b) -> bool | None:
    """Whether the 95 % intervals of two per-seed samples do not overlap; None without intervals."""
    ia, ib = bootstrap_ci(a, seed=0), bootstrap_ci(b, seed=0)
    if not all(np.isfinite([ia.low, ia.high, ib.low, ib.high])):
        return None
    return ia.high < ib.low or ib.high < ia.low


HOLDS = ("holds", "does not hold")
"""Verdict words for whether the paper's ordering carries over to a task set the paper has not."""


def _verdict(ours_better: bool, sep: bool | None, words=("**reproduces**", "**does not reproduce**")) -> str:
    word = words[0] if ours_better else words[1]
    if sep is None:
        return word + " (one seed: untested)"
    if sep:
        return word + " (95 % intervals apart)"
    return word + (" (but the" if ours_better else " (the") + " 95 % intervals overlap: not resolved)"


def _caveat(me: dict, other: dict) -> str:
    """A clause for when MAML-PPO-BE's lower abs(d) comes with fewer points in band and more
    over-ground zones than the other's (per-seed metric lists of the same task set)."""
    band = np.mean(me["points_in_band"]) < np.mean(other["points_in_band"])
    over = np.mean(me["zones_overground"]) > np.mean(other["zones_overground"])
    return ", though MAML-PPO-BE puts fewer points in band and over-grinds more zones" if band and over else ""


def _lower(pct: float) -> str:
    return f"{pct:.1f} % lower" if pct >= 0 else f"{-pct:.1f} % higher"


def table5_lines(per: dict, budget: int | None = None) -> list[str]:
    """PPO-BE against PPO and TRPO on the three Table 5 figures, paper beside ours.

    Args:
        per: Per algorithm and figure, the per-seed values (``report_write.t5_section``).
        budget: Training transitions per target, to flag curves that do not settle within it.

    Returns:
        Markdown lines.
    """
    lines = ["### Table 5 (PPO-BE vs PPO vs TRPO on TR-48)", ""]
    names = ("reward convergence", "deviation convergence", "final deviation")
    keys = ("reward_convergence", "deviation_convergence", "final_deviation_mm")
    for i, (name, key) in enumerate(zip(names, keys)):
        for other in ("ppo", "trpo"):
            p_be, p_o = PAPER_T5["ppo-be"][i], PAPER_T5[other][i]
            o_be, o_o = float(np.mean(per["ppo-be"][key])), float(np.mean(per[other][key]))
            sep = _separated(per["ppo-be"][key], per[other][key])
            if key == "final_deviation_mm":
                lines.append(
                    f"- {name}, PPO-BE vs {LABELS[other]}: paper {p_be * 1000:.1f} vs {p_o * 1000:.1f} um; "
                    f"ours {o_be * 1000:.1f} vs {o_o * 1000:.1f} um: {_verdict(o_be < o_o, sep)}."
                )
                continue
            verdict = _verdict(o_be < o_o, sep)
            extra = ""
            if f"{key}_transitions" in per["ppo-be"]:
                t_be = float(np.mean(per["ppo-be"][f"{key}_transitions"])) / 1000
                t_o = float(np.mean(per[other][f"{key}_transitions"])) / 1000
                if budget and min(t_be, t_o) > 0.9 * budget / 1000:
                    verdict = "**not resolved**: neither curve settles before the last 10 % of the budget"
                    extra = f" (in transitions {t_be:.1f} k vs {t_o:.1f} k of {budget / 1000:g} k)"
                else:
                    extra = f" In transitions: {t_be:.1f} k vs {t_o:.1f} k ({'fewer' if t_be < t_o else 'more'})."
            line = (
                f"- {name}, PPO-BE vs {LABELS[other]}: paper {p_be} vs {p_o} steps; ours {o_be:.0f} vs "
                f"{o_o:.0f} episodes: {verdict}{'' if extra.startswith(' (') else '.'}{extra}"
            )
            if extra.startswith(" ("):
                line += "."
            lines.append(line)
    return [*lines, ""]


def table7_lines(agg: dict, rates: Rates | None = None) -> list[str]:
    """MAML-PPO-BE against each baseline, the ranking, the 357/360 figure and data-driven reasons.

    ``rates``: the tasks' true starting removal rates (``Rates``), or None to leave them out.
    """
    me = agg["maml-ppo-be"]
    d_me = float(np.mean(me["seeds"]["mean_abs_dev_mm"]))
    lines = ["### Table 7 and Section 4.2 (mean abs(residual - target) on the test tasks)", ""]
    for a, red in PAPER_REDUCTION.items():
        if a not in agg:
            continue
        d_o = float(np.mean(agg[a]["seeds"]["mean_abs_dev_mm"]))
        ours = 100.0 * (1.0 - d_me / d_o) if d_o > 0 else float("nan")
        sep = _separated(me["seeds"]["mean_abs_dev_mm"], agg[a]["seeds"]["mean_abs_dev_mm"])
        lines.append(
            f"- MAML-PPO-BE vs {LABELS[a]}: paper {PAPER_T7['maml-ppo-be'][0] * 1000:.1f} vs "
            f"{PAPER_T7[a][0] * 1000:.1f} um ({red:.1f} % lower); ours {d_me * 1000:.1f} vs {d_o * 1000:.1f} um "
            f"({_lower(ours)}): {_verdict(ours > 0, sep)}{_caveat(me['seeds'], agg[a]['seeds']) if ours > 0 else ''}."
        )
    paper_rank = sorted(PAPER_T7, key=lambda a: PAPER_T7[a][0])
    our_rank = sorted((a for a in agg if a in PAPER_T7), key=lambda a: np.mean(agg[a]["seeds"]["mean_abs_dev_mm"]))
    same = "the same" if paper_rank == our_rank else "a different"
    lines += [
        "",
        f"- Ranking by mean abs(d), best first. Paper: {', '.join(LABELS[a] for a in paper_rank)}. "
        f"Ours: {', '.join(LABELS[a] for a in our_rank)} ({same} order).",
    ]
    if "model-based" in agg:
        d_mb = float(np.mean(agg["model-based"]["seeds"]["mean_abs_dev_mm"]))
        lines.append(
            f"- The model-based controller (not in the paper): {d_mb * 1000:.1f} um against MAML-PPO-BE's "
            f"{d_me * 1000:.1f} um."
        )
    band = float(np.mean(me["seeds"]["points_in_band"]))
    lines += [
        f"- The 357/360 experiment: the paper's MAML-PPO-BE put 357 of 360 gauge points (99.2 %) in the band "
        f"with a mean deviation of 25 um. Ours puts {band * 360:.0f} of 360 in the band ({band * 100:.1f} %, "
        f"{me['dev'].size} points measured over all seeds) with a mean abs(d) of {d_me * 1000:.1f} um: "
        f"{'**reproduces**' if band >= 357 / 360 else '**does not reproduce**'}.",
        *generalisation_lines(agg),
        "",
        "Why, from our data:",
        "",
        *reasons(agg, rates),
        "",
    ]
    return lines


def generalisation_lines(agg: dict) -> list[str]:
    """Whether MAML-PPO-BE's lead over each of the paper's baselines holds on the generalisation set.

    The paper has no such set, so the question is whether its ordering (MAML-PPO-BE's mean
    abs(d) below each baseline's) carries over to tasks outside the training and test sets;
    points in band and over-ground zones stand beside it, since a low abs(d) can come with
    over-grinding and a high one from unfinished zones. Empty for results made before the
    set was evaluated.
    """
    if agg["maml-ppo-be"]["general"] is None:
        return []
    me = agg["maml-ppo-be"]["general"]

    def figures(g: dict) -> tuple[float, float, float]:
        return tuple(float(np.mean(g[k])) for k in ("mean_abs_dev_mm", "points_in_band", "zones_overground"))

    d_me, band_me, over_me = figures(me)
    lines = ["", "On the generalisation set (tasks outside the training and test sets; the paper has none):", ""]
    for a in PAPER_REDUCTION:
        if a not in agg or agg[a]["general"] is None:
            continue
        d_o, band_o, over_o = figures(agg[a]["general"])
        ours = 100.0 * (1.0 - d_me / d_o) if d_o > 0 else float("nan")
        sep = _separated(me["mean_abs_dev_mm"], agg[a]["general"]["mean_abs_dev_mm"])
        lines.append(
            f"- MAML-PPO-BE vs {LABELS[a]}: {d_me * 1000:.1f} vs {d_o * 1000:.1f} um ({_lower(ours)}); points in "
            f"band {band_me * 100:.1f} vs {band_o * 100:.1f} %, over-ground zones {over_me * 100:.2f} vs "
            f"{over_o * 100:.2f} %: the paper's ordering by abs(d) {_verdict(ours > 0, sep, HOLDS)}"
            f"{_caveat(me, agg[a]['general']) if ours > 0 else ''}."
        )
    ranked = [a for a in agg if a in PAPER_T7 and agg[a]["general"] is not None]
    ranked.sort(key=lambda a: np.mean(agg[a]["general"]["mean_abs_dev_mm"]))
    paper_rank = [a for a in sorted(PAPER_T7, key=lambda a: PAPER_T7[a][0]) if a in ranked]
    same = "the order" if paper_rank == ranked else "not the order"
    lines.append(
        f"- Ranking by mean abs(d) on it, best first: {', '.join(LABELS[a] for a in ranked)} ({same} of the "
        "paper's test ranking)."
    )
    if "model-based" in agg and agg["model-based"]["general"] is not None:
        d_mb, band_mb, over_mb = figures(agg["model-based"]["general"])
        lines.append(
            f"- The model-based controller there: {d_mb * 1000:.1f} um, {band_mb * 100:.1f} % of points in band, "
            f"{over_mb * 100:.2f} % of zones over-ground."
        )
    return lines


def reasons(agg: dict, rates: Rates | None = None) -> list[str]:
    """Measured causes of each decision maker's figure: unfinished zones, over-grinding, where it stops.

    ``rates``: the tasks' true starting removal rates (``Rates``), or None to leave them out.
    """
    out = []
    for a, g in agg.items():
        band = float(np.mean(g["seeds"]["points_in_band"]))
        over = float(np.mean(g["seeds"]["zones_overground"]))
        spread = float(np.mean(g["seeds"]["aim_spread_mm"]))
        why = []
        if g["unfinished"] > 0.1:
            why.append(
                f"leaves {g['unfinished'] * 100:.0f} % of zones unfinished at the {MAX_PASSES}-pass limit, so "
                "its abs(d) counts coating it never ground off"
            )
        if over > 0.01:
            why.append(f"over-grinds {over * 100:.1f} % of zones" + _where_over(g["tasks"], rates, a in GRADIENT_ALGOS))
        if g["signed_mean_mm"] > 0.03 and g["unfinished"] <= 0.1:
            why.append(
                f"stops high in the band (mean d {g['signed_mean_mm'] * 1000:.0f} um, spread {spread * 1000:.0f} um), "
                "so its abs(d) is set by where it stops rather than by its precision"
            )
        if not why:
            why.append(f"finishes its zones ({band * 100:.1f} % of points in band, spread {spread * 1000:.0f} um)")
        out.append(f"- {LABELS[a]} " + "; ".join(why) + ".")
    return out


def _where_over(per_seed: list[list[dict]], rates: Rates | None, trained: bool = True) -> str:
    """Where most over-ground zones fell, when one test-task draw holds at least half of them.

    ``per_seed[s]`` holds seed s's per-task rows (policy.evaluate.TaskMetrics as dicts). The
    task's draw for seed s (policy.tasks.test_tasks) is named with its hidden factors and, with
    ``rates``, its true removal rate as a zone starts; for a decision maker that ``trained`` on
    that seed's training tasks, against their range: a task that removes faster or slower than
    everything a learner trained on asks it to extrapolate (the rule-based ones never saw
    them). The decision makers never see these figures.
    """
    cells = [(seed, row) for seed, rows in enumerate(per_seed) for row in rows]
    counts = np.array([row["zones_overground"] * row["zones"] for _, row in cells])
    if len(cells) < 2 or counts.sum() <= 0:
        return ""
    i = int(np.argmax(counts))
    share = counts[i] / counts.sum()
    seed, row = cells[i]
    task = next((t for t in test_tasks(seed) if t.name == row["task"]), None)
    if share < 0.5 or task is None:
        return ""
    text = (
        f", {share * 100:.0f} % of them on one task draw ({row['task']} of seed {seed}: "
        f"{row['zones_overground'] * 100:.0f} % of its zones; hidden removal factor {task.k_factor:.2f}, "
        f"wear factor {task.wear_factor:.2f}"
    )
    if rates is not None:
        rate = rates([task])[0] * 1000
        text += f"; it removes {rate:.0f} um a pass at the reference point as a zone starts"
        if trained:
            train = rates(training_tasks(seed)) * 1000
            where = "above" if rate > train.max() else "below" if rate < train.min() else "inside"
            span = f"{train.min():.0f}-{train.max():.0f} um"
            text += f", {where} the range of that seed's {train.size} training tasks, {span}"
    return text + ")"


def default_dm_lines(agg: dict) -> list[str]:
    """Whether MAML-PPO-BE beats the model-based controller, i.e. may become the episode default."""
    if "model-based" not in agg or "maml-ppo-be" not in agg:
        return []
    me, mb = agg["maml-ppo-be"]["seeds"], agg["model-based"]["seeds"]
    better = np.mean(me["points_in_band"]) > np.mean(mb["points_in_band"]) and np.mean(
        me["zones_overground"]
    ) <= np.mean(mb["zones_overground"])
    text = (
        "MAML-PPO-BE beats the model-based controller on the test tasks (more points in band, no more "
        "over-ground zones): its checkpoint qualifies as the default of `grindcell episode`."
        if better
        else "MAML-PPO-BE does not beat the model-based controller on the test tasks (points in band "
        f"{np.mean(me['points_in_band']) * 100:.1f} % vs {np.mean(mb['points_in_band']) * 100:.1f} %, over-ground "
        f"zones {np.mean(me['zones_overground']) * 100:.2f} % vs {np.mean(mb['zones_overground']) * 100:.2f} %), "
        "so the default decision maker of `grindcell episode` stays model-based."
    )
    return ["## Default decision maker", "", text, ""]
