"""The paper's comparison reproduced: Table 5 and Table 7 analogues over seeds, with CIs.

Table 5 (paper 3.1). The paper's "200 training samples" per TR-48 target are grinding
experiments that fit its simulator; its learners then train in that simulator for about 200
"steps", each "a complete state-action-reward sequence". Our simulator is given, so each of
PPO-BE, PPO and TRPO gets ``t5_steps`` transitions on each target (TR-48, P400, the paper's
Table 4 ranges) and convergence is counted in zone episodes, Fig. 4's steps. Convergence: the
first episode after which the moving average (window ``n / 20``, at least 5) of the curve
stays within 10 % of its range of its final value (mean of its last 10 %). The 10 test samples
are 10 fresh zones ground by the trained policy without adaptation.

Table 7 (paper 3.2). Every learner trains on the 24 training tasks of its seed with the same
transition budget (``t7_steps``, MAML-PPO-BE's meta-training default), then each decision
maker adapts to each of the 5 test tasks from at most 50 transitions and grinds ``zones``
fresh zones (policy.evaluate), and the same on the shipped generalisation task set
(``assets/tasks/generalisation.toml``: tasks outside the training and test sets). PPO-BE, PPO
and SAC train multi-task (one policy over the 24 tasks) and adapt by fine-tuning; FLC and the
model-based controller do not train. The 95 % bootstrap intervals resample the per-seed means
(the seeds are the independent replications).

A user catalogue (``grindcell report --catalogue FILE``) reaches every env, learner and
evaluation of both analogues: the report's task sets stay the shipped ones (TR-48 and the four
shipped coatings on shipped grits), with the removal properties the file gives them, so a file
that overrides TR-48 or a grit changes the figures and one that only adds coatings does not.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from models.process import TARGET_RANGE_MM
from models.schema import Count, Flag, Real
from policy.checkpoint import load_checkpoint
from policy.env import learner_env_config, zone_env_factory
from policy.evaluate import evaluate, summary
from policy.fuzzy import FuzzyController
from policy.maml_ppo_be import MAMLPPOBEConfig
from policy.maml_vpg import MAMLVPGConfig
from policy.model_based import ModelBasedController
from policy.ppo import PPOConfig
from policy.ppo_be import PPOBEConfig
from policy.report_recorders import Recorder, RecordingEnv
from policy.sb3_baselines import SACConfig, TRPOConfig, train_sb3
from policy.tasks import K_FACTOR_RANGE, TASK_DIR, WEAR_FACTOR_RANGE, Task, load_tasks, test_tasks, training_tasks
from policy.train import train

T5_ALGOS = ("ppo-be", "ppo", "trpo")
T7_ALGOS = ("maml-ppo-be", "maml-vpg", "ppo-be", "sac", "flc", "ppo", "model-based")
LABELS = {
    "maml-ppo-be": "MAML-PPO-BE",
    "maml-vpg": "MAML (VPG)",
    "ppo-be": "PPO-BE",
    "ppo": "PPO",
    "trpo": "TRPO",
    "sac": "SAC",
    "flc": "FLC",
    "model-based": "model-based",
}
GRADIENT_ALGOS = ("maml-ppo-be", "maml-vpg", "ppo-be", "sac", "ppo")
"""Decision makers whose adaptation takes gradient steps (the adaptation curves)."""
GENERALISATION_TASKS = TASK_DIR / "generalisation.toml"
"""The generalisation task set the Table 7 analogue evaluates beside the test tasks."""


@dataclass
class ReportConfig:
    """Budgets and sizes of the report's experiments."""

    seeds: Count[1, 1000] = 5
    """Independent seeds (training, tasks' hidden factors and evaluation)."""
    t5_targets: tuple[Real[TARGET_RANGE_MM[0], TARGET_RANGE_MM[1]], ...] = field(default=(0.35, 0.8, 1.2))
    """TR-48 targets of the Table 5 analogue [mm]."""
    t5_steps: Count[1, 10**10] = 10_000
    """Training transitions per target and learner in the Table 5 analogue."""
    t5_test_zones: Count[1, 1_000_000] = 10
    """Test zones per target (the paper's 10 test samples)."""
    t7_steps: Count[1, 10**10] = 960_000
    """Training transitions of every learner in the Table 7 analogue."""
    zones: Count[1, 1_000_000] = 100
    """Evaluation zones per test task."""
    adapt_samples: Count[0, 50] = 50
    """Adaptation budget on a new task [transitions] (DESIGN.md: at most 50)."""
    adapt_curve_steps: Count[0, 100] = 3
    """Adaptation curves after 0..k gradient steps."""
    curve_zones: Count[1, 1_000_000] = 30
    """Zones per task for the adaptation curves and the train-task gap."""
    gap_every: Count[1, 1000] = 4
    """Every k-th training task is evaluated for the train-task vs test-task gap."""
    quick: Flag = False
    """Tiny learner configs (smoke test of the whole report)."""


