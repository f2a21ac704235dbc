"""TRPO (sb3-contrib) and SAC (Stable-Baselines3) on the zone MDP, wrapped as DecisionMakers.

Both learn on the same batched env as the learners (policy.sb3_vecenv presents any batched
zone env as an SB3 ``VecEnv``, truncation bootstrap included), with the same transition budget,
the paper's Table 3 networks (128-64 ReLU, separate actor and critic) and otherwise the
maintained libraries' own defaults, which are their tuned settings: nothing is weakened. The
few-shot adaptation spends the same at most 50 transitions of the new task as MAML-PPO-BE,
through each library's own update: TRPO collects them as one rollout and takes ``adapt_steps``
trust-region steps on it; SAC stores them in a fresh replay buffer and takes ``adapt_steps``
gradient steps (one per transition, its standard update-to-data ratio). A trained model is
kept as SB3's zip bytes, so copies are cheap and ``adapt`` can re-load it onto an env with
another number of parallel zones (the way SB3 documents for that).

Training runs in chunks of ``CHECKPOINT_EVERY`` transitions (whole rollouts for TRPO). After
each, the unfinished run is checkpointed atomically: the model's zip (networks, optimisers,
step counters, its last observations), SAC's replay buffer, the env with its RNG and open
zones, and the global RNGs. A run that is killed or stopped goes on from its last chunk and
ends where an uninterrupted run ends, losing at most one chunk; the chunks themselves change
nothing: SB3's ``learn(..., reset_num_timesteps=False)`` continues a run, so a run in chunks
ends where one ``learn`` call over the whole budget ends (tested), and loading with
``force_reset=False`` keeps the open zones.
"""

from __future__ import annotations

import io
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from models.errors import ConfigError
from models.outputs import atomic_write
from policy.checkpoint import capture_rng, code_version, load_checkpoint, restore_rng, save_checkpoint
from policy.env import OBS_BOUND, zone_env_factory
from policy.run_catalogue import catalogue_record, check_same_catalogue
from policy.sb3_vecenv import ZoneVecEnv
from policy.sweep.job import ProgressNote
from policy.tasks import training_tasks


@dataclass
class TRPOConfig:
    """Hyperparameters of TRPO (sb3-contrib defaults; rollout as PPO's Table 2 pool)."""

    total_steps: int = 960_000
    """Environment steps of training (MAML-PPO-BE's meta-training budget)."""
    n_envs: int = 20
    """Parallel zone envs per rollout."""
    n_steps: int = 250
    """Steps per env per rollout (n_envs * n_steps = 5000, PPO's experience pool)."""
    batch_size: int = 250
    """Minibatch size of the critic updates (PPO's Table 1 n; a factor of the rollout)."""
    learning_rate: float = 1e-3
    """Critic learning rate (sb3-contrib default; Table 2's eta_c)."""
    gamma: float = 0.99
    """Discount factor (Table 2)."""
    gae_lambda: float = 0.95
    """GAE lambda (Table 2)."""
    target_kl: float = 0.01
    """KL trust-region radius of each policy step (sb3-contrib default)."""
    cg_max_steps: int = 15
    """Conjugate-gradient iterations for the natural gradient."""
    n_critic_updates: int = 10
    """Critic passes per rollout."""
    log_std_init: float = -1.0
    """Initial log std of the Gaussian policy (as the learners)."""
    hidden: tuple[int, ...] = field(default=(128, 64))
    """Hidden widths of actor and critic (Table 3)."""
    adapt_samples: int = 50
    """Most transitions a few-shot adaptation may collect."""
    adapt_steps: int = 1
    """Trust-region steps on the adaptation rollout."""


