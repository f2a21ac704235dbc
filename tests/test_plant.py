"""The MuJoCo plant: tangent-plane contact, friction, scene, and removal in the loop."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from cell import names
from cell.contact import TangentPlaneContact
from cell.loop import CellLoop, joint_reference, sweep_reference
from cell.plant import CellPlant
from cell.removal_hook import RemovalInLoop
from cell.scene import SceneConfig, build_scene
from controllers.robot_model import controller_model
from models.cabin import cabin_mesh
from models.catalogue import Catalogue
from models.errors import ConfigError
from models.field import ThicknessField
from models.footprint import DiscGeometry, contact_footprint
from models.removal import StrokeTable
from models.sandpaper import SandpaperState

Q_GUESS = np.array([0.0, -1.6, 1.6, -1.6, -1.57, 0.0])


def _trough(radius_mm=1000.0) -> trimesh.Trimesh:
    """The inside of a cylinder arc, opening upwards: a concave coated surface."""
    mesh = cabin_mesh(radius_mm, 400.0, 30.0)
    return trimesh.Trimesh(mesh.vertices * [1.0, 1.0, -1.0], mesh.faces[:, ::-1], process=False)


@pytest.fixture(scope="module")
def convex():
    scene = build_scene(SceneConfig(visual_mesh=False))
    return CellPlant(scene), controller_model()


def _sweep(plant, robot, start, length_m, force=40.0, removal=None):
    q_ref, v_ref, q0, line = sweep_reference(plant, robot, start, [1, 0, 0], length_m, 0.01, force, Q_GUESS)
    plant.reset(q0)
    loop = CellLoop(plant, robot, removal=removal)
    loop.force.set_force(force)
    loop.spindle.set_speed(400)
    log = loop.run(q_ref, v_ref)  # raises on NaN
    assert plant.warnings() == {}  # no MuJoCo instability or contact overflow
    return log, line


@pytest.mark.parametrize("concave", [False, True])
def test_tangent_plane_matches_the_analytic_surface_on_convex_and_concave_sections(concave):
    mesh = _trough() if concave else cabin_mesh(1000.0, 400.0, 30.0)
    contact = TangentPlaneContact(mesh.vertices * 1e-3, mesh.vertex_normals)
    rng = np.random.default_rng(0)
    for _ in range(50):
        phi, x = rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15)
        radial = np.array([0.0, np.sin(phi), np.cos(phi)])
        true_n = -radial if concave else radial
        surface = np.array([x, 0.0, 0.0]) + (-1.0 if concave else 1.0) * radial
        plane = contact.plane_at(surface + 0.002 * true_n)
        assert plane.on_surface
        assert plane.normal @ true_n > 1 - 1e-5
        assert abs((surface - plane.origin_m) @ plane.normal) < 2e-6  # < 2 um height error


def _walk_and_jumps(contact, rng, n=400):
    """Query points: a slow walk 1-4 mm off the surface (the tool while it grinds), then jumps far off."""
    v = contact.vertices_m
    start = v[rng.integers(len(v))]
    walk = start + np.cumsum(rng.normal(0.0, 3e-4, (n, 3)), axis=0) + 0.002 * contact.normals[0]
    jumps = v[rng.integers(len(v), size=n // 4)] + rng.normal(0.0, 0.05, (n // 4, 3))
    return np.vstack([walk, jumps, walk[::-1]])


def test_the_nearest_vertex_from_the_local_candidates_is_the_kd_trees(convex):
    plant, _ = convex
    contact = TangentPlaneContact(plant.contact.vertices_m, plant.contact.normals)
    tree = cKDTree(contact.vertices_m)
    for p in _walk_and_jumps(contact, np.random.default_rng(3)):
        d, i = tree.query(p)
        j = contact.nearest_vertex(p)
        assert j == i or np.linalg.norm(contact.vertices_m[j] - p) == pytest.approx(d, abs=1e-12)


@pytest.mark.slow
def test_on_a_million_vertices_the_nearest_vertex_is_still_the_kd_trees():
    mesh = cabin_mesh(1000.0, 400.0, 30.0, min_vertices=1_000_000)
    contact = TangentPlaneContact(mesh.vertices * 1e-3, mesh.vertex_normals)
    tree = cKDTree(contact.vertices_m)
    points = _walk_and_jumps(contact, np.random.default_rng(4), 2000)
    nearest = [contact.nearest_vertex(p) for p in points]
    assert np.array_equal(nearest, tree.query(points)[1])


def test_beyond_the_mesh_border_there_is_no_contact(convex):
    plant, _ = convex
    far = np.asarray(plant.scene.config.apex_m) + np.array([0.0, 0.3, 0.0])  # 100 mm past the section's end
    assert not plant.contact.plane_at(far).on_surface
    assert plant.contact.plane_at(np.asarray(plant.scene.config.apex_m)).on_surface


def test_force_is_held_sweeping_a_concave_surface():
    scene = build_scene(SceneConfig(visual_mesh=False, apex_m=(0.5, 0.0, 0.1)), mesh_mm=_trough())
    plant, robot = CellPlant(scene), controller_model()
    bottom = np.array([0.5, 0.0, 0.1 - 1.0 * (1 - np.cos(np.radians(15.0)))])
    log, line = _sweep(plant, robot, bottom + np.array([-0.015, 0.0, 0.0]), 0.03)
    err = log.force_measured_n[line:] - 40.0
    assert err.std() < 0.3 and np.abs(err).max() < 1.5
    assert np.abs(log.contact_force_n[line:] - 40.0).max() < 1.5
    assert plant.warnings() == {}


def test_friction_is_coulomb_at_the_pressed_rim_against_the_spin(convex):
    plant, robot = convex
    _sweep(plant, robot, np.asarray(plant.scene.config.apex_m), 0.004)
    fn = plant.contact_force_n
    wrench = plant.data.xfrc_applied[plant.model.body(names.DISC_BODY).id]
    spin = plant.spindle_rad_s
    assert np.linalg.norm(wrench[:3]) == pytest.approx(0.5 * fn * np.tanh(spin / 2.0), rel=0.02)
    assert abs(wrench[:3] @ plant.plane.normal) < 0.05 * np.linalg.norm(wrench[:3])  # tangential
    axis = plant.data.xmat[plant.model.body(names.DISC_BODY).id].reshape(3, 3)[:, 2]
    assert wrench[3:] @ axis == pytest.approx(-0.5 * fn * 0.025, rel=0.05)  # brakes the spin


def test_removal_in_the_loop_matches_the_models_pass_integral_within_5_percent(convex):
    plant, robot = convex
    scene = plant.scene
    field = scene.thickness_field(1.0)
    paper = SandpaperState(grit=320)
    hook = RemovalInLoop(scene, field, k_eff=1e-4, exponent=1.0, paper=paper)
    start = np.asarray(scene.config.apex_m) + np.array([-0.05, 0.0, 0.0])
    _sweep(plant, robot, start, 0.1, removal=hook)
    table = StrokeTable.build(contact_footprint(40.0, DiscGeometry(), 1e-3, 0.0), 1e-4, 1.0, 400.0, 10.0)
    expected = table.volume_rate_mm3_s * hook.contact_s
    assert hook.removed_mm3 == pytest.approx(expected, rel=0.05)
    removed = np.flatnonzero(field.thickness_mm < 1.0)
    path_mm = scene.to_cabin_mm(np.array([start, start + np.array([0.1, 0.0, 0.0])]))
    assert np.abs(field.vertices_mm[removed, 0] - path_mm[0, 0]).max() < 0.5 * 40.0  # cross
    assert hook.paper.usage_s == pytest.approx(hook.contact_s)
    assert hook.paper.loaded_mm3 == pytest.approx(hook.removed_mm3)
    assert hook.paper.work_kj > 0


def test_removal_along_a_line_is_even_out_to_the_footprints_edge(convex):
    """A steady stroke removes the same depth all along the line at every offset across it.

    Each removal segment's stroke frame follows the tool's feed axis; a frame that followed the
    jittering chord of the tracked tool left a 1-2 % pattern at 12 mm off the line.
    """
    plant, robot = convex
    scene = plant.scene
    field = ThicknessField.from_mesh(scene.mesh_mm, 5.0)
    hook = RemovalInLoop(scene, field, k_eff=1e-4, exponent=1.0)
    start = np.asarray(scene.config.apex_m) + np.array([-0.03, 0.0, 0.0])
    q_ref, v_ref, q0, _ = sweep_reference(plant, robot, start, [1, 0, 0], 0.06, 0.002, 65.0, Q_GUESS)
    plant.reset(q0)
    loop = CellLoop(plant, robot, removal=hook)
    loop.force.set_force(65.0)
    loop.spindle.set_speed(600)
    loop.run(q_ref, v_ref)
    v = field.vertices_mm
    p0 = scene.to_cabin_mm(start)
    feed = scene.rotation.T @ np.array([1.0, 0.0, 0.0])
    across = np.cross([0.0, 0.0, 1.0], feed)
    u, w = (v - p0) @ feed, (v - p0) @ across
    removed = 5.0 - field.thickness_mm
    for w0 in (0.0, 6.0, 12.0):
        line = removed[(np.abs(w - w0) < 1.1) & (u > 15.0) & (u < 45.0)]  # the vertex columns 2 mm apart
        assert line.size >= 10 and line.min() > 0.0
        assert line.std() / line.mean() < 0.003, f"{w0} mm across: {100 * line.std() / line.mean():.2f} %"


def test_removal_does_not_depend_on_the_contact_penetration():
    removed = []
    for stiffness in (2.0e4, 4.0e4):  # the pad sinks in twice as far with the softer one
        scene = build_scene(SceneConfig(visual_mesh=False, pad_stiffness_n_m=stiffness))
        plant, robot = CellPlant(scene), controller_model()
        field = ThicknessField.from_mesh(scene.mesh_mm, 1.0)
        hook = RemovalInLoop(scene, field, k_eff=1e-4, exponent=1.0)
        _sweep(plant, robot, np.asarray(scene.config.apex_m), 0.02, removal=hook)
        removed.append(hook.removed_mm3 / hook.contact_s)
    assert removed[0] == pytest.approx(removed[1], rel=0.02)


def test_scene_carries_the_cabin_mesh_as_a_visual_only_geom():
    scene = build_scene()
    m = scene.model
    mesh = m.mesh(names.CABIN_MESH)
    assert int(mesh.vertnum[0]) >= 50_000
    geom = next(g for g in range(m.ngeom) if m.geom_dataid[g] == mesh.id)
    assert m.geom_contype[geom] == 0 and m.geom_conaffinity[geom] == 0
    assert m.npair == 1
    np.testing.assert_allclose(scene.to_cabin_mm(scene.to_world_m([[1.0, 2.0, 3.0]])), [[1.0, 2.0, 3.0]])


def test_plant_refuses_a_bad_reset_and_settings(convex):
    plant, _ = convex
    with pytest.raises(ConfigError, match=r"q_arm must be 6 finite joint angles"):
        plant.reset(np.zeros(5))
    with pytest.raises(ConfigError, match=r"stroke_m = 0.03 m is out of range; allowed \[0, 0.025\] m"):
        plant.reset(np.zeros(6), stroke_m=0.03)


def test_hard_end_stops_hold_the_carriage(convex):
    plant, robot = convex
    lo, hi = plant.stroke_range_m
    # free air, 65 N commanded: the carriage runs out onto the extended stop
    q_hold = robot.inverse_kinematics(np.diag([1.0, -1, -1]), [0.5, 0.0, 0.25], Q_GUESS)
    plant.reset(q_hold, stroke_m=0.5 * (lo + hi))
    loop = CellLoop(plant, robot)
    loop.force.set_force(65.0)
    log = loop.run(*joint_reference([0.0, 0.5], [q_hold, q_hold], plant.dt))
    # hitting the stop at about 1 m/s overshoots by under 1 mm for a few ms, then rests on it
    assert log.stroke_m.max() < hi + 1e-3 and abs(log.stroke_m[-1] - hi) < 1e-4
    assert loop.force.at_stop == "extended"
    # the robot drives 15 mm past the pressed pose: the carriage bottoms out on the retracted stop
    start = np.asarray(plant.scene.config.apex_m)
    q_ref, v_ref, q0, _ = sweep_reference(plant, robot, start, [1, 0, 0], 0.002, 0.01, 40.0, Q_GUESS)
    rot, p = robot.frame_pose(robot.full_q(q_ref[-1], 0.5 * (lo + hi)))
    q_deep = robot.inverse_kinematics(rot, p + 0.015 * rot[:, 2], q_ref[-1], 0.5 * (lo + hi))
    q2, v2 = joint_reference([0.0, 1.0, 1.2], [q_ref[-1], q_deep, q_deep], plant.dt)
    plant.reset(q0)
    loop = CellLoop(plant, robot)
    loop.force.set_force(40.0)
    log = loop.run(np.vstack([q_ref, q2]), np.vstack([v_ref, v2]))
    assert log.stroke_m.min() > lo - 5e-4 and abs(log.stroke_m[-1] - lo) < 2e-4
    assert loop.force.at_stop == "retracted"
    assert log.contact_force_n[-1] > 60.0  # the robot, not the actuator, now sets the force
    assert plant.warnings() == {}


def test_a_worn_and_loaded_paper_removes_less_as_the_pass_goes_on(convex):
    plant, robot = convex
    scene = plant.scene
    cat = Catalogue.load()
    coating, paper = cat.coating("TR-52"), cat.sandpaper(320)
    state = SandpaperState(grit=320)
    rates = []
    for _ in range(2):
        field = ThicknessField.from_mesh(scene.mesh_mm, 1.0)
        k = cat.preston_k("TR-52", 320)
        hook = RemovalInLoop(scene, field, k, 1.0, paper=state, sandpaper=paper, coating=coating)
        _sweep(plant, robot, np.asarray(scene.config.apex_m), 0.02, removal=hook)
        rates.append(hook.removed_mm3 / hook.contact_s)
        assert hook.paper.capability(paper, coating) < state.capability(paper, coating)
        state = hook.paper
    assert rates[1] < rates[0]


def test_package_exports_resolve_and_import_lightly():
    import subprocess
    import sys

    code = (
        "import sys, cell, controllers; "
        "assert 'mujoco' not in sys.modules and 'pinocchio' not in sys.modules; "
        "[getattr(cell, n) for n in cell.__all__]; [getattr(controllers, n) for n in controllers.__all__]"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=str(names.ASSETS_DIR.parent))
