"""Device emulators (separate processes on loopback) speaking the cell's real protocols."""

from cell.hardware.emulators.launch import EmulatorProcess, EmulatorSet, spawn_emulator, wait_ready
from cell.hardware.emulators.mujoco_twin import MujocoJointTwin
from cell.hardware.emulators.twin import FirstOrderJointTwin, JointTwin, make_twin

__all__ = [
    "EmulatorProcess",
    "EmulatorSet",
    "FirstOrderJointTwin",
    "JointTwin",
    "MujocoJointTwin",
    "make_twin",
    "spawn_emulator",
    "wait_ready",
]