@dataclass
class SACConfig:
    """Hyperparameters of SAC (Stable-Baselines3 defaults; Table 3 networks)."""

    total_steps: int = 960_000
    """Environment steps of training (MAML-PPO-BE's meta-training budget)."""
    n_envs: int = 4
    """Parallel zone envs stepped together."""
    learning_rate: float = 3e-4
    """Adam learning rate of actor, critics and temperature (SB3 default)."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity [transitions] (SB3 default)."""
    learning_starts: int = 100
    """Transitions collected before the first update (SB3 default)."""
    batch_size: int = 256
    """Minibatch size (SB3 default)."""
    tau: float = 0.005
    """Polyak factor of the target critics (SB3 default)."""
    gamma: float = 0.99
    """Discount factor (Table 2)."""
    updates_per_transition: float = 1.0
    """Gradient steps per collected transition (SB3's default ratio with one env)."""
    ent_coef: str = "auto"
    """Entropy temperature, 'auto' to learn it (SB3 default)."""
    hidden: tuple[int, ...] = field(default=(128, 64))
    """Hidden widths of actor and critics (Table 3)."""
    adapt_samples: int = 50
    """Most transitions a few-shot adaptation may collect."""
    adapt_steps: int = 50
    """Gradient steps on the adaptation transitions (one per transition)."""


def _trpo_cls():
    from sb3_contrib import TRPO

    return TRPO


def _quiet(model):
    """The model with a logger that writes nothing: SB3's default makes a folder in the temp
    directory on every ``learn`` call, hundreds of them over a report or a test run."""
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def build_model(algo: str, config, venv: VecEnv, seed: int):
    """A fresh SB3 model of ``algo`` ('trpo' or 'sac') on ``venv``."""
    return _quiet(_build_model(algo, config, venv, seed))


def _build_model(algo: str, config, venv: VecEnv, seed: int):
    """The SB3 model of ``algo`` with the paper's settings from ``config``, before its logger is set."""
    arch = list(config.hidden)
    if algo == "trpo":
        return _trpo_cls()(
            "MlpPolicy",
            venv,
            learning_rate=config.learning_rate,
            n_steps=config.n_steps,
            batch_size=config.batch_size,
            gamma=config.gamma,
            gae_lambda=config.gae_lambda,
            target_kl=config.target_kl,
            cg_max_steps=config.cg_max_steps,
            n_critic_updates=config.n_critic_updates,
            policy_kwargs={
                "net_arch": {"pi": arch, "vf": arch},
                "activation_fn": nn.ReLU,
                "log_std_init": config.log_std_init,
            },
            seed=seed,
            device="cpu",
        )
    if algo == "sac":
        return SAC(
            "MlpPolicy",
            venv,
            learning_rate=config.learning_rate,
            buffer_size=config.buffer_size,
            learning_starts=config.learning_starts,
            batch_size=config.batch_size,
            tau=config.tau,
            gamma=config.gamma,
            train_freq=1,
            gradient_steps=max(1, round(config.updates_per_transition * venv.num_envs)),
            ent_coef=config.ent_coef,
            policy_kwargs={"net_arch": {"pi": arch, "qf": arch}, "activation_fn": nn.ReLU},
            seed=seed,
            device="cpu",
        )
    raise ConfigError(f"unknown SB3 baseline {algo!r}; known: sac, trpo")


CHECKPOINT_EVERY = 50_000
"""Transitions between the checkpoints of an unfinished SB3 run (about 6 min of SAC on one core)."""
PARTIAL_NAME = "partial.pt"
"""In an SB3 run folder: the unfinished run's checkpoint (policy.checkpoint's atomic file)."""

CONFIGS = {"trpo": TRPOConfig, "sac": SACConfig}
"""Config dataclass of each SB3 baseline."""