def quick_config(**overrides) -> ReportConfig:
    """One seed, tiny budgets: the whole report in well under a minute."""
    base = ReportConfig(seeds=1, t5_steps=200, t5_test_zones=4, t7_steps=320, zones=4, quick=True)
    return replace(base, adapt_curve_steps=1, curve_zones=4, gap_every=12, **overrides)


def learner_config(algo: str, steps: int, cfg: ReportConfig, single_task: bool = False):
    """The config dataclass of a learner for a budget of ``steps`` transitions.

    Args:
        algo: Learner name (``LABELS``).
        steps: Training transitions.
        cfg: Report settings (``quick`` picks tiny rollouts).
        single_task: Table 5 sizes (8 envs x 50 steps per rollout) instead of the defaults.

    Returns:
        The config dataclass, or None for the rule-based decision makers.
    """
    small = {"n_envs": 4, "n_steps": 25, "batch_size": 50, "n_epochs": 2} if cfg.quick else {}
    if single_task and not cfg.quick:
        small = {"n_envs": 8, "n_steps": 50, "batch_size": 100}
    meta = {"meta_batch_tasks": 2, "task_samples": 20, "test_samples": 20, "task_envs": 4} if cfg.quick else {}
    if algo == "ppo":
        return PPOConfig(total_steps=steps, **small)
    if algo == "ppo-be":
        return PPOBEConfig(total_steps=steps, **small)
    if algo == "maml-ppo-be":
        return MAMLPPOBEConfig(total_steps=steps, **small, **meta, **({"meta_epochs": 1} if cfg.quick else {}))
    if algo == "maml-vpg":
        return MAMLVPGConfig(total_steps=steps, **small, **meta)
    if algo == "trpo":
        keys = {k: v for k, v in small.items() if k != "n_epochs"}
        return TRPOConfig(total_steps=steps, **keys)
    if algo == "sac":
        return SACConfig(total_steps=steps, **({"learning_starts": 50, "batch_size": 32} if cfg.quick else {}))
    return None


