"""Model-based adaptive controller: inverse Preston with a Bayesian (Kalman) filter on log removal.

What it knows is what a cell knows: the catalogue (each task's coating and grit give the
pressure exponent a), the raster geometry and gauge of the env config, and its own actions and
measurements. It never reads a task's hidden ``k_factor`` or ``wear_factor``.

Model. A pass with process x = (F, Rs, Ms) removes ``m * D(x) / D(x_ref)`` [mm], where D is the
zone-average Preston stroke integral per unit coefficient (models.zone_pass, the function the
MDP itself uses) and m the removal per pass at the reference point x_ref. A Kalman filter per
zone tracks ``(log m, b)``, b the per-pass drift of log m as the paper wears and loads:
``log m_{k+1} = log m_k + b u_k + w``, ``b_{k+1} = rho b_k + w_b``, with u_k the wear dose of pass k,
F Rs / Ms relative to the reference point (abrasion work per pass is proportional to it), and
rho < 1 letting the drift fade as break-in wear does (innovations of a constant drift were
biased: -0.5 sigma on the second pass, +0.5..0.9 sigma on the next ones; rho = 0.5 took the
24 training tasks from 71.2% to 75.1% of points in band and 1.25% to 0.28% of zones
over-ground, seed 1, 60 zones each). The measured removal gives
``y = log(removed / (D(x) / D(x_ref)))`` with ``var(y) = cv^2 + (sigma_diff / removed)^2``
(pass-to-pass variation and gauge noise of two zone means). Each task's first-pass log m and
its drift are remembered across zones (same coating, grit and starting paper), so the next
zone starts from what was learned; the very first prior is the catalogue nominal Ma.

Decision. With measured allowance R = Ha - H [mm] and aim A inside the band, the planned
removal is ``d = min(R - S, R exp(-z s))``, ``s^2 = P + q + cv^2``, z the (1 - p_over) normal
quantile: the chance that the pass removes more than R (over-grinding) is at most p_over.
S = A when one safe pass can reach the aim (R <= A / (1 - exp(-z s))); otherwise S is that
largest directly finishable allowance, so the approach ends with one precise pass instead of
stopping wherever a large pass happens to land in the band (the MDP stops in band). The
action is found by inverting D: the grid candidate closest in log D, with the feed refined
continuously (D scales as 1 / Ms), ties going to the fastest feed.
"""

from __future__ import annotations

from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from models.catalogue import default_catalogue
from models.errors import ConfigError
from models.zone_pass import ZonePassModel
from policy.zone_dynamics import REFERENCE_ACTION, action_to_process, process_to_action

DOSE_REF = REFERENCE_ACTION[0] * REFERENCE_ACTION[1] / REFERENCE_ACTION[2]
"""Wear dose F Rs / Ms of a pass at the reference point [N rpm s/mm]."""


