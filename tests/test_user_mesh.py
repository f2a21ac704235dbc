"""Episodes on a user's own part mesh: config keys, region selection, the mesh checks, a CLI run."""

import dataclasses
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay

from cell.episode import Episode
from cell.episode_config import EpisodeConfig, RegionSpec, load_episode_config
from cell.part import episode_part
from cell.recording import load_recording
from cell.scene import build_scene
from models.errors import ConfigError, MeshError, UnreachablePose

ROOT = Path(__file__).resolve().parent.parent
STEP_MM = 4.0
"""Grid step of the test dome [mm]; vertex (a, b) lies at (4 a, 4 b)."""
A_MAX, B_MAX = 25, 20
"""The dome's grid runs over a in [-25, 25], b in [-20, 20]."""
DOME_R_MM = 1500.0
"""Radius of the dome's sphere-like cap, z = -(x^2 + y^2) / (2 R) [mm]."""


def _dome(step_mm: float = STEP_MM, a_max: int = A_MAX, b_max: int = B_MAX) -> tuple[trimesh.Trimesh, np.ndarray]:
    """A gently domed grid in mm, normals up; returns it and the (a, b) index of every vertex."""
    a, b = np.meshgrid(np.arange(-a_max, a_max + 1), np.arange(-b_max, b_max + 1), indexing="ij")
    ab = np.column_stack([a.ravel(), b.ravel()])
    x, y = step_mm * ab[:, 0], step_mm * ab[:, 1]
    v = np.column_stack([x, y, -(x**2 + y**2) / (2.0 * DOME_R_MM)])
    nb = 2 * b_max + 1
    i, j = np.meshgrid(np.arange(2 * a_max), np.arange(2 * b_max), indexing="ij")
    k = (i * nb + j).ravel()
    faces = np.concatenate([np.column_stack([k, k + nb, k + nb + 1]), np.column_stack([k, k + nb + 1, k + 1])])
    return trimesh.Trimesh(v, faces, process=False), ab


def _region(**where) -> RegionSpec:
    return RegionSpec("P", "TR-48", 0.8, 240, (1.05, 1.15), patches=1, **where)


def _config(mesh_path, *regions, **kw) -> EpisodeConfig:
    base = {"seed": 7, "max_passes": 2, "mesh": str(mesh_path), "mesh_units": "mm"}
    return EpisodeConfig(regions=regions or (_region(box_mm=((-20.0, -20.0, -50.0), (20.0, 20.0, 50.0))),), **base | kw)


def _keys(vertices: np.ndarray) -> set:
    return {(round(float(x), 3), round(float(y), 3)) for x, y in np.asarray(vertices)[:, :2]}


def _expected(ab: np.ndarray, keep) -> set:
    sel = ab[[bool(keep(int(a), int(b))) for a, b in ab]]
    return _keys(STEP_MM * sel.astype(float))


@pytest.fixture(scope="module")
def labelled_ply(tmp_path_factory):
    """The dome as a PLY in mm with a ``zone_id`` vertex property: 2 where a >= 10 and b <= -5, 3 where
    a <= -10 and b >= 5, else 1."""
    mesh, ab = _dome()
    a, b = ab[:, 0], ab[:, 1]
    zone_id = np.where((a >= 10) & (b <= -5), 2, np.where((a <= -10) & (b >= 5), 3, 1))
    mesh.vertex_attributes["zone_id"] = zone_id.astype(np.int32)
    path = tmp_path_factory.mktemp("ply") / "dome.ply"
    path.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
    return path, ab


def _selected(path, region: RegionSpec) -> set:
    _, part = episode_part(_config(path, region))
    return _keys(part.vertices[part.select(region)])


def test_a_box_selects_the_vertices_inside_it_in_x_y_and_z(labelled_ply):
    path, ab = labelled_ply
    box = _region(box_mm=((-22.0, -10.0, -50.0), (14.0, 30.0, 50.0)))  # x in -20..12, y in -8..28
    assert _selected(path, box) == _expected(ab, lambda a, b: -5 <= a <= 3 and -2 <= b <= 7)
    cap = _region(box_mm=((-100.0, -80.0, -0.2), (100.0, 80.0, 1.0)))  # z >= -0.2: 16 (a^2 + b^2) <= 600
    assert _selected(path, cap) == _expected(ab, lambda a, b: a * a + b * b <= 37)


def test_a_concave_polygon_selects_the_vertices_inside_it(labelled_ply):
    path, ab = labelled_ply
    ell = ((-31.0, -31.0), (31.0, -31.0), (31.0, -9.0), (-9.0, -9.0), (-9.0, 31.0), (-31.0, 31.0))
    got = _selected(path, _region(polygon_mm=ell))
    assert got == _expected(ab, lambda a, b: (-7 <= a <= 7 and -7 <= b <= -3) or (-7 <= a <= -3 and -7 <= b <= 7))
    strip = ((-21.0, -5.0), (21.0, -5.0), (21.0, 5.0), (-21.0, 5.0))  # (x, z) seen along y: |x| < 21
    assert _selected(path, _region(polygon_mm=strip, polygon_axis="y")) == _expected(ab, lambda a, b: abs(a) <= 5)


