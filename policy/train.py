"""Training loop for every learner: progress bar, curves (CSV, TensorBoard), checkpoints, resume."""

from __future__ import annotations

import csv
import dataclasses
import json
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from models.errors import CheckpointError, ConfigError, Interrupted, check_range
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
from policy.env import EnvFactory, learner_env_config, zone_env_factory
from policy.maml_ppo_be import MAMLPPOBEConfig, make_maml_ppo_be
from policy.maml_vpg import MAMLVPGConfig, make_maml_vpg
from policy.ppo import PPOConfig, make_ppo
from policy.ppo_be import PPOBEConfig, make_ppo_be
from policy.run_catalogue import catalogue_record
from policy.sweep.job import ProgressNote
from policy.tasks import training_tasks


@dataclass(frozen=True)
class Algorithm:
    """A learner by name: its config dataclass, its builder and a one-line description."""

    Config: type
    build: Callable[..., Any]
    help: str


ALGORITHMS: dict[str, Algorithm] = {
    "ppo": Algorithm(PPOConfig, make_ppo, "PPO (Eqs. 1-2) on the zone MDP"),
    "ppo-be": Algorithm(PPOBEConfig, make_ppo_be, "PPO-BE: PPO guided by better experience (Eqs. 3-9)"),
    "maml-ppo-be": Algorithm(MAMLPPOBEConfig, make_maml_ppo_be, "MAML-PPO-BE: meta-learned PPO-BE (Table 1)"),
    "maml-vpg": Algorithm(MAMLVPGConfig, make_maml_vpg, "MAML with a REINFORCE inner loop (Finn et al. 2017)"),
}
"""Learners by CLI name."""
GROUPS = ("charts", "losses", "process")
"""Curve groups; each is written to ``<run>/<group>.csv``."""
CHECKPOINT_NAME = "checkpoint.pt"


