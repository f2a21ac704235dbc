"""Viewer push cost: heatmap updates on 100k and 1M vertices, and the live view's toll on a MuJoCo loop.

Run from the repository root:  python bench/bench_viewer.py [--vertices 100000 1000000] [--push-only]

Workload: the default cell with cabin sections of the sizes given (the first, 100k by default,
for everything; the others for the push figures). (1) ``CellViewer.set_thickness`` (deviation
look-up, GLB bytes, viser queueing; above 200k vertices the decimated display mesh and its
worst-member colours, ``cell.viewer.display_mesh``) with one websocket client process
attached that reads and discards every message, as a browser tab would, median over
repeats, whole fields and a moving footprint; for reference, on the first size, the same
colours through trimesh's GLB export, the path viser's add_mesh_trimesh takes. (2)
``mujoco.mj_step`` on the cell model in 1 s segments, alternately alone and calling
``LiveViewer.update`` every step (new joint angles each step, a new thickness field every 50
steps) while the live view pushes at its default rate; the slowdown is the drop in steps per
second, against the alone segments of the same run. The live view's push process (viser,
colours, GLB, websocket) is timed by its own CPU, read from /proc, since it holds no GIL of the
simulation's process but does take a core. Thickness fields come either as a pass makes them (a
footprint moving over the part, so a push resends the few tiles under it) or changed everywhere
(the worst case). (3) The same for the full cell loop. Goals: push < 20 ms on 100k vertices,
slowdown < 10 %, at least 10 pushes a second (issue 7); push < 50 ms on 1M (issue 16). The
last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import mujoco
import numpy as np
import viser

from cell.scene import SceneConfig, build_scene
from cell.viewer import CellViewer, LiveViewer
from cell.viewer.colormap import deviation_rgb

N_VERTICES = 100_000
REPEATS = 30
PROCESS = {"force_n": 40.0, "spindle_rpm": 300.0, "feed_mm_s": 6.0}
CELL_Q_GUESS = np.array([0.0, -1.6, 1.6, -1.6, -1.57, 0.0])
CELL_RUNS = 16
SEGMENTS = 16
SEGMENT_STEPS = 30_000


DRAIN = """
import sys
from websockets.sync.client import connect
with connect(sys.argv[1], max_size=None, subprotocols=[sys.argv[2]]) as ws:
    try:
        while True:
            ws.recv()
    except Exception:
        pass
