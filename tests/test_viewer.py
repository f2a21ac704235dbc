"""Tests of the browser viewer: colour map, GLB encoding, timeline, errors, CLI, live view, browser."""

from __future__ import annotations

import io
import json
import re
import socket
import struct
import tempfile
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from cell.recording import Recording, load_recording
from cell.summary import zone_summary
from cell.viewer import DeviationLut, LiveViewer, ReplayViewer, Timeline, deviation_rgb, zone_stats
from cell.viewer.colormap import _SRGB_TO_LINEAR, NEUTRAL_RGB, UNCOATED_RGB
from cell.viewer.glb import ColouredMeshGlb
from cell.viewer.overlays import zone_outline_edges
from cell.viewer.server import mesh_tiles
from cell.viewer.timeline import area_cell
from cell.viewer_cli import _view
from models.cabin import cabin_mesh
from models.errors import ConfigError
from models.gauge import gauge_points

CHROMIUM = Path("/usr/bin/chromium")
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts" / "viewer"

TARGET_MM = 1.0
"""Target residual of the coated region [mm]."""
FINAL_DEV_MM = {0: 0.02, 1: -0.03, 2: 0.20}
"""Residual - target after the last pass per zone [mm]: in band, over-ground, above band."""


def write_short_recording(path: Path, min_vertices: int = 5000) -> Path:
    """Write a 4-pass, 3-zone episode on a 400 mm x 30 deg section; return its path."""
    mesh = cabin_mesh(1000.0, 400.0, 30.0, None, min_vertices)
    v = np.asarray(mesh.vertices)
    phi = np.degrees(np.arctan2(v[:, 1], v[:, 2]))
    zone = np.full(len(v), -1, dtype=np.int32)
    coated = np.abs(phi) < 12.0
    zone[coated] = np.clip(((v[coated, 0] + 200.0) // (400.0 / 3)).astype(int), 0, 2)
    target = np.where(coated, TARGET_MM, np.nan).astype(np.float32)
    initial = np.where(coated, 1.45 + 0.01 * np.sin(v[:, 0] / 30.0), 1.5).astype(np.float32)
    attrs = {
        "seed": 7,
        "config": json.dumps({"scene": {"radius_mm": 1000.0}}),
        "code_version": "test",
        "created": "2026-01-01T00:00:00Z",
    }
    rec = Recording(
        attrs=attrs,
        mesh={
            "vertices_mm": v.astype(np.float32),
            "faces": mesh.faces.astype(np.int32),
            "zone": zone,
            "target_mm": target,
        },
        initial_mm=initial,
    )
    plan = [(0, 0.5), (1, 1.0), (0, 1.0), (2, 1.0)]  # (zone, share of the zone's final removal done)
    th = initial.astype(float).copy()
    t0, paper_usage = 0.0, 10.0
    for row, (z, share) in enumerate(plan):
        m = zone == z
        final = TARGET_MM + FINAL_DEV_MM[z] + 0.002 * np.sin(v[m, 1] / 20.0)
        before = th[m].mean()
        th[m] = initial[m] + share * (final - initial[m])
        dur = 40.0
        paper_usage += dur
        rec.add_pass(
            {
                "zone": z,
                "pass_index": sum(p[0] == z for p in plan[:row]),
                "force_n": 30.0 + 5 * row,
                "spindle_rpm": 300.0 + 50 * row,
                "feed_mm_s": 6.0 - row,
                "measured_before_mm": before,
                "measured_after_mm": th[m].mean(),
                "removed_mm": before - th[m].mean(),
                "time_s": t0,
                "duration_s": dur,
                "paper_usage_s": paper_usage,
                "paper_capability": 0.9 - 0.05 * row,
                "sandpaper_changes": 0,
            },
            th.astype(np.float32),
        )
        n = 40
        ts = t0 + np.linspace(0.0, dur, n, endpoint=False)
        q = np.tile([0.0, -1.9, 1.9, -1.57, -1.57, 0.0], (n, 1))
        q[:, 0] = 0.3 * np.sin(ts / 20.0)
        q[:, 1] += 0.2 * np.sin(ts / 10.0)
        tcp = np.column_stack([0.5 + 0.1 * np.sin(ts / 10.0), 0.1 * np.cos(ts / 10.0), np.full(n, 0.05)])
        rec.add_signals(
            time_s=ts,
            q=q,
            force_command_n=np.full(n, 30.0),
            force_measured_n=np.full(n, 29.5),
            contact_force_n=np.full(n, 29.0),
            spindle_rad_s=np.full(n, 31.4),
            tcp_m=tcp,
            pass_row=np.full(n, row),
        )
        t0 += dur + 5.0
    gp = gauge_points(v, zone)
    rec.gauge = {
        "vertex": np.concatenate([gp[z] for z in sorted(gp)]).astype(np.int32),
        "zone": np.concatenate([np.full(len(gp[z]), z) for z in sorted(gp)]).astype(np.int32),
    }
    rec.event("sandpaper_change", 0.0, 0, "fresh paper fitted")
    return rec.save(path)


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    return write_short_recording(tmp_path_factory.mktemp("viewer") / "short.h5")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_band_centre_maps_to_the_neutral_colour():
    assert tuple(deviation_rgb(0.025)) == NEUTRAL_RGB
    assert tuple(deviation_rgb(0.05, band_mm=0.1)) == NEUTRAL_RGB


def test_below_zero_is_saturated_red_and_nothing_else_is_red():
    r, g, b = deviation_rgb(-0.001).astype(int)
    assert r > 200 and g < 60 and b < 60
    deep = deviation_rgb(-0.5).astype(int)
    assert deep[0] > 90 and deep[1] == 0 and deep[2] == 0 and deep[0] < r
    rest = deviation_rgb(np.linspace(0.0, 2.0, 2001)).astype(int)
    assert np.all(rest[:, 0] < rest[:, 1] + 60)  # green or blue dominates from 0 up


def test_band_edges_are_green_above_band_is_blue_and_no_target_is_grey():
    for d in (0.0, 0.05):
        r, g, b = deviation_rgb(d).astype(int)
        assert g > r + 60 and g > b + 60
    for d in (0.06, 0.2, 1.0):
        r, g, b = deviation_rgb(d).astype(int)
        assert b > r + 60 and b > g + 40
    assert tuple(deviation_rgb(np.nan)) == UNCOATED_RGB
    assert deviation_rgb(np.zeros((4, 5))).shape == (4, 5, 3)


def test_lookup_table_keeps_the_jump_at_zero_and_matches_the_map():
    lut = DeviationLut()
    d = np.array([-1e-7, 0.0, 0.04999, 0.05001, -0.3, 3.0, np.nan, np.inf])
    got = lut.linear_rgba(d)[:, :3]
    red, green, blue = (_SRGB_TO_LINEAR[deviation_rgb(x)] for x in (-1e-7, 0.0, 0.05001))
    assert np.abs(got[0].astype(int) - red).max() <= 1 and np.abs(got[1].astype(int) - green).max() <= 1
    assert np.abs(got[2].astype(int) - green).max() <= 1 and np.abs(got[3].astype(int) - blue).max() <= 1
    assert np.array_equal(got[4], _SRGB_TO_LINEAR[deviation_rgb(-0.2)])
    assert np.array_equal(got[5], _SRGB_TO_LINEAR[deviation_rgb(1.6)])
    assert np.array_equal(got[6], _SRGB_TO_LINEAR[list(UNCOATED_RGB)]) and np.array_equal(got[6], got[7])
    rnd = np.random.default_rng(0).uniform(-0.15, 1.5, 5000)
    diff = np.abs(lut.linear_rgba(rnd)[:, :3].astype(int) - _SRGB_TO_LINEAR[deviation_rgb(rnd)].astype(int))
    assert diff.max() <= 2


def test_glb_holds_the_geometry_once_and_the_colours_last():
    mesh = cabin_mesh(min_vertices=500)
    glb = ColouredMeshGlb(mesh.vertices * 1e-3, mesh.faces)
    rgba = np.random.default_rng(1).integers(0, 256, (len(mesh.vertices), 4), dtype=np.uint8)
    data = glb.encode(rgba)
    magic, version, total = struct.unpack("<4sII", data[:12])
    assert (magic, version, total) == (b"glTF", 2, len(data))
    js_len = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20 : 20 + js_len])
    assert doc["accessors"][0]["count"] == len(mesh.vertices)
    assert doc["accessors"][1]["count"] == mesh.faces.size and doc["accessors"][1]["componentType"] == 5123
    assert data[-rgba.size :] == rgba.tobytes()
    pos = np.frombuffer(data, np.float32, 3 * len(mesh.vertices), 28 + js_len).reshape(-1, 3)
    assert np.allclose(pos, mesh.vertices * 1e-3, atol=1e-6)
    idx = np.frombuffer(data, np.uint16, mesh.faces.size, 28 + js_len + pos.nbytes).reshape(-1, 3)
    assert np.array_equal(idx, mesh.faces)


