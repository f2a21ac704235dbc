"""Dry runs of the planned episode: the standoff trajectory, the MuJoCo twin, a loopback run."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from cell.cli import main as cli_main
from cell.dry_run.controller_kinematics import ControllerKinematics
from cell.dry_run.emulators.mujoco_twin import MAX_CATCH_UP_S, MujocoJointTwin
from cell.dry_run.episode_trajectory import STANDOFF_MM, episode_trajectory
from cell.dry_run.kinematics import HOME_Q
from cell.dry_run.log import PHASES, read_log
from cell.episode_config import load_episode_config
from cell.hardware.limits import load_limits
from cell.scene import SceneConfig, build_scene
from models.errors import ConfigError

SMALL_EPISODE = """
[episode]
seed = 0
cabin_vertices = 5000

[[region]]
name = "A"
coating = "TR-52"
target_mm = 1.2
grit = 320
thickness_mm = [1.77, 3.16]
axial_mm = [-130.0, -100.0]
arc_mm = [-110.0, -80.0]
patches = 1
"""
"""One 30 x 30 mm region on a coarse cabin mesh: one zone, planned in well under a second."""


@pytest.fixture(scope="module")
def small_episode(tmp_path_factory):
    path = tmp_path_factory.mktemp("episode") / "small.toml"
    path.write_text(SMALL_EPISODE)
    return path


@pytest.fixture(scope="module")
def small_trajectory(small_episode):
    return episode_trajectory(small_episode)


def test_episode_trajectory_keeps_the_tool_at_the_standoff_with_the_decision_set_points(
    small_episode, small_trajectory
):
    traj = small_trajectory
    zone = traj.meta["zones"][0]
    assert traj.dt_s == 0.002 and zone["source"] == "decision" and traj.meta["standoff_mm"] == STANDOFF_MM
    assert 15.0 <= zone["force_n"] <= 65.0 and 100.0 <= zone["spindle_rpm"] <= 600.0 and 2.0 <= zone["feed_mm_s"]
    assert zone["measured_mm"] > zone["target_mm"] and 0.0 < zone["predicted_removal_mm"] < zone["measured_mm"]
    pressed = traj.force_n > 0.0
    assert traj.force_n.max() == pytest.approx(zone["force_n"]) and 0.5 < pressed.mean() < 1.0
    assert np.all((traj.force_n == 0.0) | (traj.force_n >= 15.0))  # never below the actuator minimum
    assert np.all(traj.spindle_rpm == zone["spindle_rpm"]) and np.all(traj.force_n[:250] == 0.0)
    # The TCP (planner's stroke) sits the standoff above the surface on every pressed sample.
    cfg = load_episode_config(small_episode)
    scene = build_scene(replace(SceneConfig(), min_vertices=cfg.cabin_vertices))
    kin = ControllerKinematics()
    k = np.flatnonzero(pressed)[::25]
    tcp_mm = scene.to_cabin_mm(np.array([kin.tool_position(q) for q in traj.q[k]]))
    mesh = scene.mesh_mm
    near = cKDTree(mesh.vertices).query(tcp_mm)[1]
    normals = np.asarray(mesh.vertex_normals)[near]
    gap = np.einsum("ij,ij->i", tcp_mm - mesh.vertices[near], normals)
    assert np.abs(gap - STANDOFF_MM).max() < 0.3
    # Per-sample normals are unit and along the surface normal (in the world frame).
    assert np.allclose(np.linalg.norm(traj.normal, axis=1), 1.0)
    cos = np.einsum("ij,ij->i", traj.normal[k], normals @ scene.rotation.T)
    assert cos.min() > np.cos(np.deg2rad(1.0))
    speed = np.abs(np.diff(traj.q, axis=0)).max(axis=0) / traj.dt_s
    assert np.all(speed < np.asarray(load_limits().joints.velocity_max_rad_s))  # the supervisor need not clamp


def test_a_standoff_the_extended_carriage_would_close_is_refused(small_episode):
    with pytest.raises(
        ConfigError, match=r"dry_run\.standoff_mm = 10\.0 mm is out of range; allowed \[14\.5, 200\] mm"
    ):
        episode_trajectory(small_episode, standoff_mm=10.0)


def test_fixed_set_points_replace_the_decision_makers(small_episode):
    traj = episode_trajectory(small_episode, force_n=30.0, spindle_rpm=300.0, feed_mm_s=8.0)
    zone = traj.meta["zones"][0]
    assert (zone["force_n"], zone["spindle_rpm"], zone["feed_mm_s"], zone["source"]) == (30.0, 300.0, 8.0, "flag")
    assert traj.force_n.max() == 30.0 and 0.0 < zone["predicted_removal_mm"]


def test_mujoco_twin_tracks_joint_references_at_the_pace_of_its_commands():
    q0 = np.array(HOME_Q)
    twin = MujocoJointTwin(q0)
    dt, errors = 0.002, []
    for k in range(750):  # 1.5 s of a 0.5 Hz, 0.05 rad sweep of every joint
        w = 2 * np.pi * 0.5
        ref = q0 + 0.05 * np.sin(w * k * dt)
        twin.step(ref, np.full(6, 0.05 * w * np.cos(w * k * dt)), dt)
        errors.append(np.abs(twin.q - ref).max())
    assert max(errors[50:]) < 2e-3 and twin.contact_force_n == 0.0
    assert twin.plant_steps == 750 and twin.time_s == pytest.approx(1.5)
    twin.step(twin.q, np.zeros(6), 0.005)  # a late command: its time is simulated, on the old references
    assert twin.plant_steps == 752 or twin.plant_steps == 753
    before = twin.plant_steps
    q_hold = twin.q
    twin.step(q_hold, np.zeros(6), 5.0)  # a long gap simulates at most MAX_CATCH_UP_S of hold
    assert twin.plant_steps - before == round(MAX_CATCH_UP_S / twin.plant.dt)
    assert np.abs(twin.q - q_hold).max() < 1e-3


def test_planned_episode_zone_dry_runs_on_loopback_with_the_mujoco_twin(small_episode, tmp_path):
    out = tmp_path / "run"  # the shipped limits: a busy machine's stops stay under their 100 ms
    argv = ["dry-run", "--episode", str(small_episode), "--duration-s", "2.5", "--twin", "mujoco"]
    rc = cli_main([*argv, "--out", str(out)])
    report = json.loads((out / "report.json").read_text())
    assert rc == 0, (report["status"], report["safe_stop"], report["stalls"])
    zone = report["trajectory"]["zones"][0]
    assert zone["source"] == "decision" and report["trajectory"]["cut_to_s"] == 2.5
    assert 0.0 < report["tracking"]["tool_position_m"]["rms"] < 1e-3  # the plant's joint loop lags a little
    assert not [e for e in report["supervisor_events"] if e["action"] == "reject"]
    log = read_log(out / "dry_run.h5")
    run = log["cycles"]["phase"] == PHASES["run"]
    assert run.sum() == 1250
    sent = dict(zip(log["command_names"], log["sent"][run].T))
    force = sent["actuator/force"]  # 2.5 s reach the first lead-in: the force ramps towards F
    assert 15.0 < force.max() <= zone["force_n"] and np.all((force == 0.0) | (force >= 15.0))
    assert np.all(sent["spindle/speed"] == pytest.approx(zone["spindle_rpm"]))
