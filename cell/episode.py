"""Full-cell episodes: gauge, zone, plan, then grind region by region in rounds with the decision maker.

The run, as a cell would do it:
  1. the cabin section is generated and its coated regions sprayed (uneven, seeded); each
     region gets its hidden removal factor (the task's truth, never shown to the decision maker);
  2. every region is gauged on its grid, the readings interpolated over it, and it is cut into
     zones: strips of whole raster lines of near-equal excess (cell.episode_plan);
  3. every zone's raster pass is planned and solved with mink, and the whole plan is checked
     (the coat against the cell's limits, reach, joint limits, manipulability) before anything
     moves;
  4. region by region, in rounds: every zone not yet finished gets one pass per round. The
     decision maker (one per region, acting on all its zones at once) chooses (F, Rs, Ms) per
     zone from what the gauge read; the round's position-resolved feed schedule is solved for
     all active zones together (cell.dwell_round: each zone's points lose the same share of
     their excess, and finished neighbours are spared); every pass takes the raster phase that
     cancels the line-spacing ripple of the rounds before and runs forwards and backwards in
     turn; it is timed with ruckig, its spindle speed trimmed along it by the paper's predicted
     capability (cell.wear_trim), and run in the MuJoCo cell with the force and spindle loops,
     the per-vertex field updated from the simulated contact. After the round the zones are
     gauged again; a zone is finished when the stop rule is met (every reading in band or one
     below target; or the measured mean in band) or at the pass limit; the paper is changed
     before a round once its usage exceeds the limit;
  5. the recording, the per-zone summary (Markdown), the whole-surface summary (summary.json:
     area-weighted figures over every coated vertex beside the gauge figures) and the plots
     are written and their paths printed.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from cell.decision_bridge import DecisionBridge
from cell.dwell_round import (
    chord_commands,
    pass_table,
    realised_dwell,
    round_map,
    sample_chords,
    schedule,
    zone_chords,
)
from cell.episode_config import EpisodeConfig
from cell.episode_plan import AIM_MM, PlannedZone, RegionPlan, plan_episode
from cell.loop import CellLoop, controller_model
from cell.plant import CellPlant
from cell.recording import Recording, load_recording
from cell.removal_hook import RemovalInLoop
from cell.scene import SceneConfig, build_scene
from cell.summary import format_summary, plot_deviations, plot_thickness_maps, zone_summary
from cell.surface_summary import finish_recording, write_summary_json
from cell.wear_trim import spindle_trim
from controllers.raster import reversed_path
from controllers.timing import TimingConfig, time_path
from models.field import ThicknessField
from models.footprint import DiscGeometry
from models.gauge import measure
from models.gauge_map import interpolate
from models.process import BAND_MM, SPINDLE_RANGE_RPM
from models.sandpaper import SandpaperState, work_for_usage_kj
from models.zone_pass import ripple_harmonics
from policy.zone_dynamics import action_to_process


@dataclass(frozen=True)
class EpisodeResult:
    """Files and figures of a finished episode."""

    recording: Path
    summary: Path
    plots: tuple[Path, ...]
    rows: list
    summary_json: Path | None = None


class LiveTap:
    """Wraps the removal hook so that the live viewer gets the state every control step.

    LiveViewer.update only stores references (well under a microsecond); its own thread hands
    the newest state at a capped rate to a separate process that pushes it to the browser, so
    the simulation is not held up by the viewer or the browser.
    """

    def __init__(self, hook: RemovalInLoop, live, field: ThicknessField, process: dict):
        self.hook, self.live, self.field, self.process = hook, live, field, process

    def observe(self, plant: CellPlant) -> None:
        """Removal of this control step, then hand the state over."""
        self.hook.observe(plant)
        self.live.update(self.field.thickness_mm, plant.q_arm, self.process, self.hook.paper, plant.data.time)


class Episode:
    """One full-cell episode; ``run()`` does it and writes the outputs."""

    def __init__(self, config: EpisodeConfig, progress: bool = True, live=None):
        """Build the cell, spray the part and plan every zone (raises before any motion).

        Args:
            config: Episode settings.
            progress: Show a progress bar.
            live: A ``cell.viewer.LiveViewer`` fed every control step, or None.
        """
        self.t_start = time.perf_counter()  # the episode's wall time counts from here (summary.json)
        self.cfg = config.validate()
        self.progress = progress
        self.live = live
        self.rng = np.random.default_rng(self.cfg.seed)
        scene_cfg = replace(SceneConfig(), min_vertices=self.cfg.cabin_vertices, apex_m=tuple(self.cfg.cabin_apex_m))
        self.scene = build_scene(scene_cfg)
        self.robot = controller_model()
        self.disc = DiscGeometry()
        self.plan = plan_episode(self.scene, self.robot, self.cfg, self.rng)
        self.field: ThicknessField = self.plan.field

    def run(self) -> EpisodeResult:
        """Grind every region; write recording, summary and plots; return their paths."""
        cfg, plan = self.cfg, self.plan
        self.plant = CellPlant(self.scene)
        self.plant.reset(plan.q_home)
        self.rec = self._new_recording()
        self.bridge = DecisionBridge(cfg.decision, plan.zone_model, cfg.gauge_sigma_mm)
        self.timing = TimingConfig(control_dt_s=self.plant.dt)
        self.decimate = max(1, round(1.0 / (cfg.signal_rate_hz * self.plant.dt)))
        self.paper, self.changes, self.t_cell = None, 0, 0.0
        self.bar = tqdm(total=len(plan.zones) * cfg.max_passes, desc="episode", unit="pass", disable=not self.progress)
        for rp in plan.regions:
            first = plan.zones[rp.zones[0]]
            if self.paper is None or self.paper.grit != rp.spec.grit:
                self._change_paper(first, f"P{rp.spec.grit} fitted for region {rp.spec.name}")
            self._grind_region(rp)
        self.bar.close()
        for ev in self.field.events:
            self.rec.event("substrate", self.t_cell, -1, f"{len(ev.vertices)} vertices ground to the substrate")
        return self._write(self.rec)

    def _change_paper(self, z: PlannedZone, why: str) -> None:
        self.paper = self._fresh_paper(z.region.grit)
        self.changes += 1
        self.rec.event("sandpaper_change", self.t_cell, z.label, why)

    def _grind_region(self, rp: RegionPlan) -> None:
        """Rounds over a region's zones until each meets the stop rule or the pass limit."""
        cfg, bridge, field = self.cfg, self.bridge, self.field
        region, zones = rp.spec, [self.plan.zones[i] for i in rp.zones]
        n = len(zones)
        cat = bridge.catalogue
        exponent = cat.pressure_exponent(region.coating, region.grit)
        dm = bridge.maker(region, n)
        rows = np.full(len(field.vertices_mm), -1)
        rows[rp.vertices] = np.arange(len(rp.vertices))
        zone_of = np.searchsorted(np.array([z.label for z in zones]), field.zone[rp.vertices])
        gauge_rows = [rows[z.gauge] for z in zones]
        gauge_uv = self.plan.uv_mm[np.concatenate([z.gauge for z in zones])]
        readings = [self.read_gauge(z) for z in zones]
        meas = np.array([r.mean() for r in readings])
        ma = np.full(n, bridge.nominal_rate(region, self.paper))
        done = np.zeros(n, bool)
        ripple = np.zeros(2, complex)
        phases = [v[0] for v in zones[0].variants]
        spacing = zones[0].path.spacing_mm
        made = 0
        for k in range(cfg.max_passes):
            if self.paper.usage_s > cfg.paper_usage_limit_s:
                self._change_paper(zones[int(np.argmin(done))], f"usage limit {cfg.paper_usage_limit_s:g} s")
                ma[:] = bridge.nominal_rate(region, self.paper)
            actions = dm.act(bridge.observation(region, meas, ma))
            process = action_to_process(actions)
            active = np.flatnonzero(~done)
            depth = np.array([bridge.predicted_depth(region, ma[i], process[i]) for i in range(n)])
            c_h = np.mean([depth[i] * ripple_harmonics(process[i, 0], exponent, spacing) for i in active], axis=0)
            phase_i = self._phase(phases, ripple, c_h)
            passes = self._plan_round(zones, active, process, depth, k % 2 == 1, phase_i, exponent, rows, rp)
            excess = interpolate(gauge_uv, np.concatenate(readings), rp.uv_mm, cfg.gauge_interpolation)
            excess -= region.target_mm + AIM_MM
            e_zone = np.array([r.mean() - region.target_mm - AIM_MM for r in readings])
            resolved = cfg.feed_mode == "resolved"
            chords = [p[3] for p in passes]
            target, wclass, _ = round_map(chords, process[active], excess, zone_of, active, depth, e_zone)
            weights = field.areas_mm2[rp.vertices] * wclass
            dwell = schedule(chords, process[active], target, weights, resolved)
            order = range(len(passes)) if k % 2 == 0 else range(len(passes) - 1, -1, -1)
            planned, buffered = np.ones(n), []
            for j in order:
                i, path, q, chords = passes[j]
                shape = chord_commands(path, chords, dwell[j], process[i]) if resolved else None
                tp, log = self._run_pass(zones[i], process[i], path, q, ma[i], chords, shape)
                got = realised_dwell(chords, self._on_chord, tp, process[i], shape[1], path) if resolved else dwell[j]
                planned[i] = max(float((chords.columns @ got)[gauge_rows[i]].mean()), 1e-9)
                buffered.append(self._pass_record(zones[i], k, process[i], tp, log))
            before = meas.copy()
            for i in active:
                readings[i] = self.read_gauge(zones[i])
                meas[i] = readings[i].mean()
            self._flush(buffered, before, meas, zones)
            ripple += float(np.mean(before[active] - meas[active])) * c_h / max(np.mean(depth[active]), 1e-9) * _phasors(phases[phase_i])
            finished, over = np.zeros(n, bool), np.zeros(n, bool)
            for i in active:
                removed = (before[i] - meas[i]) * depth[i] / planned[i]  # as if at the uniform feed
                ma[i] = bridge.updated_rate(region, ma[i], removed, process[i])
                finished[i], over[i] = self.finished(region, readings[i])
                if over[i]:
                    self.rec.event("overground", self.t_cell, zones[i].label, self._overground_text(region, readings[i]))
            last = k == cfg.max_passes - 1 or self.paper.usage_s > cfg.paper_usage_limit_s
            next_obs = bridge.observation(region, meas, ma)
            ended = finished | over
            dm.observe(actions, next_obs, ended, np.full(n, last) & ~done, {"final_obs": next_obs})
            self.bar.update(len(active))
            made += len(active)
            self.bar.set_postfix(region=region.name, active=int((~(done | ended)).sum()))
            done |= ended
            if done.all():
                break
        self.bar.update(n * cfg.max_passes - made)

    def _plan_round(self, zones, active, process, depth, backwards, phase_i, exponent, rows, rp) -> list:
        """Each active zone's pass for this round: (zone index, path, q, chords with their columns)."""
        out = []
        disc = self.disc
        model = self.plan.zone_model
        for i in active:
            _, path, q = zones[i].variants[phase_i]
            if backwards:
                path, q = reversed_path(path), q[::-1]
            f, rs, ms = (float(x) for x in process[i])
            unit = float(np.asarray(model.depth_mm(1.0, f, rs, ms, exponent)).ravel()[0])
            table = pass_table(f, rs, ms, exponent, disc)
            out.append((i, path, q, zone_chords(path, self.field, table, depth[i] / unit, rows, len(rp.vertices))))
        return out

    @staticmethod
    def _phase(phases: list[float], ripple: np.ndarray, pass_ripple: np.ndarray) -> int:
        """Index of the raster phase whose ripple best cancels the ripple of the rounds so far.

        A pass of depth d at force F leaves a ripple with the line spacing s as period, whose
        harmonics h = 1, 2 are the phasors ``d c_h(F) exp(2 pi i h phase)``
        (models.zone_pass.ripple_harmonics: a few % of d, largest at low force, of opposite
        sign at low and high force). The phase taken brings the accumulated phasors nearest zero.

        Args:
            phases: The planned raster phases [line spacings].
            ripple: Accumulated phasors of the rounds so far, (2,) complex [mm].
            pass_ripple: Mean d c_h(F) of the coming round, (2,) [mm].
        """
        cost = [float(np.sum(np.abs(ripple + pass_ripple * _phasors(ph)) ** 2)) for ph in phases]
        return int(np.argmin(cost))

    def _run_pass(self, z: PlannedZone, process, path, q_path, ma: float, chords, shape):
        """Time and run one zone pass in the cell, removal in the loop; returns (timed path, log).

        ``shape`` is the position-resolved schedule (feed per waypoint, spindle share per chord;
        cell.dwell_round.chord_commands) or None for the uniform pass; the chord of every sample
        is kept in ``_on_chord``.
        """
        cfg, region, bridge = self.cfg, z.region, self.bridge
        cat = bridge.catalogue
        coating, sandpaper = cat.coating(region.coating), cat.sandpaper(region.grit)
        k_nom, exponent = cat.preston_k(region.coating, region.grit), cat.pressure_exponent(region.coating, region.grit)
        f, rs, ms = (float(x) for x in process)
        noise = max(1.0 + cfg.pass_cv * self.rng.standard_normal(), 0.05)
        hook = RemovalInLoop(
            self.scene, self.field, k_nom * z.k_factor * noise, exponent, paper=self.paper, sandpaper=sandpaper, coating=coating
        )
        tap = hook if self.live is None else LiveTap(hook, self.live, self.field, {"F_N": f, "Rs_rpm": rs, "Ms_mm_s": ms})
        loop = CellLoop(self.plant, self.robot, removal=tap)
        feeds = None if shape is None else shape[0]
        tp = time_path(
            path, q_path, ms, self.robot.velocity_limit, q_start=self.plant.q_arm.copy(), cfg=self.timing, point_feed_mm_s=feeds
        )
        loop.spindle.set_speed(rs)
        trim = np.ones(len(tp.t_s))
        if cfg.wear_trim:
            k_est = k_nom * ma / bridge.nominal_rate(region, self.paper)
            paper_model = (self.paper, sandpaper, coating)
            trim = spindle_trim(tp, process, *paper_model, k_est, exponent, self.plan.zone_model, hook.disc.radius_mm, hook.mu)
        if shape is not None:
            self._on_chord = sample_chords(path, chords, tp)
            trim = trim * np.where(self._on_chord >= 0, shape[1][np.maximum(self._on_chord, 0)], 1.0)
        trim = np.clip(trim, SPINDLE_RANGE_RPM[0] / rs, SPINDLE_RANGE_RPM[1] / rs)
        log = loop.run(tp.q, tp.dq, force_n=f, force_scale=tp.force_scale, spindle_scale=trim)
        self.paper = hook.paper
        self._pass_paper = (sandpaper, coating)
        return tp, log

    def _pass_record(self, z: PlannedZone, k: int, process, tp, log) -> dict:
        """One pass's recording data, kept until the round's gauge readings are in."""
        duration = float(tp.t_s[-1])
        f, rs, ms = (float(x) for x in process)
        sandpaper, coating = self._pass_paper
        row = {
            "zone": z.label,
            "pass_index": k,
            "force_n": f,
            "spindle_rpm": rs,
            "feed_mm_s": ms,
            "time_s": self.t_cell,
            "duration_s": duration,
            "paper_usage_s": self.paper.usage_s,
            "paper_capability": self.paper.capability(sandpaper, coating),
            "sandpaper_changes": self.changes,
        }
        self.changes = 0
        sl = slice(None, None, self.decimate)
        signals = {
            "time_s": self.t_cell + log.time_s[sl] - log.time_s[0],
            "q": tp.q[sl],
            "force_command_n": log.force_command_n[sl],
            "force_measured_n": log.force_measured_n[sl],
            "contact_force_n": log.contact_force_n[sl],
            "spindle_rad_s": log.spindle_rad_s[sl],
            "tcp_m": log.tcp_m[sl],
        }
        self.t_cell += duration
        return {"row": row, "signals": signals, "thickness": self.field.thickness_mm.astype(np.float32)}

    def _flush(self, buffered: list[dict], before: np.ndarray, after: np.ndarray, zones: list) -> None:
        """Add a round's passes to the recording, with the zones' measured means before and after it."""
        index = {z.label: i for i, z in enumerate(zones)}
        for b in buffered:
            i = index[b["row"]["zone"]]
            row = {**b["row"], "measured_before_mm": before[i], "measured_after_mm": after[i]}
            row["removed_mm"] = before[i] - after[i]
            self.rec.add_pass(row, b["thickness"])
            sig = b["signals"]
            self.rec.add_signals(**sig, pass_row=np.full(len(sig["time_s"]), len(self.rec.passes) - 1))

    def _fresh_paper(self, grit: int) -> SandpaperState:
        """A new paper, broken in on a coupon for ``paper_conditioning_s`` before use."""
        t = self.cfg.paper_conditioning_s
        return SandpaperState(grit, t, float(work_for_usage_kj(t)), 0.0)

    def read_gauge(self, z: PlannedZone) -> np.ndarray:
        """Gauge readings at a zone's points [mm] (noisy, never below 0)."""
        return measure(self.field.thickness_mm[z.gauge], self.rng, self.cfg.gauge_sigma_mm)

    def gauge(self, z: PlannedZone) -> float:
        """Measured mean thickness of a zone at its gauge points [mm]."""
        return float(self.read_gauge(z).mean())

    def finished(self, region, readings_mm: np.ndarray) -> tuple[bool, bool]:
        """(in band, over-ground) of a zone after a round, by the config's stop rule.

        ``"mean"`` stops as the zone MDP does, when the measured mean is in band; ``"all_points"``
        (a process engineer's rule) stops when every gauge reading is in band, or when a reading
        is already below the target (another pass could only deepen it).
        """
        d = np.asarray(readings_mm) - region.target_mm
        dev = float(d.mean())
        if self.cfg.stop_rule == "mean":
            return 0.0 <= dev <= BAND_MM, dev < 0.0
        return bool(d.min() >= 0.0 and d.max() <= BAND_MM), bool(dev < 0.0 or d.min() < 0.0)

    @staticmethod
    def _overground_text(region, readings_mm: np.ndarray) -> str:
        """What tripped the over-ground stop: the measured mean, or the lowest gauge reading."""
        d = np.asarray(readings_mm) - region.target_mm
        dev = float(d.mean())
        if dev < 0.0:
            return f"measured mean {1e3 * -dev:.1f} um below target"
        i = int(np.argmin(d))
        return f"gauge reading {i} {1e3 * -d[i]:.1f} um below target (measured mean {1e3 * dev:.1f} um above it)"

    def _new_recording(self) -> Recording:
        plan, mesh = self.plan, self.scene.mesh_mm
        attrs = {
            "seed": self.cfg.seed,
            "config": _jsonable(asdict(self.cfg)),
            "code_version": _code_version(),
            "decision": self.cfg.decision,
        }
        for z in plan.zones:
            attrs[f"zone{z.label}_region"] = z.region.name
        rec = Recording(
            attrs,
            {
                "vertices_mm": np.asarray(mesh.vertices, np.float32),
                "faces": np.asarray(mesh.faces, np.int32),
                "zone": self.field.zone.astype(np.int32),
                "target_mm": plan.target_mm.astype(np.float32),
            },
            self.field.thickness_mm.copy(),
        )
        rec.gauge = {
            "vertex": np.concatenate([z.gauge for z in plan.zones]).astype(np.int32),
            "zone": np.concatenate([np.full(len(z.gauge), z.label) for z in plan.zones]).astype(np.int32),
        }
        return rec

    def _write(self, rec: Recording) -> EpisodeResult:
        out = Path(self.cfg.out_dir)
        wall_s = time.perf_counter() - self.t_start
        surface = finish_recording(rec, self.cfg.regions, wall_s, self.scene.mesh_mm.vertices)
        path = rec.save(out / f"episode-seed{self.cfg.seed}.h5")
        loaded = load_recording(path)
        rows = zone_summary(loaded)
        summary = out / "summary.md"
        tmp = summary.with_suffix(".md.tmp")
        tmp.write_text(format_summary(rows, surface) + "\n")
        tmp.replace(summary)
        summary_json = write_summary_json(surface, out / "summary.json")
        plots = (plot_deviations(loaded, out / "deviations.png"), plot_thickness_maps(loaded, out / "thickness.png"))
        return EpisodeResult(path, summary, plots, rows, summary_json)


def _phasors(phase: float) -> np.ndarray:
    """exp(2 pi i h phase) of the ripple harmonics h = 1, 2 of a raster shifted by ``phase`` spacings."""
    return np.exp(2j * np.pi * np.array([1.0, 2.0]) * phase)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def _code_version() -> str:
    try:
        import subprocess

        root = Path(__file__).resolve().parent.parent
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


__all__ = ["Episode", "EpisodeResult"]
