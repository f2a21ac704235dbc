"""The zone-level grinding MDP (paper section 3): a batched env and a gymnasium env.

State: policy.zone_state, built from what the cell measures (the hidden task factors never
appear): by default (``obs="gauge"``) the paper's (H/H0, Ha/Ha0, Ma/M0) and what the gauge has
read of the zone's points, filtered over the passes; ``obs="paper"`` the paper's three alone.
Action (F, Rs, Ms) normalised to [-1, 1]^3 about the range mid-points (the paper normalises
by the means). Reward: policy.reward (Eq. 14 made finite), scored by default on the zone's
lowest estimated gauge point. An episode ends by the cell's stop rule (models.stop_rule, the
function the cell's episodes use; ``stop_rule="all_points"``): every gauge reading in band
(success), or one below the target (over-ground as the cell sees it), or at the pass limit
(truncated). With a guard ``stop_guard_mm`` > 0 (the cell's is 0.01; the MDP's default 0 is
the rule its learners were trained on) readings within it of the band's top ask for one more
pass unless the lowest is within it of the target, and a zone is held when its lowest reading
is within it of the target while another reads above the band (no uniform pass brings both
in). ``stop_rule="mean"`` ends it when the measured mean lies in the band or below the
target, as the paper does. Both envs run the same
ZoneDynamics code; the batched one auto-resets. The metrics of a finished zone
(``info["episode"]``) judge the simulated true thickness of every gauge point.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from models.catalogue import Catalogue, default_catalogue
from models.errors import ConfigError
from models.point_filter import PointFilterConfig
from models.process import BAND_MM
from models.realism import GAUGE_SIGMA_MM, PASS_CV, POINT_CV, POINT_SPREAD_MM, REFERENCE_COATING, REFERENCE_GRIT
from models.schema import check_config
from models.stop_rule import STOP_RULES, zone_end
from policy.reward import RewardConfig, reward_terms, scored_deviation, total_reward
from policy.tasks import Task, training_tasks
from policy.zone_dynamics import REFERENCE_ACTION, ZoneDynamics, action_to_process
from policy.zone_state import ZoneState, ZoneStateConfig, obs_dim

ACT_DIM = 3
OBS_BOUND = 10.0
"""Bound of the gymnasium observation space (every normalised column lies well inside it)."""


@dataclass(frozen=True)
class ZoneEnvConfig:
    """Zone MDP settings; the realism floor of DESIGN.md is on by default.

    Attributes:
        zone_length_mm: Length of the zone's raster lines [mm].
        n_lines: Raster lines per pass.
        line_spacing_mm: Line spacing [mm].
        n_points: Gauge points per zone (20 mm grid over 100 x 24 mm: 5 x 2).
        point_spread_mm: Std of initial thickness between a zone's gauge points [mm].
        pass_cv: Coefficient of variation of a pass's removal about its expectation [-].
        point_cv: Extra per-point removal variation within a pass [-].
        gauge_sigma_mm: Gauge noise [mm].
        max_passes: Pass limit of an episode.
        band_mm: Tolerance band above the target [mm].
        ma_smoothing: Weight of the newest observation in the removal-rate estimate Ma [-].
        h0_mm: Normaliser of the target H [mm] (mean target).
        ha0_mm: Normaliser of the thickness Ha [mm] (mean thickness).
        obs: Observation mode: ``"gauge"`` or ``"paper"`` (policy.zone_state).
        stop_rule: ``"all_points"`` (the cell's rule) or ``"mean"`` (the paper's).
        stop_guard_mm: Guard g of the stop rule (models.stop_rule) [mm]. 0 (the default)
            judges the readings against the band alone, the rule the report's learners and the
            shipped checkpoint were trained on; 0.01 is the cell's (an episode's
            ``stop_guard_mm``): a top guard and the held stop.
        reward: Reward settings.
    """

    zone_length_mm: float = 100.0
    n_lines: int = 2
    line_spacing_mm: float = 12.0
    n_points: int = 10
    point_spread_mm: float = POINT_SPREAD_MM
    pass_cv: float = PASS_CV
    point_cv: float = POINT_CV
    gauge_sigma_mm: float = GAUGE_SIGMA_MM
    max_passes: int = 30
    band_mm: float = BAND_MM
    ma_smoothing: float = 0.5
    h0_mm: float = 1.0
    ha0_mm: float = 2.0
    obs: str = "gauge"
    stop_rule: str = "all_points"
    stop_guard_mm: float = 0.0
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        obs_dim(self.obs)
        if self.stop_rule not in STOP_RULES:
            raise ConfigError(f"stop_rule = {self.stop_rule!r}; allowed: {', '.join(STOP_RULES)}")
        if not 0.0 <= self.stop_guard_mm < self.band_mm / 2:
            half = self.band_mm / 2
            raise ConfigError(f"stop_guard_mm = {self.stop_guard_mm!r}; allowed: 0 <= g < band / 2 = {half:g}")

    def state_config(self) -> ZoneStateConfig:
        """How this MDP's observations are built (policy.zone_state)."""
        pf = PointFilterConfig(gauge_sigma_mm=self.gauge_sigma_mm, point_cv=self.point_cv)
        return ZoneStateConfig(obs=self.obs, h0_mm=self.h0_mm, ha0_mm=self.ha0_mm, point_filter=pf)