def test_heatmap_tiles_cover_every_face_once():
    mesh = cabin_mesh(min_vertices=20_000)
    tiles = mesh_tiles(mesh.vertices, mesh.faces, max_vertices=3000)
    assert 6 <= len(tiles) <= 12
    faces = np.concatenate([ids[local] for ids, local in tiles])
    assert len(faces) == len(mesh.faces)
    key = np.sort(faces, axis=1)
    assert len(np.unique(key, axis=0)) == len(mesh.faces)
    assert max(len(ids) for ids, _ in tiles) < 4500


def test_zone_outlines_run_between_zones_and_round_the_border():
    mesh = cabin_mesh(1000.0, 100.0, 5.0, None, 400)
    zone = (np.asarray(mesh.vertices)[:, 0] > 0).astype(int)
    edges = zone_outline_edges(mesh.faces, zone)
    assert len(edges) > 0
    assert np.all(zone[edges[:, 0]] == zone[edges[:, 1]])
    none = zone_outline_edges(mesh.faces, np.full(len(mesh.vertices), -1))
    assert none.shape == (0, 2)


def test_timeline_steps_the_heatmap_at_pass_ends(recording):
    rec = load_recording(recording)
    tl = Timeline(rec)
    assert tl.n_passes == 4 and tl.end_s == pytest.approx(175.0)
    assert tl.rows_done(0.0) == 0 and tl.row_at(0.0) == 0
    assert tl.rows_done(39.9) == 0 and tl.rows_done(40.0) == 1
    assert tl.row_at(42.0) == 0  # between passes: the last finished one
    assert tl.next_pass_end(0.0) == 40.0 and tl.previous_pass_end(40.0) == 0.0
    assert tl.signal_index(1000.0) == len(rec.signals["time_s"]) - 1


