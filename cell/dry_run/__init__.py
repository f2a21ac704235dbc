"""The dry-run application: trajectories, the paced loop, log, report, CLI and device emulators.

It drives the hardware boundary (``cell.hardware``) against the cell's devices or their
loopback emulators, and may use the loop and the episode (``--episode`` dry-runs the planned
episode's zone passes at a standoff).
"""

from __future__ import annotations

from models.lazy import lazy_exports

# Public name -> defining module. Imported on first use (PEP 562), so that the emulator
# processes, which import a few submodules only, start without h5py and the whole stack.
_EXPORTS = {
    "ControllerKinematics": "cell.dry_run.controller_kinematics",
    "DHArm": "cell.dry_run.kinematics",
    "DryRunConfig": "cell.dry_run.runner",
    "DryRunReport": "cell.dry_run.report",
    "Endpoints": "cell.dry_run.stack",
    "HOME_Q": "cell.dry_run.kinematics",
    "HilLog": "cell.dry_run.log",
    "MujocoJointTwin": "cell.dry_run.emulators.mujoco_twin",
    "StandoffTrajectory": "cell.dry_run.trajectory",
    "ToolKinematics": "cell.dry_run.kinematics",
    "TwinBackend": "cell.dry_run.twin_backend",
    "ZoneSetpoints": "cell.dry_run.episode_trajectory",
    "default_trajectory": "cell.dry_run.stack",
    "dry_run_on_emulators": "cell.dry_run.stack",
    "episode_trajectory": "cell.dry_run.episode_trajectory",
    "load_trajectory": "cell.dry_run.trajectory",
    "make_kinematics": "cell.dry_run.controller_kinematics",
    "network_backend": "cell.dry_run.stack",
    "raster_trajectory": "cell.dry_run.trajectory",
    "read_log": "cell.dry_run.log",
    "run_dry_run": "cell.dry_run.runner",
    "supervised": "cell.dry_run.stack",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