class SB3DecisionMaker:
    """A trained SB3 model as a DecisionMaker (policy.decision): deterministic actions.

    Args:
        algo: 'trpo' or 'sac'.
        config: Its config dataclass.
        model: The trained SB3 model.
        seed: Seed of adaptation runs.
    """

    aim_mm: float | None = None

    def __init__(self, algo: str, config, model, seed: int = 0, train_s: float | None = None) -> None:
        self.name, self.cfg, self.seed = algo, config, int(seed)
        self.train_s = train_s
        """Seconds the model's training took over all its parts; None when unknown (a part
        resumed from was written before training times were kept)."""
        buf = io.BytesIO()
        model.save(buf)
        self.blob = buf.getvalue()
        self.model = model
        self.stats: dict = {}

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["model"] = None  # rebuilt from the zip bytes
        return state

    def _load(self, venv: VecEnv | None = None, **custom):
        cls = _trpo_cls() if self.name == "trpo" else SAC
        return _quiet(cls.load(io.BytesIO(self.blob), env=venv, device="cpu", custom_objects=custom or None))

    def bind(self, env) -> None:
        """Learned policies need nothing from the env."""

    def observe(self, *args, **kwargs) -> None:
        """No per-zone state."""

    def act(self, obs, info=None) -> np.ndarray:
        """Deterministic normalised actions (N, 3) for observations (N, D)."""
        if self.model is None:
            self.model = self._load()
        obs = np.clip(np.atleast_2d(np.asarray(obs, np.float32)), -OBS_BOUND, OBS_BOUND)
        action, _ = self.model.predict(obs, deterministic=True)
        return np.clip(np.asarray(action, np.float32), -1.0, 1.0)

    def adapt(self, env, max_samples: int | None = None, steps: int | None = None) -> dict:
        """Spend at most ``max_samples`` transitions of ``env`` and ``steps`` updates on them."""
        max_samples = self.cfg.adapt_samples if max_samples is None else int(max_samples)
        steps = self.cfg.adapt_steps if steps is None else int(steps)
        venv = ZoneVecEnv(env)
        per_env = max_samples // venv.num_envs
        if per_env < 1:
            raise ConfigError(f"adaptation budget of {max_samples} samples is below one step of {venv.num_envs} envs")
        if steps <= 0:
            return {"samples": 0, "updates": 0}
        n = per_env * venv.num_envs
        if self.name == "trpo":
            model = self._load(venv, n_steps=per_env, batch_size=min(self.cfg.batch_size, n))
            model.set_random_seed(self.seed)
            model.learn(n, reset_num_timesteps=False)  # one rollout, one trust-region step
            for _ in range(steps - 1):
                model.train()
        else:
            model = self._load(venv, buffer_size=n, gradient_steps=0, learning_starts=0)
            model.set_random_seed(self.seed)
            model.learn(n, reset_num_timesteps=False)  # collect only
            model.train(gradient_steps=steps, batch_size=min(self.cfg.batch_size, n))
        self.model = model
        return {"samples": n, "updates": steps}


