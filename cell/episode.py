"""Full-cell episodes: gauge, zone, plan, then grind region by region in rounds with the decision maker.

The run, as a cell would do it:
  1. the cabin section is generated, or the user's mesh loaded, checked and placed (cell.part),
     and its coated regions sprayed (uneven, seeded); each region gets its hidden removal
     factor (the task's truth, never shown to the decision maker);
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
     are written into the seed's own folder, ``<out_dir>/seed<N>/``, and their paths printed.

Ctrl-C or SIGTERM stops a run between two control steps: the pass under way is dropped, the
recording keeps the passes done (each with its thickness field; the passes of an unfinished
round without their gauge readings) and is written with ``complete = false``, with the
summaries and the plots of what was done; ``run`` then raises Interrupted listing those files.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from cell.decision_bridge import DecisionBridge
from cell.dwell_round import sample_chords, share_chord
from cell.episode_config import EpisodeConfig
from cell.episode_plan import PlannedZone, plan_episode
from cell.loop import CellLoop
from cell.part import episode_part
from cell.plant import CellPlant
from cell.recording import Recording, load_recording
from cell.region_run import RegionRun
from cell.removal_hook import RemovalInLoop
from cell.summary import format_summary, plot_deviations, plot_thickness_maps, zone_summary
from cell.surface_summary import finish_recording, write_summary_json
from cell.wear_trim import trim_and_capability
from controllers.robot_model import controller_model
from controllers.timing import TimingConfig, time_path
from models.errors import Interrupted
from models.field import ThicknessField
from models.footprint import DiscGeometry
from models.gauge import measure
from models.interrupts import InterruptRequest, shielded
from models.outputs import atomic_write, prepare_out_dir
from models.process import BAND_MM, SPINDLE_RANGE_RPM
from models.sandpaper import SandpaperState, work_for_usage_kj
from models.stop_rule import ZoneEnd, zone_end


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


def one_blas_thread():
    """The linear algebra of an episode on one thread (threadpoolctl), wherever it runs.

    An episode's decisions follow from its map and schedule fits, and a multi-threaded BLAS
    sums in an order that depends on its thread count: the same seed gave 99.8 % of the area in
    band in process (several threads) and 99.9 % as a Ray job (one thread), which grew from
    such rounding differences through the rounds. On one thread everywhere a seed gives one
    result, and a sweep's jobs on a 2-core machine do not contend for threads.
    """
    return threadpool_limits(limits=1, user_api="blas")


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
        self.scene, self.part = episode_part(self.cfg)  # a user mesh is loaded and checked here
        self.robot = controller_model()
        self.disc = DiscGeometry()
        with one_blas_thread():
            self.plan = plan_episode(self.scene, self.robot, self.cfg, self.rng, self.part)
        self.field: ThicknessField = self.plan.field

    def run(self) -> EpisodeResult:
        """Grind every region; write recording, summary and plots; return their paths.

        Raises:
            Interrupted: Ctrl-C or SIGTERM stopped it; the files written (a partial recording
                marked ``complete = false``, its summary and plots) are listed in ``kept``.
        """
        with one_blas_thread():
            return self._run()

    def _run(self) -> EpisodeResult:
        cfg, plan = self.cfg, self.plan
        prepare_out_dir(cfg.seed_dir)
        self.plant = CellPlant(self.scene)
        self.plant.reset(plan.q_home)
        self.rec = self._new_recording()
        self.bridge = DecisionBridge(
            cfg.decision, plan.zone_model, cfg.gauge_sigma_mm, catalogue=cfg.loaded_catalogue()
        )
        self.timing = TimingConfig(control_dt_s=self.plant.dt)
        self.decimate = max(1, round(1.0 / (cfg.signal_rate_hz * self.plant.dt)))
        self.paper, self.changes, self.t_cell = None, 0, 0.0
        self.bar = tqdm(total=len(plan.zones) * cfg.max_passes, desc="episode", unit="pass", disable=not self.progress)
        self.pending = None  # the passes of the round under way, until it is gauged
        z = plan.zones[0]
        try:
            for rp in plan.regions:
                z = plan.zones[rp.zones[0]]
                if self.paper is None or self.paper.grit != rp.spec.grit:
                    self.change_paper(z, f"P{rp.spec.grit} fitted for region {rp.spec.name}")
                made = RegionRun(self, rp).run()
                self.bar.update(len(rp.zones) * cfg.max_passes - made)
        except KeyboardInterrupt as exc:
            self.bar.close()
            self._stopped(exc, z)
        self.bar.close()
        for ev in self.field.events:
            self.rec.event("substrate", self.t_cell, -1, f"{len(ev.vertices)} vertices ground to the substrate")
        return self._write(self.rec)

    def _stopped(self, exc: KeyboardInterrupt, z: PlannedZone):
        """Write what was done (marked incomplete) and raise Interrupted listing the files."""
        if self.pending is not None:
            buffered, before, zones = self.pending
            self.flush(buffered, before, np.full(len(before), np.nan), zones)
        done = len(self.rec.passes)
        signal_name = exc.args[0] if exc.args else "Ctrl-C (SIGINT)"
        why = f"{signal_name} during zone {z.label}, after {done} complete passes"
        self.rec.attrs.update(complete=False, stopped=why)
        self.rec.event("interrupted", self.t_cell, z.label, why)
        result = self._write(self.rec)
        raise Interrupted(f"episode stopped by {why}", kept=(result.recording, result.summary, *result.plots)) from None

    def change_paper(self, z: PlannedZone, why: str) -> None:
        """Fit a fresh paper before a pass on ``z``, recording why."""
        self.paper = self._fresh_paper(z.region.grit)
        self.changes += 1
        self.rec.event("sandpaper_change", self.t_cell, z.label, why)

    def change_paper_if_worn(self, z: PlannedZone) -> bool:
        """Change the paper before a pass on ``z`` if its usage exceeds the limit; True if changed."""
        if self.paper.usage_s <= self.cfg.paper_usage_limit_s:
            return False
        self.change_paper(z, f"usage limit {self.cfg.paper_usage_limit_s:g} s")
        return True

    def capability(self, region) -> float:
        """The fitted paper's capability on a region's coating, by the catalogue's paper model [-]."""
        cat = self.bridge.catalogue
        return self.paper.capability(cat.sandpaper(region.grit), cat.coating(region.coating))

    def advance_bar(self, passes: int, region: str, active: int) -> None:
        """Advance the progress bar by a round's passes."""
        self.bar.update(passes)
        self.bar.set_postfix(region=region, active=active)

    def run_pass(self, z: PlannedZone, process, path, q_path, ma: float, chords, shape, capability: float):
        """Time and run one zone pass in the cell, removal in the loop; returns (timed path, log).

        Args:
            z: The zone.
            process: (F [N], Rs [rpm], Ms [mm/s]) of the pass.
            path: The pass's path (its raster phase and direction).
            q_path: Joint angles per waypoint [rad].
            ma: The cell's removal-rate estimate Ma of the zone [mm/pass at the reference point].
            chords: The pass's chords (cell.dwell_round.zone_chords).
            shape: The position-resolved schedule (feed per waypoint, spindle share per chord;
                cell.dwell_round.chord_commands), or None for the uniform pass. The chord of
                every sample is kept in ``on_chord``.
            capability: Paper capability the pass is held at by the spindle trim [-].
        """
        cfg, region, bridge = self.cfg, z.region, self.bridge
        cat = bridge.catalogue
        coating, sandpaper = cat.coating(region.coating), cat.sandpaper(region.grit)
        k_nom, exponent = cat.preston_k(region.coating, region.grit), cat.pressure_exponent(region.coating, region.grit)
        f, rs, ms = (float(x) for x in process)
        noise = max(1.0 + cfg.pass_cv * self.rng.standard_normal(), 0.05)
        hook = RemovalInLoop(
            self.scene,
            self.field,
            k_nom * z.k_factor * noise,
            exponent,
            paper=self.paper,
            sandpaper=sandpaper,
            coating=coating,
        )
        tap = (
            hook if self.live is None else LiveTap(hook, self.live, self.field, {"F_N": f, "Rs_rpm": rs, "Ms_mm_s": ms})
        )
        loop = CellLoop(self.plant, self.robot, removal=tap)
        feeds = None if shape is None else shape[0]
        tp = time_path(
            path,
            q_path,
            ms,
            self.robot.velocity_limit,
            q_start=self.plant.q_arm.copy(),
            cfg=self.timing,
            point_feed_mm_s=feeds,
        )
        loop.spindle.set_speed(rs)
        trim, held = np.ones(len(tp.t_s)), np.full(len(tp.t_s), capability)
        if cfg.wear_trim:
            k_est = k_nom * ma / bridge.nominal_rate(region, self.paper)
            paper_model = (self.paper, sandpaper, coating)
            model = (k_est, exponent, self.plan.zone_model, hook.disc.radius_mm, hook.mu)
            trim, cap = trim_and_capability(tp, process, *paper_model, *model, reference=capability)
            held = cap * trim
        self.on_chord = sample_chords(path, chords, tp)
        share = 1.0
        if shape is not None:
            at = share_chord(self.on_chord, tp)
            share = np.where(at >= 0, shape[1][np.maximum(at, 0)], 1.0)
        wanted = trim * share
        trim = np.clip(wanted, SPINDLE_RANGE_RPM[0] / rs, SPINDLE_RANGE_RPM[1] / rs)
        # the intensity each sample runs at against the plan's (the chord's share at the round's
        # capability): below 1 where the top speed held the trim under the paper's dulling, or
        # the speed range cut the share
        self.intensity = share * (held / capability) * (trim / wanted)
        log = loop.run(tp.q, tp.dq, force_n=f, force_scale=tp.force_scale, spindle_scale=trim)
        self.paper = hook.paper
        self._pass_paper = (sandpaper, coating)
        return tp, log

    def pass_record(self, z: PlannedZone, k: int, process, tp, log) -> dict:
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

    def flush(self, buffered: list[dict], before: np.ndarray, after: np.ndarray, zones: list) -> None:
        """Add a round's passes to the recording, with the zones' measured means before and after it.

        Each pass is recorded whole or not at all (Ctrl-C waits); ``after`` is NaN for the passes
        of a round that was stopped before its gauge readings.
        """
        with shielded():
            self._flush(buffered, before, after, zones)
        self.pending = None

    def _flush(self, buffered, before, after, zones) -> None:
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

    def finished(self, region, readings_mm: np.ndarray) -> ZoneEnd:
        """How a zone's readings after a round end it, by the config's stop rule (models.stop_rule).

        ``"mean"`` stops as the paper does, when the measured mean is in band; ``"all_points"``
        (a process engineer's rule) stops when every gauge reading is in band (readings within
        ``stop_guard_mm`` of its top ask for one more light pass), when a reading is already
        below the target, or, held, when the lowest reading is within the guard of the target
        while another is above the band (the next pass would take the lowest below).
        """
        d = np.asarray(readings_mm) - region.target_mm
        end = zone_end(d, BAND_MM, self.cfg.stop_guard_mm, self.cfg.stop_rule)
        return ZoneEnd(*(bool(x) for x in end))

    @staticmethod
    def overground_text(region, readings_mm: np.ndarray) -> str:
        """What tripped the over-ground stop: the measured mean, or the lowest gauge reading."""
        d = np.asarray(readings_mm) - region.target_mm
        dev = float(d.mean())
        if dev < 0.0:
            return f"measured mean {1e3 * -dev:.1f} um below target"
        i = int(np.argmin(d))
        return f"gauge reading {i} {1e3 * -d[i]:.1f} um below target (measured mean {1e3 * dev:.1f} um above it)"

    @staticmethod
    def held_text(region, readings_mm: np.ndarray) -> str:
        """Why a zone was held: its lowest reading near the target, its highest above the band."""
        d = 1e3 * (np.asarray(readings_mm) - region.target_mm)
        lo, hi = int(np.argmin(d)), int(np.argmax(d))
        return (
            f"gauge reading {lo} {d[lo]:.1f} um above target, reading {hi} {d[hi] - 1e3 * BAND_MM:.1f} um above "
            "the band: another pass would take the lowest below the target; the high points are left for a repair"
        )

    def _new_recording(self) -> Recording:
        plan, mesh = self.plan, self.scene.mesh_mm
        config = asdict(self.cfg)
        if self.cfg.mesh is not None:  # where the replay places the part (cell.viewer.replay.scene_config_of)
            sc = self.scene.config
            config["scene"] = {"rotation_deg": sc.rotation_deg, "position_m": self.scene.position_m.tolist()}
        attrs = {
            "seed": self.cfg.seed,
            "config": _jsonable(config),
            "code_version": _code_version(),
            "decision": self.cfg.decision,
            "catalogue": self._materials(),
            "complete": True,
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

    def _materials(self) -> dict:
        """The catalogue entries the regions grind with (a user file's included), for the recording."""
        cat = self.cfg.loaded_catalogue()
        coatings = {r.coating: asdict(cat.coating(r.coating)) for r in self.cfg.regions}
        papers = {str(r.grit): asdict(cat.sandpaper(r.grit)) for r in self.cfg.regions}
        return {"user_file": cat.user_file or None, "coatings": coatings, "sandpapers": papers}

    def _write(self, rec: Recording) -> EpisodeResult:
        """Write recording, summaries and plots into the seed's folder, each atomically.

        Ctrl-C and SIGTERM wait until the files are written (a second one stops at once; the
        files already renamed into place are complete).
        """
        out = self.cfg.seed_dir
        with InterruptRequest():
            wall_s = time.perf_counter() - self.t_start
            layout = self.part.layout(self.cfg.regions, self.plan.owner)
            surface = finish_recording(rec, self.cfg.regions, wall_s, self.scene.mesh_mm.vertices, layout=layout)
            path = rec.save(out / f"episode-seed{self.cfg.seed}.h5")
            loaded = load_recording(path)
            rows = zone_summary(loaded)
            head = "" if rec.attrs.get("complete", True) else f"**Incomplete**: stopped by {rec.attrs['stopped']}.\n\n"
            text = head + format_summary(rows, surface) + "\n"
            summary = atomic_write(out / "summary.md", lambda p: p.write_text(text))
            summary_json = write_summary_json(surface, out / "summary.json")
            plots = tuple(
                atomic_write(out / name, lambda p, plot=plot: plot(loaded, p))
                for name, plot in (("deviations.png", plot_deviations), ("thickness.png", plot_thickness_maps))
            )
        return EpisodeResult(path, summary, plots, rows, summary_json)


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