def test_zone_stats_at_the_end_equal_the_episode_summary(recording):
    rec = load_recording(recording)
    end = zone_stats(rec, len(rec.passes["zone"]))
    for mine, theirs in zip(end, zone_summary(rec)):
        keys = ("zone", "points", "mean_abs_dev_mm", "in_band", "overground", "passes")
        for k in (*keys, "area_in_band", "area_below_target", "area_above_band", "worst_below_target_mm"):
            assert mine[k] == pytest.approx(theirs[k])
    start = zone_stats(rec, 0)
    assert all(r["passes"] == 0 and not r["overground"] and r["area_above_band"] == 1.0 for r in start)


def _run_cli(argv):
    from cell.cli import main

    err = io.StringIO()
    import contextlib

    with contextlib.redirect_stderr(err):
        code = main(argv)
    return code, err.getvalue()


def test_a_missing_recording_gives_a_clear_error(tmp_path):
    code, err = _run_cli(["view", str(tmp_path / "nope.h5")])
    assert code == 2
    assert err == f"grindcell view: error: recording {str(tmp_path / 'nope.h5')!r} does not exist\n"


def test_a_truncated_recording_gives_a_clear_error(recording, tmp_path):
    cut = tmp_path / "cut.h5"
    cut.write_bytes(recording.read_bytes()[:3000])
    code, err = _run_cli(["view", str(cut)])
    assert code == 2
    assert err.startswith(f"grindcell view: error: recording {str(cut)!r} is not a readable HDF5 file (truncated?)")
    assert "Traceback" not in err


