"""The dry-run report: cycle-time statistics, deadline misses, tracking errors, every event."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from cell.dry_run.log import PHASES, HilLog
from cell.hardware.specs import joint_names

SETTLE_S = 0.5
"""Force and spindle errors count as settled this long after their set-point last changed [s]."""


def _stats(x: np.ndarray) -> dict[str, float]:
    if len(x) == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {
        "p50": float(np.percentile(x, 50)),
        "p99": float(np.percentile(x, 99)),
        "max": float(np.max(x)),
    }


def _err(err: np.ndarray) -> dict[str, float]:
    if len(err) == 0:
        return {"rms": float("nan"), "max_abs": float("nan"), "samples": 0}
    return {
        "rms": float(np.sqrt(np.mean(err**2))),
        "max_abs": float(np.max(np.abs(err))),
        "samples": len(err),
    }


@dataclass
class DryRunReport:
    """What a dry run did (units in the key names; times of events are monotonic [s]).

    Attributes:
        status: ``completed``; ``completed_with_rejections`` when the run went to its end but
            the supervisor rejected at least one command (it sent a safe value instead);
            ``safe_stop`` (the watchdog stopped the cell), ``interrupted`` (the operator did,
            SIGINT or SIGTERM: the safe stop ran) or ``error``.
        error: The error message when status is ``error``.
        cycles: Cycles run (= rows in the log).
        duration_s: Wall time from the first to the last cycle [s].
        period_s: Nominal period [s].
        cycle_time_s: Compute time of a cycle (read, supervise, write, log) p50/p99/max [s].
        cycle_period_s: Start-to-start interval p50/p99/max [s].
        wake_latency_s: How late each cycle woke after the deadline it slept to, p50/p99/max [s].
        deadline_misses: Cycles whose work ended after their deadline.
        skipped_ticks: Deadlines passed over after misses.
        tracking: Command (previous cycle) vs readback errors during the ``run`` phase, rms
            and max; ``*_settled`` only ``SETTLE_S`` after the set-point last changed.
        supervisor_counts: Clamped and rejected commands: ``{"clamp": n, "reject": n,
            "by_interface": {interface: {"clamp": n, "reject": n}}}``.
        stalls: Late readbacks (older than 1.5 periods) split by cause: ``by_device`` counts
            per device the episodes the host caused (the loop itself was late) and those the
            device caused (the loop ran on time), with the worst age [ms]; ``host_stalls``
            counts distinct host stalls (one seen by every device counts once),
            ``device_stalls`` the device episodes, ``worst_host_ms`` / ``worst_device_ms``
            their worst ages; ``limit_ms`` the stall limits.
        supervisor_events: Every clamp or rejection.
        watchdog_events: Every watchdog observation.
        safe_stop: Trigger and duration of the safe stop, if any.
        log_path: The HDF5 log.
        scheduling: The loop thread's scheduling (``normal`` or ``SCHED_FIFO <priority>``).
        trajectory: What was driven (``StandoffTrajectory.meta``: source, standoff, zones
            with the decision maker's force, spindle speed and feed).
    """

    status: str
    error: str
    cycles: int
    duration_s: float
    period_s: float
    cycle_time_s: dict[str, float]
    cycle_period_s: dict[str, float]
    deadline_misses: int
    skipped_ticks: int
    tracking: dict[str, dict]
    wake_latency_s: dict[str, float] = field(default_factory=dict)
    supervisor_counts: dict = field(default_factory=dict)
    stalls: dict = field(default_factory=dict)
    supervisor_events: list[dict] = field(default_factory=list)
    watchdog_events: list[dict] = field(default_factory=list)
    safe_stop: dict | None = None
    log_path: str = ""
    scheduling: str = "normal"
    trajectory: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Return the report as JSON-able values."""
        return asdict(self)

    def to_json(self) -> str:
        """Return the report as JSON text."""
        return json.dumps(self.to_dict(), indent=1, allow_nan=True)

    def event_rows(self) -> dict[str, list[dict]]:
        """Return the events by kind, for the log."""
        return {"supervisor": self.supervisor_events, "watchdog": self.watchdog_events}

    def summary(self) -> str:
        """Return a few human-readable lines."""
        ct, cp = self.cycle_time_s, self.cycle_period_s
        lines = [
            f"status: {self.status}{' (' + self.error + ')' if self.error else ''}",
            f"cycles: {self.cycles} in {self.duration_s:.2f} s at {1 / self.period_s:g} Hz ({self.scheduling})",
            f"cycle time [ms]: p50 {ct['p50'] * 1e3:.3f}  p99 {ct['p99'] * 1e3:.3f}  max {ct['max'] * 1e3:.3f}",
            f"cycle period [ms]: p50 {cp['p50'] * 1e3:.3f}  p99 {cp['p99'] * 1e3:.3f}  max {cp['max'] * 1e3:.3f}",
            f"deadline misses: {self.deadline_misses} (skipped ticks {self.skipped_ticks})",
        ]
        wl = self.wake_latency_s
        if wl:
            lines.append(
                f"wake-up latency [ms]: p50 {wl['p50'] * 1e3:.3f}  p99 {wl['p99'] * 1e3:.3f}  max {wl['max'] * 1e3:.3f}"
            )
        sc = self.supervisor_counts
        if sc:
            lines.append(f"supervisor: {sc['clamp']} commands clamped, {sc['reject']} rejected")
        st = self.stalls
        if st:
            lines.append(
                f"stalls (readback late): {st['host_stalls']} host (the loop itself late, worst "
                f"{st['worst_host_ms']:.1f} ms), {st['device_stalls']} device (loop on time, worst "
                f"{st['worst_device_ms']:.1f} ms); stall limits [ms] "
                + ", ".join(f"{d} {v:g}" for d, v in st["limit_ms"].items())
            )
        tr = self.trajectory
        if tr.get("source"):
            lines.append(f"trajectory: {tr['source']}, standoff {tr.get('standoff_mm', 0):g} mm")
        for z in tr.get("zones", []):
            lines.append(
                f"zone {z['zone']} ({z['region']}): F {z['force_n']:.1f} N  Rs {z['spindle_rpm']:.0f} rpm  "
                f"Ms {z['feed_mm_s']:.2f} mm/s ({z['source']}), {z['duration_s']:.1f} s; gauged "
                f"{z['measured_mm']:.3f} mm, target {z['target_mm']:.3f} mm, predicted removal "
                f"{1e3 * z['predicted_removal_mm']:.1f} um"
            )
        for key, t in self.tracking.items():
            if "rms" in t:
                lines.append(f"tracking {key}: rms {t['rms']:.4g}  max {t['max_abs']:.4g}")
        kinds: dict[str, int] = {}
        for e in self.supervisor_events:
            k = f"{e['interface']} {e['action']} ({e['reason']})"
            kinds[k] = kinds.get(k, 0) + 1
        for k, n in sorted(kinds.items()):
            lines.append(f"supervisor: {n} x {k}")
        for e in self.watchdog_events:
            if e["kind"] not in ("late", "recovered"):
                cause = f" ({e['cause']} stall)" if e["cause"] else ""
                lines.append(f"watchdog: cycle {e['cycle']} {e['device']} {e['kind']}{cause}: {e['detail']}")
        for dev, c in sorted(st.get("by_device", {}).items()):
            lines.append(
                f"watchdog: {dev} readback late {c['host'] + c['device']} times: {c['host']} host, "
                f"{c['device']} device, worst {c['worst_ms']:.1f} ms"
            )
        if self.safe_stop:
            lines.append(f"safe stop: {json.dumps(self.safe_stop)}")
        return "\n".join(lines)


def _supervisor_counts(events) -> dict:
    counts = {"clamp": 0, "reject": 0, "by_interface": {}}
    for e in events:
        counts[e.action] += 1
        per = counts["by_interface"].setdefault(e.interface, {"clamp": 0, "reject": 0})
        per[e.action] += 1
    return counts


def _stalls(watchdog) -> dict:
    """Late-readback episodes by device and cause, from the watchdog's events."""
    by_device = {d: {"host": 0, "device": 0, "worst_ms": 0.0} for d in watchdog.devices}
    worst = {"host": 0.0, "device": 0.0}
    host_cycles, device_stalls = set(), 0
    first: dict[str, int] = {}
    episodes = []  # (device, first cycle, worst age [s], cause)
    for e in watchdog.events:
        if e.kind == "late":
            first[e.device] = e.cycle
        elif e.kind == "recovered" and e.device in first:
            episodes.append((e.device, first.pop(e.device), e.age_s, e.cause))
    episodes += [(d, c, age, cause) for d, (age, cause, c) in watchdog.open_episodes().items()]
    for device, cycle, age_s, cause in episodes:
        d = by_device[device]
        d[cause] += 1
        d["worst_ms"] = max(d["worst_ms"], 1e3 * age_s)
        worst[cause] = max(worst[cause], 1e3 * age_s)
        if cause == "host":
            host_cycles.add(cycle)
        else:
            device_stalls += 1
    return {
        "host_stalls": len(host_cycles),
        "device_stalls": device_stalls,
        "worst_host_ms": worst["host"],
        "worst_device_ms": worst["device"],
        "by_device": by_device,
        "limit_ms": {d: 1e3 * v for d, v in watchdog.limit_s.items()},
    }


def _tracking(log: HilLog, arm) -> dict[str, dict]:
    phase = log.cols["phase"][: log.n]
    k = np.flatnonzero(phase == PHASES["run"])
    k = k[k >= 1]
    out: dict[str, dict] = {}
    fresh = log.column("state", "arm/fresh")[k] >= 0.5
    ka = k[fresh]
    q_sent = np.column_stack([log.column("sent", f"arm/{j}/position") for j in joint_names()])
    q_meas = np.column_stack([log.column("state", f"arm/{j}/position") for j in joint_names()])
    err = q_sent[ka - 1] - q_meas[ka]
    for i, j in enumerate(joint_names()):
        out[f"arm/{j}/position_rad"] = _err(err[:, i])
    sub = ka[:: max(1, len(ka) // 2000)]
    if len(sub):
        d = [np.linalg.norm(arm.tool_position(q_sent[i - 1]) - arm.tool_position(q_meas[i])) for i in sub]
        out["tool_position_m"] = _err(np.asarray(d))
    t = log.cols["t_mono_s"][: log.n]
    for name, unit in (("actuator/force", "n"), ("spindle/speed", "rpm")):
        dev = name.split("/")[0]
        kk = k[log.column("state", f"{dev}/fresh")[k] >= 0.5]
        sent = log.column("sent", name)
        e = sent[kk - 1] - log.column("state", name)[kk]
        out[f"{name}_{unit}"] = _err(e)
        changed = np.flatnonzero(np.diff(sent, prepend=np.nan) != 0.0)
        last = np.zeros(log.n, dtype=int)
        last[changed] = changed
        last = np.maximum.accumulate(last)
        settled = t[kk] - t[last[kk - 1]] >= SETTLE_S
        out[f"{name}_{unit}_settled"] = _err(e[settled])
    return out


def build_report(
    log: HilLog,
    period_s,
    status,
    error,
    misses,
    skipped,
    sup_events,
    watchdog,
    stop,
    arm,
    log_path: Path,
    scheduling: str = "normal",
    trajectory: dict | None = None,
) -> DryRunReport:
    """Compute the report from the in-memory log and the event lists."""
    n = log.n
    t = log.cols["t_mono_s"][:n]
    safe = None
    if watchdog.trip is not None:
        trip = watchdog.trip._asdict()
        safe = {
            "trigger": trip,
            "started_t_s": stop.started_t,
            "done_t_s": stop.done_t,
            "duration_s": None if stop.done_t is None else stop.done_t - stop.started_t,
            "retract_error": stop.retract_error,
        }
    return DryRunReport(
        status=status,
        error=error,
        cycles=n,
        duration_s=float(t[-1] - t[0]) if n else 0.0,
        period_s=period_s,
        cycle_time_s=_stats(log.cols["work_s"][:n]),
        cycle_period_s=_stats(np.diff(t)),
        deadline_misses=misses,
        skipped_ticks=skipped,
        tracking=_tracking(log, arm) if n > 1 else {},
        wake_latency_s=_stats(log.cols["wake_s"][:n]),
        supervisor_counts=_supervisor_counts(sup_events),
        stalls=_stalls(watchdog),
        supervisor_events=[e._asdict() for e in sup_events],
        watchdog_events=[e._asdict() for e in watchdog.events],
        safe_stop=safe,
        log_path=str(log_path),
        scheduling=scheduling,
        trajectory=dict(trajectory or {}),
    )
