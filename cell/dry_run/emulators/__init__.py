"""Device emulators (separate processes on loopback) speaking the cell's real protocols."""

from __future__ import annotations

from models.lazy import lazy_exports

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

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