def test_a_recording_of_another_version_gives_a_clear_error(recording, tmp_path):
    other = tmp_path / "v2.h5"
    other.write_bytes(recording.read_bytes())
    with h5py.File(other, "a") as f:
        f.attrs["version"] = 2
    code, err = _run_cli(["view", str(other)])
    assert code == 2
    assert err == f"grindcell view: error: {str(other)!r} has recording version 2; this grindcell reads version 1\n"


def test_view_command_serves_on_localhost_and_prints_the_url(recording, capsys):
    import argparse

    port = _free_port()
    stop = threading.Event()
    timer = threading.Timer(1.5, stop.set)
    timer.start()
    assert _view(argparse.Namespace(recording=str(recording), host="127.0.0.1", port=port), stop) == 0
    out = capsys.readouterr().out
    assert f"at http://127.0.0.1:{port} (Ctrl-C to stop)" in out and "4 passes" in out


def test_replay_controls_and_click_readout(recording):
    rec = load_recording(recording)
    rv = ReplayViewer(rec, port=_free_port())
    try:
        assert rv.viewer.server.get_host() == "127.0.0.1"
        rv.step(+1)
        assert rv.slider.value == pytest.approx(40.0) and "pass row 1/4 (done)" in rv.pass_md.content
        rv.speed.value = "500x"
        rv.play()
        time.sleep(0.5)
        rv.pause()
        assert rv.slider.value > 40.0 + 50.0 and rv.viewer.arm.data.qpos[0] != 0.0
        rv.slider.value = rv.timeline.end_s
        assert "| 1 | 30.0 | 0 % | **yes** (100 %) | 1 | 0 / 100 / 0 |" in rv.zones_md.content
        assert "% of the area in band" in rv.zones_md.content  # the whole coated surface under the table
        scene = rv.viewer.scene
        k = int(rec.gauge["vertex"][rec.gauge["zone"] == 1][0])
        p = scene.to_world_m(rec.mesh["vertices_mm"][k])
        normal = scene.world_normals()[k]
        hit = rv.viewer.pick_vertex(p + 0.5 * normal, -normal)
        assert hit is not None and np.linalg.norm(rec.mesh["vertices_mm"][hit] - rec.mesh["vertices_mm"][k]) < 8.0
        text = rv.viewer.describe_vertex(k)
        assert "over-ground" in text and f"{rec.after_pass_mm[-1][k]:.3f} mm" in text
    finally:
        rv.close()


def test_live_update_returns_at_once_and_pushes_at_a_capped_rate(recording):
    rec = load_recording(recording)
    from cell.scene import build_scene
    from cell.viewer.replay import scene_config_of
    from cell.viewer.server import cabin_trimesh

    scene = build_scene(scene_config_of(rec), cabin_trimesh(rec.mesh["vertices_mm"], rec.mesh["faces"]))
    live = LiveViewer(scene, rec.mesh["target_mm"], rec.mesh["zone"], port=_free_port(), rate_hz=10.0)
    try:
        q = rec.signals["q"]
        t0 = time.monotonic()
        n = 0
        while time.monotonic() - t0 < 0.6:
            live.update(rec.after_pass_mm[n % 4], q[n % len(q)], {"force_n": 30.0}, {"usage_s": 12.0}, 0.01 * n)
            n += 1
        elapsed = time.monotonic() - t0
        time.sleep(0.25)
        assert 1 <= live.pushes <= 10.0 * (elapsed + 0.25) + 2 < n
        assert "force_n = 30" in live.status_text and "usage_s = 12" in live.status_text  # as the push process shows
        assert "| 1 |" in live.zones_text
        live.update(q=np.zeros(5))  # a bad state stops the pusher; the next update says why
        time.sleep(0.3)
        with pytest.raises(ConfigError, match="the live view stopped on a bad state: expected 6 finite joint angles"):
            live.update(time_s=1.0)
    finally:
        live.close()


def _central(png: bytes) -> np.ndarray:
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    h, w = img.shape[:2]
    return img[int(0.3 * h) : int(0.7 * h), int(0.3 * w) : int(0.7 * w)]


def _red_mask(region: np.ndarray) -> np.ndarray:
    r, g, b = region[..., 0], region[..., 1], region[..., 2]
    return (r > 180) & (g < 110) & (b < 110)


