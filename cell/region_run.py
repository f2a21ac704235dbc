"""One coated region ground in rounds: decisions, the round's feed schedule, the gauge and the stop rule.

Every zone not yet finished gets one pass per round. One decision maker acts for all of the
region's zones at once (env i is zone i), from what the gauge read and the removal rate Ma the
cell has observed. The round's position-resolved schedule is solved for all active zones
together (cell.dwell_round). Rounds alternate the pass direction. The 20 mm gauge grid cannot see
the ripple the raster lines leave (one and two line spacings), so the plan keeps account of it:
what each round's planned removal leaves on that scale beside its aim is accumulated, every
round takes the raster phase whose lines best cancel it, and the round's map asks for it back
where the line-by-line dwell can. After the round every active zone is gauged, its points'
thickness filtered over the passes (models.gauge_filter), its Ma updated from the measured
removal, and the stop rule applied.

Sandpaper. The paper is changed before a pass once its usage exceeds the limit. Every pass of a
round is held, by the spindle trim along it (cell.wear_trim), at the paper capability the round
started with, so a pass later in the round, or one on a paper changed within the round, removes
what the round was planned for. Between rounds the capability the next round starts with is
predicted by the catalogue's paper model, and Ma is carried over in proportion (the removal
factor the gauge measured on this coat stays; only the paper's share changes); when the paper
was changed the decision maker's episode ends (truncated), as its own estimate belongs to the
old paper.
"""

from __future__ import annotations

import numpy as np

from cell.dwell_round import (
    chord_commands,
    pass_table,
    realised_dwell,
    round_map,
    schedule,
    zone_chords,
)
from cell.episode_plan import AIM_MM, RegionPlan
from controllers.raster import reversed_path
from models.gauge_filter import PointFilter
from models.gauge_map import interpolate, smoothing_operator
from models.process import FEED_RANGE_MM_S, SPINDLE_RANGE_RPM
from policy.zone_dynamics import action_to_process, process_to_action

OVER_WEIGHT = 9.0
"""Extra weight of over-removed points in the round's fit at the share 1 (the last pass) [-]."""
RIPPLE_SIGMA = 0.6
"""Width of the smoothing that separates the ripple of the raster lines from the map, in line spacings."""


def best_phase(fine: np.ndarray, uniform: list[np.ndarray], smooth, on: np.ndarray) -> int:
    """Index of the raster phase whose line ripple best cancels the fine-scale residual so far.

    Args:
        fine: Fine-scale residual the earlier rounds were planned to leave [mm], (N,).
        uniform: Each phase's uniform removal map over the region [mm], (N,) each.
        smooth: Smoothing operator whose residual ``f - S f`` is the fine scale (models.gauge_map).
        on: Points that count (the active zones'), (N,).

    Returns:
        The index minimising the sum of squares of ``fine + (u - S u)`` over ``on``.
    """
    costs = [float(np.sum(((fine + u - smooth @ u) * on) ** 2)) for u in uniform]
    return int(np.argmin(costs))


def equivalent_process(process: np.ndarray, share: np.ndarray) -> np.ndarray:
    """The uniform pass that removes what each scheduled pass did: (F, Rs, Ms) with Rs / Ms scaled.

    The round's schedule may give a zone less than its decision maker's pass would have removed
    at the uniform feed (``share`` < 1: the region's common share, the room to shape). The
    decision maker is shown the pass it effectively got, so that its own removal estimate is
    not biased by what the schedule changed: removal scales as Rs / Ms, so the feed is raised
    by 1 / share, and what the feed range cannot take is taken by the spindle speed.

    Args:
        process: (F, Rs, Ms) per zone, (N, 3).
        share: Realised intensity relative to the uniform pass, (N,).

    Returns:
        (F, Rs, Ms) per zone, (N, 3), within the action ranges.
    """
    out = np.array(process, dtype=float)
    r = np.maximum(np.asarray(share, dtype=float), 1e-6)
    feed = np.clip(out[:, 2] / r, *FEED_RANGE_MM_S)
    out[:, 1] = np.clip(out[:, 1] * r * feed / out[:, 2], *SPINDLE_RANGE_RPM)
    out[:, 2] = feed
    return out