@dataclass
class ModelBasedConfig:
    """Settings of the model-based controller."""

    aim_mm: float = 0.025
    """Aimed residual above target [mm] (the band's middle)."""
    p_over: float = 0.002
    """Bound on the probability that one pass over-grinds [-]."""
    prior_sigma: float = 0.25
    """Prior std of log m about the catalogue nominal (hidden factor 0.7-1.3, wear) [-]."""
    pass_cv: float = 0.08
    """Pass-to-pass removal variation the cell has measured [-]."""
    drift_sigma: float = 0.03
    """Random-walk std of log m per pass (paper wear and loading) [-]."""
    between_sigma: float = 0.05
    """Random-walk std of a task's first-pass log m and drift between zones [-]."""
    drift_prior: float = 0.1
    """Prior std of the per-pass drift of log m (wear, loading) before any zone [-]."""
    drift_walk: float = 0.01
    """Random-walk std of the drift per pass [-]."""
    drift_decay: float = 0.5
    """Factor on the drift per pass: < 1 lets it fade, as break-in wear does [-]."""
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
        """Attach to a batched zone env: read its public task list, geometry and normalisers."""
        cfg = env.config
        self._env = env
        self.tasks = list(env.tasks)
        self.n = int(env.num_envs)
        self.task_index = np.arange(self.n) % len(self.tasks)
        self.h0, self.ha0, self.m0 = cfg.h0_mm, cfg.ha0_mm, float(env.m0)
        self.sigma_diff = np.sqrt(2.0 / cfg.n_points) * cfg.gauge_sigma_mm
        cat = default_catalogue()
        self.exponent = np.array([cat.pressure_exponent(t.coating, t.grit) for t in self.tasks])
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

    def _shape(self, process: np.ndarray, exponent) -> np.ndarray:
        return self.model.depth_mm(1.0, process[..., 0], process[..., 1], process[..., 2], exponent)

    def _start_zone(self, envs: np.ndarray, obs: np.ndarray) -> None:
        c = self.cfg
        for i in envs:
            name = self.tasks[self.task_index[i]].name
            if name not in self.memory:
                m_nom = max(float(obs[i, 2]) * self.m0, 1e-6)
                self.memory[name] = (float(np.log(m_nom)), c.prior_sigma**2, 0.0, c.drift_prior**2)
            l0, p0, b, pb = self.memory[name]
            self.x[i] = (l0, b)
            self.C[i] = np.diag([p0, pb])
        self.first[envs] = True

    def act(self, obs, info=None) -> np.ndarray:
        """Normalised actions (N, 3) in [-1, 1] for the observations (N, 3)."""
        if self._env is None:
            raise ConfigError("model-based controller is not bound to an env; call bind(env) first")
        obs = np.asarray(obs, dtype=float).reshape(self.n, 3)
        new = np.flatnonzero(np.isnan(self.x[:, 0]))
        if new.size:
            self._start_zone(new, obs)
        h, meas = obs[:, 0] * self.h0, obs[:, 1] * self.ha0
        self.last_meas = meas
        allowance = meas - h
        s = np.sqrt(self.C[:, 0, 0] + self.cfg.pass_cv**2)
        safe = np.exp(-self.z * s)
        direct = self.cfg.aim_mm / (1.0 - safe)  # largest allowance one safe pass can finish
        stage = np.where(allowance <= direct, self.cfg.aim_mm, self.cfg.stage_fraction * direct)
        plan = np.maximum(np.minimum(allowance - stage, allowance * safe), 1e-5)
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
        ratio = np.array([self._shape(proc[i : i + 1], self.exponent[t])[0] for i, t in enumerate(self.task_index)])
        ratio = ratio / self.ref_d[self.task_index]
        ok = removed > 2.0 * self.sigma_diff
        y = np.log(np.where(ok, removed, 1.0) / ratio)
        r = c.pass_cv**2 + (self.sigma_diff / np.where(ok, removed, 1.0)) ** 2
        for i in np.flatnonzero(ok & self.first):  # a task's first-pass removal, kept across zones
            name = self.tasks[self.task_index[i]].name
            l0, p0, b, pb = self.memory[name]
            p0 = p0 + c.between_sigma**2
            g0 = p0 / (p0 + r[i])
            self.memory[name] = (l0 + g0 * (y[i] - l0), (1.0 - g0) * p0, b, pb)
        gain = np.where(ok[:, None], self.C[:, :, 0] / (self.C[:, 0, 0] + r)[:, None], 0.0)
        self.x = self.x + gain * (y - self.x[:, 0])[:, None]
        self.C = self.C - gain[:, :, None] * self.C[:, 0, None, :]
        for i in np.flatnonzero(done):  # the zone's drift estimate becomes the task's prior
            name = self.tasks[self.task_index[i]].name
            l0, p0, _, _ = self.memory[name]
            self.memory[name] = (l0, p0, float(self.x[i, 1]), float(self.C[i, 1, 1]) + c.between_sigma**2)
        # predict the next pass: log m += b * dose of the pass just made, plus random walks
        dose = proc[:, 0] * proc[:, 1] / proc[:, 2] / DOSE_REF
        F = np.zeros((self.n, 2, 2))
        F[:, 0, 0] = 1.0
        F[:, 1, 1] = c.drift_decay
        F[:, 0, 1] = dose
        self.x = np.einsum("nij,nj->ni", F, self.x)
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
