"""Benchmark of the cell at the size of real meshes: bare MuJoCo against the full cell, per mesh size.

Run from the repository root:
    python bench/bench_cell.py [--vertices 100000 1000000] [--repeats 3] [--clock cpu] [--profile]

For each surface size (vertices of the generated cabin section) it measures, in MuJoCo steps
(1 ms) per second: (1) bare MuJoCo, a Python loop of ``mj_step`` on the cell model with the
disc pressed on the surface and constant controls; (2) the full cell without removal: 500 Hz
joint, force and spindle loops through the hardware boundary, the tangent-plane contact with
friction, over a 100 mm line at 10 mm/s and 400 rpm, 40 N; (3) the full cell with removal in
the loop on that surface, as on an episode's later passes: one thickness field, reset before
each run, whose curvature estimates the warm-up run made, and warm footprint tables. The
three are run in turn ``--repeats`` times, so a shared machine's load falls on all alike;
each figure is the best of its repeats and the ratio is full cell over bare. Once more, a run
on a fresh field (its curvature estimated on the way, as on a first pass) is timed alone.
The issue's goals: the full cell with removal at >= 0.5 of bare on 100k vertices and >= 0.4
on 1M. ``--profile`` adds, per size, the functions that take most of one full run with
removal (cProfile, own time; its overhead inflates small calls, so for shares of the loop
sample it instead: ``py-spy record -f raw -o prof.txt -- python bench/bench_cell.py``). Single
thread, one core. The last line is one JSON object; keys carry their units.
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import json
import pstats
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cell.loop import CellLoop, sweep_reference
from cell.plant import CellPlant, PlantConfig
from cell.removal_hook import RemovalInLoop
from cell.scene import SceneConfig, build_scene
from controllers.robot_model import controller_model
from models.field import ThicknessField

Q_GUESS = np.array([0.0, -1.6, 1.6, -1.6, -1.57, 0.0])
FORCE_N = 40.0
GOALS = {100_000: 0.5, 1_000_000: 0.4}
"""The issue's goals: full cell with removal over bare MuJoCo, by surface vertices asked for."""
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
"""Wall-clock time, or this process's CPU time (steadier when the machine is shared)."""
clock = time.perf_counter


def _line(plant, robot):
    start = np.asarray(plant.scene.config.apex_m) + np.array([-0.05, 0.0, 0.0])
    return sweep_reference(plant, robot, start, [1, 0, 0], 0.1, 0.01, FORCE_N, Q_GUESS)


def _full(plant, robot, refs, removal=None):
    """One full-cell run: (MuJoCo steps/s, real-time factor, force error std [N], peak [N])."""
    q_ref, v_ref, q0, line = refs
    plant.reset(q0)
    loop = CellLoop(plant, robot, removal=removal)
    loop.force.set_force(FORCE_N)
    loop.spindle.set_speed(400.0)
    tic = clock()
    log = loop.run(q_ref, v_ref)
    wall = clock() - tic
    err = log.force_measured_n[line:] - FORCE_N
    steps = len(q_ref) * plant.substeps  # MuJoCo steps, comparable with the bare rate
    return steps / wall, len(q_ref) * plant.dt / wall, float(err.std()), float(np.abs(err).max())


def _bare(plant, steps):
    """Bare MuJoCo steps/s from the plant's state (restored afterwards)."""
    m, d = plant.model, plant.data
    state = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    tic = clock()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    rate = steps / (clock() - tic)
    mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    return rate


def _profile(plant, robot, refs, hook, top: int) -> list[str]:
    """The ``top`` functions by own time over one full run with removal, as printable lines."""
    prof = cProfile.Profile()
    prof.enable()
    _full(plant, robot, refs, hook)
    prof.disable()
    stats = pstats.Stats(prof)
    total = sum(row[2] for row in stats.stats.values())
    rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    lines = []
    for (file, line, name), (_, calls, own, cum, _) in rows:
        where = f"{Path(file).parent.name}/{Path(file).name}:{line}" if line else "~"
        lines.append(f"  {100 * own / total:5.1f} % own, {100 * cum / total:5.1f} % cum  {calls:7d}x  {name}  {where}")
    return lines


