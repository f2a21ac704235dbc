"""Removal update vs mr-sim on mr-sim's own workload: a flat 50 mm rotary disc across a plate.

Workload (issue 2): disc held flat (tilt 0), 40 N, 300 rpm, crossing a 100 x 100 mm plate at
5 mm/s along its centre line, both at 0.5 mm resolution; Preston with kp = 1e-4 and pressure
exponent 1. Both must match the analytic centre-line depth kp F omega / (pi v) within 1 %.
mr-sim (a 2-D heightmap, updated over the whole grid every step) runs at dt = 0.05 s.
grindcell runs (a) at the same dt, one stroke update per step, and (b) one stroke update per
straight raster line, which its exact stroke integral allows without time-stepping error.
At the same dt, grindcell steps along the line with a StrokeLine (vertices of the line's
corridor cached once, sorted by arc length; each step slices them and interpolates in u).
"""

from __future__ import annotations

import itertools
import json
import time

import numpy as np

from models.field import ThicknessField
from models.footprint import DiscGeometry, contact_footprint
from models.removal import StrokeTable
from models.surface import plate_mesh

KP, FORCE, RPM, FEED, R, DT = 1e-4, 40.0, 300.0, 5.0, 25.0, 0.05
OMEGA = 2 * np.pi * RPM / 60
X0, X1 = -80.0, 80.0  # start and end of the disc centre [mm]; the disc is off the plate at both
SIM_S = (X1 - X0) / FEED
ANALYTIC = KP * FORCE * OMEGA / (np.pi * FEED)


def run_mrsim() -> tuple[float, float]:
    """Wall time [s] and centre depth [mm] of mr-sim."""
    import matplotlib

    matplotlib.use("Agg")
    from mr_sim import Flat, Preston, Rotary, Round, create_simulation

    sim = create_simulation(Round, Flat, Rotary, Preston)(100.0, 100.0, dx=0.5, dy=0.5, dt=DT, radius=R, kp=KP)
    sim.set_force(FORCE)
    sim.set_speed(OMEGA)
    xs = X0 + FEED * DT * (np.arange(round(SIM_S / DT)) + 0.5)  # mid-step positions
    t = time.perf_counter()
    for x in xs:
        sim.set_location(x, 0.0)
        sim.step()
    wall = time.perf_counter() - t
    iy, ix = np.unravel_index(np.argmin(np.hypot(sim.X, sim.Y)), sim.X.shape)
    return wall, float(sim.profile[iy, ix])


def run_grindcell(step_mm: float | None) -> tuple[float, float]:
    """Wall time [s] and centre depth [mm]; one stroke per ``step_mm`` of travel, or per line."""
    mesh = plate_mesh(100.0, 100.0, 0.5)
    mesh.vertices -= [50.0, 50.0, 0.0]
    field = ThicknessField.from_mesh(mesh, 1.0, index_cell_mm=5.0)
    t = time.perf_counter()
    table = StrokeTable.build(
        contact_footprint(FORCE, DiscGeometry(tilt_deg=0.0), resolution=(200, 200)), KP, 1.0, RPM, FEED
    )
    if step_mm is None:
        field.apply_stroke(table, [X0, 0.0, 0.0], [X1, 0.0, 0.0], [0.0, 0.0, 1.0])
    else:
        line = field.line([X0, 0.0, 0.0], [X1, 0.0, 0.0], [0.0, 0.0, 1.0], table)
        s = np.linspace(0.0, X1 - X0, round((X1 - X0) / step_mm) + 1)
        for a, b in itertools.pairwise(s):
            line.advance(table, a, b)
    wall = time.perf_counter() - t
    centre = int(np.argmin(np.linalg.norm(mesh.vertices, axis=1)))
    return wall, 1.0 - float(field.thickness_mm[centre])


def best_of(fn, repeats: int = 3) -> tuple[float, float]:
    """Fastest of ``repeats`` runs (the machine is shared), and the depth."""
    runs = [fn() for _ in range(repeats)]
    return min(r[0] for r in runs), runs[0][1]


def main() -> None:
    """Run both and print the figures; the last line is one JSON object."""
    m_wall, m_depth = best_of(run_mrsim)
    g_wall, g_depth = best_of(lambda: run_grindcell(None))
    s_wall, s_depth = best_of(lambda: run_grindcell(FEED * DT))
    print(f"analytic centre-line depth {ANALYTIC * 1e3:.4f} um x1e3 over {SIM_S:.0f} s simulated")
    for name, wall, depth in (
        ("mr-sim dt=0.05 s", m_wall, m_depth),
        ("grindcell per line", g_wall, g_depth),
        ("grindcell dt=0.05 s", s_wall, s_depth),
    ):
        err = 100 * (depth / ANALYTIC - 1)
        print(f"{name:22s} {wall / SIM_S * 1e3:8.3f} ms per simulated s, depth error {err:+.3f} %")
    print(
        json.dumps(
            {
                "mrsim_wall_ms_per_sim_s": m_wall / SIM_S * 1e3,
                "grindcell_line_wall_ms_per_sim_s": g_wall / SIM_S * 1e3,
                "grindcell_dt_wall_ms_per_sim_s": s_wall / SIM_S * 1e3,
                "ratio_line_vs_mrsim": m_wall / g_wall,
                "ratio_dt_vs_mrsim": m_wall / s_wall,
                "mrsim_depth_error_pct": 100 * (m_depth / ANALYTIC - 1),
                "grindcell_line_depth_error_pct": 100 * (g_depth / ANALYTIC - 1),
                "grindcell_dt_depth_error_pct": 100 * (s_depth / ANALYTIC - 1),
            }
        )
    )


if __name__ == "__main__":
    main()