def _red(region: np.ndarray) -> int:
    return int(_red_mask(region).sum())


def _blue(region: np.ndarray) -> int:
    r, g, b = region[..., 0], region[..., 1], region[..., 2]
    return int(((b > r + 50) & (b > g + 30)).sum())


def _poll(canvas, cond, timeout_s: float) -> np.ndarray:
    end = time.monotonic() + timeout_s
    while True:
        region = _central(canvas.screenshot())
        if cond(region) or time.monotonic() > end:
            return region
        time.sleep(0.5)


@pytest.mark.browser
def test_browser_draws_the_cell_shows_zone_statistics_and_the_slider_recolours(recording):
    if not CHROMIUM.exists():
        pytest.skip("needs Debian chromium at /usr/bin/chromium (apt-get install -y chromium)")
    from playwright.sync_api import sync_playwright

    rec = load_recording(recording)
    final = zone_summary(rec)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    rv = ReplayViewer(rec, port=_free_port())
    try:
        with sync_playwright() as pw, tempfile.TemporaryDirectory() as profile:
            ctx = pw.chromium.launch_persistent_context(
                profile,
                executable_path=str(CHROMIUM),
                headless=True,
                viewport={"width": 1024, "height": 768},
                args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-quic"],
            )
            try:
                t0 = time.monotonic()
                page = ctx.new_page()
                page.goto(rv.url, wait_until="domcontentloaded")
                canvas = page.locator("canvas[data-engine^='three.js']")
                canvas.wait_for(timeout=30_000)
                print(f"canvas after {time.monotonic() - t0:.1f} s")
                before = _poll(canvas, lambda r: _blue(r) > 2000, 30.0)
                print(f"heatmap drawn after {time.monotonic() - t0:.1f} s")
                page.screenshot(path=str(ARTIFACTS / "replay_start.png"))
                colours = len(np.unique(before.reshape(-1, 3), axis=0))
                assert colours > 50, f"the canvas' centre holds only {colours} colours"
                assert _blue(before) > 2000 and _red(before) == 0  # all zones above band at t = 0

                page.get_by_role("slider").first.press("End")  # drag the time slider to its end
                after = _poll(canvas, lambda r: _red(r) > 1000, 20.0)
                print(f"recoloured after {time.monotonic() - t0:.1f} s")
                page.screenshot(path=str(ARTIFACTS / "replay_end.png"))
                assert _red(after) > 1000, "the over-ground zone is not red after moving the slider"
                changed = np.abs(after - before).sum(axis=-1) > 30
                assert changed.mean() > 0.02

                red = np.argwhere(_red_mask(after))  # click the over-ground zone: the readout says so
                y, x = np.median(red, axis=0)
                box = canvas.bounding_box()
                page.mouse.click(box["x"] + 0.3 * box["width"] + x, box["y"] + 0.3 * box["height"] + y)
                page.get_by_text("clicked point").wait_for(timeout=15_000)
                readout = re.search(r"residual - target ([-+]\d+\.\d) um \(([a-z -]+)\)", page.inner_text("body"))
                assert readout is not None and readout[2] == "over-ground", readout
                assert float(readout[1]) == pytest.approx(1e3 * FINAL_DEV_MM[1], abs=3.0)

                page.get_by_text("mean abs dev [um]").wait_for(timeout=10_000)
                rows = [r.inner_text() for r in page.locator("tr").all()]
                for z in final:  # gauge figures, then the zone's area figures beside them
                    want = [str(z["zone"]), f"{1e3 * z['mean_abs_dev_mm']:.1f}", f"{100 * z['in_band']:.0f} %"]
                    area = area_cell(z)  # in band / below / above, as zone_summary has them
                    cells = [r.split("\t") for r in rows]
                    assert any(c[:3] == want and c[5:6] == [area] for c in cells), f"zone {z['zone']}: {want} {area}"
                assert any(c[0] == "1" and c[5] == "0 / 100 / 0" for c in cells)  # zone 1: all its area below
                assert "of the area in band" in page.inner_text("body")
            finally:
                ctx.close()
    finally:
        rv.close()
