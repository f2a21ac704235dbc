"""Cabin-section surfaces: generated shells and validated user meshes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from models.cabin import cabin_mesh, load_surface_mesh
from models.errors import ConfigError, MeshError


def test_cylinder_section_has_50k_vertices_outward_normals_and_the_right_area():
    mesh = cabin_mesh(radius_mm=1000.0, length_mm=400.0, arc_deg=30.0)
    v = mesh.vertices
    assert len(v) >= 50_000
    radial = v[:, 1:] / np.linalg.norm(v[:, 1:], axis=1, keepdims=True)
    np.testing.assert_allclose(np.linalg.norm(v[:, 1:], axis=1), 1000.0)
    assert np.min(np.sum(mesh.vertex_normals[:, 1:] * radial, axis=1)) > 0.9999
    assert mesh.area == pytest.approx(1000.0 * np.radians(30.0) * 400.0, rel=1e-4)
    assert v[:, 2].max() == pytest.approx(1000.0)
    assert mesh.is_winding_consistent


def test_cone_frustum_runs_between_its_two_radii():
    mesh = cabin_mesh(radius_mm=1200.0, length_mm=500.0, arc_deg=40.0, end_radius_mm=900.0, min_vertices=60_000)
    v = mesh.vertices
    r = np.linalg.norm(v[:, 1:], axis=1)
    assert len(v) >= 60_000
    np.testing.assert_allclose(r[np.isclose(v[:, 0], -250.0)], 1200.0)
    np.testing.assert_allclose(r[np.isclose(v[:, 0], 250.0)], 900.0)
    # the cone's outward normal leans towards the narrow end
    assert np.all(mesh.face_normals[:, 0] > 0)


def test_generator_refuses_a_parameter_out_of_range():
    with pytest.raises(ConfigError, match=r"^arc_deg = 400 deg is out of range; allowed \[1, 360\] deg$"):
        cabin_mesh(arc_deg=400)


def _save(mesh: trimesh.Trimesh, path) -> str:
    mesh.export(path)
    return str(path)


def test_a_mesh_saved_in_metres_is_recognised_and_scaled_to_millimetres(tmp_path):
    mm = cabin_mesh(1000.0, 400.0, 30.0, min_vertices=5_000)
    path = _save(trimesh.Trimesh(mm.vertices * 1e-3, mm.faces), tmp_path / "section.stl")
    loaded = load_surface_mesh(path)
    assert len(loaded.vertices) == len(mm.vertices)  # STL's per-face vertices merged again
    assert np.ptp(loaded.vertices, axis=0).max() == pytest.approx(np.ptp(mm.vertices, axis=0).max(), rel=1e-5)
    with pytest.raises(MeshError, match=r"is 0.5\d* mm across in units='mm'; allowed \[50, 10000\] mm"):
        load_surface_mesh(path, units="mm")


def test_a_mesh_of_no_plausible_size_is_refused(tmp_path):
    path = _save(trimesh.creation.box((30.0, 30.0, 30.0)), tmp_path / "cube.obj")
    with pytest.raises(MeshError, match=r"largest extent 30, which fits neither millimetres"):
        load_surface_mesh(path)


def test_degenerate_faces_are_dropped_when_few_and_refused_when_many(tmp_path):
    mesh = cabin_mesh(1000.0, 400.0, 30.0, min_vertices=5_000)
    faces = np.asarray(mesh.faces)
    few = np.vstack([faces, [[0, 0, 1]] * 3])
    loaded = load_surface_mesh(_save(trimesh.Trimesh(mesh.vertices, few, process=False), tmp_path / "few.ply"))
    assert len(loaded.faces) == len(faces)
    many = np.vstack([faces, [[0, 0, 1]] * (len(faces) // 10)])
    with pytest.raises(MeshError, match=r"degenerate faces of \d+ \(9.1%\); allowed at most 1.0%"):
        load_surface_mesh(_save(trimesh.Trimesh(mesh.vertices, many, process=False), tmp_path / "many.ply"))


def test_inconsistent_winding_is_repaired(tmp_path):
    mesh = cabin_mesh(1000.0, 400.0, 30.0, min_vertices=5_000)
    faces = np.asarray(mesh.faces).copy()
    faces[::7] = faces[::7, ::-1]
    assert not trimesh.Trimesh(mesh.vertices, faces, process=False).is_winding_consistent
    loaded = load_surface_mesh(_save(trimesh.Trimesh(mesh.vertices, faces, process=False), tmp_path / "w.ply"))
    assert loaded.is_winding_consistent


def test_a_too_coarse_mesh_is_refused(tmp_path):
    coarse = cabin_mesh(1000.0, 400.0, 30.0, min_vertices=100)
    with pytest.raises(MeshError, match=r"is too coarse: median edge \d+\.?\d* mm; expected <= 10 mm"):
        load_surface_mesh(_save(coarse, tmp_path / "coarse.stl"))


def test_unknown_type_and_missing_file_are_refused_with_clear_messages(tmp_path):
    with pytest.raises(MeshError, match=r"has type '\.step'; known: \.obj, \.ply, \.stl"):
        load_surface_mesh(tmp_path / "part.step")
    with pytest.raises(MeshError, match=r"does not exist"):
        load_surface_mesh(tmp_path / "missing.stl")
    with pytest.raises(MeshError, match=r"units = 'inch'; known: auto, m, mm"):
        load_surface_mesh(tmp_path / "missing.stl", units="inch")


def test_non_finite_vertices_are_refused(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 100 0 0\nv nan 100 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"non-finite vertex coordinates"):
        load_surface_mesh(path)