class RegionRun:
    """The rounds over one region of an episode (``cell.episode.Episode`` runs the passes)."""

    def __init__(self, episode, rp: RegionPlan):
        """Gauge the region's zones and bind its decision maker.

        Args:
            episode: The running episode (its cell, paper, bridge, recording).
            rp: The region's plan.
        """
        self.ep, self.rp = episode, rp
        self.region = rp.spec
        self.zones = [episode.plan.zones[i] for i in rp.zones]
        n = len(self.zones)
        self.exponent = episode.bridge.catalogue.pressure_exponent(self.region.coating, self.region.grit)
        self.dm = episode.bridge.maker(self.region, n)
        field = episode.field
        self.rows = np.full(len(field.vertices_mm), -1)
        self.rows[rp.vertices] = np.arange(len(rp.vertices))
        self.zone_of = np.searchsorted(np.array([z.label for z in self.zones]), field.zone[rp.vertices])
        self.gauge_rows = [self.rows[z.gauge] for z in self.zones]
        self.gauge_uv = episode.plan.uv_mm[np.concatenate([z.gauge for z in self.zones])]
        self.readings = [episode.read_gauge(z) for z in self.zones]
        self.meas = np.array([r.mean() for r in self.readings])
        self.filters = [PointFilter(r, episode.cfg.gauge_sigma_mm) for r in self.readings]
        self.smooth = smoothing_operator(rp.uv_mm, RIPPLE_SIGMA * self.zones[0].path.spacing_mm)
        self.fine = np.zeros(len(rp.vertices))  # planned fine-scale residual the gauge cannot see [mm]
        self.estimate = [r.copy() for r in self.readings]
        self.ma = np.full(n, episode.bridge.nominal_rate(self.region, episode.paper))
        self.capability = episode.capability(self.region)
        self.done = np.zeros(n, bool)
        self.phases = [v[0] for v in self.zones[0].variants]

    def run(self) -> int:
        """Rounds until every zone is finished or the pass limit; returns the passes made."""
        made = 0
        for k in range(self.ep.cfg.max_passes):
            made += self.round(k)
            if self.done.all():
                break
        return made

    def round(self, k: int) -> int:
        """One round: every active zone's pass, then the gauge; returns the passes made."""
        ep, cfg, region, n = self.ep, self.ep.cfg, self.region, len(self.zones)
        changed = ep.change_paper_if_worn(self.zones[int(np.argmin(self.done))])
        capability = ep.capability(region)
        self.ma *= capability / self.capability
        self.capability = capability
        actions = self.dm.act(ep.bridge.observation(region, self.meas, self.ma))
        process = action_to_process(actions)
        active = np.flatnonzero(~self.done)
        depth = np.array([ep.bridge.predicted_depth(region, self.ma[i], process[i]) for i in range(n)])
        passes = self._phase_and_schedule(active, process, depth, k % 2 == 1)
        dwell, target = self._schedule(passes, active, process, depth)
        resolved = cfg.feed_mode == "resolved"
        share, buffered = np.ones(n), []  # realised intensity relative to the uniform pass, per zone
        planned = np.zeros(len(self.rp.vertices))  # the round's planned removal over the region
        for j in range(len(passes)) if k % 2 == 0 else range(len(passes) - 1, -1, -1):
            i, path, q, chords = passes[j]
            changed |= ep.change_paper_if_worn(self.zones[i])
            shape = chord_commands(path, chords, dwell[j], process[i]) if resolved else None
            tp, log = ep.run_pass(self.zones[i], process[i], path, q, self.ma[i], chords, shape, self.capability)
            got = realised_dwell(chords, ep.on_chord, tp, process[i], shape[1], path) if resolved else dwell[j]
            rows, removal = self.gauge_rows[i], chords.columns @ got
            planned += removal
            share[i] = float(removal[rows].mean()) / max(float(chords.columns[rows].sum(axis=1).mean()), 1e-12)
            buffered.append(ep.pass_record(self.zones[i], k, process[i], tp, log))
            ep.pending = (buffered, self.meas.copy(), self.zones)
        residual = planned - target
        self.fine += residual - self.smooth @ residual
        before = self.meas.copy()
        for i in active:
            self.readings[i] = ep.read_gauge(self.zones[i])
            self.meas[i] = self.readings[i].mean()
            self.estimate[i] = self.filters[i].step(self.readings[i], planned[self.gauge_rows[i]])
        ep.flush(buffered, before, self.meas, self.zones)
        removed = before - self.meas
        ended = np.zeros(n, bool)
        for i in active:
            # the removal as if the pass had run at the uniform feed, which Ma is defined for
            self.ma[i] = ep.bridge.updated_rate(region, self.ma[i], removed[i] / max(share[i], 1e-6), process[i])
            in_band, over = ep.finished(region, self.readings[i])
            ended[i] = in_band or over
            if over:
                ep.rec.event("overground", ep.t_cell, self.zones[i].label, ep.overground_text(region, self.readings[i]))
        truncated = changed or ep.paper.usage_s > cfg.paper_usage_limit_s or k == cfg.max_passes - 1
        next_obs = ep.bridge.observation(region, self.meas, self.ma)
        ran = process_to_action(equivalent_process(process, share)).astype(np.float32)
        self.dm.observe(ran, next_obs, ended, np.full(n, truncated) & ~self.done, {"final_obs": next_obs})
        self.done |= ended
        ep.advance_bar(len(active), region.name, int((~self.done).sum()))
        return len(active)

    def _phase_and_schedule(self, active, process, depth, backwards: bool) -> list:
        """The round's passes at the raster phase whose line ripple best cancels what is left.

        For every planned phase, the uniform passes' fine-scale part (what differs from their own
        smoothed map: the ripple of one and two line spacings), scaled to the round's depth, is
        added to the fine-scale residual the earlier rounds were planned to leave; the phase with
        the smallest sum over the active zones wins. With the feed uniform this also works, since
        it only moves the lines.
        """
        on = np.isin(self.zone_of, active)
        options = [self._passes(active, process, depth, backwards, p) for p in range(len(self.phases))]
        uniform = [sum(p[3].columns @ np.ones(p[3].columns.shape[1]) for p in passes) for passes in options]
        return options[best_phase(self.fine, uniform, self.smooth, on)]

    def _passes(self, active, process, depth, backwards: bool, phase: int) -> list:
        """Each active zone's pass of the round: (zone position, path, q, chords with their columns)."""
        ep, out = self.ep, []
        for i in active:
            _, path, q = self.zones[i].variants[phase]
            if backwards:
                path, q = reversed_path(path), q[::-1]
            f, rs, ms = (float(x) for x in process[i])
            unit = float(np.asarray(ep.plan.zone_model.depth_mm(1.0, f, rs, ms, self.exponent)).ravel()[0])
            table = pass_table(f, rs, ms, self.exponent, ep.disc)
            chords = zone_chords(path, ep.field, table, depth[i] / unit, self.rows, len(self.rp.vertices))
            out.append((i, path, q, chords))
        return out

    def _schedule(self, passes, active, process, depth) -> tuple[list[np.ndarray], np.ndarray]:
        """The round's relative intensity per chord of every active zone, and its wanted removal map.

        The map is the round's share of the excess (cell.dwell_round.round_map), less what the
        earlier rounds' schedules were planned to leave on the scale of the raster lines (the
        part of their planned removal that differs from their aim by ripple of one and two line
        spacings): the gauge grid cannot see it, so the plan keeps account of it and takes it
        back where the line-by-line dwell can. The map returned is the share of the excess alone,
        against which the round's planned removal is accounted.
        """
        cfg, region = self.ep.cfg, self.region
        excess = interpolate(self.gauge_uv, np.concatenate(self.estimate), self.rp.uv_mm, cfg.gauge_interpolation)
        excess -= region.target_mm + AIM_MM
        e_zone = np.array([r.mean() - region.target_mm - AIM_MM for r in self.estimate])
        chords = [p[3] for p in passes]
        target, wclass, share = round_map(chords, process[active], excess, self.zone_of, active, depth, e_zone)
        aim = target
        if cfg.feed_mode == "resolved":  # take back the fine-scale ridges earlier rounds were planned to leave
            aim = np.where(wclass == 1.0, np.maximum(target - self.fine, 0.0), target)
        weights = self.ep.field.areas_mm2[self.rp.vertices] * wclass
        over = 1.0 + OVER_WEIGHT * share**2  # the nearer the band, the less a point may lose too much
        return schedule(chords, process[active], aim, weights, cfg.feed_mode == "resolved", over), target


__all__ = ["RegionRun", "best_phase", "equivalent_process"]
