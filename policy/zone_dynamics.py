"""Vectorised transition of the zone MDP: one raster pass over N zones at once (pure numpy).

A zone is a strip of ``n_lines`` raster lines of ``zone_length_mm`` with ``n_points`` gauge
points. Per pass, with the task's coating c, grit g and the paper's state:
    depth = k_nom(c, g) * k_factor * capability(paper) * D(F, Rs, Ms; a) * (1 + cv_pass e)
at every gauge point times (1 + cv_point e_i), where D is the zone-average pass depth per unit
coefficient of models.zone_pass (the same stroke integral the cell applies per vertex),
k_factor the task's hidden factor and e, e_i standard normal draws. The paper then advances
by the pass's contact time, abrasion work and removed volume (models.sandpaper, rates scaled
by the hidden wear_factor). The gauge reads every point with noise; the observation's
removal rate Ma is what the cell can infer: measured removal / D(action) * D(reference),
smoothed exponentially, i.e. [mm per pass at the reference parameters]. The readings of every
point are kept (``readings``) for the observation's per-point filter (policy.zone_state).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from models.catalogue import Catalogue, default_catalogue
from models.process import FEED_RANGE_MM_S, FORCE_RANGE_N, SPINDLE_RANGE_RPM
from models.sandpaper import TYPICAL_RATE_MM3_S, work_for_usage_kj
from models.zone_pass import ZonePassModel
from policy.tasks import Task

LOW = np.array([FORCE_RANGE_N[0], SPINDLE_RANGE_RPM[0], FEED_RANGE_MM_S[0]])
HIGH = np.array([FORCE_RANGE_N[1], SPINDLE_RANGE_RPM[1], FEED_RANGE_MM_S[1]])
MID, HALF = 0.5 * (LOW + HIGH), 0.5 * (HIGH - LOW)
REFERENCE_ACTION = np.array([40.0, 350.0, 6.0])
"""Process point at which the observed removal rate Ma is expressed (F [N], Rs [rpm], Ms [mm/s])."""
FRICTION = 0.6
"""Friction coefficient of paper on coating, for the abrasion work [-]."""
MEAN_SLIDE_RADIUS = 0.9
"""Mean sliding radius of the footprint as a fraction of the disc radius [-]."""


def action_to_process(actions) -> np.ndarray:
    """Map normalised actions in [-1, 1]^3 to (F [N], Rs [rpm], Ms [mm/s]); clipped."""
    return MID + HALF * np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)


def process_to_action(process) -> np.ndarray:
    """Inverse of action_to_process."""
    return (np.asarray(process, dtype=float) - MID) / HALF


def pass_dose(process, n_lines: int, zone_length_mm: float, disc_radius_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Contact time [s] and abrasion work [kJ] a raster pass with ``process`` (..., 3) puts on the paper.

    The contact lasts the raster's length over the feed; the work is friction times force times
    the disc's mean sliding speed times that time.
    """
    p = np.asarray(process, dtype=float)
    contact = n_lines * zone_length_mm / p[..., 2]
    slide = 2.0 * np.pi * p[..., 1] / 60.0 * MEAN_SLIDE_RADIUS * disc_radius_mm
    return contact, FRICTION * p[..., 0] * slide * contact * 1e-6


def update_rate(ma, removed_mm, d_action, d_ref, smoothing: float):
    """The observed removal rate Ma after a pass [mm per pass at the reference point].

    Args:
        ma: Previous estimate [mm/pass].
        removed_mm: Measured removal of the pass (mean before - mean after) [mm].
        d_action: Zone pass depth per unit coefficient at the pass's process [mm].
        d_ref: The same at the reference process [mm].
        smoothing: Weight of the new observation [-].

    Returns:
        The new estimate (negative measured removals count as zero).
    """
    observed = np.maximum(removed_mm, 0.0) * d_ref / d_action
    return smoothing * observed + (1.0 - smoothing) * ma


