"""Training loop for every learner: progress bar, curves (CSV, TensorBoard), checkpoints, resume."""

from __future__ import annotations

import csv
import dataclasses
import json
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from models.errors import ConfigError, Interrupted, check_range
from models.interrupts import InterruptRequest
from models.outputs import atomic_write
from policy.checkpoint import (
    capture_rng,
    check_same_run,
    code_version,
    load_checkpoint,
    restore_rng,
    save_checkpoint,
)
from policy.maml_ppo_be import MAMLPPOBE
from policy.maml_vpg import MAMLVPG
from policy.ppo import PPO
from policy.ppo_be import PPOBE

ALGORITHMS: dict[str, type[PPO]] = {"ppo": PPO, "ppo-be": PPOBE, "maml-ppo-be": MAMLPPOBE, MAMLVPG.name: MAMLVPG}
"""Learners by CLI name."""
GROUPS = ("charts", "losses", "process")
"""Curve groups; each is written to ``<run>/<group>.csv``."""
CHECKPOINT_NAME = "checkpoint.pt"

EnvFactory = Callable[[Sequence[Any], int, int], Any]
"""(tasks, num_envs, seed) -> batched env with the CONTRACT.md interface."""


def make_learner(algo: str, config=None, seed: int = 0) -> PPO:
    """Instantiate a learner by name with its config dataclass (defaults if None)."""
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}; known: {', '.join(sorted(ALGORITHMS))}")
    return ALGORITHMS[algo](config, seed=seed)


def zone_env_factory(env_config=None) -> EnvFactory:
    """Factory of the lead's ``policy.env.BatchedZoneEnv`` with an optional env config."""
    from policy.env import BatchedZoneEnv

    def factory(tasks, num_envs, seed):
        return BatchedZoneEnv(list(tasks), num_envs, env_config, seed=seed)

    return factory


