"""One coated region ground in rounds: decisions, the round's feed schedule, the gauge and the stop rule.

Every zone not yet finished gets one pass per round. One decision maker acts for all of the
region's zones at once (env i is zone i), from what the gauge read and the removal rate Ma the
cell has observed. The round's position-resolved schedule is solved for all active zones
together (cell.dwell_round). Rounds alternate the pass direction and take the raster phase that
cancels the line-spacing ripple of the rounds before. After the round every active zone is
gauged, its Ma updated from the measured removal, and the stop rule applied.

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
from models.gauge_map import interpolate
from models.zone_pass import ripple_harmonics
from policy.zone_dynamics import action_to_process


def phasors(phase: float) -> np.ndarray:
    """exp(2 pi i h phase) of the ripple harmonics h = 1, 2 of a raster shifted by ``phase`` spacings."""
    return np.exp(2j * np.pi * np.array([1.0, 2.0]) * phase)


def best_phase(phases: list[float], ripple: np.ndarray, pass_ripple: np.ndarray) -> int:
    """Index of the raster phase whose ripple best cancels the ripple of the rounds so far.

    A pass of depth d at force F leaves a ripple with the line spacing s as period, whose
    harmonics h = 1, 2 are the phasors ``d c_h(F) exp(2 pi i h phase)``
    (models.zone_pass.ripple_harmonics: a few % of d, largest at low force, of opposite sign at
    low and high force). The phase taken brings the accumulated phasors nearest zero; with four
    phases a quarter spacing apart both harmonics can be cancelled.

    Args:
        phases: The planned raster phases [line spacings].
        ripple: Accumulated phasors of the rounds so far, (2,) complex [mm].
        pass_ripple: Mean d c_h(F) of the coming round, (2,) [mm].
    """
    cost = [float(np.sum(np.abs(ripple + pass_ripple * phasors(ph)) ** 2)) for ph in phases]
    return int(np.argmin(cost))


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
        self.ma = np.full(n, episode.bridge.nominal_rate(self.region, episode.paper))
        self.capability = episode.capability(self.region)
        self.done = np.zeros(n, bool)
        self.ripple = np.zeros(2, complex)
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
        spacing = self.zones[0].path.spacing_mm
        c_h = np.mean([depth[i] * ripple_harmonics(process[i, 0], self.exponent, spacing) for i in active], axis=0)
        phase = best_phase(self.phases, self.ripple, c_h)
        passes = self._passes(active, process, depth, k % 2 == 1, phase)
        dwell = self._schedule(passes, active, process, depth)
        resolved = cfg.feed_mode == "resolved"
        planned, buffered = np.ones(n), []
        for j in range(len(passes)) if k % 2 == 0 else range(len(passes) - 1, -1, -1):
            i, path, q, chords = passes[j]
            changed |= ep.change_paper_if_worn(self.zones[i])
            shape = chord_commands(path, chords, dwell[j], process[i]) if resolved else None
            tp, log = ep.run_pass(self.zones[i], process[i], path, q, self.ma[i], chords, shape, self.capability)
            got = realised_dwell(chords, ep.on_chord, tp, process[i], shape[1], path) if resolved else dwell[j]
            planned[i] = max(float((chords.columns @ got)[self.gauge_rows[i]].mean()), 1e-9)
            buffered.append(ep.pass_record(self.zones[i], k, process[i], tp, log))
            ep.pending = (buffered, self.meas.copy(), self.zones)
        before = self.meas.copy()
        for i in active:
            self.readings[i] = ep.read_gauge(self.zones[i])
            self.meas[i] = self.readings[i].mean()
        ep.flush(buffered, before, self.meas, self.zones)
        removed = before - self.meas
        scale = float(np.mean(removed[active])) / max(float(np.mean(depth[active])), 1e-9)
        self.ripple += scale * c_h * phasors(self.phases[phase])
        ended = np.zeros(n, bool)
        for i in active:
            # the removal as if the pass had run at the uniform feed, which Ma is defined for
            self.ma[i] = ep.bridge.updated_rate(region, self.ma[i], removed[i] * depth[i] / planned[i], process[i])
            in_band, over = ep.finished(region, self.readings[i])
            ended[i] = in_band or over
            if over:
                ep.rec.event("overground", ep.t_cell, self.zones[i].label, ep.overground_text(region, self.readings[i]))
        truncated = changed or ep.paper.usage_s > cfg.paper_usage_limit_s or k == cfg.max_passes - 1
        next_obs = ep.bridge.observation(region, self.meas, self.ma)
        self.dm.observe(actions, next_obs, ended, np.full(n, truncated) & ~self.done, {"final_obs": next_obs})
        self.done |= ended
        ep.advance_bar(len(active), region.name, int((~self.done).sum()))
        return len(active)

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

    def _schedule(self, passes, active, process, depth) -> list[np.ndarray]:
        """The round's relative intensity per chord of every active zone (cell.dwell_round)."""
        cfg, region = self.ep.cfg, self.region
        excess = interpolate(self.gauge_uv, np.concatenate(self.readings), self.rp.uv_mm, cfg.gauge_interpolation)
        excess -= region.target_mm + AIM_MM
        e_zone = np.array([r.mean() - region.target_mm - AIM_MM for r in self.readings])
        chords = [p[3] for p in passes]
        target, wclass, _ = round_map(chords, process[active], excess, self.zone_of, active, depth, e_zone)
        weights = self.ep.field.areas_mm2[self.rp.vertices] * wclass
        return schedule(chords, process[active], target, weights, cfg.feed_mode == "resolved")


__all__ = ["RegionRun", "best_phase", "phasors"]
