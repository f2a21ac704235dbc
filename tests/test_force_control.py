"""The force loop holds the commanded force on touch-down and while sweeping the curved surface."""

from __future__ import annotations

import numpy as np
import pytest

from cell.loop import CellLoop, joint_reference, sweep_reference
from cell.plant import CellPlant, PlantConfig
from cell.scene import SceneConfig, build_scene
from controllers.force_control import ForceController
from controllers.robot_model import controller_model
from controllers.safety import SetpointLimits
from models.errors import ConfigError, SafetyLimitError

Q_GUESS = np.array([0.0, -1.6, 1.6, -1.6, -1.57, 0.0])


@pytest.fixture(scope="module")
def cell():
    scene = build_scene(SceneConfig(visual_mesh=False))
    return CellPlant(scene), controller_model()


def _run(cell, force_n, length_m, speed_m_s=0.01, rpm=400.0, start_offset_m=-0.05):
    plant, robot = cell
    start = np.asarray(plant.scene.config.apex_m) + np.array([start_offset_m, 0.0, 0.0])
    q_ref, v_ref, q0, line = sweep_reference(plant, robot, start, [1, 0, 0], length_m, speed_m_s, force_n, Q_GUESS)
    plant.reset(q0)
    loop = CellLoop(plant, robot)
    loop.force.set_force(force_n)
    loop.spindle.set_speed(rpm)
    return loop.run(q_ref, v_ref), line


@pytest.mark.parametrize("force_n", [15.0, 40.0, 65.0])
def test_force_hold_settles_within_1_n_in_under_0_3_s_after_touch_down(cell, force_n):
    log, _ = _run(cell, force_n, length_m=0.002)
    touch = int(np.argmax(log.contact_force_n > 0.5))
    assert touch > 0, "no touch-down"
    off = np.flatnonzero(np.abs(log.force_measured_n[touch:] - force_n) > 1.0)
    settle_s = log.time_s[touch + off[-1] + 1] - log.time_s[touch] if off.size else 0.0
    assert settle_s < 0.3
    # the last 0.2 s: within the carriage's seal-friction band (0.5 N) of the command
    tail = log.time_s > log.time_s[-1] - 0.2
    assert np.abs(log.force_measured_n[tail] - force_n).max() < 0.5
    assert np.abs(log.contact_force_n[tail] - force_n).max() < 0.5
    assert cell[0].warnings() == {}


def test_sweep_of_100_mm_at_10_mm_s_and_400_rpm_over_the_curved_surface_holds_the_force(cell):
    force = 40.0
    log, line = _run(cell, force, length_m=0.100)
    err = log.force_measured_n[line:] - force
    travel = np.linalg.norm(np.diff(log.tcp_m[line:], axis=0), axis=1).sum()
    assert travel == pytest.approx(0.100, abs=0.002)
    tcp_z = log.tcp_m[line:, 2]
    assert np.ptp(tcp_z) > 0.001  # the line really follows the curvature (sagitta 1.25 mm)
    assert err.std() < 0.3
    assert np.abs(err).max() < 1.5
    contact_err = log.contact_force_n[line:] - force
    assert contact_err.std() < 0.3 and np.abs(contact_err).max() < 1.5
    rpm = log.spindle_rad_s[line:] * 60 / (2 * np.pi)
    assert np.abs(rpm - 400.0).max() < 4.0
    lo, hi = cell[0].stroke_range_m
    assert lo + 0.003 < log.stroke_m[line:].min() and log.stroke_m[line:].max() < hi - 0.003
    assert cell[0].warnings() == {}


def test_force_command_outside_15_to_65_n_is_refused_with_a_clear_error(cell):
    loop = CellLoop(*cell)
    with pytest.raises(
        SafetyLimitError,
        match=r"^force command = 70 N is outside the safety limits; allowed \[15, 65\] N$",
    ):
        loop.force.set_force(70.0)
    with pytest.raises(SafetyLimitError, match=r"force command = 14.9 N"):
        loop.force.set_force(14.9)
    with pytest.raises(SafetyLimitError, match=r"force command = nan N"):
        loop.force.set_force(float("nan"))
    assert not loop.force.active