def convergence_episode(curve) -> int:
    """Episodes until a learning curve settles (module docstring).

    Args:
        curve: One value per training episode, in training order.

    Returns:
        The 1-based episode after which the smoothed curve stays within 10 % of its range of
        its final value.
    """
    y = np.asarray(curve, dtype=float)
    if y.size < 2:
        return int(y.size)
    w = max(5, y.size // 20) if y.size >= 10 else 1
    s = np.convolve(y, np.ones(w) / w, mode="valid")
    final = s[-max(1, s.size // 10) :].mean()
    tol = 0.1 * (s.max() - s.min()) + 1e-12
    outside = np.flatnonzero(np.abs(s - final) > tol)
    return int((outside[-1] + 1 if outside.size else 0) + w)


def transitions_at(records: np.ndarray, episode: int) -> float:
    """Training transitions spent when the 1-based ``episode`` of ``records`` (``fit``) ended."""
    if len(records) == 0 or episode < 1:
        return 0.0
    return float(records[min(episode, len(records)) - 1, 0])


def t5_task(target_mm: float, seed: int) -> Task:
    """TR-48 with one target, P400 paper and the paper's Table 4 ranges; hidden factors from the seed."""
    rng = np.random.default_rng([seed, 48, round(target_mm * 100)])
    thick = (max(0.6, target_mm + 0.4), min(3.0, target_mm + 1.8))
    return Task(
        f"TR-48/H{target_mm:g}/P400",
        "TR-48",
        target_mm,
        400,
        float(np.round(rng.uniform(5.0, 60.0), 1)),
        thick,
        float(rng.uniform(*K_FACTOR_RANGE)),
        float(rng.uniform(*WEAR_FACTOR_RANGE)),
    )


def fit(algo: str, config, out_dir: Path, seed: int, tasks, record: bool = False, catalogue=None):
    """Train ``algo`` on ``tasks``, or reuse the finished run in ``out_dir``.

    Args:
        algo: Learner name (policy.train's or 'trpo' / 'sac').
        config: Its config dataclass.
        out_dir: Run folder (checkpoint or model.zip).
        seed: Seed of the run.
        tasks: Training tasks.
        record: Log every training episode (``RecordingEnv``).
        catalogue: Catalogue of the tasks' coatings and grits (models.catalogue.Catalogue); the
            shipped one when None. A run in ``out_dir`` made with another is refused.

    Returns:
        ``(decision maker, records (E, 4): transitions so far, return, abs(mean d) [mm], share in
        band, its training time over all parts [s] or None when a part predates that record)``.
    """
    base = zone_env_factory(learner_env_config(config) if algo not in ("trpo", "sac") else None, catalogue=catalogue)
    factory = (lambda t, n, s: RecordingEnv(base(t, n, s))) if record else base
    if algo in ("trpo", "sac"):
        dm, env = train_sb3(algo, config, out_dir, seed, tasks, factory, catalogue=catalogue)
        path = out_dir / "records.npy"
        if env is not None and record:
            np.save(path, np.asarray(env.records, dtype=float).reshape(-1, 4))
        return dm, (np.load(path) if record and path.is_file() else np.zeros((0, 4))), dm.train_s
    run = train(algo, config, out_dir, seed, tasks, factory, checkpoint_every=25, progress=False, catalogue=catalogue)
    if not record:
        return run.learner, np.zeros((0, 4)), run.train_s
    workspace = load_checkpoint(run.checkpoint)["workspace"]
    return run.learner, np.asarray(workspace.env.records, dtype=float).reshape(-1, 4), run.train_s


def run_t5_cell(cfg: ReportConfig, algo: str, target: float, seed: int, root: Path, catalogue=None) -> dict:
    """One learner on one TR-48 target and seed of the Table 5 analogue (one job of the report's sweep).

    Args:
        cfg: Report settings.
        algo: Learner (``T5_ALGOS``).
        target: Target [mm].
        seed: Seed of the task's hidden factors, the training and the test zones.
        root: Folder of the training runs.
        catalogue: Catalogue of training and test (models.catalogue.Catalogue); the shipped one when None.

    Returns:
        Convergence [episodes] and [transitions], final abs(d) [mm], share in band, curves.
    """
    task = t5_task(target, seed)
    conf = learner_config(algo, cfg.t5_steps, cfg, single_task=True)
    run_dir = root / f"t5-{cfg.t5_steps}" / algo / f"H{target:g}" / f"seed{seed}"
    dm, rec, _ = fit(algo, conf, run_dir, seed, [task], record=True, catalogue=catalogue)
    row = evaluate(dm, [task], zones=cfg.t5_test_zones, seed=seed, adapt_samples=0, catalogue=catalogue)[0]
    k_ret, k_dev = convergence_episode(rec[:, 1]), convergence_episode(rec[:, 2])
    return {
        "reward_convergence": k_ret,
        "deviation_convergence": k_dev,
        "reward_convergence_transitions": transitions_at(rec, k_ret),
        "deviation_convergence_transitions": transitions_at(rec, k_dev),
        "final_deviation_mm": row.mean_abs_dev_mm,
        "points_in_band": row.points_in_band,
        "episodes": int(rec.shape[0]),
        "curve_return": rec[:, 1].tolist(),
        "curve_deviation_mm": rec[:, 2].tolist(),
    }


def run_table5(cfg: ReportConfig, seed: int, root: Path, catalogue=None) -> dict:
    """One seed of the Table 5 analogue: ``{algo: {target: run_t5_cell(...)}}``."""
    return {a: {f"{t:g}": run_t5_cell(cfg, a, t, seed, root, catalogue) for t in cfg.t5_targets} for a in T5_ALGOS}


def make_decision_maker(algo: str, cfg: ReportConfig, seed: int, root: Path, catalogue=None):
    """``(decision maker, training time over all parts [s] or None)`` of ``algo`` for the Table 7
    analogue (trained with ``catalogue``; rule-based ones do not train: None)."""
    if algo == "flc":
        return FuzzyController(), None
    if algo == "model-based":
        return ModelBasedController(), None
    conf = learner_config(algo, cfg.t7_steps, cfg)
    run_dir = root / f"t7-{cfg.t7_steps}" / algo / f"seed{seed}"
    dm, _, train_s = fit(algo, conf, run_dir, seed, training_tasks(seed), catalogue=catalogue)
    return dm, train_s


def trained_transitions(dm) -> int | None:
    """Training transitions a decision maker has seen (our learners and SB3 models count them; None: no training)."""
    model = getattr(dm, "model", None)
    n = getattr(dm, "num_timesteps", getattr(model, "num_timesteps", None))
    return None if n is None else int(n)


def budget_of(algo: str, cfg: ReportConfig, dm, train_wall_s: float, train_s: float | None) -> dict:
    """The training budget a Table 7 decision maker got, beside its own default budget.

    Args:
        algo: The decision maker.
        cfg: Report settings.
        dm: The trained decision maker.
        train_wall_s: This job's time for training it (or for loading a finished run) [s].
        train_s: Its training time over all the parts it ran in (policy.train.RunResult.train_s,
            SB3DecisionMaker.train_s) [s]; None when unknown.

    Returns:
        ``requested_transitions`` (the report's ``t7_steps``), ``trained_transitions`` (what the
        learner counted), ``default_transitions`` (its config's default ``total_steps``),
        ``train_wall_s`` (its training over all parts [s]; this job's time when those are
        unknown), ``train_parts_timed`` (whether they are known) and ``train_wall_s_here``
        (this job's share [s]); all None for FLC and model-based, which do not train.
    """
    conf = learner_config(algo, cfg.t7_steps, cfg)
    keys = ("requested_transitions", "trained_transitions", "default_transitions", "train_wall_s")
    if conf is None:
        return dict.fromkeys((*keys, "train_parts_timed", "train_wall_s_here"))
    return {
        "requested_transitions": int(conf.total_steps),
        "trained_transitions": trained_transitions(dm),
        "default_transitions": int(type(conf)().total_steps),
        "train_wall_s": float(train_wall_s if train_s is None else max(train_s, train_wall_s)),
        "train_parts_timed": train_s is not None,
        "train_wall_s_here": float(train_wall_s),
    }


def run_t7_cell(cfg: ReportConfig, algo: str, seed: int, root: Path, catalogue=None) -> dict:
    """One decision maker and seed of the Table 7 analogue (one job of the report's sweep).

    Args:
        cfg: Report settings.
        algo: Decision maker (``T7_ALGOS``).
        seed: Seed of the task sets' hidden factors, the training and the evaluation.
        root: Folder of the training runs.
        catalogue: Catalogue of training, adaptation and evaluation (models.catalogue.Catalogue);
            the shipped one when None.

    Returns:
        ``{"summary", "tasks", "zones" (raw per zone), "adapt_curve", "train_summary",
        "generalisation" (its "summary" and "tasks"), "budget"}``.
    """
    torch.set_num_threads(1)
    tests, trains = test_tasks(seed), training_tasks(seed)[:: cfg.gap_every]
    general = load_tasks(GENERALISATION_TASKS)
    t0 = time.perf_counter()
    dm, train_s = make_decision_maker(algo, cfg, seed, root, catalogue)
    budget = budget_of(algo, cfg, dm, time.perf_counter() - t0, train_s)
    rec = Recorder(dm)
    rows = evaluate(rec, tests, zones=cfg.zones, seed=seed, adapt_samples=cfg.adapt_samples, catalogue=catalogue)
    res = {"summary": summary(rows), "tasks": [asdict(r) for r in rows], "zones": rec.sink}
    if algo in GRADIENT_ALGOS:
        res["adapt_curve"] = [
            summary(evaluate(dm, tests, cfg.curve_zones, seed + 100, None, cfg.adapt_samples, k, catalogue))
            for k in range(cfg.adapt_curve_steps + 1)
        ]
    train_rows = evaluate(dm, trains, cfg.curve_zones, seed + 200, None, cfg.adapt_samples, catalogue=catalogue)
    res["train_summary"] = summary(train_rows)
    rows = evaluate(dm, general, cfg.zones, seed + 300, None, cfg.adapt_samples, catalogue=catalogue)
    res["generalisation"] = {"summary": summary(rows), "tasks": [asdict(r) for r in rows]}
    res["budget"] = budget
    return res


def run_table7(cfg: ReportConfig, seed: int, root: Path, algos=T7_ALGOS, catalogue=None) -> dict:
    """One seed of the Table 7 analogue: ``{algo: run_t7_cell(...)}``."""
    return {algo: run_t7_cell(cfg, algo, seed, root, catalogue) for algo in algos}