def train_sb3(
    algo: str,
    config=None,
    out_dir=None,
    seed: int = 0,
    tasks=None,
    env_factory=None,
    resume=True,
    catalogue=None,
    checkpoint_every: int = CHECKPOINT_EVERY,
    stop_after: int | None = None,
):
    """Train an SB3 baseline on ``tasks`` (or reuse the finished run in ``out_dir``).

    Args:
        algo: 'trpo' or 'sac'.
        config: Its config dataclass; defaults if None.
        out_dir: Run folder for ``model.zip`` and ``run.json``; nothing is written if None.
        seed: Seed of the model and the env.
        tasks: Training tasks; the 24 training tasks if None.
        env_factory: (tasks, num_envs, seed) -> batched env; the zone MDP (of ``catalogue``) if None.
        resume: Reuse a finished run of the same algo, seed, config and tasks in ``out_dir``; a
            finished run there made with another catalogue is refused (CheckpointError naming both).
        catalogue: Catalogue of the tasks' coatings and grits (models.catalogue.Catalogue); the
            shipped one when None. Recorded in ``run.json`` (user file and content digest).
        checkpoint_every: Transitions between the unfinished run's checkpoints (``PARTIAL_NAME``
            in ``out_dir``); rounded to whole steps of the envs.
        stop_after: Stop after this many chunks of ``checkpoint_every`` (tests of kill-and-resume).

    Returns:
        ``(decision maker, the training env or None when reused)``.
    """
    if algo not in CONFIGS:
        raise ConfigError(f"unknown SB3 baseline {algo!r}; known: {', '.join(sorted(CONFIGS))}")
    cfg = config if config is not None else CONFIGS[algo]()
    tasks = list(tasks) if tasks is not None else training_tasks(seed)
    factory = env_factory or zone_env_factory(catalogue=catalogue)
    identity = {
        "algo": algo,
        "seed": int(seed),
        "config": asdict(cfg),
        "tasks": [getattr(t, "name", str(t)) for t in tasks],
        "catalogue": catalogue_record(catalogue),
    }
    info = json.loads(json.dumps(identity))  # the run's identity as run.json holds it (tuples become lists)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None and resume and (out / "model.zip").is_file() and (out / "run.json").is_file():
        saved = json.loads((out / "run.json").read_text())
        where, fix = f"finished run {str(out / 'run.json')!r}", "a new run folder"
        check_same_catalogue(saved.get("catalogue"), info["catalogue"], where, fix)  # absent: shipped (older runs)
        if {k: saved.get(k) for k in info} == info:
            cls = _trpo_cls() if algo == "trpo" else SAC
            model = _quiet(cls.load(out / "model.zip", device="cpu"))
            return SB3DecisionMaker(algo, cfg, model, seed, saved.get("train_s")), None
    torch.set_num_threads(1)
    partial = out / PARTIAL_NAME if out is not None else None
    resumed = _resume(algo, partial, info) if partial is not None and resume else None
    if resumed is None:
        venv = ZoneVecEnv(factory(tasks, cfg.n_envs, seed))
        model = build_model(algo, cfg, venv, seed)
        earlier_s = 0.0
    else:
        model, venv, earlier_s = resumed
    t0 = time.perf_counter()

    def train_s() -> float | None:
        return None if earlier_s is None else earlier_s + time.perf_counter() - t0

    unit = venv.num_envs * (cfg.n_steps if algo == "trpo" else 1)  # one step of the envs, or TRPO's rollout
    chunk = max(1, checkpoint_every // unit) * unit
    chunks = 0
    note = _NoteProgress(out, cfg.total_steps) if out is not None else None
    while model.num_timesteps < cfg.total_steps:
        if stop_after is not None and chunks >= stop_after:
            return SB3DecisionMaker(algo, cfg, model, seed, train_s()), venv.env
        model.learn(min(chunk, cfg.total_steps - model.num_timesteps), callback=note, reset_num_timesteps=False)
        chunks += 1
        if out is not None and model.num_timesteps < cfg.total_steps:
            note.note(model.num_timesteps, force=True)
            _save_partial(partial, model, venv, info, train_s())
    total_s = train_s()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(out / "model.zip", model.save)
        record = json.dumps({**info, "code_version": code_version(), "train_s": total_s}, indent=2)
        atomic_write(out / "run.json", lambda p: p.write_text(record))
        partial.unlink(missing_ok=True)
    return SB3DecisionMaker(algo, cfg, model, seed, total_s), venv.env


class _NoteProgress(BaseCallback):
    """SB3 callback that keeps the run folder's progress note (policy.sweep.job.ProgressNote) up to date."""

    def __init__(self, folder: Path, total: int) -> None:
        super().__init__()
        self.note = ProgressNote(folder, total)

    def _on_step(self) -> bool:
        self.note(self.model.num_timesteps)
        return True


def _save_partial(path: Path, model, venv: ZoneVecEnv, info: dict, train_s: float | None) -> None:
    """Everything the next chunk depends on: the model's zip (networks, optimisers, step counters,
    last observations), its replay buffer, the env with its RNG and open zones, the global RNGs;
    and the seconds of training so far (``train_s``, None when unknown)."""
    buf = io.BytesIO()
    model.save(buf)
    replay = getattr(model, "replay_buffer", None)
    payload = {"info": info, "model": buf.getvalue(), "replay": replay, "venv": venv, "train_s": train_s}
    save_checkpoint(path, {**payload, "rng": capture_rng()})


def _resume(algo: str, path: Path, info: dict):
    """``(model, venv, train_s)`` of an unfinished run of the same identity in ``path``, or None to start afresh.

    ``train_s`` is the seconds of training so far, None for a partial run written before
    training times were kept.

    A partial run of another identity (config, seed, tasks or catalogue) is started afresh:
    its folder is the finished run's, which is refused or replaced the same way.
    """
    if not path.is_file():
        return None
    saved = load_checkpoint(path)
    if saved["info"] != info:
        return None
    venv = saved["venv"]
    cls = _trpo_cls() if algo == "trpo" else SAC
    # force_reset=False keeps the saved last observations: the next chunk goes on from the open zones
    model = _quiet(cls.load(io.BytesIO(saved["model"]), env=venv, device="cpu", force_reset=False))
    if saved["replay"] is not None:
        model.replay_buffer = saved["replay"]
    restore_rng(saved["rng"])  # load re-seeded the globals
    return model, venv, saved.get("train_s")
