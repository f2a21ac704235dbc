"""Model-based adaptive controller: inverse Preston with a Bayesian (Kalman) filter on log removal.

What it knows is what a cell knows: the catalogue (each task's coating and grit give the
pressure exponent a), the raster geometry and gauge of the env config, and its own actions and
measurements. It never reads a task's hidden ``k_factor`` or ``wear_factor``.

Model. A pass with process x = (F, Rs, Ms) removes ``m * D(x) / D(x_ref)`` [mm], where D is the
zone-average Preston stroke integral per unit coefficient (models.zone_pass, the function the
MDP itself uses) and m the removal per pass at the reference point x_ref. A Kalman filter per
zone tracks ``(log m, b)``: between passes ``log m`` moves by what the catalogue's paper model
predicts of the paper's wear and loading over the pass just made, Delta = log cap(after) -
log cap(before) (models.sandpaper at the task's nominal factors, from the paper's usage, the
pass's abrasion work and the measured removed volume), times (1 + b), b the relative error of
that prediction (the task's hidden wear factor): ``log m_{k+1} = log m_k + (1 + b) Delta_k +
w``, ``b_{k+1} = b_k + w_b``. The measured removal gives ``y = log(removed / (D(x) /
D(x_ref)))`` with ``var(y) = cv^2 + (sigma_diff / removed)^2`` (pass-to-pass variation and
gauge noise of two zone means). What each task's first pass removed, relative to the
catalogue nominal Ma the zone starts from, and its b are remembered across zones (same
coating and grit), so the next zone starts from what was learned.

Decision on the gauge's state (``obs="gauge"``, the default). The zone is finished when its
lowest gauge point is safe, not its mean: with L = R + low the lowest point's allowance (R =
Ha - H the measured mean allowance, low the filter's lowest offset), a pass of planned depth d
lands that point at L - d with a spread ``sqrt(d^2 e^2 + c^2)``, e^2 = P + cv^2 + cv_point^2
(the pass's relative error) and c^2 = low_sd^2 + sigma^2 / P (how well the gauge knows the
point and the mean). The finishing depth is the largest d with ``L - d >= z sqrt(d^2 e^2 +
c^2)`` (z the (1 - p_over) normal quantile), so the zone mean lands where its own lowest point
allows, not at one aim for every zone. The goal of a finishing pass is to land the mean at
``finish_max_mm`` or, where the zone's lowest point does not allow that, ``finish_slack_mm``
above the lowest landing any pass allows (``c z - low``, as d -> 0); if this pass would land
above the goal, a staging pass first takes the zone to ``stage_fraction`` of the largest
allowance from which a finishing pass reaches it: the approach ends with one precise pass.
(The pass's error is taken at its quantile, ``d (exp(z e) - 1)``, added in quadrature to
``z c``; the largest such d is found by bisection.)

Decision on the paper's state (``obs="paper"``). With measured allowance R = Ha - H [mm] and aim A
inside the band, the planned removal is ``d = min(R - S, R exp(-z s))``, ``s^2 = P + q + cv^2``:
the chance that the pass removes more than R (over-grinding) is at most p_over. S = A when one
safe pass can reach the aim (R <= A / (1 - exp(-z s))); otherwise S is that largest directly
finishable allowance times ``stage_fraction``.

In both, the action is found by inverting D: the grid candidate closest in log D, with the feed
refined continuously (D scales as 1 / Ms), ties going to the fastest feed.
"""

from __future__ import annotations

from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from models.catalogue import default_catalogue
from models.errors import ConfigError
from models.realism import PASS_CV, POINT_CV
from models.sandpaper import TYPICAL_RATE_MM3_S, capability, work_for_usage_kj
from models.zone_pass import ZonePassModel
from policy.zone_dynamics import REFERENCE_ACTION, action_to_process, pass_dose, process_to_action
from policy.zone_state import OFFSET0_MM, USAGE0_S


@dataclass
class ModelBasedConfig:
    """Settings of the model-based controller."""

    aim_mm: float = 0.025
    """Aimed mean residual above target on the paper's state [mm] (the band's middle)."""
    finish_max_mm: float = 0.022
    """Gauge state: highest mean residual a finishing pass may land at before staging is preferred [mm]."""
    finish_slack_mm: float = 0.004
    """Gauge state: a finishing pass may land this far above the lowest landing the zone allows [mm]."""
    point_cv: float = POINT_CV
    """Gauge state: per-point removal variation of a pass [-]."""
    p_over: float = 0.002
    """Bound on the probability that one pass over-grinds [-]."""
    prior_sigma: float = 0.25
    """Prior std of log m about the catalogue nominal (hidden factor 0.7-1.3, wear) [-]."""
    pass_cv: float = PASS_CV
    """Pass-to-pass removal variation the cell has measured [-]."""
    drift_sigma: float = 0.03
    """Random-walk std of log m per pass beyond the paper model's prediction [-]."""
    between_sigma: float = 0.05
    """Random-walk std of a task's first-pass log m and drift error between zones [-]."""
    drift_prior: float = 0.3
    """Prior std of b, the relative error of the paper model's predicted wear and loading [-]."""
    drift_walk: float = 0.02
    """Random-walk std of b per pass [-]."""
    stage_fraction: float = 0.85
    """Approach passes leave this fraction of the largest directly finishable allowance [-]."""


