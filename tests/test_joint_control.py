"""Joint tracking with model-based gravity compensation, and the spindle speed loop."""

from __future__ import annotations

import numpy as np
import pytest

from cell.loop import CellLoop, joint_reference
from cell.plant import CellPlant
from cell.scene import SceneConfig, build_scene
from controllers.joint_control import JointGains
from controllers.robot_model import controller_model

Q_HOLD = np.array([0.3, -1.2, 1.4, -1.8, -1.57, 0.2])


@pytest.fixture(scope="module")
def cell():
    return CellPlant(build_scene(SceneConfig(visual_mesh=False))), controller_model()


def _hold(cell, gains, seconds=0.6, rpm=None):
    plant, robot = cell
    plant.reset(Q_HOLD, stroke_m=0.0)
    loop = CellLoop(plant, robot, joint_gains=gains)
    if rpm is not None:
        loop.spindle.set_speed(rpm)
    q_ref, v_ref = joint_reference([0.0, seconds], [Q_HOLD, Q_HOLD], plant.dt)
    return loop.run(q_ref, v_ref)


def test_gravity_compensation_from_the_model_holds_a_pose_without_integral_action(cell):
    pd_only = JointGains(ki=(0.0,) * 6)
    log = _hold(cell, pd_only)
    # without g(q) the shoulder alone would sag by g / kp = 80 N m / 6000 N m/rad = 0.013 rad
    settled = log.time_s > 0.5  # after the start transient of the actuator and spindle
    assert log.q_error_rad[settled].max() < 1e-4
    assert cell[0].warnings() == {}


def test_joint_tracking_follows_a_moving_reference(cell):
    plant, robot = cell
    plant.reset(Q_HOLD, stroke_m=0.0)
    loop = CellLoop(plant, robot)
    target = Q_HOLD + np.array([0.2, 0.1, -0.15, 0.2, 0.3, -0.4])
    q_ref, v_ref = joint_reference([0.0, 1.0, 1.3], [Q_HOLD, target, target], plant.dt)
    log = loop.run(q_ref, v_ref)
    assert log.q_error_rad.max() < 3e-3
    assert log.q_error_rad[-1] < 1e-3


@pytest.mark.parametrize("rpm", [100.0, 600.0])
def test_spindle_loop_reaches_and_holds_its_speed(cell, rpm):
    log = _hold(cell, None, seconds=1.0, rpm=rpm)
    speed = log.spindle_rad_s * 60 / (2 * np.pi)
    late = log.time_s > 0.5
    assert np.abs(speed[late] - rpm).max() < 0.01 * rpm
