"""Device emulators (separate processes on loopback) speaking the cell's real protocols."""

from __future__ import annotations

from importlib import import_module

# Public name -> defining module, imported on first use (PEP 562): an emulator process imports
# only its own modules (the MuJoCo twin's plant only with ``--twin mujoco``).
_EXPORTS = {
    "EmulatorProcess": "cell.dry_run.emulators.launch",
    "EmulatorSet": "cell.dry_run.emulators.launch",
    "FirstOrderJointTwin": "cell.dry_run.emulators.twin",
    "JointTwin": "cell.dry_run.emulators.twin",
    "MujocoJointTwin": "cell.dry_run.emulators.mujoco_twin",
    "make_twin": "cell.dry_run.emulators.twin",
    "spawn_emulator": "cell.dry_run.emulators.launch",
    "wait_ready": "cell.dry_run.emulators.launch",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'cell.dry_run.emulators' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