def test_spindle_command_outside_100_to_600_rpm_is_refused(cell):
    loop = CellLoop(*cell)
    with pytest.raises(
        SafetyLimitError,
        match=r"^spindle speed command = 650 rpm is outside the safety limits; allowed \[100, 600\] rpm$",
    ):
        loop.spindle.set_speed(650)


def test_a_spindle_trim_to_an_end_of_the_range_runs_and_one_beyond_it_is_refused(cell):
    """A trim of exactly 600 / Rs (100 / Rs) lands on the top (lowest) speed, not past it by a rounding."""
    plant, robot = cell
    start = np.asarray(plant.scene.config.apex_m) + np.array([-0.05, 0.0, 0.0])
    q_ref, v_ref, q0, _ = sweep_reference(plant, robot, start, [1, 0, 0], 0.001, 0.01, 20.0, Q_GUESS)
    # a speed whose round trip rpm -> rad/s -> rpm, times 600 / Rs, lands one rounding above 600
    rs = next(
        r for r in np.arange(300.0, 600.0, 0.5) if r * (2.0 * np.pi / 60.0) * 60.0 / (2.0 * np.pi) * (600.0 / r) > 600
    )
    plant.reset(q0)
    loop = CellLoop(plant, robot)
    loop.force.set_force(20.0)
    loop.spindle.set_speed(rs)
    loop.run(q_ref, v_ref, spindle_scale=np.full(len(q_ref), 600.0 / rs))
    low = next(
        r for r in np.arange(100.5, 600.0, 0.5) if r * (2.0 * np.pi / 60.0) * 60.0 / (2.0 * np.pi) * (100.0 / r) < 100
    )
    loop.spindle.set_speed(low)
    loop.run(q_ref, v_ref, spindle_scale=np.full(len(q_ref), 100.0 / low))  # and to the lowest
    loop.spindle.set_speed(rs)
    with pytest.raises(SafetyLimitError, match=r"^spindle speed command = 601\.2 rpm is outside the safety limits"):
        loop.run(q_ref, v_ref, spindle_scale=np.full(len(q_ref), 601.2 / rs))


def test_tool_pose_outside_the_workspace_is_refused_with_a_clear_error():
    limits = SetpointLimits()
    with pytest.raises(
        SafetyLimitError,
        match=r"^tool pose z = -0.5 m is outside the safety limits; allowed \[-0.2, 0.9\] m$",
    ):
        limits.check_pose([0.5, 0.0, -0.5])
    with pytest.raises(SafetyLimitError, match=r"tool pose reach from the shoulder = 1.2\d* m"):
        limits.check_pose([0.85, 0.85, 0.2])
    limits.check_pose([0.5, 0.0, 0.05])


def test_a_joint_path_leaving_the_workspace_is_refused_before_it_runs(cell):
    plant, robot = cell
    loop = CellLoop(plant, robot)
    q_low = robot.inverse_kinematics(np.diag([1.0, -1, -1]), [0.5, 0.0, 0.3], Q_GUESS)
    q_far = robot.inverse_kinematics(np.diag([1.0, -1, -1]), [0.5, 0.0, -0.3], q_low)  # below the bench
    q_ref, v_ref = joint_reference([0.0, 3.0], [q_low, q_far], plant.dt)
    t0 = plant.time_s
    with pytest.raises(SafetyLimitError, match=r"tool pose z = .* m is outside the safety limits"):
        loop.run(q_ref, v_ref)
    assert plant.time_s == t0


def test_measured_force_is_zero_in_free_air_in_any_orientation(cell):
    plant, robot = cell
    force = ForceController(plant.dt, robot.tool)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-2.5, 2.5, 6)
        plant.reset(q, stroke_m=0.0125)
        # hold still for the sensor: gravity compensation by the controller's own model
        g = robot.gravity(plant.qpos)
        f = robot.tool.spring_n_m * (plant.stroke_m - robot.tool.spring_ref_m)
        f += 9.81 * robot.tool.moving_mass_kg * plant.tcp_rot[8]
        gain = plant.model.actuator("fca").gainprm[0]  # the valve error the controller ignores
        plant.data.act[:] = f / gain  # the actuator's lagged force already at its steady value
        plant.step(g[:6], f, 0.0)
        z = plant.tcp_rot[[2, 5, 8]]
        assert abs(force.measure(plant.force_local, z)) < 0.05