@dataclass(frozen=True)
class TaskArrays:
    """Per-task constants gathered into arrays, indexed by task number."""

    target: np.ndarray
    k_nom: np.ndarray
    exponent: np.ndarray
    k_factor: np.ndarray
    wear_factor: np.ndarray
    usage0: np.ndarray
    thick_lo: np.ndarray
    thick_hi: np.ndarray
    break_in_loss: np.ndarray
    break_in_time: np.ndarray
    wear_work: np.ndarray
    abrasiveness: np.ndarray
    loading_max: np.ndarray
    loading_volume: np.ndarray

    @classmethod
    def from_tasks(cls, tasks: Sequence[Task], catalogue: Catalogue | None = None) -> TaskArrays:
        """Validate the tasks and gather their constants."""
        cat = catalogue or default_catalogue()
        rows = []
        for t in tasks:
            t.validate(cat)
            c, p = cat.coating(t.coating), cat.sandpaper(t.grit)
            rows.append(
                (
                    t.target_mm,
                    cat.preston_k(t.coating, t.grit),
                    cat.pressure_exponent(t.coating, t.grit),
                    t.k_factor,
                    t.wear_factor,
                    t.usage_s,
                    t.thickness_mm[0],
                    t.thickness_mm[1],
                    p.break_in_loss,
                    p.break_in_time_s,
                    p.wear_work_kj,
                    c.abrasiveness,
                    c.loading_max,
                    c.loading_volume_mm3 * p.loading_scale,
                )
            )
        cols = np.array(rows, dtype=float).T
        return cls(*cols)

    def capability(self, ti, usage, work, loaded, wear_factor=None):
        """Cutting fraction of the paper (models.sandpaper formula), vectorised over envs."""
        wf = self.wear_factor[ti] if wear_factor is None else wear_factor
        breakin = 1.0 - self.break_in_loss[ti] * (1.0 - np.exp(-usage / self.break_in_time[ti]))
        wear = breakin * np.exp(-self.abrasiveness[ti] * wf * work / self.wear_work[ti])
        load = self.loading_max[ti] * (1.0 - np.exp(-wf * loaded / self.loading_volume[ti]))
        return wear * (1.0 - load)


def start_rates_mm(tasks: Sequence[Task], line_spacing_mm: float, catalogue: Catalogue | None = None) -> np.ndarray:
    """Each task's true removal rate as its zones start [mm per pass at ``REFERENCE_ACTION``].

    The catalogue's coefficient times the task's hidden removal factor and its paper's cutting
    fraction at the task's starting usage (the state ``ZoneDynamics.reset`` draws a zone in),
    times the zone pass depth per unit coefficient at the reference process: what a pass at the
    reference point removes on average on the task's first pass. For reports (which tasks lie
    beyond which); no decision maker sees it.
    """
    arr = TaskArrays.from_tasks(tasks, catalogue)
    ti = np.arange(len(tasks))
    usage = arr.usage0
    cap = arr.capability(ti, usage, work_for_usage_kj(usage), usage * TYPICAL_RATE_MM3_S)
    f, rs, ms = REFERENCE_ACTION
    return arr.k_nom * arr.k_factor * cap * ZonePassModel(line_spacing_mm).depth_mm(1.0, f, rs, ms, arr.exponent)