class CurveLogger:
    """Keeps logged rows in memory and mirrors them to one CSV per group (and TensorBoard)."""

    def __init__(self, out_dir: Path, rows: list[dict] | None = None, tensorboard: bool = True):
        self.out_dir = Path(out_dir)
        self.rows: list[dict] = list(rows or [])
        self._tb = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # TensorBoard is optional
                SummaryWriter = None
            if SummaryWriter is not None:
                self._tb = SummaryWriter(str(self.out_dir / "tb"))
        self.flush()

    def log(self, iteration: int, timesteps: int, stats: dict[str, float]) -> None:
        """Append one row and rewrite the CSVs."""
        self.rows.append({"iteration": iteration, "timesteps": timesteps, **stats})
        if self._tb is not None:
            for k, v in stats.items():
                self._tb.add_scalar(k, v, timesteps)
        self.flush()

    def flush(self) -> None:
        """Write ``<group>.csv`` for every group from the rows (each atomically)."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        for group in GROUPS:
            keys = sorted({k for r in self.rows for k in r if k.startswith(group + "/")})

            def write(path: Path, keys=keys) -> None:
                with open(path, "w", newline="") as fh:
                    w = csv.writer(fh)
                    w.writerow(["iteration", "timesteps", *(k.split("/", 1)[1] for k in keys)])
                    for r in self.rows:
                        w.writerow([r["iteration"], r["timesteps"], *(r.get(k, "") for k in keys)])

            atomic_write(self.out_dir / f"{group}.csv", write)

    @property
    def files(self) -> tuple[Path, ...]:
        """The CSV files of the curves."""
        return tuple(self.out_dir / f"{group}.csv" for group in GROUPS)


@dataclass
class RunResult:
    """What a training run produced."""

    learner: PPO
    out_dir: Path
    checkpoint: Path
    iterations: int
    finished: bool


def train(
    algo: str,
    config=None,
    out_dir: str | Path = "runs/train",
    seed: int = 0,
    tasks: Sequence[Any] | None = None,
    env_factory: EnvFactory | None = None,
    resume: bool = True,
    checkpoint_every: int = 1,
    stop_after: int | None = None,
    progress: bool = True,
) -> RunResult:
    """Train ``algo`` on ``tasks``, checkpointing every ``checkpoint_every`` iterations.

    Args:
        algo: Learner name, one of ``ALGORITHMS``.
        config: The learner's config dataclass; defaults if None.
        out_dir: Run folder for the checkpoint, the curves and ``run.json``.
        seed: Seed of everything the run draws.
        tasks: Training tasks; the 24 of ``policy.tasks.training_tasks`` if None.
        env_factory: Batched-env factory; ``zone_env_factory()`` if None.
        resume: Continue from ``out_dir``'s checkpoint if there is one (same algo, seed, config).
        checkpoint_every: Iterations between checkpoints (the last one is always written).
        stop_after: Stop after this many iterations of this call (for tests and time limits).
        progress: Show a tqdm progress bar.

    Returns:
        The learner and where its files are.

    Raises:
        Interrupted: Ctrl-C or SIGTERM asked to stop; the run stopped after the iteration under
            way, with a checkpoint of it (a second signal stops at once, leaving the last
            checkpoint). Training again with the same arguments resumes to the result an
            uninterrupted run gives.
    """
    out = Path(out_dir)
    check_range("train.checkpoint_every", checkpoint_every, 1, 1e9)
    if stop_after is not None:
        check_range("train.stop_after", stop_after, 1, 1e12)
    learner = make_learner(algo, config, seed)
    cfg = dataclasses.asdict(learner.cfg)
    if tasks is None:
        from policy.tasks import training_tasks

        tasks = training_tasks(seed)
    env_factory = env_factory or zone_env_factory()
    ckpt_path = out / CHECKPOINT_NAME
    if resume and ckpt_path.exists():
        saved = load_checkpoint(ckpt_path)
        check_same_run(saved, algo, seed, cfg)
        if saved["code_version"] != code_version():
            warnings.warn(f"resuming {ckpt_path} written by code {saved['code_version']}", stacklevel=2)
        workspace = saved["workspace"]
        learner.load_state_dict(saved["learner"])
        restore_rng(saved["rng"])
        logger = CurveLogger(out, saved["rows"])
    else:
        workspace = learner.init_workspace(env_factory, tasks)
        logger = CurveLogger(out)
    n_iter = learner.iterations_for(learner.cfg.total_steps)
    info = {
        "algo": algo,
        "seed": seed,
        "config": cfg,
        "code_version": code_version(),
        "tasks": [getattr(t, "name", str(t)) for t in tasks],
        "iterations": n_iter,
    }
    atomic_write(out / "run.json", lambda p: p.write_text(json.dumps(info, indent=2, default=str)))
    done_here = 0
    bar = tqdm(total=n_iter, initial=learner.iteration, desc=f"train {algo}", disable=not progress)
    with InterruptRequest() as stop:  # Ctrl-C / SIGTERM: finish the iteration, checkpoint it, stop
        while learner.iteration < n_iter and (stop_after is None or done_here < stop_after) and not stop.requested:
            stats = learner.iterate(workspace, env_factory)
            done_here += 1
            logger.log(learner.iteration, learner.num_timesteps, stats)
            bar.update(1)
            if "charts/episode_return" in stats:
                bar.set_postfix(ret=f"{stats['charts/episode_return']:.3g}")
            last = learner.iteration >= n_iter
            if last or learner.iteration % checkpoint_every == 0 or done_here == stop_after or stop.requested:
                save_checkpoint(
                    ckpt_path,
                    {
                        "algo": algo,
                        "seed": seed,
                        "config": cfg,
                        "iteration": learner.iteration,
                        "learner": learner.state_dict(),
                        "workspace": workspace,
                        "rng": capture_rng(),
                        "rows": logger.rows,
                    },
                )
    bar.close()
    if stop.requested and learner.iteration < n_iter:
        kept = (ckpt_path, *logger.files, out / "run.json") if ckpt_path.exists() else (out / "run.json",)
        raise Interrupted(
            f"training stopped by {stop.requested} after iteration {learner.iteration} of {n_iter}; "
            "the same command resumes it from the checkpoint",
            kept=kept,
        )
    return RunResult(learner, out, ckpt_path, learner.iteration, learner.iteration >= n_iter)


LEGACY_DEFAULTS = {"features": "raw"}
"""Config values of settings older checkpoints predate: what the code did before the setting came."""


def load_learner(path: str | Path) -> PPO:
    """The learner of a checkpoint (for evaluation), with its saved config and seed."""
    saved = load_checkpoint(path)
    algo = saved.get("algo")
    if algo not in ALGORITHMS:
        raise ConfigError(f"checkpoint algorithm {algo!r} is unknown; known: {', '.join(sorted(ALGORITHMS))}")
    cls = ALGORITHMS[algo]
    known = {f.name for f in fields(cls.Config)}
    legacy = {k: v for k, v in LEGACY_DEFAULTS.items() if k in known}
    learner = cls(cls.Config(**{**legacy, **saved["config"]}), seed=saved["seed"])
    learner.load_state_dict(saved["learner"])
    return learner


def export_policy(src: str | Path, dst: str | Path) -> Path:
    """Write a small, shippable copy of a checkpoint: the learner without envs, pools or curves.

    The copy loads with ``load_learner`` and acts exactly as the source; it cannot resume
    training (use the full checkpoint for that).

    Args:
        src: Checkpoint written by ``train``.
        dst: Destination file.

    Returns:
        The destination path.
    """
    saved = load_checkpoint(src)
    learner = load_learner(src)
    state = learner.state_dict()
    if "pool" in state:
        state["pool"] = learner.new_pool()
    for key in ("task_pools", "task_guides", "task_opts"):  # training tasks' experience only
        if key in state:
            state[key] = []
    payload = {k: saved[k] for k in ("algo", "seed", "config", "iteration")}
    return save_checkpoint(dst, {**payload, "learner": state, "exported_from": str(src)})