def test_integrator_is_frozen_at_the_extended_stop_and_output_clamped(cell):
    plant, robot = cell
    force = ForceController(plant.dt, robot.tool)
    force.set_force(40.0)
    z = np.array([0.0, 0.0, -1.0])
    hi = robot.tool.stroke_range_m[1]
    first = force.update(np.zeros(3), z, hi)
    for _ in range(500):
        u = force.update(np.zeros(3), z, hi)
    assert force.at_stop == "extended"
    assert u == pytest.approx(first)  # no windup while there is nothing to push on
    for _ in range(2000):
        u = force.update(200.0 * robot.tool.axis_in_sensor, z, 0.0125)  # a huge reading
    assert u == robot.tool.actuator_range_n[0]
    recovered = [force.update(np.zeros(3), z, 0.0125) for _ in range(100)]
    assert recovered[-1] > robot.tool.actuator_range_n[0]  # clamped integrator recovers quickly


def test_a_joint_path_faster_than_the_velocity_limits_is_refused(cell):
    plant, robot = cell
    loop = CellLoop(plant, robot)
    q_ref, v_ref = joint_reference([0.0, 0.2], [Q_GUESS, Q_GUESS + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])], plant.dt)
    with pytest.raises(SafetyLimitError, match=r"^joint speed wrist_3 = 7.5 rad/s is outside the safety limits"):
        loop.run(q_ref, v_ref)


def test_force_ramps_on_the_leads_follow_the_setpoint_and_zero_retracts(cell):
    plant, robot = cell
    start = np.asarray(plant.scene.config.apex_m)
    q_ref, v_ref, q0, line = sweep_reference(plant, robot, start, [1, 0, 0], 0.01, 0.01, 40.0, Q_GUESS)
    n = len(q_ref)
    t = np.arange(n) * plant.dt
    t_up, t_down = t[line] - 0.4, t[-1] - 0.4  # ramp up in the dwell, down at the line's end
    scale = np.clip((t - t_up) / 0.2, 0.0, 1.0) * np.clip((t_down - t) / 0.2, 0.0, 1.0)
    plant.reset(q0)
    loop = CellLoop(plant, robot)
    loop.spindle.set_speed(400)
    log = loop.run(q_ref, v_ref, force_n=40.0, force_scale=scale)  # 0-40 N setpoints: no refusal
    np.testing.assert_allclose(log.force_command_n, 40.0 * scale)
    assert np.all(log.contact_force_n[t < t_up] == 0.0)  # carriage retracted: no contact yet
    held = (t > t_up + 0.35) & (t < t_down - 0.2)
    assert np.abs(log.force_measured_n[held] - 40.0).max() < 1.0
    assert log.contact_force_n[-1] == 0.0 and log.stroke_m[-1] < 0.001  # retracted, lifted off
    with pytest.raises(ConfigError, match=r"force_scale must be \(N,\)"):
        loop.run(q_ref, v_ref, force_scale=np.full(n, 1.5))


def test_a_500_hz_plant_with_2_ms_steps_holds_the_force_too():
    scene = build_scene(SceneConfig(visual_mesh=False, timestep_s=0.002))
    plant = CellPlant(scene)
    assert plant.substeps == 1 and plant.dt == pytest.approx(0.002)
    log, line = _run((plant, controller_model()), 40.0, length_m=0.05)
    err = log.force_measured_n[line:] - 40.0
    assert err.std() < 0.3 and np.abs(err).max() < 1.5
    assert plant.warnings() == {}


def test_a_control_period_that_is_no_multiple_of_the_time_step_is_refused(cell):
    with pytest.raises(ConfigError, match=r"control_period_s = 0.0025 s must be a whole multiple of the MuJoCo"):
        CellPlant(cell[0].scene, PlantConfig(control_period_s=0.0025))
