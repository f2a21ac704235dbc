"""One coated region ground in rounds: decisions, the round's feed schedule, the gauge and the stop rule.

Every zone not yet finished gets one pass per round. One decision maker acts for all of the
region's zones at once (env i is zone i), each zone seen in the zone MDP's state
(cell.decision_bridge.ZoneView: its filtered gauge points, the paper's usage, the passes so
far) and at the removal rate Ma the cell has observed, pooled over the region's zones (they
share the coat, the paper and its hidden factor, so one rate scales every zone's pass in the
schedule alike). The round's
position-resolved schedule is solved for all active zones together (cell.dwell_round) on the
region's map (models.region_map: predicted from every pass's planned removal, corrected by the
filtered gauge readings), which also keeps the line ripple the 20 mm gauge grid cannot see:
every round takes the raster phase whose lines best take it off, and the schedule takes back
what the line-by-line dwell can. Rounds alternate the pass direction. After the round every
active zone is gauged, the map updated, Ma updated from the measured removal, and the stop
rule applied.

Sandpaper. The paper is changed before a pass once its usage exceeds the limit, but not while a
region is finishing (every zone's excess within FINISH_EXCESS_MM, up to 1.5 times the limit);
a region entering its finish on a paper that would not last it gets a fresh one first.
Every pass of a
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
from models.gauge_map import planning_points, smoothing_operator
from models.process import FEED_RANGE_MM_S, SPINDLE_RANGE_RPM
from models.region_map import RegionMap
from policy.zone_dynamics import action_to_process, process_to_action

FINISH_EXCESS_MM = 0.15
"""Largest zone excess at which a region counts as finishing: its paper is then not changed
(over its usage limit if need be), so the last passes run on a paper whose rate the rounds
before have measured instead of a fresh one's first guess [mm]."""
FINISH_USAGE_SHARE = 1.5
"""A finishing region keeps its paper up to this share of the usage limit [-]."""
FINISH_ROUNDS = 3
"""Rounds a finish is expected to take: a region entering its finish on a paper that would pass
FINISH_USAGE_SHARE of the limit within them, at the last round's usage, gets a fresh paper then,
whose rate its first finishing round measures, instead of one within the finish."""
OVER_WEIGHT = 9.0
"""Extra weight of over-removed points in the round's fit at the share 1 (the last pass) [-]."""
LAND_FLOOR_MM = 0.02
"""Lowest mean residual above target a round plans a zone down to [mm]. The decision maker
finishes a zone on its lowest gauge point, and may aim the mean below the band's middle to do
so; the map between the gauge points holds vertices lower than the gauge sees (up to 10-20 um
below the interpolation on an uneven coat), so a round's depth is capped at the zone's map
excess down to this floor: 5 um below the band's middle. What is not removed shows as a share
below 1 (``equivalent_process``)."""
MIN_DEPTH_MM = 0.003
"""Smallest depth a round plans for an active zone [mm] (one whose mean already lies at the floor
but whose high points still lie above the band: the schedule takes those)."""
RIPPLE_SIGMA = 0.6
"""Width of the smoothing that separates the ripple of the raster lines from the map, in line spacings."""
PLANNING_CELL_MM = 1.0
"""The region's map and feed schedule are kept at no more than one point per square of this side
[mm] (models.gauge_map.planning_points): every vertex of a mesh with 2 mm spacing such as the
generated default, a fifth of a 1M-vertex scan's, whose planning would otherwise grow with the
square of its density."""