def test_a_ply_label_selects_the_vertices_that_carry_it(labelled_ply):
    path, ab = labelled_ply
    got = _selected(path, _region(label=2, label_attribute="zone_id"))
    assert got == _expected(ab, lambda a, b: a >= 10 and b <= -5)
    with pytest.raises(ConfigError, match=r"^region\.P: no vertex of mesh file '.*dome\.ply' lies in zone_id = 7; "):
        _selected(path, _region(label=7, label_attribute="zone_id"))
    with pytest.raises(MeshError, match=r"has no per-vertex property 'colour'; its vertex properties: zone_id$"):
        _selected(path, _region(label=2, label_attribute="colour"))


def test_the_mesh_path_is_read_relative_to_the_episode_file_and_regions_must_fit_the_part(tmp_path):
    mesh, _ = _dome()
    (tmp_path / "parts").mkdir()
    mesh.export(tmp_path / "parts" / "dome.stl")
    body = "[[region]]\nname='P'\ncoating='TR-48'\ntarget_mm=0.8\ngrit=240\nthickness_mm=[1.05, 1.15]\n"
    ep = tmp_path / "ep.toml"
    ep.write_text("[episode]\nmesh = 'parts/dome.stl'\n" + body + "box_mm = [[-20, -20, -50], [20, 20, 50]]\n")
    assert Path(load_episode_config(ep).mesh) == tmp_path / "parts" / "dome.stl"
    ep.write_text("[episode]\nmesh = 'parts/dome.stl'\n" + body + "axial_mm = [0, 40]\narc_mm = [0, 40]\n")
    with pytest.raises(ConfigError, match=r"region\[0\] \(P\)\.axial_mm = \[0\.0, 40\.0\]: a region on the user mesh"):
        load_episode_config(ep)
    ep.write_text("[episode]\n" + body + "box_mm = [[-20, -20, -50], [20, 20, 50]]\n")
    with pytest.raises(ConfigError, match=r"on the generated cabin section is given by axial_mm and arc_mm"):
        load_episode_config(ep)
    ep.write_text("[episode]\nmesh = 'dome.stl'\n" + body + "box_mm = [[-20, -20, -50], [20, 20, 50]]\n")
    with pytest.raises(ConfigError, match=r"episode\.mesh = '.*/dome\.stl': no such file"):
        load_episode_config(ep)


def _fails(path, match, **kw):
    """The episode refuses the mesh while it is built, before any motion."""
    with pytest.raises(MeshError, match=match):
        Episode(_config(path, **kw), progress=False)


def test_a_non_manifold_mesh_is_refused_naming_the_file_and_the_fix(tmp_path):
    mesh, ab = _dome()
    e0, e1 = (int(np.flatnonzero((ab == p).all(axis=1))[0]) for p in ([0, 0], [1, 0]))
    v = np.vstack([mesh.vertices, [[2.0, 2.0, 5.0]]])
    fin = trimesh.Trimesh(v, np.vstack([mesh.faces, [[e0, e1, len(v) - 1]]]), process=False)  # a third face on an edge
    path = tmp_path / "fin.stl"
    fin.export(path)
    _fails(
        path,
        rf"^mesh file {re.escape(repr(str(path)))} is non-manifold: 1 edges are shared by more than two "
        r"faces \(the first at \(2\.0, 0\.0, -0\.0\) mm\); .*remove duplicate and internal faces",
    )


def test_a_hole_in_a_region_is_refused_and_one_outside_it_is_not(tmp_path):
    mesh, _ = _dome()
    centre = mesh.triangles_center
    holed = trimesh.Trimesh(mesh.vertices, mesh.faces[np.hypot(centre[:, 0], centre[:, 1]) > 6.0], process=False)
    path = tmp_path / "holed.stl"
    holed.export(path)
    _fails(
        path,
        r"region 'P': the mesh has a hole in the region \(a boundary loop of \d+ vertices, \d+ mm round, "
        r"about \(0, 0, -?0\) mm\); the tool would fall into it: fill the hole",
    )
    elsewhere = _region(box_mm=((40.0, 20.0, -50.0), (80.0, 60.0, 50.0)))
    episode_part(_config(path, elsewhere))  # the hole lies outside this region


