"""The hardware boundary: interfaces and slots, plant and network backends, registers, supervisor, watchdog, limits.

It imports nothing above it in ``cell/`` (the loop, the episode and the dry run build on it).
"""

from __future__ import annotations

from models.lazy import lazy_exports

# Public name -> defining module. Imported on first use (PEP 562), so that the emulator
# processes, which import a few submodules only, start without the whole boundary.
_EXPORTS = {
    "CompositeBackend": "cell.hardware.interface",
    "DeviceMap": "cell.hardware.registers",
    "HardwareBackend": "cell.hardware.interface",
    "HardwareInterface": "cell.hardware.interface",
    "HardwareLimits": "cell.hardware.limits",
    "InterfaceSpec": "cell.hardware.specs",
    "JointStreamBackend": "cell.hardware.arm_backend",
    "ModbusDeviceBackend": "cell.hardware.modbus_backend",
    "PlantBackend": "cell.hardware.plant_backend",
    "SafeStop": "cell.hardware.watchdog",
    "SafetySupervisor": "cell.hardware.supervisor",
    "Slot": "cell.hardware.slots",
    "SlotTable": "cell.hardware.slots",
    "SupervisorEvent": "cell.hardware.supervisor",
    "Watchdog": "cell.hardware.watchdog",
    "WatchdogEvent": "cell.hardware.watchdog",
    "comm_timeouts_s": "cell.hardware.register_file",
    "load_device_map": "cell.hardware.registers",
    "load_limits": "cell.hardware.limits",
    "load_registers": "cell.hardware.register_file",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
