"""Control-loop cycle statistics of a HIL dry run against the loopback emulators (default 60 s)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from timer_peer import c_timer_loop, python_timer_loop  # beside this script, first on sys.path

from cell.dry_run.episode_trajectory import episode_trajectory
from cell.dry_run.runner import DryRunConfig
from cell.dry_run.stack import default_trajectory, dry_run_on_emulators
from cell.hardware.limits import load_limits


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures.

    Usage: ``PYTHONPATH=. python bench/bench_dry_run.py [--episode [CONFIG]] [--twin mujoco]
    [--duration-s 60] [--rate-hz 500] [--rt-priority N] [--emulator-rt-priority N]``.
    Without ``--episode`` it drives the synthetic raster; with it, the planned episode's first
    zone(s) at the standoff with the decision maker's set-points, cut to ``--duration-s``.
    Prints the run summary, then one JSON line with units in the key names. Goal: p99 cycle
    time under 2 ms and no deadline miss on an idle machine; the JSON carries the load average
    before and after, since a shared machine inflates both figures. Before the dry run, two
    peers run for the same duration at the same rate and count misses by the same rule: a
    Python loop that only sleeps to its deadlines and a C loop (clock_nanosleep, mlockall,
    SCHED_FIFO at ``--rt-priority`` when given), bench/timer_peer.py; their misses are what the
    machine alone costs (``--peer-s 0`` skips them).
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=60.0, help="run duration [s] (raster, or episode cut)")
    ap.add_argument(
        "--episode", nargs="?", const="", default=None, metavar="CONFIG", help="dry-run the planned episode"
    )
    ap.add_argument("--zones", type=int, default=1, help="with --episode: zones from the first")
    ap.add_argument("--twin", default="first-order", help="arm emulator twin: first-order, mujoco, module:factory")
    ap.add_argument("--rate-hz", type=float, default=500.0, help="control rate [Hz]")
    ap.add_argument("--modbus-transport", choices=("inline", "thread"), default="inline")
    ap.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority of the loop (0: normal)")
    ap.add_argument(
        "--emulator-rt-priority",
        type=int,
        default=0,
        help="SCHED_FIFO priority of the emulator processes (0: normal); they stand for devices on their own CPUs",
    )
    ap.add_argument(
        "--stall-cycles",
        type=int,
        default=None,
        help="override the watchdog stall limit (shipped: 3) so a busy machine does not end the run",
    )
    ap.add_argument("--peer-s", type=float, default=None, help="peer loop duration [s] (default: --duration-s)")
    ap.add_argument("--out", type=Path, default=None, help="keep the log here (default: a temp folder)")
    args = ap.parse_args(argv)
    config = DryRunConfig(rate_hz=args.rate_hz, rt_priority=args.rt_priority)
    limits = load_limits()
    if args.stall_cycles is not None:
        limits = dataclasses.replace(limits, stall_cycles=args.stall_cycles)
    period = 1.0 / config.rate_hz
    if args.episode is None:
        traj = default_trajectory(args.duration_s, period)
    else:
        traj = episode_trajectory(args.episode or None, args.zones, period_s=period, limits=limits)
        traj = traj.head(args.duration_s)
    peer_s = args.duration_s if args.peer_s is None else args.peer_s
    peers = {}
    if peer_s > 0:
        print(f"peers: {peer_s:g} s each of do-nothing Python and C loops at {config.rate_hz:g} Hz", flush=True)
        peers["python"] = python_timer_loop(config.rate_hz, peer_s)
        peers["c"] = c_timer_loop(config.rate_hz, peer_s, args.rt_priority)
        for name, fig in peers.items():
            print(f"peer {name}: {fig}", flush=True)
    load_before = os.getloadavg()
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        log_path = (args.out or Path(tmp)) / "bench_dry_run.h5"
        extra = {"arm": ("--twin", args.twin)}
        emulators = {}
        report = dry_run_on_emulators(
            log_path,
            traj,
            limits,
            config,
            None,
            extra,
            None,
            args.modbus_transport,
            on_start=lambda emus: emulators.update(scheduling=emus.scheduling),
            emulator_rt_priority=args.emulator_rt_priority,
        )
        print(report.summary())
    wall = time.monotonic() - t0
    load_after = os.getloadavg()
    ct, cp = report.cycle_time_s, report.cycle_period_s
    figures = {
        "status": report.status,
        "trajectory": report.trajectory.get("source", "synthetic raster"),
        "zones": [
            {k: z[k] for k in ("zone", "force_n", "spindle_rpm", "feed_mm_s")}
            for z in report.trajectory.get("zones", [])
        ],
        "twin": args.twin,
        "rate_hz": config.rate_hz,
        "modbus_transport": args.modbus_transport,
        "scheduling": report.scheduling,
        "emulator_scheduling": emulators.get("scheduling", "normal"),
        "stall_cycles": limits.stall_cycles,
        "cycles": report.cycles,
        "run_duration_s": round(report.duration_s, 3),
        "wall_s": round(wall, 3),
        "cycle_time_p50_ms": round(ct["p50"] * 1e3, 4),
        "cycle_time_p99_ms": round(ct["p99"] * 1e3, 4),
        "cycle_time_max_ms": round(ct["max"] * 1e3, 4),
        "cycle_period_p50_ms": round(cp["p50"] * 1e3, 4),
        "cycle_period_p99_ms": round(cp["p99"] * 1e3, 4),
        "cycle_period_max_ms": round(cp["max"] * 1e3, 4),
        "deadline_misses": report.deadline_misses,
        "skipped_ticks": report.skipped_ticks,
        "tool_tracking_rms_mm": round(report.tracking.get("tool_position_m", {}).get("rms", float("nan")) * 1e3, 5),
        "late_readbacks": sum(e["kind"] == "late" for e in report.watchdog_events),
        "goal_p99_under_2ms": ct["p99"] < 2e-3,
        "goal_no_deadline_miss": report.deadline_misses == 0,
        "peer_s": peer_s,
        "load_avg_1min_before": round(load_before[0], 2),
        "load_avg_1min_after": round(load_after[0], 2),
        "cpu_count": os.cpu_count(),
    }
    for name in ("python", "c"):
        fig = peers.get(name, {})
        figures[f"peer_{name}_deadline_misses"] = fig.get("deadline_misses")
        figures[f"peer_{name}_max_wake_latency_ms"] = fig.get("max_wake_latency_ms")
    figures["peer_c_scheduling"] = peers.get("c", {}).get("scheduling", peers.get("c", {}).get("skipped"))
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
