"""The controller's Pinocchio model agrees with the MuJoCo plant built from the same MJCF."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from cell import names
from cell.scene import SceneConfig, build_scene
from controllers.robot_model import RobotModel, controller_model
from models.errors import CatalogueError, UnreachablePose


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return controller_model()


@pytest.fixture(scope="module")
def mj():
    """The plant's model: the whole cell scene, not just the robot file."""
    m = build_scene(SceneConfig(visual_mesh=False)).model
    return m, mujoco.MjData(m)


def _random_q(rng, robot: RobotModel) -> np.ndarray:
    q_arm = rng.uniform(np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi))
    q = robot.full_q(q_arm, rng.uniform(*robot.tool.stroke_range_m))
    q[-1] = rng.uniform(-np.pi, np.pi)  # spindle angle
    return q


def test_pinocchio_and_mujoco_agree_on_the_tool_pose_in_100_random_configurations(robot, mj):
    m, d = mj
    site = m.site(names.TCP_SITE).id
    rng = np.random.default_rng(0)
    worst_p = worst_r = 0.0
    for _ in range(100):
        q = _random_q(rng, robot)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        rot, pos = robot.frame_pose(q)
        worst_p = max(worst_p, np.abs(pos - d.site_xpos[site]).max())
        worst_r = max(worst_r, np.abs(rot - d.site_xmat[site].reshape(3, 3)).max())
    assert worst_p < 1e-9
    assert worst_r < 1e-9


def test_tool_jacobian_matches_central_finite_differences(robot):
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(5):
        q = _random_q(rng, robot)
        jac = robot.frame_jacobian(q)
        num = np.zeros_like(jac)
        for i in range(robot.model.nv):
            dq = np.zeros(robot.model.nv)
            dq[i] = h
            r1, p1 = robot.frame_pose(pin.integrate(robot.model, q, dq))
            r0, p0 = robot.frame_pose(pin.integrate(robot.model, q, -dq))
            num[:3, i] = (p1 - p0) / (2 * h)
            num[3:, i] = pin.log3(r1 @ r0.T) / (2 * h)
        np.testing.assert_allclose(jac, num, atol=1e-7)


def test_tool_jacobian_matches_mujoco_site_jacobian(robot, mj):
    m, d = mj
    site = m.site(names.TCP_SITE).id
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    q = _random_q(np.random.default_rng(2), robot)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    mujoco.mj_jacSite(m, d, jp, jr, site)
    np.testing.assert_allclose(robot.frame_jacobian(q), np.vstack([jp, jr]), atol=1e-12)


def test_gravity_torques_match_mujoco_bias_forces_at_rest(robot, mj):
    m, d = mj
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = _random_q(rng, robot)
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(robot.gravity(q), d.qfrc_bias, atol=1e-9)


def test_tool_parameters_are_read_from_the_mjcf(robot):
    tool = robot.tool
    assert tool.spring_n_m == 300.0
    assert tool.stroke_range_m == (0.0, 0.025)
    assert tool.moving_mass_kg == pytest.approx(1.8)
    assert tool.sensed_mass_kg == pytest.approx(1.4)
    assert tool.actuator_range_n == (-20.0, 120.0)
    np.testing.assert_allclose(robot.velocity_limit, np.pi, rtol=1e-5)
    np.testing.assert_allclose(robot.torque_limit, [150, 150, 150, 28, 28, 28])


def test_inverse_kinematics_reaches_a_tool_pose(robot):
    rot = np.diag([1.0, -1.0, -1.0])
    target = np.array([0.5, 0.1, 0.1])
    q = robot.inverse_kinematics(rot, target, np.array([0, -1.6, 1.6, -1.6, -1.57, 0]), 0.01)
    r, p = robot.frame_pose(robot.full_q(q, 0.01))
    np.testing.assert_allclose(p, target, atol=1e-9)
    np.testing.assert_allclose(r, rot, atol=1e-9)


def test_inverse_kinematics_refuses_a_pose_out_of_reach(robot):
    with pytest.raises(UnreachablePose, match=r"tool pose at \[2.0, 0.0, 0.1\] m not reached"):
        robot.inverse_kinematics(np.eye(3), [2.0, 0.0, 0.1], np.zeros(6), max_iter=50)


def test_unknown_frame_is_refused_with_the_known_names():
    with pytest.raises(CatalogueError, match=r"unknown frame 'no_such_site'; known: .*tcp"):
        RobotModel(names.ROBOT_MJCF, names.ARM_JOINTS, "no_such_site", names.STROKE_JOINT, names.FT_SITE)