def best_phase(fine: np.ndarray, uniform: list[np.ndarray], smooth, on: np.ndarray) -> int:
    """Index of the raster phase whose line ripple best cancels the fine-scale residual so far.

    Args:
        fine: Fine-scale removal the earlier passes left in excess [mm], (N,) (where the part is
            lower than its smooth trend, positive).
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
        bridge = episode.bridge
        self.exponent = bridge.catalogue.pressure_exponent(self.region.coating, self.region.grit)
        field = episode.field
        at = np.full(len(field.vertices_mm), -1)
        at[rp.vertices] = np.arange(len(rp.vertices))
        gauged = at[np.concatenate([z.gauge for z in self.zones])]
        kept, self.areas = planning_points(rp.uv_mm, field.areas_mm2[rp.vertices], PLANNING_CELL_MM, gauged)
        self.vertices, self.uv = rp.vertices[kept], rp.uv_mm[kept]
        """The region's planning points: field vertices (P,) and their surface coordinates [mm] (P, 2)."""
        self.rows = np.full(len(field.vertices_mm), -1)
        self.rows[self.vertices] = np.arange(len(self.vertices))
        self.zone_of = np.searchsorted(np.array([z.label for z in self.zones]), field.zone[self.vertices])
        self.gauge_rows = [self.rows[z.gauge] for z in self.zones]
        self.readings = [episode.read_gauge(z) for z in self.zones]
        self.meas = np.array([r.mean() for r in self.readings])
        self.dm = bridge.maker(self.region, n, min(len(r) for r in self.readings))
        self.ma = np.full(n, bridge.nominal_rate(self.region, episode.paper))
        self.views = [bridge.start_zone(self.region, r, ma=self.ma[i], zones=n) for i, r in enumerate(self.readings)]
        """Each zone's decision state (cell.decision_bridge.ZoneView: the zone MDP's, from its readings)."""
        groups = np.concatenate([np.full(len(z.gauge), i) for i, z in enumerate(self.zones)])
        cfg = episode.cfg
        self.map = RegionMap(
            self.uv,
            np.concatenate(self.gauge_rows),
            np.concatenate(self.readings),
            groups,
            cfg.gauge_sigma_mm,
            cfg.gauge_interpolation,
        )
        self.smooth = smoothing_operator(self.uv, RIPPLE_SIGMA * self.zones[0].path.spacing_mm)
        self.capability = episode.capability(self.region)
        self.done = np.zeros(n, bool)
        self.finishing = False
        """Whether the region has entered its finish (every zone's excess within FINISH_EXCESS_MM)."""
        self.round_usage_s = 0.0
        """Paper usage of the last round [s]."""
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
        first = self.zones[int(np.argmin(self.done))]
        finishing = float(self._zone_excess()[~self.done].max()) <= FINISH_EXCESS_MM
        keep = FINISH_USAGE_SHARE * cfg.paper_usage_limit_s
        changed = False
        if finishing and not self.finishing and ep.paper.usage_s + FINISH_ROUNDS * self.round_usage_s > keep:
            ep.change_paper(first, "a fresh paper for the finish (the worn one would not last it)")
            changed = True
        self.finishing |= finishing
        finishing &= ep.paper.usage_s <= keep
        changed |= not finishing and ep.change_paper_if_worn(first)
        capability = ep.capability(region)
        self.ma *= capability / self.capability
        self.capability = capability
        paper_before = ep.paper
        actions = self.dm.act(self._observe())
        process = action_to_process(actions)
        active = np.flatnonzero(~self.done)
        depth = np.array([ep.bridge.predicted_depth(region, self.ma[i], process[i]) for i in range(n)])
        depth = np.minimum(depth, np.maximum(self._zone_excess() + AIM_MM - LAND_FLOOR_MM, MIN_DEPTH_MM))
        passes = self._phase_and_schedule(active, process, depth, k % 2 == 1)
        dwell = self._schedule(passes, active, process, depth)
        resolved = cfg.feed_mode == "resolved"
        uniform, buffered, removals, used = np.ones(n), [], [], 0.0  # each zone's uniform pass at its points [mm]
        for j in range(len(passes)) if k % 2 == 0 else range(len(passes) - 1, -1, -1):
            i, path, q, chords = passes[j]
            changed |= not finishing and ep.change_paper_if_worn(self.zones[i])
            shape = chord_commands(path, chords, dwell[j], process[i]) if resolved else None
            usage = ep.paper.usage_s
            tp, log = ep.run_pass(self.zones[i], process[i], path, q, self.ma[i], chords, shape, self.capability)
            used += ep.paper.usage_s - usage
            got = realised_dwell(chords, ep.on_chord, tp, process[i], ep.intensity, path)
            removals.append((i, chords.columns @ got))
            uniform[i] = max(float(chords.columns[self.gauge_rows[i]].sum(axis=1).mean()), 1e-12)
            buffered.append(ep.pass_record(self.zones[i], k, process[i], tp, log))
            ep.pending = (buffered, self.meas.copy(), self.zones)
        # what each zone's points were planned to lose (its own pass and its neighbours'), relative to
        # its own pass at the uniform feed: the intensity the zone effectively got
        planned = sum((r for _, r in removals), np.zeros(len(self.vertices)))
        share = np.array([planned[rows].mean() for rows in self.gauge_rows]) / uniform
        before = self.meas.copy()
        for i in active:
            self.readings[i] = ep.read_gauge(self.zones[i])
            self.meas[i] = self.readings[i].mean()
        self.map.step(removals, {i: self.readings[i] for i in active})
        ep.flush(buffered, before, self.meas, self.zones)
        # each zone's state takes its readings, with the removal planned at its points relative to the
        # pass's mean (its own pass and its neighbours') and the share of its uniform pass it got;
        # then one removal rate for the region (one coat, one paper, one hidden factor): the zones'
        # rates, each read as if its pass had run at the uniform feed, pooled by gauge points
        for i in active:
            rel = planned[self.gauge_rows[i]] / max(float(planned[self.gauge_rows[i]].mean()), 1e-12)
            self.views[i].after_pass(self.readings[i], process[i], paper_before, ep.paper, rel, share[i])
        points = np.array([len(self.readings[i]) for i in active], dtype=float)
        self.ma[:] = float(np.dot(points, [self.views[i].ma for i in active]) / points.sum())
        self.round_usage_s = used
        ended = np.zeros(n, bool)
        for i in active:
            end = ep.finished(region, self.readings[i])
            ended[i] = end.done
            if end.over:
                ep.rec.event("overground", ep.t_cell, self.zones[i].label, ep.overground_text(region, self.readings[i]))
            if end.held:
                ep.rec.event("held", ep.t_cell, self.zones[i].label, ep.held_text(region, self.readings[i]))
        truncated = changed or ep.paper.usage_s > cfg.paper_usage_limit_s or k == cfg.max_passes - 1
        next_obs = self._observe()
        ran = process_to_action(equivalent_process(process, share)).astype(np.float32)
        self.dm.observe(ran, next_obs, ended, np.full(n, truncated) & ~self.done, {"final_obs": next_obs})
        self.done |= ended
        ep.advance_bar(len(active), region.name, int((~self.done).sum()))
        return len(active)

    def _observe(self) -> np.ndarray:
        """The decision maker's observations of the region's zones, (n, obs_dim), at the pooled Ma."""
        for view, ma in zip(self.views, self.ma):
            view.ma = float(ma)
        return np.concatenate([view.observe(self.ep.paper.usage_s) for view in self.views])

    def _phase_and_schedule(self, active, process, depth, backwards: bool) -> list:
        """The round's passes at the raster phase whose line ripple best takes off the map's ridges.

        The map keeps each earlier pass's planned line ripple (models.region_map), which the
        gauge grid cannot see. For every planned phase the uniform passes' fine-scale part (what
        differs from their own smoothed map: ripple of one and two line spacings), scaled to the
        share of the excess the round is expected to remove, is set against the map's fine-scale
        part; the phase that leaves the least over the active zones wins. With the feed uniform
        this also works, since it only moves the lines.
        """
        on = np.isin(self.zone_of, active)
        e_zone = self._zone_excess()
        asked = np.array([depth[i] / e_zone[i] if e_zone[i] > 1e-9 else 1.0 for i in active])
        share = min(1.0, float(asked.min()))
        options = [self._passes(active, process, depth, backwards, p) for p in range(len(self.phases))]
        uniform = [
            sum((share / f) * (p[3].columns @ np.ones(p[3].columns.shape[1])) for p, f in zip(passes, asked))
            for passes in options
        ]
        ridges = self.smooth @ self.map.values - self.map.values  # where the map lies below its trend
        return options[best_phase(ridges, uniform, self.smooth, on)]

    def _zone_excess(self) -> np.ndarray:
        """Each zone's mean excess over the band's middle at its gauge points, from the map [mm]."""
        level = self.region.target_mm + AIM_MM
        return np.array([self.map.at_gauge(i).mean() - level for i in range(len(self.zones))])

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
            chords = zone_chords(path, ep.field, table, depth[i] / unit, self.rows, len(self.vertices))
            out.append((i, path, q, chords))
        return out

    def _schedule(self, passes, active, process, depth) -> list[np.ndarray]:
        """The round's relative intensity per chord of every active zone (cell.dwell_round).

        The wanted map is the round's share of the excess in the region's map, whose fine scale
        holds the ridges the earlier passes were planned to leave: the fit takes them back where
        the line-by-line dwell can.
        """
        cfg, region = self.ep.cfg, self.region
        excess = self.map.values - (region.target_mm + AIM_MM)
        chords = [p[3] for p in passes]
        zone_excess = self._zone_excess()
        target, wclass, share = round_map(chords, process[active], excess, self.zone_of, active, depth, zone_excess)
        weights = self.areas * wclass
        over = 1.0 + OVER_WEIGHT * share**2  # the nearer the band, the less a point may lose too much
        return schedule(chords, process[active], target, weights, cfg.feed_mode == "resolved", over)


__all__ = ["RegionRun", "best_phase", "equivalent_process"]
