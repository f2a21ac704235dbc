"""Benchmark of the cell: bare MuJoCo step rate and the full cell's real-time factor.

Run from the repository root:  python bench/bench_cell.py  [--clock cpu]
Prints figures for (1) bare MuJoCo steps (1 ms) of the cell model with the disc pressed on the
surface (a Python loop of mj_step, constant controls), (2) the full cell, counted in the same
MuJoCo steps and as a real-time factor: 500 Hz joint,
force and spindle loops, tangent-plane contact with friction, over a 100 mm line at 10 mm/s
and 400 rpm, 40 N, without and with removal in the loop on a 100k-vertex surface. Ends with
one JSON line; keys carry their units. Single thread, one core; each figure is the best of
two or three runs, as the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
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
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
"""Wall-clock time, or this process's CPU time (steadier when the machine is shared)."""
clock = time.perf_counter


def _line(plant, robot, force):
    start = np.asarray(plant.scene.config.apex_m) + np.array([-0.05, 0.0, 0.0])
    return sweep_reference(plant, robot, start, [1, 0, 0], 0.1, 0.01, force, Q_GUESS)


def _full(plant, robot, refs, force, removal=None):
    q_ref, v_ref, q0, line = refs
    plant.reset(q0)
    loop = CellLoop(plant, robot, removal=removal)
    loop.force.set_force(force)
    loop.spindle.set_speed(400.0)
    tic = clock()
    log = loop.run(q_ref, v_ref)
    wall = clock() - tic
    err = log.force_measured_n[line:] - force
    steps = len(q_ref) * plant.substeps  # MuJoCo steps, comparable with the bare rate
    return steps / wall, len(q_ref) * plant.dt / wall, float(err.std()), float(np.abs(err).max())


def _bare(plant, steps):
    m, d = plant.model, plant.data
    state = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    tic = clock()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    rate = steps / (clock() - tic)
    mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    return rate


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, default=100_000, help="surface vertices")
    parser.add_argument("--max-steps", type=int, default=100, help="longest removal segment [control steps]")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall", help="time base of the rates")
    parser.add_argument("--timestep-ms", type=float, default=1.0, help="MuJoCo time step [ms]")
    args = parser.parse_args()
    global clock
    clock = CLOCKS[args.clock]
    force = 40.0
    scene = build_scene(SceneConfig(visual_mesh=False, min_vertices=args.vertices, timestep_s=args.timestep_ms * 1e-3))
    plant, robot = CellPlant(scene, PlantConfig()), controller_model()
    refs = _line(plant, robot, force)
    _full(plant, robot, refs, force)  # warm-up; leaves the disc pressed at the line's end
    print(f"contact force at the bare-step state: {plant.contact_force_n:.2f} N")
    bare = max(_bare(plant, 20_000) for _ in range(3))
    print(f"bare MuJoCo steps of the cell model, disc in contact: {bare:,.0f} steps/s")
    no_rem = max((_full(plant, robot, refs, force) for _ in range(3)), key=lambda r: r[0])
    print(
        f"full cell, no removal: {no_rem[0]:,.0f} steps/s, {no_rem[1]:.1f}x real time, "
        f"{no_rem[0] / bare:.2f} of bare; force error std {no_rem[2]:.3f} N, peak {no_rem[3]:.3f} N"
    )

    def hook():
        field = ThicknessField.from_mesh(scene.mesh_mm, 1.0)
        return RemovalInLoop(scene, field, k_eff=1e-4, exponent=1.0, max_steps=args.max_steps)

    warm = hook()
    tic = time.perf_counter()
    _full(plant, robot, refs, force, warm)
    print(f"first pass with removal (builds the footprint tables): {time.perf_counter() - tic:.2f} s wall")
    runs = []
    for _ in range(2):  # best of two: the machine is shared
        h = hook()
        h._shape = warm._shape  # same surface: reuse the curvature estimates too
        runs.append((_full(plant, robot, refs, force, h), h))
    rem, hook = max(runs, key=lambda r: r[0][0])
    field = hook.field
    print(
        f"full cell with removal on {len(field.vertices_mm):,} vertices, segments up to "
        f"{args.max_steps * plant.dt * 1e3:.0f} ms: {rem[0]:,.0f} steps/s, {rem[1]:.1f}x real time, "
        f"{rem[0] / bare:.2f} of bare; removed {hook.removed_mm3:.2f} mm^3 in {hook.segments} segments"
    )
    print(
        json.dumps(
            {
                "bare_mujoco_steps_per_s": round(bare),
                "full_cell_no_removal_steps_per_s": round(no_rem[0]),
                "full_cell_no_removal_realtime_x": round(no_rem[1], 1),
                "full_cell_steps_per_s": round(rem[0]),
                "full_cell_realtime_x": round(rem[1], 1),
                "full_cell_over_bare_ratio": round(rem[0] / bare, 3),
                "mesh_vertices": len(field.vertices_mm),
                "removal_segment_max_ms": args.max_steps * plant.dt * 1e3,
                "removal_segments": hook.segments,
                "mujoco_timestep_ms": plant.model.opt.timestep * 1e3,
                "control_period_ms": plant.dt * 1e3,
                "clock": args.clock,
                "force_error_std_n": round(rem[2], 4),
                "force_error_peak_n": round(rem[3], 4),
                "removed_volume_mm3": round(hook.removed_mm3, 3),
            }
        )
    )


if __name__ == "__main__":
    main()