def rate_normaliser(model, catalogue=None) -> float:
    """M0 [mm per pass]: a fresh paper of the reference coating and grit (models.realism) at the
    reference point, on ``model``'s zone, from the catalogue (the shipped one when None)."""
    cat = catalogue or default_catalogue()
    k = cat.preston_k(REFERENCE_COATING, REFERENCE_GRIT)
    exponent = cat.pressure_exponent(REFERENCE_COATING, REFERENCE_GRIT)
    ref = np.broadcast_to(REFERENCE_ACTION, (1, 3))
    return float(model.depth_mm(k, *ref.T, exponent)[0])


def default_config(**overrides: Any) -> ZoneEnvConfig:
    """The default zone MDP config with field overrides applied."""
    return replace(ZoneEnvConfig(), **overrides)


class BatchedZoneEnv:
    """N zone MDPs stepped as arrays in one call; env i runs task i mod len(tasks)."""

    action_dim = ACT_DIM

    def __init__(
        self,
        tasks: Sequence[Task] | None = None,
        num_envs: int = 1,
        config: ZoneEnvConfig | None = None,
        seed: int = 0,
        catalogue: Catalogue | None = None,
    ) -> None:
        """Create the envs.

        Args:
            tasks: Tasks to run; the 24 training tasks when None.
            num_envs: Number of parallel zones N.
            config: MDP settings; default_config() when None.
            seed: Seed of every random draw of this env.
            catalogue: Catalogue of the tasks' coatings and grits (models.catalogue.load_catalogue
                with a user file); the shipped one when None.
        """
        self.config = config or default_config()
        self.tasks = list(tasks) if tasks is not None else training_tasks()
        self.num_envs = int(num_envs)
        self.catalogue = catalogue or default_catalogue()
        """The catalogue the tasks read (public: a model-based decision maker reads it too)."""
        self.dyn = ZoneDynamics(self.tasks, self.num_envs, self.config, seed, self.catalogue)
        self.m0 = rate_normaliser(self.dyn.model)
        """Normaliser of Ma [mm/pass]: a fresh P320 on TR-48 of the shipped catalogue at the
        reference point, whatever the env's catalogue, so that checkpoints stay valid."""
        self.state = ZoneState(self.num_envs, self.config.n_points, self.config.state_config(), self.m0)
        self.observation_dim = self.state.dim
        self.episode_return = np.zeros(self.num_envs)

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start a new episode in every env; returns observations (N, 3) float32."""
        if seed is not None:
            self.dyn.rng = np.random.default_rng(seed)
        self.dyn.reset(np.ones(self.num_envs, dtype=bool))
        self.state.start(self.dyn.readings, self.dyn.ma)
        self.episode_return[:] = 0.0
        return self.observe()

    def observe(self) -> np.ndarray:
        """Current observations (N, observation_dim) float32 (policy.zone_state)."""
        d = self.dyn
        return self.state.observe(d.arr.target[d.task_index], d.ma, d.usage)

    def _scored(self, target: np.ndarray) -> np.ndarray:
        """The deviation each zone's reward is scored on [mm] (policy.reward.scored_deviation)."""
        return scored_deviation(self.state.meas - target, self.state.point_deviation(target), self.config.reward)

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One pass in every env.

        Args:
            actions: Normalised actions (N, 3) in [-1, 1] (clipped).

        Returns:
            obs (N, observation_dim) float32 (next episode's first for finished envs), reward (N,),
            terminated (N,), truncated (N,), info with ``final_obs``, ``reward_terms``,
            ``done`` and, for the done envs, ``episode`` metrics (see ``_episode_info``).
        """
        a = np.asarray(actions, dtype=float).reshape(self.num_envs, ACT_DIM)
        if not np.all(np.isfinite(a)):
            raise ValueError("actions contain NaN or inf")
        d, c = self.dyn, self.config
        process = action_to_process(a)
        target = d.arr.target[d.task_index]
        score_old = self._scored(target)
        d.grind(process)
        self.state.after_pass(d.readings, d.ratio, d.delta_log_cap)
        terms = reward_terms(score_old, self._scored(target), c.band_mm, c.reward)
        reward = total_reward(terms, c.reward)
        self.episode_return += reward
        end = zone_end(d.readings - target[:, None], c.band_mm, c.stop_guard_mm, c.stop_rule)
        in_band, terminated = end.in_band, end.done
        truncated = ~terminated & (d.passes >= c.max_passes)
        done = terminated | truncated
        final_obs = self.observe()
        info: dict[str, Any] = {"final_obs": final_obs, "reward_terms": terms, "done": done, "process": process}
        if done.any():
            info["episode"] = self._episode_info(done, in_band)
            self.episode_return[done] = 0.0
            d.reset(done)
            self.state.start(d.readings[done], d.ma[done], np.flatnonzero(done))
        return self.observe(), reward, terminated, truncated, info

    def _episode_info(self, done: np.ndarray, in_band: np.ndarray) -> dict[str, np.ndarray]:
        """End-of-episode metrics of the done envs, from the true (simulated) thickness."""
        d, c = self.dyn, self.config
        target = d.arr.target[d.task_index][done]
        dev = d.true[done] - target[:, None]
        return {
            "env": np.flatnonzero(done),
            "task": d.task_index[done],
            "return": self.episode_return[done].copy(),
            "passes": d.passes[done].copy(),
            "grinding_time_s": d.time_s[done].copy(),
            "success": in_band[done],
            "point_deviation_mm": dev,
            "points_in_band": ((dev >= 0) & (dev <= c.band_mm)).mean(axis=1),
            "overground": (dev < 0).any(axis=1),
            "substrate": d.substrate[done].copy(),
            "mean_deviation_mm": dev.mean(axis=1),
        }


class ZoneEnv(gym.Env):
    """Single-zone gymnasium env over the same dynamics (a BatchedZoneEnv of size 1)."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(
        self,
        tasks: Sequence[Task] | None = None,
        config: ZoneEnvConfig | None = None,
        seed: int = 0,
        catalogue: Catalogue | None = None,
    ):
        """Create the env; each reset draws one of ``tasks`` at random (the 24 training tasks).

        ``catalogue`` is the tasks' catalogue, the shipped one when None (BatchedZoneEnv).
        """
        self._tasks = list(tasks) if tasks is not None else training_tasks()
        self._batch = BatchedZoneEnv(self._tasks, 1, config, seed, catalogue)
        self._task_rng = np.random.default_rng(seed)
        dim = self._batch.observation_dim
        self.observation_space = gym.spaces.Box(-OBS_BOUND, OBS_BOUND, (dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a zone; ``options={"task": i}`` picks the task."""
        super().reset(seed=seed)
        if seed is not None:
            self._task_rng = np.random.default_rng(seed)
            self._batch.dyn.rng = np.random.default_rng([seed, 1])
        ti = (options or {}).get("task")
        if ti is None:
            ti = int(self._task_rng.integers(len(self._tasks)))
        self._batch.dyn.task_index[0] = ti
        obs = self._batch.reset()
        return np.clip(obs[0], -OBS_BOUND, OBS_BOUND), {"task": self._tasks[ti].name}

    def step(self, action):
        """One pass; returns obs, reward, terminated, truncated, info (gymnasium API)."""
        obs, rew, term, trunc, info = self._batch.step(np.asarray(action, dtype=np.float32)[None])
        out = {"reward_terms": {k: float(v[0]) for k, v in info["reward_terms"].items()}}
        if "episode" in info:
            out["episode"] = {k: v[0] for k, v in info["episode"].items()}
            obs = info["final_obs"]
        return np.clip(obs[0], -OBS_BOUND, OBS_BOUND), float(rew[0]), bool(term[0]), bool(trunc[0]), out


EnvFactory = Callable[[Sequence[Any], int, int], Any]
"""(tasks, num_envs, seed) -> batched env with the CONTRACT.md interface."""


def learner_env_config(cfg):
    """The zone MDP a learner with config ``cfg`` trains on: its state, its reward, its stop rule's guard.

    ``reward="points"`` is policy.reward's default (Eq. 14 made finite, shaped, scored on the
    zone's lowest estimated point); ``"paper"`` is Eq. 14 per pass on the measured mean.
    """
    check_config(cfg)  # a learner's config (its reward among them) is checked before it is read
    weights = {"overgrind_weight": cfg.overgrind_weight, "pass_cost": cfg.pass_cost}
    if cfg.reward == "paper":
        rew = RewardConfig(score="mean", mode="per_step", potential="eq14", **weights)
    else:
        rew = RewardConfig(**weights)
    return default_config(obs=cfg.obs, reward=rew, stop_guard_mm=cfg.stop_guard_mm)


def zone_env_factory(env_config=None, obs: str | None = None, catalogue: Catalogue | None = None) -> EnvFactory:
    """Factory of ``policy.env.BatchedZoneEnv`` with an optional env config and observation mode.

    Args:
        env_config: Zone MDP settings; ``policy.env.default_config()`` when None.
        obs: Observation mode that replaces the config's (a learner's ``obs``), or None.
        catalogue: Catalogue of the tasks' coatings and grits; the shipped one when None.
    """
    cfg = env_config or default_config()
    if obs is not None:
        cfg = replace(cfg, obs=obs)

    def factory(tasks, num_envs, seed):
        return BatchedZoneEnv(list(tasks), num_envs, cfg, seed=seed, catalogue=catalogue)

    return factory
