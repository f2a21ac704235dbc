"""The MuJoCo plant behind the hardware boundary: zero-copy interfaces, same signals as stepping it directly."""

from __future__ import annotations

import numpy as np
import pytest

from cell.dry_run.emulators.mujoco_twin import MujocoJointTwin
from cell.hardware.plant_backend import CONFIGURATION, PlantBackend
from cell.hardware.slots import SlotTable, slots
from cell.hardware.specs import InterfaceSpec
from cell.loop import CellLoop, sweep_reference
from cell.plant import CellPlant
from cell.scene import SceneConfig, build_scene
from controllers.force_control import ForceController
from controllers.joint_control import JointController
from controllers.robot_model import controller_model
from controllers.spindle import SpindleController
from models.errors import CatalogueError, ConfigError

Q_GUESS = np.array([0.0, -1.6, 1.6, -1.6, -1.57, 0.0])


@pytest.fixture(scope="module")
def cell():
    scene = build_scene(SceneConfig(visual_mesh=False))
    plant, robot = CellPlant(scene), controller_model()
    start = np.asarray(scene.config.apex_m) + np.array([-0.01, 0.0, 0.0])
    refs = sweep_reference(plant, robot, start, [1, 0, 0], 0.01, 0.01, 40.0, Q_GUESS, approach_s=0.3, dwell_s=0.2)
    return plant, robot, refs


def test_the_loop_through_the_boundary_gives_the_signals_of_stepping_the_plant_directly(cell):
    plant, robot, (q_ref, v_ref, q0, _) = cell
    n = len(q_ref)
    scale = np.clip(np.linspace(0.0, 2.0, n), 0.0, 1.0)
    plant.reset(q0)
    loop = CellLoop(plant, robot)
    loop.spindle.set_speed(400.0)
    log = loop.run(q_ref, v_ref, force_n=40.0, force_scale=scale)

    plant.reset(q0)  # the same controllers on the plant's own arrays, no boundary
    joint = JointController(robot, None, plant.dt)
    force = ForceController(plant.dt, robot.tool, None, loop.limits)
    spindle = SpindleController(plant.dt, None, loop.limits)
    force.set_force(40.0)
    spindle.set_speed(400.0)
    s, rot = plant.sensordata, plant.tcp_rot
    q_log, f_log = np.empty((n, 6)), np.empty(n)
    for k in range(n):
        force.scale = scale[k]
        tau = joint.torque(plant.qpos, plant.dq_arm, q_ref[k], v_ref[k])
        u = force.update(plant.force_local, (rot[2], rot[5], rot[8]), s[plant.sensor_index_stroke])
        plant.step(tau, u, spindle.torque(s[plant.sensor_index_spindle]))
        q_log[k], f_log[k] = plant.q_arm, force.measured_n
    np.testing.assert_array_equal(log.force_measured_n, f_log)
    np.testing.assert_array_equal(np.abs(q_ref - q_log).max(axis=1), log.q_error_rad)
    assert log.contact_force_n.max() > 10.0  # the run pressed on the surface


def test_plant_interfaces_are_views_into_mujoco_memory(cell):
    plant, _, (_, _, q0, _) = cell
    plant.reset(q0)
    hw = PlantBackend(plant)
    q = hw.state.view(*CONFIGURATION)
    assert np.shares_memory(q, plant.qpos) and q.shape == (plant.model.nq,)
    z = hw.state.view("tcp/rotation.xz", "tcp/rotation.yz", "tcp/rotation.zz")
    np.testing.assert_array_equal(z, plant.tcp_rot.reshape(3, 3)[:, 2])
    hw.command.view("spindle/effort")[0] = 0.25
    assert plant.ctrl[plant.ctrl_index_spindle] == 0.25
    t0 = hw.time_s
    hw.write_slots()
    assert hw.time_s == pytest.approx(t0 + plant.dt)
    assert hw.state.get("spindle/velocity") > 0.0  # the torque spun the disc up


def test_the_plant_backend_also_serves_the_dict_boundary(cell):
    plant, _, (_, _, q0, _) = cell
    plant.reset(q0)
    hw = PlantBackend(plant)
    state: dict[str, float] = {}
    hw.read(state, 0.0)
    assert set(state) == {s.name for s in hw.state_interfaces()}
    assert state["arm/joint_2/position"] == q0[1]
    t0 = hw.time_s
    hw.write({"actuator/effort": 5.0}, 0.0)
    assert plant.ctrl[plant.ctrl_index_force] == 5.0 and hw.time_s > t0


def test_a_claim_over_slots_not_evenly_spaced_is_refused_naming_them():
    mem = np.zeros(4)
    table = SlotTable("state", slots([InterfaceSpec(n, "1") for n in "abcd"], mem))
    with pytest.raises(ConfigError, match=r"^state interfaces a, b, d do not lie evenly spaced in one array; claim"):
        table.view("a", "b", "d")
    with pytest.raises(CatalogueError, match=r"^unknown state interface 'e'; known: a, b, c, d$"):
        table.view("e")
    v = table.view("b", "d")
    v[:] = (1.0, 2.0)
    assert table.snapshot() == {"a": 0.0, "b": 1.0, "c": 0.0, "d": 2.0}


def test_the_mujoco_twin_runs_the_cells_joint_controller_through_the_boundary():
    twin = MujocoJointTwin(Q_GUESS)
    assert np.shares_memory(twin.joint._tau, twin.plant.ctrl)
    target = Q_GUESS + 0.01
    for _ in range(200):
        twin.step(target, np.zeros(6), 0.002)
    assert np.abs(twin.q - target).max() < 1e-3
