"""Assembly of the dry-run stack: network backends, supervised boundary, emulator-backed dry run."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cell.dry_run.controller_kinematics import make_kinematics
from cell.dry_run.emulators.launch import EmulatorSet
from cell.dry_run.kinematics import HOME_Q, ToolKinematics
from cell.dry_run.report import DryRunReport
from cell.dry_run.runner import DryRunConfig, run_dry_run
from cell.dry_run.trajectory import StandoffTrajectory, raster_trajectory
from cell.hardware.arm_backend import JointStreamBackend
from cell.hardware.interface import CompositeBackend, HardwareInterface
from cell.hardware.limits import HardwareLimits
from cell.hardware.modbus_backend import ModbusDeviceBackend
from cell.hardware.registers import comm_timeouts_s, load_device_map
from cell.hardware.supervisor import SafetySupervisor


@dataclass(frozen=True)
class Endpoints:
    """Network addresses of the three devices (host, port)."""

    arm: tuple[str, int]
    spindle: tuple[str, int]
    actuator: tuple[str, int]


def network_backend(
    endpoints: Endpoints,
    period_s: float,
    registers: str | Path | None = None,
    modbus_transport: str = "inline",
) -> CompositeBackend:
    """Build the arm (GJS1) + spindle and actuator (Modbus TCP) backends, not yet connected.

    Args:
        endpoints: Device addresses.
        period_s: Control period [s].
        registers: Register-map TOML; the shipped one when None.
        modbus_transport: ``inline`` or ``thread`` (see ``modbus_link``).
    """
    timeout = 1.5 * period_s
    return CompositeBackend(
        [
            JointStreamBackend(*endpoints.arm, period_s=period_s),
            *(
                ModbusDeviceBackend(d, *getattr(endpoints, d), load_device_map(d, registers), timeout, modbus_transport)
                for d in ("spindle", "actuator")
            ),
        ]
    )


def check_stall_limits(
    limits: HardwareLimits, period_s: float, registers: str | Path | None = None, source: str = "limits"
) -> None:
    """Refuse stall limits under two periods or not below the Modbus drives' own comm timeouts.

    Args:
        limits: The hardware limits.
        period_s: Control period [s].
        registers: Register file whose ``comm_timeout_s`` the limits are checked against; the
            shipped one when None.
        source: Where the limits came from, for the message (``limits file 'a.toml'``).
    """
    own = comm_timeouts_s(registers)
    own.pop("arm")  # the arm's own timeout holds it still: its safe state, whichever fires first
    limits.check_against(period_s, own, source)


def supervised(
    backend, limits: HardwareLimits, period_s: float, arm: ToolKinematics | None = None
) -> HardwareInterface:
    """Wrap ``backend`` in the boundary with a safety supervisor on ``arm`` (the controller's model)."""
    arm = arm or make_kinematics()
    return HardwareInterface(backend, SafetySupervisor(limits, arm.tool_position, period_s))


def default_trajectory(
    duration_s: float,
    period_s: float,
    force_n: float = 40.0,
    spindle_rpm: float = 400.0,
    arm: ToolKinematics | None = None,
) -> StandoffTrajectory:
    """The synthetic standoff raster from the emulator's home pose, lasting ``duration_s`` [s]."""
    return raster_trajectory(
        np.asarray(HOME_Q),
        dt_s=period_s,
        force_n=force_n,
        spindle_rpm=spindle_rpm,
        duration_s=duration_s,
        spin_up_s=min(0.5, duration_s / 4),
        arm=arm,
    )


def dry_run_on_emulators(
    log_path: str | Path,
    traj: StandoffTrajectory,
    limits: HardwareLimits,
    config: DryRunConfig | None = None,
    registers: str | Path | None = None,
    extra: dict[str, tuple[str, ...]] | None = None,
    progress=None,
    modbus_transport: str = "inline",
    arm: ToolKinematics | None = None,
    on_start=None,
    emulator_rt_priority: int = 0,
) -> DryRunReport:
    """Start the three emulators on loopback, dry-run ``traj`` against them, stop them.

    Args:
        log_path: HDF5 log to write.
        traj: Trajectory at the control period.
        limits: Safety limits.
        config: Loop settings.
        registers: Register-map TOML; the shipped one when None.
        extra: Extra emulator arguments per device (e.g. a twin for the arm). Unless it gives
            the arm a ``--q0``, the emulated arm starts at the trajectory's first reference (a
            real arm is brought there by the dry run's approach phase).
        progress: Progress callback, see ``run_dry_run``.
        modbus_transport: ``inline`` or ``thread``.
        arm: Kinematics of the supervisor and the safe stop; the controller's model when None.
        on_start: Called with the running ``EmulatorSet`` before the run (e.g. to print ports).
        emulator_rt_priority: SCHED_FIFO priority of the emulator processes (0: normal), see
            ``EmulatorSet``.
    """
    config = config or DryRunConfig()
    period = 1.0 / config.rate_hz
    check_stall_limits(limits, period, registers)
    extra = dict(extra or {})
    if "--q0" not in extra.get("arm", ()):  # the emulated arm starts where the trajectory does
        extra["arm"] = (*extra.get("arm", ()), "--q0", ",".join(repr(float(v)) for v in traj.q[0]))
    if registers is not None:  # the emulators serve the register file the backends read
        for d in ("arm", "spindle", "actuator"):
            extra[d] = (*extra.get(d, ()), "--registers", str(registers))
    with EmulatorSet(extra, emulator_rt_priority) as emus:
        if on_start is not None:
            on_start(emus)
        ep = Endpoints(*(("127.0.0.1", emus[d].port) for d in ("arm", "spindle", "actuator")))
        with network_backend(ep, period, registers, modbus_transport) as backend:
            hw = supervised(backend, limits, period, arm)
            return run_dry_run(hw, traj, limits, log_path, config, arm, progress)
