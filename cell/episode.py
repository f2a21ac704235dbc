"""Full-cell episodes: gauge, zone, plan, then grind zone by zone with the decision maker in the loop.

The run, as a cell would do it:
  1. the cabin section is generated and its coated regions sprayed (uneven, seeded); each
     region gets its hidden removal factor (the task's truth, never shown to the decision maker);
  2. every region is gauged on the 20 mm grid and divided into removal zones of near-equal
     allowance (models.zoning);
  3. every zone's raster path is planned and solved with mink, and the whole plan is checked
     (reach, joint limits, manipulability) before anything moves;
  4. zone by zone, the decision maker chooses (F, Rs, Ms) from (H, Ha, Ma); the pass takes
     the planned raster variant (shifted by a fraction of the line spacing) that cancels the
     ripple the passes before left, and runs forwards or backwards, whichever works against
     the removal gradient the gauge has seen across the zone so far (fitted to the measured
     per-point removal of every pass); it is timed with ruckig at Ms, its spindle speed is
     trimmed along it by the paper's predicted capability (cell.wear_trim), and it is run in
     the MuJoCo cell with the force and spindle loops, the per-vertex field updated from the
     simulated contact; the zone is gauged again; until the stop rule is met (every reading
     in band or one below target; or the measured mean in band) or the pass limit; the paper
     is changed when its usage exceeds the limit;
  5. the recording, the per-zone summary and the plots are written into the seed's own folder,
     ``<out_dir>/seed<N>/``, and their paths printed.

Ctrl-C or SIGTERM stops a run between two control steps: the pass under way is dropped, the
recording keeps the passes done (each with its thickness field) and is written with
``complete = false``, with the summary and the plots of what was done; ``run`` then raises
Interrupted listing those files.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from cell.decision_bridge import DecisionBridge
from cell.episode_config import EpisodeConfig
from cell.episode_plan import PlannedZone, plan_episode
from cell.loop import CellLoop
from cell.plant import CellPlant
from cell.recording import Recording, load_recording
from cell.removal_hook import RemovalInLoop
from cell.scene import SceneConfig, build_scene
from cell.summary import format_summary, plot_deviations, plot_thickness_maps, zone_summary
from cell.wear_trim import spindle_trim
from controllers.raster import RasterConfig, reversed_path
from controllers.robot_model import controller_model
from controllers.timing import TimingConfig, time_path
from models.errors import Interrupted
from models.field import ThicknessField
from models.gauge import measure
from models.interrupts import InterruptRequest, shielded
from models.outputs import atomic_write, prepare_out_dir
from models.process import BAND_MM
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
        self.cfg = config.validate()
        self.progress = progress
        self.live = live
        self.rng = np.random.default_rng(self.cfg.seed)
        scene_cfg = replace(SceneConfig(), min_vertices=self.cfg.cabin_vertices, apex_m=tuple(self.cfg.cabin_apex_m))
        self.scene = build_scene(scene_cfg)
        self.robot = controller_model()
        self.plan = plan_episode(self.scene, self.robot, self.cfg, self.rng)
        self.field: ThicknessField = self.plan.field

    def run(self) -> EpisodeResult:
        """Grind every zone; write recording, summary and plots; return their paths.

        Raises:
            Interrupted: Ctrl-C or SIGTERM stopped it; the files written (a partial recording
                marked ``complete = false``, its summary and plots) are listed in ``kept``.
        """
        cfg, plan = self.cfg, self.plan
        prepare_out_dir(cfg.seed_dir)
        self.plant = CellPlant(self.scene)
        self.plant.reset(plan.q_home)
        self.rec = self._new_recording()
        self.bridge = DecisionBridge(cfg.decision, plan.zone_model, cfg.gauge_sigma_mm)
        self.timing = TimingConfig(control_dt_s=self.plant.dt)
        self.decimate = max(1, round(1.0 / (cfg.signal_rate_hz * self.plant.dt)))
        self.paper, self.changes, self.t_cell = None, 0, 0.0
        self.bar = tqdm(total=len(plan.zones) * cfg.max_passes, desc="episode", unit="pass", disable=not self.progress)
        z = plan.zones[0]
        try:
            for z in plan.zones:
                if self.paper is None or self.paper.grit != z.region.grit:
                    self._change_paper(z, f"P{z.region.grit} fitted for region {z.region.name}")
                passes = self._grind_zone(z)
                self.bar.update(cfg.max_passes - passes)
        except KeyboardInterrupt as exc:
            self.bar.close()
            self._stopped(exc, z)
        self.bar.close()
        for ev in self.field.events:
            self.rec.event("substrate", self.t_cell, -1, f"{len(ev.vertices)} vertices ground to the substrate")
        return self._write(self.rec)

    def _stopped(self, exc: KeyboardInterrupt, z: PlannedZone):
        """Write what was done (marked incomplete) and raise Interrupted listing the files."""
        done = len(self.rec.passes)
        signal_name = exc.args[0] if exc.args else "Ctrl-C (SIGINT)"
        why = f"{signal_name} during zone {z.label}, after {done} complete passes"
        self.rec.attrs.update(complete=False, stopped=why)
        self.rec.event("interrupted", self.t_cell, z.label, why)
        result = self._write(self.rec)
        raise Interrupted(f"episode stopped by {why}", kept=(result.recording, result.summary, *result.plots)) from None

    def _change_paper(self, z: PlannedZone, why: str) -> None:
        self.paper = self._fresh_paper(z.region.grit)
        self.changes += 1
        self.rec.event("sandpaper_change", self.t_cell, z.label, why)

    def _grind_zone(self, z: PlannedZone) -> int:
        """Passes over one zone until the config's stop rule is met (``finished``) or the pass limit.

        Returns:
            The number of passes made.
        """
        cfg, region, bridge = self.cfg, z.region, self.bridge
        cat = bridge.catalogue
        coating, sandpaper = cat.coating(region.coating), cat.sandpaper(region.grit)
        k_nom, exponent = cat.preston_k(region.coating, region.grit), cat.pressure_exponent(region.coating, region.grit)
        meas = self.gauge(z)
        view = bridge.start_zone(region, self.last_readings, self.paper)
        dm = bridge.maker(region)
        ma = view.ma
        # position of the gauge points along the raster's progression (forward passes start low)
        across = self.field.vertices_mm[z.gauge] @ np.asarray(RasterConfig().cross_direction, dtype=float)
        across = across - across.mean()
        slope = 0.0  # accumulated d(removal)/d(across) measured so far [mm/mm]
        ripple = np.zeros(2, complex)  # raster ripple so far, harmonics 1 and 2: pass depths [mm] at their phases
        for k in range(cfg.max_passes):
            if self.paper.usage_s > cfg.paper_usage_limit_s:
                self._change_paper(z, f"usage limit {cfg.paper_usage_limit_s:g} s")
                view.new_paper(self.paper)
                ma = view.ma
            paper_before = self.paper
            action = dm.act(view.observe(self.paper.usage_s))
            process = action_to_process(action)[0]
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
                hook
                if self.live is None
                else LiveTap(hook, self.live, self.field, {"F_N": f, "Rs_rpm": rs, "Ms_mm_s": ms})
            )
            loop = CellLoop(self.plant, self.robot, removal=tap)
            backwards = slope < 0.0  # more removed at the end forward passes start from
            ripple_per_mm = ripple_harmonics(f, exponent, z.path.spacing_mm)
            depth = bridge.predicted_depth(region, ma, process)
            phase, path, q_path = self._variant(z, ripple, depth * ripple_per_mm)
            if backwards:
                path, q_path = reversed_path(path), q_path[::-1]
            tp = time_path(
                path, q_path, ms, self.robot.velocity_limit, q_start=self.plant.q_arm.copy(), cfg=self.timing
            )
            loop.spindle.set_speed(rs)
            trim = None
            if cfg.wear_trim:
                k_est = k_nom * ma / bridge.nominal_rate(region, self.paper)
                paper_model = (self.paper, sandpaper, coating)
                zone_model = (k_est, exponent, self.plan.zone_model)
                trim = spindle_trim(tp, process, *paper_model, *zone_model, hook.disc.radius_mm, hook.mu)
            log = loop.run(tp.q, tp.dq, force_n=f, force_scale=tp.force_scale, spindle_scale=trim)
            self.paper = hook.paper
            readings_before = self.last_readings
            before, meas = meas, self.gauge(z)
            removed = readings_before - self.last_readings
            slope += float(across @ (removed - removed.mean()) / max(across @ across, 1e-9))
            ripple += (before - meas) * ripple_per_mm * _phasors(phase)
            view.after_pass(self.last_readings, process, paper_before, self.paper)
            ma = view.ma
            final_obs = next_obs = view.observe(self.paper.usage_s)
            dev = meas - region.target_mm
            done_band, over = self.finished(region, meas)
            # a paper change before the next pass ends the decision maker's episode (its rate
            # estimate belongs to the old paper); the next pass starts from the new one's nominal
            change = self.paper.usage_s > cfg.paper_usage_limit_s
            if change:  # the next episode's first observation: the new paper's nominal rate
                fresh = self._fresh_paper(region.grit)
                view.new_paper(fresh)
                next_obs = view.observe(fresh.usage_s)
            last = k == cfg.max_passes - 1 or change
            dm.observe(action, next_obs, np.array([done_band or over]), np.array([last]), {"final_obs": final_obs})
            self._record(z, k, process, before, meas, tp, log, sandpaper, coating)
            self.bar.update(1)
            self.bar.set_postfix(zone=z.label, d_um=f"{1e3 * dev:.0f}")
            if done_band or over:
                if over:
                    self.rec.event("overground", self.t_cell, z.label, self._overground_text(dev, region.target_mm))
                break
        return k + 1

    @staticmethod
    def _variant(z: PlannedZone, ripple: np.ndarray, pass_ripple: np.ndarray) -> tuple:
        """The zone's planned raster variant whose phase best cancels the ripple so far.

        A pass of depth d at force F leaves a ripple with the line spacing s as period, whose
        harmonics h = 1, 2 are the phasors ``d c_h(F) exp(2 pi i h phase)``
        (models.zone_pass.ripple_harmonics: a few % of d, largest at low force, of opposite
        sign at low and high force). The variant taken is the one that brings the accumulated
        phasors nearest zero.

        Args:
            z: The zone.
            ripple: Accumulated phasors of the passes so far, (2,) complex [mm].
            pass_ripple: d c_h(F) of the coming pass, (2,) [mm].

        Returns:
            (phase, path, q) of the variant.
        """
        if len(z.variants) < 2:
            return 0.0, z.path, z.q
        cost = [float(np.sum(np.abs(ripple + pass_ripple * _phasors(ph)) ** 2)) for ph, *_ in z.variants]
        return z.variants[int(np.argmin(cost))]

    def _record(self, z, k, process, before, meas, tp, log, sandpaper, coating) -> None:
        with shielded():  # a pass is recorded whole or not at all
            self._record_pass(z, k, process, before, meas, tp, log, sandpaper, coating)

    def _record_pass(self, z, k, process, before, meas, tp, log, sandpaper, coating) -> None:
        duration = float(tp.t_s[-1])
        f, rs, ms = (float(x) for x in process)
        row = {
            "zone": z.label,
            "pass_index": k,
            "force_n": f,
            "spindle_rpm": rs,
            "feed_mm_s": ms,
            "measured_before_mm": before,
            "measured_after_mm": meas,
            "removed_mm": before - meas,
            "time_s": self.t_cell,
            "duration_s": duration,
            "paper_usage_s": self.paper.usage_s,
            "paper_capability": self.paper.capability(sandpaper, coating),
            "sandpaper_changes": self.changes,
        }
        self.changes = 0
        rec = self.rec
        rec.add_pass(row, self.field.thickness_mm)
        sl = slice(None, None, self.decimate)
        rec.add_signals(
            time_s=self.t_cell + log.time_s[sl] - log.time_s[0],
            q=tp.q[sl],
            force_command_n=log.force_command_n[sl],
            force_measured_n=log.force_measured_n[sl],
            contact_force_n=log.contact_force_n[sl],
            spindle_rad_s=log.spindle_rad_s[sl],
            tcp_m=log.tcp_m[sl],
            pass_row=np.full(len(log.time_s[sl]), len(rec.passes) - 1),
        )
        self.t_cell += duration

    def _fresh_paper(self, grit: int) -> SandpaperState:
        """A new paper, broken in on a coupon for ``paper_conditioning_s`` before use."""
        t = self.cfg.paper_conditioning_s
        return SandpaperState(grit, t, float(work_for_usage_kj(t)), 0.0)

    def gauge(self, z: PlannedZone) -> float:
        """Measured mean thickness of a zone at its gauge points [mm] (readings kept in ``last_readings``)."""
        self.last_readings = measure(self.field.thickness_mm[z.gauge], self.rng, self.cfg.gauge_sigma_mm)
        return float(self.last_readings.mean())

    def finished(self, region, measured_mm: float) -> tuple[bool, bool]:
        """(in band, over-ground) of a zone after a pass, by the config's stop rule.

        ``"mean"`` stops as the zone MDP does, when the measured mean is in band; ``"all_points"``
        (a process engineer's rule) stops when every gauge reading is in band, or when a reading
        is already below the target (another pass could only deepen it).
        """
        dev = measured_mm - region.target_mm
        if self.cfg.stop_rule == "mean":
            return 0.0 <= dev <= BAND_MM, dev < 0.0
        d = self.last_readings - region.target_mm
        return bool(d.min() >= 0.0 and d.max() <= BAND_MM), bool(dev < 0.0 or d.min() < 0.0)

    def _overground_text(self, dev_mm: float, target_mm: float) -> str:
        """What tripped the over-ground stop: the measured mean, or the lowest gauge reading."""
        if dev_mm < 0.0:
            return f"measured mean {1e3 * -dev_mm:.1f} um below target"
        low = self.last_readings - target_mm
        i = int(np.argmin(low))
        return f"gauge reading {i} {1e3 * -low[i]:.1f} um below target (measured mean {1e3 * dev_mm:.1f} um above it)"

    def _new_recording(self) -> Recording:
        plan, mesh = self.plan, self.scene.mesh_mm
        attrs = {
            "seed": self.cfg.seed,
            "config": _jsonable(asdict(self.cfg)),
            "code_version": _code_version(),
            "decision": self.cfg.decision,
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

    def _write(self, rec: Recording) -> EpisodeResult:
        """Write recording, summary and plots into the seed's folder, each atomically.

        Ctrl-C and SIGTERM wait until the files are written (a second one stops at once; the
        files already renamed into place are complete).
        """
        out = self.cfg.seed_dir
        with InterruptRequest():
            path = rec.save(out / f"episode-seed{self.cfg.seed}.h5")
            loaded = load_recording(path)
            rows = zone_summary(loaded)
            head = "" if rec.attrs.get("complete", True) else f"**Incomplete**: stopped by {rec.attrs['stopped']}.\n\n"
            summary = atomic_write(out / "summary.md", lambda p: p.write_text(head + format_summary(rows) + "\n"))
            plots = tuple(
                atomic_write(out / name, lambda p, plot=plot: plot(loaded, p))
                for name, plot in (("deviations.png", plot_deviations), ("thickness.png", plot_thickness_maps))
            )
        return EpisodeResult(path, summary, plots, rows)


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
