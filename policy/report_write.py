"""Markdown and PNG output of the comparison report (policy.report), with the paper's figures beside ours."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from policy.report import LABELS, T5_ALGOS
from policy.run_catalogue import describe
from policy.stats import bootstrap_ci

PAPER_T5 = {"ppo-be": (100, 41, 0.017), "ppo": (135, 61, 0.028), "trpo": (145, 81, 0.027)}
"""Paper Table 5: reward convergence steps, deviation convergence steps, deviation [mm]."""
PAPER_T7 = {"maml-ppo-be": (0.0234, 21), "maml-vpg": (0.0452, 33), "ppo-be": (0.0444, 43), "sac": (0.0538, 53)}
PAPER_T7["flc"] = (0.0508, 62)
"""Paper Table 7: mean material-removal deviation [mm], average convergence steps."""
PAPER_REDUCTION = {"maml-vpg": 51.4, "ppo-be": 68.9, "sac": 57.2, "flc": 55.2}
"""Paper 4.2: MAML-PPO-BE's deviation reduction over each baseline [%] (357 of 360 in band)."""
T7_METRICS = (
    ("points_in_band", "in band", ".1f", 100.0),
    ("zones_overground", "over-ground zones", ".2f", 100.0),
    ("mean_abs_dev_mm", "mean abs(d) [um]", ".1f", 1000.0),
    ("aim_spread_mm", "spread about aim [um]", ".1f", 1000.0),
    ("passes", "passes / zone", ".2f", 1.0),
    ("grinding_time_s", "grinding time / zone [s]", ".0f", 1.0),
)
MAX_PASSES = 30


def ci(values, fmt: str, scale: float = 1.0) -> str:
    """``"est [lo, hi]"`` of the per-seed values (95 % bootstrap, seeded)."""
    return bootstrap_ci(values, seed=0).format(fmt, scale)


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return out + ["| " + " | ".join(r) + " |" for r in rows]