"""


def _drain(port: int) -> subprocess.Popen:
    """A websocket client process on the viewer that reads and drops every message (a browser's share)."""
    return subprocess.Popen(
        [sys.executable, "-c", DRAIN, f"ws://127.0.0.1:{port}", f"viser-v{viser.__version__}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


class Grinding:
    """Thickness fields as a pass makes them: a 25 mm disc footprint moving 2 mm per update."""

    def __init__(self, mesh_mm, start_mm: float) -> None:
        v = np.asarray(mesh_mm.vertices)
        self.th = np.full(len(v), start_mm)
        xs = np.linspace(-150.0, 150.0, 151)
        self.spots = [np.flatnonzero(np.hypot(v[:, 0] - x, v[:, 1]) < 25.0) for x in xs]
        self.k = 0

    def next(self) -> np.ndarray:
        th = self.th.copy()
        th[self.spots[self.k % len(self.spots)]] -= 0.002
        self.th, self.k = th, self.k + 1
        return th


class Whole:
    """Thickness fields that differ everywhere from one update to the next (the worst case)."""

    def __init__(self, fields: list) -> None:
        self.fields, self.k = fields, 0

    def next(self) -> np.ndarray:
        self.k += 1
        return self.fields[self.k % len(self.fields)]


def process_cpu_s(pid: int | None) -> float:
    """CPU time (user + system) process ``pid`` has used so far [s], 10 ms resolution; 0 for None."""
    if pid is None:
        return 0.0
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Meter:
    """Wall time, this thread's CPU, the other threads' CPU and the push process's CPU over one run.

    Args:
        live: The live view whose push process is metered, or None.
    """

    def __init__(self, live: LiveViewer | None = None) -> None:
        self.pid = None if live is None else live.pid
        self.live = live

    def __enter__(self) -> Meter:
        self.w, self.m, self.p = time.perf_counter(), time.thread_time(), time.process_time()
        self.c, self.n = process_cpu_s(self.pid), 0 if self.live is None else self.live.pushes
        return self

    def __exit__(self, *exc) -> None:
        self.wall_s = time.perf_counter() - self.w
        self.main_s = time.thread_time() - self.m
        self.other_s = time.process_time() - self.p - self.main_s
        self.push_process_s = process_cpu_s(self.pid) - self.c
        self.pushes = 0 if self.live is None else self.live.pushes - self.n


def update_cost_s(n: int = 200_000) -> float:
    """CPU time of one ``LiveViewer.update`` call on this thread [s] (its pusher idle at 1 Hz)."""
    scene = build_scene(SceneConfig(min_vertices=1000, visual_mesh=False))
    live = LiveViewer(scene, np.ones(len(scene.mesh_mm.vertices)), port=8474, rate_hz=1.0)
    th, q = np.ones(len(scene.mesh_mm.vertices)), np.zeros(6)
    t = time.thread_time()
    for _ in range(n):
        live.update(th, q, PROCESS, None, 0.0)
    cost = (time.thread_time() - t) / n
    live.close()
    return cost


def _toll(runs: list[tuple[int, Meter, Meter]], update_s: float) -> dict:
    """Slowdown from (steps, alone, live) run pairs, by wall clock and as a GIL-bound estimate.

    The wall figure is what this machine showed; on a shared machine it also holds the
    others' load (on the 2-core machine of these figures, +-15 % between equal runs). The
    estimate is s_live - s_alone + u / c: s the other threads' CPU per wall second (the
    thread handing frames to the push process), u the CPU of one update call, c the
    simulation's CPU per step alone, medians over the runs: the loss if those threads took
    the GIL from the simulation for all their CPU time and had free cores otherwise. The
    push process's CPU and the pushes are summed over the live runs, per wall second.
    """
    wall = np.median([a.wall_s / b.wall_s for _, a, b in runs])
    c_alone = np.median([a.main_s / n for n, a, _ in runs])
    c_live = np.median([b.main_s / n for n, _, b in runs])
    s_alone = np.median([a.other_s / a.wall_s for _, a, _ in runs])
    s_live = np.median([b.other_s / b.wall_s for _, _, b in runs])
    live_s = sum(b.wall_s for _, _, b in runs)
    est = s_live - s_alone + update_s / c_alone
    return {
        "steps_per_s_alone": float(np.median([n / a.wall_s for n, a, _ in runs])),
        "steps_per_s_live": float(np.median([n / b.wall_s for n, _, b in runs])),
        "slowdown_wall_percent": round(100 * (1 - wall), 2),
        "slowdown_gil_estimate_percent": round(100 * float(est), 2),
        "main_cpu_per_step_us": (round(1e6 * float(c_alone), 3), round(1e6 * float(c_live), 3)),
        "viewer_threads_cpu_share_percent": round(100 * float(s_live - s_alone), 2),
        "push_process_cpu_share_percent": round(100 * sum(b.push_process_s for _, _, b in runs) / live_s, 2),
        "pushes_per_s": round(sum(b.pushes for _, _, b in runs) / live_s, 2),
    }


def _steps(model, data, live: LiveViewer | None, source, n: int) -> Meter:
    """``n`` mj_steps with a new thickness field every 50 steps, optionally fed to the live view."""
    th = source.next()
    with Meter(live) as m:
        for k in range(n):
            mujoco.mj_step(model, data)
            if k % 50 == 49:
                th = source.next()  # the same work with and without the live view
            q = data.qpos[:6].copy()
            if live is not None:
                live.update(th, q, PROCESS, None, data.time)
    return m


class Watched:
    """The removal hook of the cell loop, handing the state to a live view after each step."""

    def __init__(self, hook, live: LiveViewer | None) -> None:
        self.hook, self.live = hook, live

    def observe(self, plant) -> None:
        self.hook.observe(plant)
        if self.live is not None:
            self.live.update(self.hook.field.thickness_mm, plant.qpos[:6], PROCESS, None, plant.data.time)


def _with_live(scene, target, port: int):
    live = LiveViewer(scene, target, port=port)  # at the default rate, as `grindcell episode --view`
    client = _drain(live.port)
    time.sleep(2.0)
    return live, client


def _cell_toll(scene, target, update_s: float) -> dict:
    """Full cell loop (500 Hz controllers, contact, removal on the surface) alone and with the live view."""
    from cell.loop import CellLoop, sweep_reference
    from cell.plant import CellPlant
    from cell.removal_hook import RemovalInLoop
    from controllers.robot_model import controller_model
    from models.field import ThicknessField

    plant, robot = CellPlant(scene), controller_model()
    start = np.asarray(scene.config.apex_m) + np.array([-0.05, 0.0, 0.0])
    q_ref, v_ref, q0, _ = sweep_reference(plant, robot, start, [1, 0, 0], 0.1, 0.01, 40.0, CELL_Q_GUESS)
    live, client = _with_live(scene, target, 8473)

    def run(viewer: LiveViewer | None) -> Meter:
        hook = RemovalInLoop(scene, ThicknessField.from_mesh(scene.mesh_mm, 1.2), k_eff=1e-4, exponent=1.0)
        plant.reset(q0)
        loop = CellLoop(plant, robot, removal=Watched(hook, viewer))
        loop.force.set_force(40.0)
        loop.spindle.set_speed(400.0)
        with Meter(viewer) as m:
            loop.run(q_ref, v_ref)
        return m

    run(None)  # the first run builds the footprint tables
    pairs = []
    for i in range(CELL_RUNS):  # alternate as _live_toll does
        if i % 2 == 0:
            pairs.append((len(q_ref), run(None), run(live)))
        else:
            with_live = run(live)
            pairs.append((len(q_ref), run(None), with_live))
    live.close()
    client.wait(timeout=10)
    return _toll(pairs, update_s)


def _live_toll(scene, target, source, update_s: float) -> dict:
    """Bare mj_step loop alone and feeding the live view, over alternating segments."""
    model = scene.model
    data = mujoco.MjData(model)
    live, client = _with_live(scene, target, 8472)
    pairs = []
    for i in range(SEGMENTS):  # alternate (alone, live, live, alone, ...): the others' load hits both alike
        if i % 2 == 0:
            alone = _steps(model, data, None, source, SEGMENT_STEPS)
            pairs.append((SEGMENT_STEPS, alone, _steps(model, data, live, source, SEGMENT_STEPS)))
        else:
            with_live = _steps(model, data, live, source, SEGMENT_STEPS)
            pairs.append((SEGMENT_STEPS, _steps(model, data, None, source, SEGMENT_STEPS), with_live))
    live.close()
    client.wait(timeout=10)
    return _toll(pairs, update_s)


def heatmap_pushes(n_vertices: int, port: int) -> tuple:
    """Heatmap push figures on one surface size, with a draining client attached.

    Returns:
        The scene, the target, the whole-field thickness fields and the figures (a dict).
    """
    scene = build_scene(SceneConfig(min_vertices=n_vertices, visual_mesh=False))
    nv = len(scene.mesh_mm.vertices)
    rng = np.random.default_rng(0)
    target = np.full(nv, 1.0)
    fields = [1.0 + rng.uniform(-0.1, 0.4, nv) for _ in range(4)]
    tic = time.perf_counter()
    viewer = CellViewer(scene, target, port=port)
    build_s = time.perf_counter() - tic
    client = _drain(viewer.server.get_port())
    time.sleep(2.0)
    push, cpu, local, tiles = [], [], [], 0
    for i in range(REPEATS):
        t, c = time.perf_counter(), time.thread_time()
        viewer.set_thickness(fields[i % len(fields)])
        push.append(time.perf_counter() - t)
        cpu.append(time.thread_time() - c)
        time.sleep(0.05)
    grinding = Grinding(scene.mesh_mm, 1.2)
    for _ in range(REPEATS):
        th = grinding.next()
        t = time.perf_counter()
        tiles = viewer.set_thickness(th)
        local.append(time.perf_counter() - t)
        time.sleep(0.05)
    figures = {
        "vertices": nv,
        "drawn_vertices": len(viewer.display.vertices),
        "heatmap_tiles": viewer.n_tiles,
        "viewer_build_s": round(build_s, 2),
        "heatmap_push_median_ms": round(1e3 * float(np.median(push)), 3),
        "heatmap_push_min_ms": round(1e3 * min(push), 3),
        "heatmap_push_max_ms": round(1e3 * max(push), 3),
        "heatmap_push_thread_cpu_median_ms": round(1e3 * float(np.median(cpu)), 3),
        "heatmap_push_footprint_median_ms": round(1e3 * float(np.median(local)), 3),
        "heatmap_footprint_tiles": tiles,
    }
    print(
        f"heatmap push, {nv:,} vertices ({figures['drawn_vertices']:,} drawn in {viewer.n_tiles} tiles), all changed: "
        f"median {figures['heatmap_push_median_ms']:.2f} ms (min {figures['heatmap_push_min_ms']:.2f}, max "
        f"{figures['heatmap_push_max_ms']:.2f}; "
        f"this thread's CPU {figures['heatmap_push_thread_cpu_median_ms']:.2f} ms); "
        f"under a moving footprint ({tiles} tiles): median {figures['heatmap_push_footprint_median_ms']:.2f} ms"
    )
    viewer.close()
    client.wait(timeout=10)
    return scene, target, fields, figures


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--vertices", type=int, nargs="+", default=[N_VERTICES, 1_000_000], help="surface sizes of the push figures"
    )
    parser.add_argument("--push-only", action="store_true", help="only the heatmap push figures")
    args = parser.parse_args()
    by_mesh = []
    for i, n in enumerate(args.vertices):
        scene_i, target_i, fields_i, figures = heatmap_pushes(n, 8471 + 10 * i)
        by_mesh.append(figures)
        if i == 0:
            scene, target, fields = scene_i, target_i, fields_i
        del scene_i, target_i, fields_i
    if args.push_only:
        print(json.dumps({"heatmap_push_by_mesh": by_mesh}))
        return
    first = by_mesh[0]
    nv = first["vertices"]
    export = []
    for i in range(5):
        t = time.perf_counter()
        m = scene.mesh_mm.copy()
        m.visual.vertex_colors = deviation_rgb(fields[i % len(fields)] - target)
        m.export(file_type="glb")
        export.append(time.perf_counter() - t)

    update_s = update_cost_s()
    foot = _live_toll(scene, target, Grinding(scene.mesh_mm, 1.2), update_s)
    whole = _live_toll(scene, target, Whole(fields), update_s)
    cell = _cell_toll(scene, target, update_s)
    print(f"LiveViewer.update: {1e6 * update_s:.3f} us of CPU per call")
    print(f"trimesh GLB export of the same colours: median {1e3 * np.median(export):.1f} ms")
    for name, r in (("footprint updates", foot), ("whole-field updates", whole), ("full cell loop", cell)):
        print(
            f"{name}: {r['steps_per_s_alone']:.0f} steps/s alone, {r['steps_per_s_live']:.0f} with the live view; "
            f"slowdown {r['slowdown_wall_percent']:.1f} % by wall clock, {r['slowdown_gil_estimate_percent']:.1f} % "
            f"GIL-bound estimate (sim CPU/step {r['main_cpu_per_step_us'][0]:.2f} -> {r['main_cpu_per_step_us'][1]:.2f}"
            f" us, viewer threads {r['viewer_threads_cpu_share_percent']:.1f} % CPU, push process "
            f"{r['push_process_cpu_share_percent']:.1f} % CPU, {r['pushes_per_s']:.2f} pushes/s)"
        )
    result = {
        "vertices": nv,
        "heatmap_tiles": first["heatmap_tiles"],
        "heatmap_push_median_ms": first["heatmap_push_median_ms"],
        "heatmap_push_max_ms": first["heatmap_push_max_ms"],
        "heatmap_push_footprint_median_ms": first["heatmap_push_footprint_median_ms"],
        "heatmap_push_by_mesh": by_mesh,
        "trimesh_glb_export_median_ms": round(1e3 * float(np.median(export)), 2),
        "live_update_call_us": round(1e6 * update_s, 3),
        "live_pushes_per_s": foot["pushes_per_s"],
        "viewer_threads_cpu_share_percent": foot["viewer_threads_cpu_share_percent"],
        "push_process_cpu_share_percent": foot["push_process_cpu_share_percent"],
        "whole_field_live_pushes_per_s": whole["pushes_per_s"],
        "cell_loop_live_pushes_per_s": cell["pushes_per_s"],
        "mj_step_live_slowdown_wall_percent": foot["slowdown_wall_percent"],
        "mj_step_live_slowdown_gil_estimate_percent": foot["slowdown_gil_estimate_percent"],
        "mj_step_whole_field_live_slowdown_wall_percent": whole["slowdown_wall_percent"],
        "mj_step_whole_field_live_slowdown_gil_estimate_percent": whole["slowdown_gil_estimate_percent"],
        "cell_loop_steps_per_s_alone": round(cell["steps_per_s_alone"]),
        "cell_loop_live_slowdown_wall_percent": cell["slowdown_wall_percent"],
        "cell_loop_live_slowdown_gil_estimate_percent": cell["slowdown_gil_estimate_percent"],
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