class ZoneDynamics:
    """State arrays of N zones and the pass transition; shared by the batched and single env."""

    def __init__(self, tasks: Sequence[Task], num_envs: int, cfg, seed: int, catalogue=None):
        self.cfg = cfg
        self.tasks = list(tasks)
        self.arr = TaskArrays.from_tasks(self.tasks, catalogue)
        self.n = int(num_envs)
        self.task_index = np.arange(self.n) % len(self.tasks)
        self.model = ZonePassModel(cfg.line_spacing_mm)
        self.rng = np.random.default_rng(seed)
        self.zone_area = cfg.zone_length_mm * cfg.n_lines * cfg.line_spacing_mm
        n, p = self.n, cfg.n_points
        self.true = np.zeros((n, p))
        self.readings = np.zeros((n, p))
        self.meas = np.zeros(n)
        self.ma = np.zeros(n)
        self.usage = np.zeros(n)
        self.work = np.zeros(n)
        self.loaded = np.zeros(n)
        self.passes = np.zeros(n, dtype=np.int64)
        self.time_s = np.zeros(n)
        self.substrate = np.zeros(n, dtype=bool)

    def shape(self, ti, process):
        """Zone pass depth per unit coefficient D(F, Rs, Ms; a) [mm]."""
        return self.model.depth_mm(1.0, process[..., 0], process[..., 1], process[..., 2], self.arr.exponent[ti])

    def nominal_rate(self, ti, usage, work, loaded):
        """Ma the cell predicts from the catalogue alone [mm per pass at the reference point]."""
        ref = np.broadcast_to(REFERENCE_ACTION, (np.size(ti), 3))
        cap = self.arr.capability(ti, usage, work, loaded, wear_factor=1.0)
        return self.arr.k_nom[ti] * cap * self.shape(ti, ref)

    def reset(self, mask: np.ndarray) -> None:
        """Draw new zones for the envs in ``mask``; their tasks stay."""
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            return
        a, cfg, ti = self.arr, self.cfg, self.task_index[idx]
        mean = self.rng.uniform(a.thick_lo[ti], a.thick_hi[ti])
        pts = mean[:, None] + self.rng.normal(0.0, cfg.point_spread_mm, (idx.size, cfg.n_points))
        self.true[idx] = np.maximum(pts, 0.0)
        self.usage[idx] = a.usage0[ti]
        self.work[idx] = work_for_usage_kj(a.usage0[ti])
        self.loaded[idx] = a.usage0[ti] * TYPICAL_RATE_MM3_S
        self.meas[idx] = self._gauge(idx)
        self.ma[idx] = self.nominal_rate(ti, self.usage[idx], self.work[idx], self.loaded[idx])
        self.passes[idx] = 0
        self.time_s[idx] = 0.0
        self.substrate[idx] = False

    def _gauge(self, idx) -> np.ndarray:
        """Read the gauge points of zones ``idx`` (kept in ``readings``); returns their means [mm]."""
        noise = self.rng.normal(0.0, self.cfg.gauge_sigma_mm, (idx.size, self.cfg.n_points))
        self.readings[idx] = np.maximum(self.true[idx] + noise, 0.0)
        return self.readings[idx].mean(axis=1)

    def grind(self, process: np.ndarray) -> np.ndarray:
        """Run one pass with ``process`` (N, 3) in every env; returns the old measurement (N,).

        Also keeps what the cell knows of the pass for the rate filter (policy.zone_state):
        ``ratio`` = D(x) / D(x_ref) and ``delta_log_cap``, the catalogue's predicted change of
        the paper's log capability over the pass (nominal factors, the paper's state).
        """
        cfg, a, ti, n = self.cfg, self.arr, self.task_index, self.n
        cap = a.capability(ti, self.usage, self.work, self.loaded)
        nominal_before = self.nominal_rate(ti, self.usage, self.work, self.loaded)
        d_unit = self.shape(ti, process)
        depth = a.k_nom[ti] * a.k_factor[ti] * cap * d_unit
        depth = depth * np.maximum(1.0 + cfg.pass_cv * self.rng.standard_normal(n), 0.0)
        pts = depth[:, None] * np.maximum(1.0 + cfg.point_cv * self.rng.standard_normal((n, cfg.n_points)), 0.0)
        new = self.true - pts
        self.substrate |= (new < 0).any(axis=1)
        removed = (self.true - np.maximum(new, 0.0)).mean(axis=1)
        self.true = np.maximum(new, 0.0)
        contact, work = pass_dose(process, cfg.n_lines, cfg.zone_length_mm, self.model.disc.radius_mm)
        self.usage = self.usage + contact
        self.work = self.work + work
        self.loaded = self.loaded + removed * self.zone_area
        self.time_s = self.time_s + contact
        self.passes += 1
        old = self.meas
        self.meas = self._gauge(np.arange(n))
        ref = np.broadcast_to(REFERENCE_ACTION, (n, 3))
        d_ref = self.shape(ti, ref)
        self.ma = update_rate(self.ma, old - self.meas, d_unit, d_ref, cfg.ma_smoothing)
        self.ratio = d_unit / d_ref
        self.delta_log_cap = np.log(self.nominal_rate(ti, self.usage, self.work, self.loaded) / nominal_before)
        return old