def measure(vertices: int, args) -> dict:
    """All figures for one surface size."""
    scene = build_scene(SceneConfig(visual_mesh=False, min_vertices=vertices, timestep_s=args.timestep_ms * 1e-3))
    plant, robot = CellPlant(scene, PlantConfig()), controller_model()
    refs = _line(plant, robot)

    field = ThicknessField.from_mesh(scene.mesh_mm, 1.0)

    def hook(surface: ThicknessField = field):
        surface.thickness_mm[:] = 1.0
        surface.events.clear()
        return RemovalInLoop(scene, surface, k_eff=1e-4, exponent=1.0, max_steps=args.max_steps)

    nv = len(scene.mesh_mm.vertices)
    tic = time.perf_counter()
    _full(plant, robot, refs, hook())  # warm-up: footprint tables, curvature; leaves the disc pressed
    print(f"{nv:,} vertices: first pass with removal (builds the footprint tables) {time.perf_counter() - tic:.2f} s")
    print(f"  contact force at the bare-step state: {plant.contact_force_n:.2f} N")
    bare, no_rem, rem = [], [], []
    for _ in range(args.repeats):
        bare.append(_bare(plant, 20_000))
        no_rem.append(_full(plant, robot, refs))
        h = hook()
        rem.append((*_full(plant, robot, refs, h), h))
    cold = _full(plant, robot, refs, hook(ThicknessField.from_mesh(scene.mesh_mm, 1.0)))
    cold_ratio = cold[0] / _bare(plant, 20_000)
    best_bare = max(bare)
    per_repeat = [r[0] / b for r, b in zip(rem, bare)]
    no_rem = max(no_rem, key=lambda r: r[0])
    rem = max(rem, key=lambda r: r[0])
    h = rem[4]
    ratio = rem[0] / best_bare
    goal = GOALS.get(vertices)
    verdict = "" if goal is None else f" (goal >= {goal}: {'met' if ratio >= goal else 'missed'})"
    print(f"  bare MuJoCo, disc in contact: {best_bare:,.0f} steps/s")
    print(
        f"  full cell, no removal: {no_rem[0]:,.0f} steps/s, {no_rem[1]:.1f}x real time, "
        f"{no_rem[0] / best_bare:.3f} of bare"
    )
    print(
        f"  full cell with removal, segments up to {args.max_steps * plant.dt * 1e3:.0f} ms: {rem[0]:,.0f} steps/s, "
        f"{rem[1]:.1f}x real time, {ratio:.3f} of bare{verdict}; force error std {rem[2]:.3f} N, peak {rem[3]:.3f} N; "
        f"removed {h.removed_mm3:.2f} mm^3 in {h.segments} segments"
    )
    print(f"  ratios per repeat (with removal / bare): {', '.join(f'{r:.3f}' for r in per_repeat)}")
    print(f"  full cell with removal on a fresh field (first pass): {cold[0]:,.0f} steps/s, {cold_ratio:.3f} of bare")
    if args.profile:
        print(f"  profile of one full run with removal on {nv:,} vertices (cProfile):")
        print("\n".join(_profile(plant, robot, refs, hook(), args.profile_top)))
    return {
        "mesh_vertices": nv,
        "bare_mujoco_steps_per_s": round(best_bare),
        "full_cell_no_removal_steps_per_s": round(no_rem[0]),
        "full_cell_no_removal_over_bare_ratio": round(no_rem[0] / best_bare, 3),
        "full_cell_steps_per_s": round(rem[0]),
        "full_cell_realtime_x": round(rem[1], 1),
        "full_cell_over_bare_ratio": round(ratio, 3),
        "goal_full_cell_over_bare_ratio": goal,
        "full_cell_over_bare_ratio_per_repeat": [round(r, 3) for r in per_repeat],
        "first_pass_full_cell_over_bare_ratio": round(cold_ratio, 3),
        "removal_segment_max_ms": args.max_steps * plant.dt * 1e3,
        "removal_segments": h.segments,
        "removed_volume_mm3": round(h.removed_mm3, 3),
        "force_error_std_n": round(rem[2], 4),
        "force_error_peak_n": round(rem[3], 4),
        "mujoco_timestep_ms": plant.model.opt.timestep * 1e3,
        "control_period_ms": plant.dt * 1e3,
    }


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, nargs="+", default=[100_000, 1_000_000], help="surface sizes")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each figure (the best counts)")
    parser.add_argument("--max-steps", type=int, default=100, help="longest removal segment [control steps]")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall", help="time base of the rates")
    parser.add_argument("--timestep-ms", type=float, default=1.0, help="MuJoCo time step [ms]")
    parser.add_argument("--profile", action="store_true", help="print where a full run's time goes")
    parser.add_argument("--profile-top", type=int, default=15, help="functions the profile lists")
    args = parser.parse_args()
    if args.repeats < 1 or min(args.vertices) < 1000:
        parser.error("--repeats must be >= 1 and every --vertices >= 1000")
    global clock
    clock = CLOCKS[args.clock]
    meshes = []
    for n in args.vertices:
        meshes.append(measure(n, args))
        gc.collect()  # the next surface's arrays need the room
    print(
        json.dumps(
            {
                "meshes": meshes,
                "repeats": args.repeats,
                "clock": args.clock,
            }
        )
    )


if __name__ == "__main__":
    main()