def t5_section(t5: list[dict], out: Path) -> tuple[list[str], dict]:
    """Table 5 analogue (mean over targets per seed, CI over seeds) and its learning-curve plot."""
    keys = ("reward_convergence", "deviation_convergence", "final_deviation_mm", "points_in_band", "episodes")
    keys += ("reward_convergence_transitions", "deviation_convergence_transitions")
    per = {a: {k: [np.mean([v.get(k, np.nan) for v in s[a].values()]) for s in t5] for k in keys} for a in T5_ALGOS}
    rows = []
    for a in T5_ALGOS:
        p = PAPER_T5[a]
        rows.append(
            [
                LABELS[a],
                ci(per[a]["reward_convergence"], ".0f"),
                ci(per[a]["reward_convergence_transitions"], ".1f", 1e-3),
                ci(per[a]["deviation_convergence"], ".0f"),
                ci(per[a]["deviation_convergence_transitions"], ".1f", 1e-3),
                ci(per[a]["final_deviation_mm"], ".1f", 1000),
                ci(per[a]["points_in_band"], ".1f", 100),
                f"{np.mean(per[a]['episodes']):.0f}",
                f"{p[0]} / {p[1]} / {p[2] * 1000:.0f}",
            ]
        )
    head = ["algorithm", "reward conv. [episodes]", "[k transitions]", "deviation conv. [episodes]", "[k transitions]"]
    head += ["final abs(d) [um]", "in band [%]", "episodes in budget"]
    lines = _table([*head, "paper: reward / deviation conv. [steps] / d [um]"], rows)
    lines += [
        "",
        "Every learner gets the same transitions; one that finishes zones in fewer passes sees more "
        "episodes, so convergence is given in both units.",
    ]
    targets = list(t5[0][T5_ALGOS[0]])
    fig, axes = plt.subplots(2, len(targets), figsize=(4 * len(targets), 6), squeeze=False)
    for j, tg in enumerate(targets):
        for a in T5_ALGOS:
            for i, key in enumerate(("curve_return", "curve_deviation_mm")):
                curves = [np.asarray(s[a][tg][key]) for s in t5 if len(s[a][tg][key])]
                n = min((len(c) for c in curves), default=0)
                if n:
                    y = np.mean([c[:n] for c in curves], axis=0)
                    w = max(1, n // 20)
                    axes[i, j].plot(np.convolve(y, np.ones(w) / w, mode="valid"), label=LABELS[a])
        axes[0, j].set_title(f"TR-48, H = {tg} mm")
        axes[1, j].set_xlabel("training episode")
    axes[0, 0].set_ylabel("episode return")
    axes[1, 0].set_ylabel("abs(mean d) [mm]")
    axes[0, 0].legend()
    fig.tight_layout()
    fig.savefig(out / "table5_curves.png", dpi=90)
    plt.close(fig)
    return [*lines, "", "![Table 5 learning curves](table5_curves.png)"], per


def t7_aggregate(t7: list[dict], algos) -> dict:
    """Per algorithm: per-seed metric lists, all point deviations, signed mean and unfinished share."""
    agg = {}
    for a in algos:
        zones = [z for s in t7 for z in s[a]["zones"]]
        dev = np.concatenate([np.atleast_1d(z["point_deviation_mm"]) for z in zones])
        agg[a] = {
            "seeds": {k: [s[a]["summary"][k] for s in t7] for k, *_ in T7_METRICS},
            "dev": dev,
            "signed_mean_mm": float(dev.mean()),
            "unfinished": float(np.mean([z["passes"] >= MAX_PASSES and not z["success"] for z in zones])),
            "tasks": [s[a].get("tasks", []) for s in t7],
            "train_band": [s[a]["train_summary"]["points_in_band"] for s in t7],
            "general": {k: [s[a]["generalisation"]["summary"][k] for s in t7] for k, *_ in T7_METRICS}
            if all("generalisation" in s[a] for s in t7)
            else None,
            "curve": [[c["points_in_band"] for c in s[a]["adapt_curve"]] for s in t7]
            if "adapt_curve" in t7[0][a]
            else None,
        }
    return agg


def t7_section(agg: dict, out: Path) -> list[str]:
    """Table 7 analogue with CIs, adaptation curves, train/test gap and deviation histograms."""
    head = ["algorithm", *(m[1] for m in T7_METRICS), "mean d [um]", "unfinished [%]", "paper d [um] / conv. steps"]
    rows = []
    for a, g in agg.items():
        paper = f"{PAPER_T7[a][0] * 1000:.1f} / {PAPER_T7[a][1]}" if a in PAPER_T7 else "-"
        cells = [ci(g["seeds"][k], f, s) for k, _, f, s in T7_METRICS]
        rows.append([LABELS[a], *cells, f"{g['signed_mean_mm'] * 1000:.1f}", f"{g['unfinished'] * 100:.1f}", paper])
    lines = _table(head, rows)
    general = [
        [LABELS[a], *(ci(g["general"][k], f, s) for k, _, f, s in T7_METRICS)] for a, g in agg.items() if g["general"]
    ]
    if general:  # results made before the generalisation set was evaluated have none
        lines += [
            "",
            "The same decision makers, after the same adaptation, on the generalisation task set "
            "(`assets/tasks/generalisation.toml`: tasks outside the training and test sets):",
            "",
            *_table(["algorithm", *(m[1] for m in T7_METRICS)], general),
        ]
    fig, ax = plt.subplots(figsize=(6, 4))
    for a, g in agg.items():
        if g["curve"]:
            c = np.asarray(g["curve"], dtype=float) * 100
            ax.errorbar(np.arange(c.shape[1]), c.mean(0), yerr=c.std(0), label=LABELS[a], capsize=3, marker="o")
    ax.set_xticks(range(max((len(g["curve"][0]) for g in agg.values() if g["curve"]), default=1)))
    ax.set_xlabel("adaptation gradient steps")
    ax.set_ylabel("gauge points in band [%]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "adaptation_curves.png", dpi=90)
    plt.close(fig)
    gap_rows = []
    for a, g in agg.items():
        tr, te = np.mean(g["train_band"]) * 100, np.mean(g["seeds"]["points_in_band"]) * 100
        gap_rows.append([LABELS[a], f"{tr:.1f}", f"{te:.1f}", f"{tr - te:+.1f}"])
    for a, g in agg.items():
        d = g["dev"] * 1000
        fig, ax = plt.subplots(figsize=(5, 3))
        bins = np.linspace(min(-50.0, d.min()), max(150.0, d.max()), 60)
        ax.hist(d[(d >= 0) & (d <= 50)], bins=bins, color="tab:blue", label="in [0, 50] um")
        ax.hist(d[(d < 0) | (d > 50)], bins=bins, color="tab:red", label="outside")
        ax.set_title(f"{LABELS[a]}: {np.mean((d >= 0) & (d <= 50)) * 100:.1f} % of {d.size} points in band")
        ax.set_xlabel("residual - target [um]")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / f"deviation_{a}.png", dpi=90)
        plt.close(fig)
    return [
        *lines,
        "",
        "## Adaptation after 0..k gradient steps",
        "",
        "![adaptation curves](adaptation_curves.png)",
        "",
        "## Train-task vs test-task gap (points in band [%], after the same adaptation)",
        "",
        *_table(["algorithm", "training tasks", "test tasks", "gap"], gap_rows),
        "",
        "## Deviation histograms (paper Figs. 12-16)",
        "",
        *(f"![{LABELS[a]}](deviation_{a}.png)" for a in agg),
    ]


def catalogue_lines(catalogue: dict | None) -> list[str]:
    """The header's catalogue: the shipped one, or the user file (path and content digest) over it.

    Args:
        catalogue: The record of ``policy.run_catalogue.file_record``; None (also for results
            made before reports took a catalogue): the shipped catalogue alone.
    """
    if catalogue is None:
        return ["Catalogue: the shipped coatings and sandpapers (assets/catalogues), no user catalogue.", ""]
    return [
        f"Catalogue: the user catalogue {describe(catalogue)} over the shipped one; the report's shipped task "
        "sets were trained and evaluated with its coatings' and grits' values.",
        "",
    ]


def budget_section(t7: list[dict]) -> list[str]:
    """The training budget each Table 7 decision maker got (from its jobs' ``budget``), as a table.

    Args:
        t7: Per-seed Table 7 results (``report.run_t7_cell`` per decision maker).

    Returns:
        Markdown lines; empty for results made before the budget was recorded.
    """
    algos = list(t7[0])
    if not all("budget" in s[a] for s in t7 for a in algos):
        return []
    rows = []
    for a in algos:
        b = [s[a]["budget"] for s in t7]
        if b[0]["requested_transitions"] is None:
            rows.append([LABELS[a], "no training", "-", "-", "-", "-"])
            continue
        trained = [x["trained_transitions"] for x in b if x["trained_transitions"] is not None]
        default = b[0]["default_transitions"]
        got = f"{np.mean(trained):,.0f}" if trained else "n/a"
        if trained and min(trained) != max(trained):
            got += f" ({min(trained):,}-{max(trained):,})"
        share = f"{100 * np.mean(trained) / default:.1f} %" if trained else "n/a"
        wall = f"{np.mean([x['train_wall_s'] for x in b]):.0f}"
        untimed = sum(x.get("train_parts_timed") is False for x in b)
        if untimed:
            wall += f" ({untimed} seed{'s' if untimed > 1 else ''}: last part only)"
        rows.append([LABELS[a], f"{b[0]['requested_transitions']:,}", got, f"{default:,}", share, wall])
    head = ["decision maker", "budget [transitions]", "trained [transitions]", "its own default", "share of it"]
    return [
        "## Training budget per decision maker",
        "",
        "Every learner gets the same budget; trained is what the learner counted, mean over the seeds "
        "(whole rollouts, so it can pass the budget by less than one rollout). Training time is the mean over "
        'the seeds, over every part a resumed run trained in ("last part only": parts stopped before training '
        "times were kept).",
        "",
        *_table([*head, "training wall [s] per seed"], rows),
        "",
    ]