def test_flipped_normals_are_refused_unless_the_placement_turns_them_up(tmp_path):
    mesh, _ = _dome()
    mesh.invert()
    path = tmp_path / "flipped.stl"
    mesh.export(path)
    _fails(
        path,
        r"region 'P': its face normals point down \(mean normal \(-?0\.00, -?0\.00, -1\.00\) in the cell\), "
        r"away from the tool.*the normals are flipped \(reverse the faces' winding",
    )
    scene, _ = episode_part(_config(path, mesh_rotation_deg=(180.0, 0.0, 0.0)))  # upside down: coated side up
    assert scene.world_normals()[:, 2].min() > 0.99


def test_units_off_by_1000_are_named_with_the_setting_that_fixes_them(tmp_path):
    mesh, _ = _dome()
    metres = mesh.copy()
    metres.apply_scale(1e-3)
    path_m, path_mm = tmp_path / "dome_m.stl", tmp_path / "dome_mm.stl"
    metres.export(path_m)
    mesh.export(path_mm)
    _fails(path_m, r"is 0\.2 mm across in units='mm'; .*the units are off by 1000, set episode\.mesh_units = 'm'$")
    _fails(path_mm, r"is 200000 mm across in units='m'; .*off by 1000, set episode\.mesh_units = 'mm'$", mesh_units="m")
    scene, _ = episode_part(_config(path_m, mesh_units="m"))
    assert np.ptp(scene.mesh_mm.vertices[:, 0]) == pytest.approx(200.0)


def test_a_mesh_too_coarse_for_the_footprint_is_refused(tmp_path):
    coarse, _ = _dome(step_mm=8.0, a_max=13, b_max=10)  # edges 8 and 11.3 mm: median below the loader's 10 mm
    path = tmp_path / "coarse.stl"
    coarse.export(path)
    _fails(
        path,
        r"region 'P': the mesh is too coarse for the tool's footprint: \d+% of its edges are longer than "
        r"7\.2 mm \(longest 11\.3 mm\).*subdivide the mesh to edges of at most 7\.2 mm",
    )
    fine = coarse.subdivide()
    fine.export(path)
    episode_part(_config(path))


def _saddle_panel(path: Path) -> None:
    """A doubly curved (saddle) panel 300 x 240 mm, irregularly triangulated, saved as binary STL in metres."""
    rng = np.random.default_rng(3)
    g = np.stack(np.meshgrid(np.arange(-150.0, 151.0, 4.0), np.arange(-120.0, 121.0, 4.0)), -1).reshape(-1, 2)
    inner = (np.abs(g[:, 0]) < 149.0) & (np.abs(g[:, 1]) < 119.0)
    g[inner] += rng.uniform(-1.2, 1.2, (int(inner.sum()), 2))  # no grid: a scan-like triangulation
    faces = Delaunay(g).simplices
    z = -(g[:, 0] ** 2) / (2.0 * 1500.0) + g[:, 1] ** 2 / (2.0 * 2500.0)  # convex along x, concave along y
    v = np.column_stack([g, z]) * 1e-3
    mesh = trimesh.Trimesh(v, faces, process=False)
    down = mesh.face_normals[:, 2] < 0
    mesh.faces[down] = mesh.faces[down][:, ::-1]
    path.write_bytes(trimesh.exchange.stl.export_stl(mesh))