def make_learner(algo: str, config=None, seed: int = 0):
    """Instantiate a learner by name with its config dataclass (defaults if None)."""
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}; known: {', '.join(sorted(ALGORITHMS))}")
    return ALGORITHMS[algo].build(config, seed)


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

    learner: Any
    out_dir: Path
    checkpoint: Path
    iterations: int
    finished: bool
    train_s: float | None = None
    """Seconds spent training this run over all its parts (its earlier, resumed-from parts
    included); None when a part it resumed from predates this record. For a finished run that
    was only loaded, the time it took when it was trained."""
    train_s_here: float = 0.0
    """Seconds of training in this call."""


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
    catalogue=None,
) -> RunResult:
    """Train ``algo`` on ``tasks``, checkpointing every ``checkpoint_every`` iterations.

    Args:
        algo: Learner name, one of ``ALGORITHMS``.
        config: The learner's config dataclass; defaults if None.
        out_dir: Run folder for the checkpoint, the curves and ``run.json``.
        seed: Seed of everything the run draws.
        tasks: Training tasks; the 24 of ``policy.tasks.training_tasks`` if None.
        env_factory: Batched-env factory; the zone MDP of ``learner_env_config`` if None.
        resume: Continue from ``out_dir``'s checkpoint if there is one (same algo, seed, config and
            catalogue content; CheckpointError naming both catalogues otherwise).
        checkpoint_every: Iterations between checkpoints (the last one is always written).
        stop_after: Stop after this many iterations of this call (for tests and time limits).
        progress: Show a tqdm progress bar.
        catalogue: Catalogue of the tasks' coatings and grits for the default env factory
            (policy.tasks.TaskSet.catalogue); the shipped one when None. A given
            ``env_factory`` brings its own; the run records this one's user file and content
            digest either way (in ``run.json`` and the checkpoint).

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
        tasks = training_tasks(seed)
    env_factory = env_factory or zone_env_factory(learner_env_config(learner.cfg), catalogue=catalogue)
    ckpt_path = out / CHECKPOINT_NAME
    used = catalogue_record(catalogue)
    if resume and ckpt_path.exists():
        saved = load_checkpoint(ckpt_path)
        defaults = {f.name: f.default for f in fields(learner.cfg) if f.default is not MISSING}
        check_same_run(saved, algo, seed, cfg, used, ckpt_path, defaults)
        if saved["code_version"] != code_version():
            warnings.warn(f"resuming {ckpt_path} written by code {saved['code_version']}", stacklevel=2)
        workspace = saved["workspace"]
        earlier_s = saved.get("train_s")  # None: written before training times were kept
        learner.load_state_dict(saved["learner"])
        restore_rng(saved["rng"])
        logger = CurveLogger(out, saved["rows"])
    else:
        workspace = learner.init_workspace(env_factory, tasks)
        earlier_s = 0.0
        logger = CurveLogger(out)
    n_iter = learner.iterations_for(learner.cfg.total_steps)
    info = {
        "algo": algo,
        "seed": seed,
        "config": cfg,
        "code_version": code_version(),
        "tasks": [getattr(t, "name", str(t)) for t in tasks],
        "catalogue": used["file"] if used else None,
        "catalogue_sha256": used["sha256"] if used else None,
        "iterations": n_iter,
    }
    atomic_write(out / "run.json", lambda p: p.write_text(json.dumps(info, indent=2, default=str)))
    done_here = 0
    bar = tqdm(total=n_iter, initial=learner.iteration, desc=f"train {algo}", disable=not progress)
    note = ProgressNote(out, n_iter, "iterations")  # how far it is, for a sweep's bar
    t0 = time.perf_counter()
    with InterruptRequest() as stop:  # Ctrl-C / SIGTERM: finish the iteration, checkpoint it, stop
        while learner.iteration < n_iter and (stop_after is None or done_here < stop_after) and not stop.requested:
            stats = learner.iterate(workspace, env_factory)
            done_here += 1
            logger.log(learner.iteration, learner.num_timesteps, stats)
            note(learner.iteration)
            bar.update(1)
            if "charts/episode_return" in stats:
                bar.set_postfix(ret=f"{stats['charts/episode_return']:.3g}")
            last = learner.iteration >= n_iter
            if last or learner.iteration % checkpoint_every == 0 or done_here == stop_after or stop.requested:
                note(learner.iteration, force=True)
                save_checkpoint(
                    ckpt_path,
                    {
                        "algo": algo,
                        "seed": seed,
                        "config": cfg,
                        "catalogue": used,
                        "iteration": learner.iteration,
                        "learner": learner.state_dict(),
                        "workspace": workspace,
                        "rng": capture_rng(),
                        "rows": logger.rows,
                        "train_s": None if earlier_s is None else earlier_s + time.perf_counter() - t0,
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
    here = time.perf_counter() - t0 if done_here else 0.0
    total = None if earlier_s is None else earlier_s + here
    return RunResult(learner, out, ckpt_path, learner.iteration, learner.iteration >= n_iter, total, here)


def load_learner(path: str | Path):
    """The learner of a checkpoint (for evaluation), with its saved config and seed."""
    saved = load_checkpoint(path)
    algo = saved.get("algo")
    if algo not in ALGORITHMS:
        raise ConfigError(f"checkpoint algorithm {algo!r} is unknown; known: {', '.join(sorted(ALGORITHMS))}")
    spec = ALGORITHMS[algo]
    known = {f.name for f in fields(spec.Config)}
    unknown = sorted(set(saved["config"]) - known)
    if unknown or "loss" not in _learner_state(saved["learner"]):
        raise CheckpointError(
            f"checkpoint {str(path)!r} was written by an older grindcell (settings {unknown or 'of another layout'});"
            " train it again with `grindcell train`"
        )
    learner = spec.build(spec.Config(**saved["config"]), saved["seed"])
    learner.load_state_dict(saved["learner"])
    return learner


def _learner_state(state: dict) -> dict:
    """The on-policy learner's part of a saved state (a meta wrapper nests it under ``learner``)."""
    return state.get("learner", state)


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
    payload = {k: saved[k] for k in ("algo", "seed", "config", "iteration")}
    return save_checkpoint(dst, {**payload, "learner": learner.state_dict(experience=False), "exported_from": str(src)})
