"""What ``grindcell dry-run`` does with checked arguments: load the files, build the trajectory, run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cell.dry_run.controller_kinematics import ControllerKinematics, make_kinematics
from cell.dry_run.episode_trajectory import STANDOFF_MM, episode_trajectory
from cell.dry_run.report import DryRunReport
from cell.dry_run.runner import DryRunConfig, run_dry_run
from cell.dry_run.stack import (
    Endpoints,
    check_stall_limits,
    default_trajectory,
    dry_run_on_emulators,
    network_backend,
    supervised,
)
from cell.dry_run.trajectory import load_trajectory
from cell.hardware.limits import DEFAULT_LIMITS, HardwareLimits, load_limits
from cell.hardware.register_file import load_registers
from models.errors import ConfigError


def trajectory_from_args(a: argparse.Namespace, period_s: float, arm, limits: HardwareLimits):
    """The trajectory the arguments ask for: a saved one, the planned episode, or the raster."""
    if a.trajectory is not None:
        return load_trajectory(a.trajectory)
    if a.episode is not None:
        if not isinstance(arm, ControllerKinematics):
            raise ConfigError("--episode needs --kinematics controller (the planner's robot model)")
        print("planning the episode ...", file=sys.stderr)
        traj = episode_trajectory(
            a.episode,
            1 if a.zones is None else a.zones,
            STANDOFF_MM if a.standoff_mm is None else a.standoff_mm,
            period_s,
            a.force_n,
            a.spindle_rpm,
            a.feed_mm_s,
            limits,
        )
        return traj if a.duration_s is None else traj.head(a.duration_s)
    force = 40.0 if a.force_n is None else a.force_n
    rpm = 400.0 if a.spindle_rpm is None else a.spindle_rpm
    return default_trajectory(10.0 if a.duration_s is None else a.duration_s, period_s, force, rpm, arm)


def dry_run_from_args(a: argparse.Namespace, log_path: Path, progress=None, on_start=None) -> DryRunReport:
    """Load and cross-check the hardware files, build the trajectory, and run against devices or emulators.

    Args:
        a: The checked arguments (``cell.dry_run.args``).
        log_path: HDF5 log to write.
        progress: Progress callback, see ``run_dry_run``.
        on_start: Called with the running emulators (when no device addresses were given).
    """
    config = DryRunConfig(rate_hz=a.rate_hz, rt_priority=a.rt_priority)
    period = 1.0 / config.rate_hz
    limits = load_limits(a.limits)
    load_registers(a.registers)  # every table and key of the file, before any work
    check_stall_limits(limits, period, a.registers, f"limits file {str(a.limits or DEFAULT_LIMITS)!r}")
    arm = make_kinematics(a.kinematics)
    traj = trajectory_from_args(a, period, arm, limits)
    if a.arm is not None:
        ep = Endpoints(*((e.host, e.port) for e in (a.arm, a.spindle, a.actuator)))
        with network_backend(ep, period, a.registers, a.modbus_transport) as backend:
            hw = supervised(backend, limits, period, arm)
            return run_dry_run(hw, traj, limits, log_path, config, arm, progress)
    return dry_run_on_emulators(
        log_path,
        traj,
        limits,
        config,
        a.registers,
        {"arm": ("--twin", a.twin)},
        progress,
        a.modbus_transport,
        arm,
        on_start,
        emulator_rt_priority=a.emulator_rt_priority,
    )