def test_an_episode_on_a_user_panel_runs_through_the_cli_and_grinds_its_region_only(tmp_path):
    _saddle_panel(tmp_path / "panel.stl")
    data = (tmp_path / "panel.stl").read_bytes()
    assert len(data) == 84 + 50 * int(np.frombuffer(data[80:84], np.uint32)[0])  # binary STL
    region = "box_mm = [[-30.0, 10.0, -100.0], [10.0, 50.0, 100.0]]"
    (tmp_path / "ep.toml").write_text(
        "[episode]\nseed = 3\nmesh = 'panel.stl'\nmesh_units = 'm'\nmax_passes = 2\nraster_margin_mm = 0.0\n"
        "[[region]]\nname = 'P'\ncoating = 'TR-48'\ntarget_mm = 0.8\ngrit = 240\nthickness_mm = [1.05, 1.15]\n"
        f"patches = 1\n{region}\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "cell.cli", "episode", str(tmp_path / "ep.toml"), "--out", str(tmp_path / "out")]
    elsewhere = tmp_path / "elsewhere"  # the mesh is found beside the episode file, not in the working folder
    elsewhere.mkdir()
    run = subprocess.run([*cmd, "--quiet"], cwd=elsewhere, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    out = tmp_path / "out" / "seed3"
    assert str(out / "summary.json") in run.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["passes"] >= 1 and [r["region"] for r in summary["regions"]] == ["P"]
    assert np.isfinite(summary["area_in_band"] + summary["mean_dev_mm"])

    rec = load_recording(out / "episode-seed3.h5")
    v = np.asarray(rec.mesh["vertices_mm"], dtype=float)
    removed = rec.initial_mm - rec.after_pass_mm[-1]
    inside = np.isfinite(rec.mesh["target_mm"])
    lo, hi = np.array([-30.0, 10.0]), np.array([10.0, 50.0])
    assert inside.sum() == int(np.all((v[:, :2] >= lo - 1e-3) & (v[:, :2] <= hi + 1e-3), axis=1).sum())
    # every vertex of the region was ground: a pass removes 0.1-0.2 mm here, and with no raster
    # margin the edge rows take the footprint's flank, at least half of that
    assert removed[inside].min() > 0.05
    beyond = np.max(np.maximum(lo - v[:, :2], v[:, :2] - hi), axis=1)  # distance outside the box [mm]
    # nothing beyond the footprint's reach of the region: half its width at 65 N (18.3 mm) across the lines,
    # a 12 mm lead plus its 6.7 mm length along them
    assert removed[beyond > 20.0].max() == 0.0
    assert removed.min() >= 0.0 and np.isfinite(rec.after_pass_mm).all()
    pytest.importorskip("viser")
    from cell.viewer.replay import scene_config_of

    mesh = trimesh.Trimesh(v, np.asarray(rec.mesh["faces"]), process=False)
    replay = build_scene(scene_config_of(rec), mesh)
    world = replay.to_world_m(v)  # the replay places the part where the episode had it: its top centre at the apex
    top = [
        0.5 * (world[:, 0].min() + world[:, 0].max()),
        0.5 * (world[:, 1].min() + world[:, 1].max()),
        world[:, 2].max(),
    ]
    np.testing.assert_allclose(top, (0.5, 0.0, 0.05), atol=1e-6)


def test_a_zone_out_of_reach_names_a_placement_that_reaches_it(tmp_path):
    _saddle_panel(tmp_path / "panel.stl")
    region = _region(box_mm=((-30.0, 10.0, -100.0), (10.0, 50.0, 100.0)))
    far = _config(tmp_path / "panel.stl", region, mesh_units="m", mesh_position_m=(1.2, 0.3, 0.05))
    with pytest.raises(UnreachablePose) as caught:
        Episode(far, progress=False)
    msg = str(caught.value)
    assert re.match(r"^zone 0, line -?\d+, waypoint \d+ at \(.*\) mm: unreachable, pose error", msg)
    found = re.search(
        r"; moving the part by \((.*)\) m, .* within reach: set episode\.mesh_position_m = \[(.*)\]$", msg
    )
    assert found, msg
    place = re.search(
        r"; zone 0 covers x (-?\d+) to (-?\d+), y (-?\d+) to (-?\d+), z -?\d+ to -?\d+ mm in the frame of mesh file "
        rf"{re.escape(repr(str(tmp_path / 'panel.stl')))} \(the waypoint is in the cell's frame\); moving",
        msg,
    )
    assert place and "axial" not in msg, msg  # where the zone lies in the coordinates of its box_mm
    x0, x1, y0, y1 = (int(g) for g in place.groups())
    assert -60 < x0 < -20 and 0 < x1 < 40 and -20 < y0 < 20 and 40 < y1 < 80  # the box, and the raster's run-off
    move, new = (np.array([float(x) for x in g.split(",")]) for g in found.groups())
    np.testing.assert_allclose(new, np.array([1.2, 0.3, 0.05]) + move, atol=1e-3)
    assert move[0] < -0.1 and move[1] < 0.0  # towards the robot base at the origin
    Episode(dataclasses.replace(far, mesh_position_m=tuple(new)), progress=False)  # the named placement plans


def test_a_preflight_failure_on_a_user_mesh_names_the_point_in_the_mesh_frame(tmp_path):
    mesh, _ = _dome()
    path = tmp_path / "dome.stl"
    mesh.export(path)
    box = ((-20.0, -20.0, -50.0), (20.0, 20.0, 50.0))
    thick = RegionSpec("P", "TR-42A", 0.5, 800, (2.4, 2.6), patches=1, box_mm=box)  # 2 mm at ~0.11 mm a pass
    with pytest.raises(ConfigError) as caught:
        Episode(_config(path, thick, max_passes=6), progress=False)
    msg = str(caught.value)
    found = re.search(
        rf"\(at x (-?\d+), y (-?\d+), z (-?\d+) mm in the frame of mesh file {re.escape(repr(str(path)))}\) needs", msg
    )
    assert msg.startswith("region 'P' cannot be ground into band within max_passes = 6: its largest") and found, msg
    x, y, z = (int(g) for g in found.groups())
    assert -20 <= x <= 20 and -20 <= y <= 20 and x % 4 == y % 4 == 0 and z == 0  # a vertex of the box, as box_mm reads
    assert "axial" not in msg and "arc" not in msg
