"""Control-loop cycle statistics of dry runs against the loopback emulators (default one run of 60 s)."""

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
from cell.hardware.limits import DEVICES, StallLimits, WatchdogLimits, load_limits


def one_run(args, config, limits, traj) -> dict:
    """Peers, then one dry run against the emulators; return its figures."""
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
    ct, cp, wl, st = report.cycle_time_s, report.cycle_period_s, report.wake_latency_s, report.stalls
    trip = (report.safe_stop or {}).get("trigger") or {}
    figures = {
        "status": report.status,
        "trip": {k: trip.get(k) for k in ("device", "kind", "cause", "age_s", "detail")} if trip else None,
        "cycles": report.cycles,
        "run_duration_s": round(report.duration_s, 3),
        "wall_s": round(wall, 3),
        "cycle_time_p50_ms": round(ct["p50"] * 1e3, 4),
        "cycle_time_p99_ms": round(ct["p99"] * 1e3, 4),
        "cycle_time_max_ms": round(ct["max"] * 1e3, 4),
        "cycle_period_p50_ms": round(cp["p50"] * 1e3, 4),
        "cycle_period_p99_ms": round(cp["p99"] * 1e3, 4),
        "cycle_period_max_ms": round(cp["max"] * 1e3, 4),
        "wake_latency_p99_ms": round(wl["p99"] * 1e3, 4),
        "wake_latency_max_ms": round(wl["max"] * 1e3, 4),
        "deadline_misses": report.deadline_misses,
        "skipped_ticks": report.skipped_ticks,
        "host_stalls": st["host_stalls"],
        "device_stalls": st["device_stalls"],
        "worst_host_stall_ms": round(st["worst_host_ms"], 3),
        "worst_device_stall_ms": round(st["worst_device_ms"], 3),
        "stalls_by_device": st["by_device"],
        "tool_tracking_rms_mm": round(report.tracking.get("tool_position_m", {}).get("rms", float("nan")) * 1e3, 5),
        "supervisor_clamped": report.supervisor_counts["clamp"],
        "supervisor_rejected": report.supervisor_counts["reject"],
        "scheduling": report.scheduling,
        "emulator_scheduling": emulators.get("scheduling", "normal"),
        "peer_s": peer_s,
        "load_avg_1min_before": round(load_before[0], 2),
        "load_avg_1min_after": round(load_after[0], 2),
    }
    for name in ("python", "c"):
        fig = peers.get(name, {})
        figures[f"peer_{name}_deadline_misses"] = fig.get("deadline_misses")
        figures[f"peer_{name}_max_wake_latency_ms"] = fig.get("max_wake_latency_ms")
    figures["peer_c_scheduling"] = peers.get("c", {}).get("scheduling", peers.get("c", {}).get("skipped"))
    c_misses = figures["peer_c_deadline_misses"]
    figures["misses_over_c_peer"] = (
        round(report.deadline_misses / max(c_misses, 1), 3) if isinstance(c_misses, int) else None
    )
    return figures


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures.

    Usage: ``PYTHONPATH=. python bench/bench_dry_run.py [--runs 5] [--episode [CONFIG]]
    [--twin mujoco] [--duration-s 60] [--rate-hz 500] [--rt-priority N] [--emulator-rt-priority N]
    [--stall-limit-ms MS]``. Without ``--episode`` it drives the synthetic raster; with it, the
    planned episode's first zone(s) at the standoff with the decision maker's set-points, cut to
    ``--duration-s``. Each run: two peers for the same duration at the same rate, counting misses
    by the same rule (a Python loop that only sleeps to its deadlines and a C loop with
    clock_nanosleep, mlockall and SCHED_FIFO at ``--rt-priority`` when given, bench/timer_peer.py;
    their misses are what the machine alone costs, ``--peer-s 0`` skips them), then the dry run
    with the shipped limits (``--stall-limit-ms`` overrides every device's). Prints each run's
    summary, then one JSON line with units in the key names: the runs' figures and the goals of
    issue 17 (at least 4 of 5 runs complete, cycle-time p99 under 2 ms, deadline misses at most
    1.5x the C peer's in the same run), with the host/device split of the stalls and the load
    average before and after each run (a shared machine inflates every figure).
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1, help="dry runs (each with its peers); the goal is met on 4 of 5")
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
        "--stall-limit-ms", type=float, default=None, help="override every device's stall limit (shipped: 100 ms)"
    )
    ap.add_argument("--peer-s", type=float, default=None, help="peer loop duration [s] (default: --duration-s)")
    ap.add_argument("--out", type=Path, default=None, help="keep the last log here (default: a temp folder)")
    args = ap.parse_args(argv)
    config = DryRunConfig(rate_hz=args.rate_hz, rt_priority=args.rt_priority)
    limits = load_limits()
    if args.stall_limit_ms is not None:
        stall = StallLimits(**dict.fromkeys(DEVICES, args.stall_limit_ms))
        limits = dataclasses.replace(limits, watchdog=WatchdogLimits(stall))
    period = 1.0 / config.rate_hz
    if args.episode is None:
        traj = default_trajectory(args.duration_s, period)
    else:
        traj = episode_trajectory(args.episode or None, args.zones, period_s=period, limits=limits)
        traj = traj.head(args.duration_s)
    runs = []
    for k in range(args.runs):
        print(f"run {k + 1} of {args.runs}", flush=True)
        runs.append(one_run(args, config, limits, traj))
        print(json.dumps(runs[-1]), flush=True)
    completed = sum(r["status"] == "completed" for r in runs)
    ratios = [r["misses_over_c_peer"] for r in runs if r["misses_over_c_peer"] is not None]
    figures = {
        "trajectory": traj.meta.get("source", "synthetic raster"),
        "twin": args.twin,
        "rate_hz": config.rate_hz,
        "modbus_transport": args.modbus_transport,
        "stall_limit_ms": dataclasses.asdict(limits.watchdog.stall_limit_ms),
        "duration_s": args.duration_s,
        "runs": args.runs,
        "completed_runs": completed,
        "cycle_time_p99_ms_max": max(r["cycle_time_p99_ms"] for r in runs),
        "deadline_misses": [r["deadline_misses"] for r in runs],
        "peer_c_deadline_misses": [r["peer_c_deadline_misses"] for r in runs],
        "misses_over_c_peer": ratios,
        "host_stalls": [r["host_stalls"] for r in runs],
        "device_stalls": [r["device_stalls"] for r in runs],
        "worst_host_stall_ms": [r["worst_host_stall_ms"] for r in runs],
        "worst_device_stall_ms": [r["worst_device_stall_ms"] for r in runs],
        "statuses": [r["status"] for r in runs],
        "trips": [r["trip"] for r in runs],
        "goal_completed_4_of_5": completed >= 0.8 * args.runs,
        "goal_p99_under_2ms": all(r["cycle_time_p99_ms"] < 2.0 for r in runs),
        "goal_misses_within_1_5x_c_peer": bool(ratios) and all(x <= 1.5 for x in ratios),
        "load_avg_1min_before": [r["load_avg_1min_before"] for r in runs],
        "cpu_count": os.cpu_count(),
    }
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