class ModelBasedController:
    """Inverse-Preston decision maker with a Kalman filter on log removal (DecisionMaker).

    Args:
        config: Controller settings.
    """

    name = "model-based"

    def __init__(self, config: ModelBasedConfig | None = None) -> None:
        self.cfg = config or ModelBasedConfig()
        if not 0.0 < self.cfg.p_over < 0.5:
            raise ConfigError(f"p_over = {self.cfg.p_over!r} is out of range; allowed (0, 0.5)")
        self.aim_mm = self.cfg.aim_mm
        self.z = NormalDist().inv_cdf(1.0 - self.cfg.p_over)
        self.memory: dict[str, tuple[float, float]] = {}
        self._env = None

    def bind(self, env) -> None:
        """Attach to a batched zone env: read its public task list, catalogue, geometry and normalisers."""
        cfg = env.config
        self._env = env
        self.gauge_obs = getattr(cfg, "obs", "paper") == "gauge"
        self.aim_mm = None if self.gauge_obs else self.cfg.aim_mm
        self.sigma_mean = cfg.gauge_sigma_mm / np.sqrt(cfg.n_points)
        self.tasks = list(env.tasks)
        self.n = int(env.num_envs)
        self.task_index = np.arange(self.n) % len(self.tasks)
        self.h0, self.ha0, self.m0 = cfg.h0_mm, cfg.ha0_mm, float(env.m0)
        self.sigma_diff = np.sqrt(2.0 / cfg.n_points) * cfg.gauge_sigma_mm
        cat = getattr(env, "catalogue", None) or default_catalogue()
        self.exponent = np.array([cat.pressure_exponent(t.coating, t.grit) for t in self.tasks])
        self.paper_model = [(cat.sandpaper(t.grit), cat.coating(t.coating)) for t in self.tasks]
        self.geometry = (cfg.n_lines, cfg.zone_length_mm)
        self.zone_area = cfg.zone_length_mm * cfg.n_lines * cfg.line_spacing_mm
        self.model = ZonePassModel(cfg.line_spacing_mm)
        axes = [np.linspace(-1, 1, 5), np.linspace(-1, 1, 11), np.linspace(-1, 1, 9)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        self.grid_process = action_to_process(grid)
        self.grid_logd = np.stack([np.log(self._shape(self.grid_process, a)) for a in self.exponent])
        self.ref_d = np.array([self._shape(REFERENCE_ACTION[None], a)[0] for a in self.exponent])
        self.x = np.full((self.n, 2), np.nan)
        self.C = np.zeros((self.n, 2, 2))
        self.first = np.ones(self.n, bool)
        self.last_meas = np.zeros(self.n)
        self.paper = np.zeros((3, self.n))  # usage [s], work [kJ], loaded volume [mm^3], as the cell tracks them
        self.nominal = np.zeros(self.n)  # log of the nominal Ma each zone started from

    def _log_capability(self, paper: np.ndarray) -> np.ndarray:
        """log of the catalogue's capability of each env's paper at nominal factors [-], (N,)."""
        out = np.empty(self.n)
        for t, (sandpaper, coating) in enumerate(self.paper_model):
            m = self.task_index == t
            out[m] = np.log(np.maximum(capability(sandpaper, coating, *paper[:, m]), 1e-6))
        return out

    def _usage(self, obs: np.ndarray) -> np.ndarray:
        """Paper usage [s] per env: from a gauge observation, else each task's starting usage."""
        if self.gauge_obs:
            return obs[:, 7] * USAGE0_S
        return np.array([self.tasks[t].usage_s for t in self.task_index], dtype=float)

    def _shape(self, process: np.ndarray, exponent) -> np.ndarray:
        return self.model.depth_mm(1.0, process[..., 0], process[..., 1], process[..., 2], exponent)

    def _depth_ratio(self, process: np.ndarray) -> np.ndarray:
        """D(x) / D(x_ref) of each zone's process (N, 3) with its task's exponent, (N,)."""
        t = self.task_index
        return self._shape(process.reshape(self.n, 3), self.exponent[t]) / self.ref_d[t]

    def _start_zone(self, envs: np.ndarray, obs: np.ndarray) -> None:
        """Priors of zones ``envs`` from the task's memory, relative to the nominal Ma they start at."""
        c = self.cfg
        usage = self._usage(obs)[envs]
        self.paper[:, envs] = (usage, work_for_usage_kj(usage), usage * TYPICAL_RATE_MM3_S)
        for i in envs:
            name = self.tasks[self.task_index[i]].name
            if name not in self.memory:
                self.memory[name] = (0.0, c.prior_sigma**2, 0.0, c.drift_prior**2)
            r0, p0, b, pb = self.memory[name]
            self.nominal[i] = np.log(max(float(obs[i, 2]) * self.m0, 1e-6))
            self.x[i] = (self.nominal[i] + r0, b)
            self.C[i] = np.diag([p0, pb])
        self.first[envs] = True

    def act(self, obs, info=None) -> np.ndarray:
        """Normalised actions (N, 3) in [-1, 1] for the observations (N, obs_dim)."""
        return self._action_for(self.plan_mm(obs))

    def plan_mm(self, obs) -> np.ndarray:
        """Planned mean depth of this pass per zone [mm], (N,); ``safe_depth_mm`` is set beside it."""
        if self._env is None:
            raise ConfigError("model-based controller is not bound to an env; call bind(env) first")
        obs = np.asarray(obs, dtype=float).reshape(self.n, -1)
        new = np.flatnonzero(np.isnan(self.x[:, 0]))
        if new.size:
            self._start_zone(new, obs)
        h, meas = obs[:, 0] * self.h0, obs[:, 1] * self.ha0
        self.last_meas = meas
        allowance = meas - h
        s = np.sqrt(self.C[:, 0, 0] + self.cfg.pass_cv**2)
        if self.gauge_obs:
            plan = self._point_plan(allowance, obs[:, 3] * OFFSET0_MM, obs[:, 5] * OFFSET0_MM, s)
        else:
            plan = self._mean_plan(allowance, s)
        return np.maximum(plan, 1e-5)

    def _mean_plan(self, allowance: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Planned removal on the paper's state [mm] (module docstring)."""
        safe = np.exp(-self.z * s)
        direct = self.cfg.aim_mm / (1.0 - safe)  # largest allowance one safe pass can finish
        stage = np.where(allowance <= direct, self.cfg.aim_mm, self.cfg.stage_fraction * direct)
        self.last_safe = allowance * safe
        return np.minimum(allowance - stage, self.last_safe)

    def _point_plan(self, allowance, low, low_sd, s) -> np.ndarray:
        """Planned removal on the gauge's state [mm]: safe for the zone's lowest point (module docstring).

        Args:
            allowance: Measured mean allowance R = Ha - H [mm], (N,).
            low: Lowest estimated point offset from the mean [mm], (N,).
            low_sd: Its standard deviation [mm], (N,).
            s: Relative std of the pass's removal about the plan [-], (N,).
        """
        z = self.z
        over = np.expm1(z * np.sqrt(s**2 + self.cfg.point_cv**2))  # removal's excess at the quantile, per mm planned
        known = z * np.sqrt(low_sd**2 + self.sigma_mean**2)  # what the gauge does not know of the point [mm]
        lowest = allowance + low
        # largest d with lowest - d >= sqrt((d over)^2 + known^2); the left side falls, the right rises
        lo, hi = np.zeros_like(lowest), np.maximum(lowest, 0.0)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            ok = lowest - mid >= np.hypot(mid * over, known)
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        finish = lo
        self.last_safe = finish
        # the lowest landing any finishing pass allows is known - low (d -> 0); aim for finish_max
        # or a little above that floor, and stage first when this pass would finish higher
        goal = np.maximum(self.cfg.finish_max_mm, known - low + self.cfg.finish_slack_mm)
        reach = np.sqrt(np.maximum((goal + low) ** 2 - known**2, 0.0)) / over
        direct = goal + reach  # largest allowance a finishing pass takes to the goal
        stage = allowance - self.cfg.stage_fraction * direct
        return np.where(allowance - finish <= goal, finish, np.minimum(stage, finish))

    def safe_depth_mm(self) -> np.ndarray:
        """Largest depth of the pass ``plan_mm`` just planned for that keeps over-grinding within ``p_over`` [mm].

        On the gauge's state: the lowest point lands at or above target at the (1 - p_over)
        quantile; on the paper's: the mean does. What a shield (policy.shield) holds a learned
        pass to.
        """
        return np.maximum(self.last_safe, 1e-5)

    def predicted_depth_mm(self, actions) -> np.ndarray:
        """Depth of the zone mean that the Kalman filter predicts for ``actions`` (N, 3), at this pass [mm], (N,)."""
        return np.exp(self.x[:, 0]) * self._depth_ratio(action_to_process(np.asarray(actions, dtype=float)))

    def action_for_depth(self, depth_mm) -> np.ndarray:
        """The controller's action (N, 3) for a planned mean depth [mm] per zone (``predicted_depth_mm`` inverted)."""
        return self._action_for(np.maximum(np.asarray(depth_mm, dtype=float), 1e-5))

    def _action_for(self, plan: np.ndarray) -> np.ndarray:
        """The grid action whose predicted removal is nearest ``plan`` [mm], feed refined."""
        need_logd = np.log(plan) - self.x[:, 0] + np.log(self.ref_d[self.task_index])
        logd = self.grid_logd[self.task_index]
        err = np.abs(logd - need_logd[:, None])
        feed = self.grid_process[:, 2]
        best = np.argmin(err + 1e-3 * (feed.max() / feed)[None, :], axis=1)
        proc = self.grid_process[best].copy()
        # D scales as 1 / Ms exactly: refine the feed to hit the needed depth.
        proc[:, 2] = np.clip(proc[:, 2] * np.exp(logd[np.arange(self.n), best] - need_logd), 2.0, 10.0)
        return np.clip(process_to_action(proc), -1.0, 1.0).astype(np.float32)

    def observe(self, actions, next_obs, terminated, truncated, info) -> None:
        """Kalman update with the pass just made, predict the next pass, restart finished zones."""
        c = self.cfg
        done = np.asarray(terminated, bool) | np.asarray(truncated, bool)
        post = np.asarray(info["final_obs"] if done.any() else next_obs, dtype=float)
        post = np.where(done[:, None], post, np.asarray(next_obs, dtype=float))
        removed = self.last_meas - post[:, 1] * self.ha0
        proc = action_to_process(actions)
        ratio = self._depth_ratio(proc)
        ok = removed > 2.0 * self.sigma_diff
        y = np.log(np.where(ok, removed, 1.0) / ratio)
        r = c.pass_cv**2 + (self.sigma_diff / np.where(ok, removed, 1.0)) ** 2
        for i in np.flatnonzero(ok & self.first):  # a task's first-pass removal over the nominal, kept across zones
            name = self.tasks[self.task_index[i]].name
            r0, p0, b, pb = self.memory[name]
            p0 = p0 + c.between_sigma**2
            g0 = p0 / (p0 + r[i])
            self.memory[name] = (r0 + g0 * (y[i] - self.nominal[i] - r0), (1.0 - g0) * p0, b, pb)
        gain = np.where(ok[:, None], self.C[:, :, 0] / (self.C[:, 0, 0] + r)[:, None], 0.0)
        self.x = self.x + gain * (y - self.x[:, 0])[:, None]
        self.C = self.C - gain[:, :, None] * self.C[:, 0, None, :]
        for i in np.flatnonzero(done):  # the zone's drift error becomes the task's prior
            name = self.tasks[self.task_index[i]].name
            r0, p0, _, _ = self.memory[name]
            self.memory[name] = (r0, p0, float(self.x[i, 1]), float(self.C[i, 1, 1]) + c.between_sigma**2)
        # predict the next pass: log m moves by (1 + b) times the paper model's predicted change
        before = self._log_capability(self.paper)
        contact, work = pass_dose(proc, *self.geometry, self.model.disc.radius_mm)
        self.paper = self.paper + np.stack([contact, work, np.maximum(removed, 0.0) * self.zone_area])
        delta = self._log_capability(self.paper) - before
        F = np.zeros((self.n, 2, 2))
        F[:, 0, 0] = F[:, 1, 1] = 1.0
        F[:, 0, 1] = delta
        self.x[:, 0] = self.x[:, 0] + (1.0 + self.x[:, 1]) * delta
        self.C = F @ self.C @ F.transpose(0, 2, 1) + np.diag([c.drift_sigma**2, c.drift_walk**2])
        self.first[:] = False
        if done.any():
            self._start_zone(np.flatnonzero(done), np.asarray(next_obs, dtype=float))

    def adapt(self, env, max_samples: int | None = 50, steps: int | None = None) -> dict:
        """Run up to ``max_samples`` passes on ``env`` to learn its tasks' removal; no gradients."""
        self.bind(env)
        obs = np.asarray(env.reset(), dtype=float)
        n_steps = int(max_samples or 50) // self.n
        for _ in range(n_steps):
            a = self.act(obs)
            obs, _, term, trunc, info = env.step(a)
            self.observe(a, obs, term, trunc, info)
        return {"samples": n_steps * self.n}
