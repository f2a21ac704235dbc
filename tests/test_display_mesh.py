"""The heatmap's display mesh: decimation of large surfaces and colours from the worst vertex below."""

import numpy as np
import trimesh

from cell.viewer.display_mesh import DisplayMesh
from models.cabin import cabin_mesh
from models.surface import plate_mesh

BAND = 0.05


def _brute_force(mesh: DisplayMesh, deviation: np.ndarray) -> np.ndarray:
    """The colour rule, one drawn vertex at a time."""
    out = np.full(len(mesh.vertices), np.nan)
    for c in range(len(mesh.vertices)):
        d = deviation[mesh.cluster == c]
        d = d[np.isfinite(d)]
        if d.size:
            out[c] = d.min() if d.min() < 0 else d.max() if d.max() > BAND else d.mean()
    return out


def test_a_small_surface_is_drawn_as_it_is():
    mesh = plate_mesh(100, 50, 2.0)
    display = DisplayMesh(mesh.vertices, mesh.faces)
    assert not display.decimated and np.array_equal(display.faces, mesh.faces)
    t = np.linspace(0.9, 1.1, len(mesh.vertices))
    target = np.full(len(t), 1.0)
    ids = np.array([5, 0, 17])
    assert np.array_equal(display.deviation(t, display.members(ids, target), BAND), t[ids] - 1.0)


def test_a_large_surface_is_drawn_with_at_most_the_vertices_allowed_and_no_broken_faces():
    mesh = cabin_mesh(1000.0, 400.0, 30.0, min_vertices=40_000)
    display = DisplayMesh(mesh.vertices, mesh.faces, max_vertices=5_000)
    assert display.decimated and 3_000 < len(display.vertices) <= 5_000
    assert np.array_equal(np.unique(display.cluster), np.arange(len(display.vertices)))  # every bin is used
    f = display.faces
    assert f.min() >= 0 and f.max() < len(display.vertices)
    assert np.all((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2]))
    assert len(np.unique(np.sort(f, axis=1), axis=0)) == len(f)
    drawn = trimesh.Trimesh(display.vertices, f, process=False)
    perimeter = 2 * (400.0 + 1000.0 * np.radians(30.0))
    assert 0 < mesh.area - drawn.area < perimeter * display.cell_size  # the border bins sit up to a cell inside
    # drawn vertices lie on the surface (within the cell's sag) and keep its orientation
    assert np.abs(np.linalg.norm(display.vertices[:, 1:], axis=1) - 1000.0).max() < 0.05
    outward = np.einsum("ij,ij->i", drawn.face_normals, drawn.triangles_center * [0, 1, 1])
    assert np.all(outward > 0)  # no face turned over, none collapsed to a line


def test_a_drawn_vertex_shows_the_lowest_member_if_one_is_over_ground_else_the_highest_above_band():
    mesh = cabin_mesh(1000.0, 400.0, 30.0, min_vertices=40_000)
    display = DisplayMesh(mesh.vertices, mesh.faces, max_vertices=5_000)
    n = len(mesh.vertices)
    rng = np.random.default_rng(0)
    target = np.where(rng.uniform(size=n) < 0.05, np.nan, 1.0)  # some uncoated vertices
    thickness = 1.0 + rng.uniform(0.0, BAND, n)  # in band
    over, above = rng.choice(n, 40, replace=False), rng.choice(n, 40, replace=False)
    thickness[over] = 0.99  # over-ground by 10 um
    thickness[above] = 1.3
    target[display.cluster == display.cluster[0]] = np.nan  # one drawn vertex stands for uncoated ones only
    ids = np.arange(len(display.vertices))
    got = display.deviation(thickness, display.members(ids, target), BAND)
    np.testing.assert_allclose(got, _brute_force(display, thickness - target), rtol=1e-12, atol=1e-15)
    finite = np.isfinite(target[over])
    assert np.all(got[display.cluster[over[finite]]] < 0.0)  # no over-ground vertex is averaged away
    assert np.isnan(got[display.cluster[0]])


def test_drawn_vertices_standing_for_many_more_vertices_than_most_get_the_same_rule():
    coarse = plate_mesh(200, 200, 2.0)
    fine = plate_mesh(20, 20, 0.25)  # a patch 64 times denser, as scans have
    fine.vertices[:, :2] += 60.0
    fine.vertices[:, 2] += 0.01
    mesh = trimesh.util.concatenate([coarse, fine])
    display = DisplayMesh(mesh.vertices, mesh.faces, max_vertices=2_000)
    counts = np.bincount(display.cluster)
    assert counts.max() > 2 * counts.mean()  # some columns overflow the table
    rng = np.random.default_rng(1)
    thickness = 1.0 + rng.uniform(-0.02, 0.1, len(mesh.vertices))
    target = np.full(len(thickness), 1.0)
    ids = rng.permutation(len(display.vertices))
    got = display.deviation(thickness, display.members(ids, target), BAND)
    np.testing.assert_allclose(got, _brute_force(display, thickness - target)[ids], rtol=1e-12)
