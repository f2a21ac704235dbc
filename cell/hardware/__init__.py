"""Hardware-in-the-loop layer: the hardware boundary, network backends, supervisor, dry runs."""

from __future__ import annotations

from importlib import import_module

# Public name -> defining module. Imported on first use (PEP 562), so that the emulator
# processes, which import a few submodules only, start without h5py and the whole stack.
_EXPORTS = {
    "CompositeBackend": "cell.hardware.interface",
    "ControllerKinematics": "cell.hardware.kinematics",
    "DHArm": "cell.hardware.kinematics",
    "DeviceMap": "cell.hardware.registers",
    "DryRunConfig": "cell.hardware.dry_run",
    "DryRunReport": "cell.hardware.dry_run_report",
    "Endpoints": "cell.hardware.stack",
    "HOME_Q": "cell.hardware.kinematics",
    "HardwareBackend": "cell.hardware.interface",
    "HardwareInterface": "cell.hardware.interface",
    "HilLog": "cell.hardware.hil_log",
    "InterfaceSpec": "cell.hardware.interface",
    "JointStreamBackend": "cell.hardware.arm_backend",
    "MujocoJointTwin": "cell.hardware.emulators.mujoco_twin",
    "ModbusDeviceBackend": "cell.hardware.modbus_backend",
    "PlantBackend": "cell.hardware.plant_backend",
    "SafeStop": "cell.hardware.watchdog",
    "Slot": "cell.hardware.slots",
    "SlotTable": "cell.hardware.slots",
    "SafetyLimits": "cell.hardware.limits",
    "SafetySupervisor": "cell.hardware.supervisor",
    "StandoffTrajectory": "cell.hardware.trajectory",
    "SupervisorEvent": "cell.hardware.supervisor",
    "ToolKinematics": "cell.hardware.kinematics",
    "TwinBackend": "cell.hardware.twin_backend",
    "Watchdog": "cell.hardware.watchdog",
    "WatchdogEvent": "cell.hardware.watchdog",
    "ZoneSetpoints": "cell.hardware.episode_trajectory",
    "default_trajectory": "cell.hardware.stack",
    "dry_run_on_emulators": "cell.hardware.stack",
    "episode_trajectory": "cell.hardware.episode_trajectory",
    "load_device_map": "cell.hardware.registers",
    "load_limits": "cell.hardware.limits",
    "load_trajectory": "cell.hardware.trajectory",
    "make_kinematics": "cell.hardware.kinematics",
    "network_backend": "cell.hardware.stack",
    "raster_trajectory": "cell.hardware.trajectory",
    "read_log": "cell.hardware.hil_log",
    "run_dry_run": "cell.hardware.dry_run",
    "supervised": "cell.hardware.stack",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'cell.hardware' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
