"""Whole-surface summary: area figures against a hand computation, summary.json, Markdown, heatmaps."""

import json

import numpy as np
import pytest

from cell.maps import band_colormap, map_figure, plot_thickness_maps
from cell.recording import PASS_FIELDS, Recording, load_recording
from cell.summary import format_summary, zone_summary
from cell.surface_summary import finish_recording, stored_summary, surface_summary, write_summary_json
from cell.viewer.colormap import deviation_rgb

REQUIRED = (
    "area_in_band",
    "area_below_target",
    "area_above_band",
    "worst_below_target_mm",
    "gauge_points_in_band",
    "zones_overground",
    "zones",
    "passes",
    "wall_time_s",
)
"""Keys issue 13 asks summary.json for."""

# Six vertices in the plane z = 0 and four triangles of known area [mm, mm^2]:
#   v2 (0,10) -- v3 (10,10) ------------ v5 (30,10)
#    |  f1  /     |  f2 (1,4,3)   /  f3 (4,5,3)
#    | f0 /       |            /
#   v0 (0,0) -- v1 (10,0) ------------ v4 (30,0)
# f0 = (0,1,2), f1 = (1,3,2): 50 each; f2 = (1,4,3), f3 = (4,5,3): 100 each.
# A vertex represents a third of its faces: v0 50/3, v1 200/3, v2 100/3, v3 250/3, v4 200/3, v5 100/3.
VERTICES = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0], [30, 0, 0], [30, 10, 0]], dtype=np.float32)
FACES = np.array([[0, 1, 2], [1, 3, 2], [1, 4, 3], [4, 5, 3]], dtype=np.int32)
AREA = np.array([50, 200, 100, 250, 200, 100]) / 3.0
TARGET = np.array([1.0, 1.0, 1.0, 0.8, 0.8, np.nan], dtype=np.float32)  # v5 uncoated
# residual - target: v0 +0.02 (in band), v1 -0.01 (below), v2 +0.03 (in), v3 +0.10 (above),
# v4 0.0 (in band, its lower edge); v5 has no target and lies far below everything else.
FINAL = np.array([1.02, 0.99, 1.03, 0.9, 0.8, 0.1], dtype=np.float32)
ZONE = np.array([0, 0, 0, 1, -1, -1], dtype=np.int32)  # v4: region B, but in no zone
REGION = np.array([0, 0, 0, 1, 1, -1], dtype=np.int32)


def _tiny_recording() -> Recording:
    rec = Recording(
        {"seed": 11, "zone0_region": "A", "zone1_region": "B", "region_names": ["A", "B"]},
        {"vertices_mm": VERTICES, "faces": FACES, "zone": ZONE, "target_mm": TARGET, "region": REGION},
        np.array([1.5, 1.5, 1.5, 1.3, 1.3, 2.5], dtype=np.float32),
    )
    rec.gauge = {"vertex": np.array([0, 1, 2, 3], np.int32), "zone": np.array([0, 0, 0, 1], np.int32)}
    row = dict.fromkeys(PASS_FIELDS, 1.0)
    rec.add_pass({**row, "zone": 0, "pass_index": 0}, np.where(ZONE == 0, FINAL, [1.5, 1.5, 1.5, 1.3, 1.3, 2.5]))
    rec.add_pass({**row, "zone": 1, "pass_index": 0}, FINAL)
    return rec


def _weighted(d, w):
    mean = (w * d).sum() / w.sum()
    return mean, np.sqrt((w * (d - mean) ** 2).sum() / w.sum())


def test_area_figures_equal_a_hand_computation_and_skip_the_uncoated_vertex():
    s = surface_summary(_tiny_recording().as_loaded(), wall_time_s=12.5)
    coated = AREA[:5].sum()  # 800/3 mm^2
    assert s["coated_area_mm2"] == pytest.approx(800 / 3)
    assert s["area_in_band"] == pytest.approx((AREA[0] + AREA[2] + AREA[4]) / coated)  # 350/800
    assert s["area_below_target"] == pytest.approx(AREA[1] / coated)  # 200/800
    assert s["area_above_band"] == pytest.approx(AREA[3] / coated)  # 250/800
    assert s["worst_below_target_mm"] == pytest.approx(0.01, abs=1e-6)  # not v5's 0.1 mm
    assert s["gauge_points_in_band"] == pytest.approx(2 / 4)
    assert (s["zones"], s["zones_overground"], s["passes"], s["wall_time_s"]) == (2, 1, 2, 12.5)
    d = np.array([0.02, -0.01, 0.03, 0.10, 0.0])
    mean, std = _weighted(d, AREA[:5])
    assert s["mean_dev_mm"] == pytest.approx(mean, abs=1e-6) and s["std_dev_mm"] == pytest.approx(std, abs=1e-6)

    a, b = s["regions"]
    assert a["region"] == "A" and a["area_mm2"] == pytest.approx(350 / 3)
    assert a["area_in_band"] == pytest.approx(150 / 350) and a["area_below_target"] == pytest.approx(200 / 350)
    assert b["region"] == "B" and b["area_mm2"] == pytest.approx(450 / 3)  # v4 counts though in no zone
    assert b["area_in_band"] == pytest.approx(200 / 450) and b["area_above_band"] == pytest.approx(250 / 450)
    assert b["worst_below_target_mm"] == 0.0 and b["zones_overground"] == 0

    z0, z1 = s["per_zone"]
    mean0, std0 = _weighted(d[:3], AREA[:3])
    assert z0["zone"] == 0 and z0["region"] == "A" and z0["overground"]
    assert z0["mean_dev_mm"] == pytest.approx(mean0, abs=1e-6) and z0["std_dev_mm"] == pytest.approx(std0, abs=1e-6)
    assert z0["gauge_points_in_band"] == pytest.approx(2 / 3)
    assert z1["area_mm2"] == pytest.approx(250 / 3) and z1["area_above_band"] == 1.0


def test_summary_json_has_every_key_and_is_stored_in_the_recording(tmp_path):
    rec = _tiny_recording()
    rec.attrs.pop("region_names")
    rec.mesh.pop("region")
    summary = finish_recording(rec, [], wall_time_s=3.0)  # no regions given: every label -1
    assert summary["regions"][0]["region"] == "(no region)"
    rec = _tiny_recording()
    path = write_summary_json(surface_summary(rec.as_loaded(), 3.0), tmp_path / "summary.json")
    data = json.loads(path.read_text())
    assert all(k in data for k in REQUIRED), [k for k in REQUIRED if k not in data]
    assert data["area_below_target"] == pytest.approx(0.25) and data["regions"] and data["per_zone"]
    for k in ("area_in_band", "area_below_target", "area_above_band", "gauge_points_in_band"):
        assert 0.0 <= data[k] <= 1.0
    assert not list(tmp_path.glob(".*tmp"))  # written through a temporary file, renamed away

    rec.attrs["summary"] = data
    loaded = load_recording(rec.save(tmp_path / "ep.h5"))
    assert stored_summary(loaded) == data
    assert surface_summary(loaded, 3.0) == data  # the file reads back to the same figures


def test_markdown_summary_shows_area_figures_beside_the_gauge_ones():
    rec = _tiny_recording().as_loaded()
    text = format_summary(zone_summary(rec), surface_summary(rec, 1.0))
    assert "in band (points)" in text and "in band (area)" in text and "below target (area)" in text
    zone0 = next(line for line in text.splitlines() if line.startswith("| 0 | A |"))
    assert "| 66.7 % | 42.9 % | 57.1 % | 0.0 % | 10.0 |" in zone0  # points in band, then area figures
    assert "43.8 % of the area in band, 25.0 % below target (worst 10.0 um below), 31.2 % above band" in text


def test_the_map_is_a_heatmap_with_the_band_colours(tmp_path):
    from matplotlib.collections import PolyCollection

    rec = _tiny_recording().as_loaded()
    fig, (_, after), uv = map_figure(rec)
    try:
        coll = [c for c in after.collections if isinstance(c, PolyCollection)]
        assert coll, "the after-map has no filled triangles"
        cmap, norm = band_colormap()
        for d in (-0.05, -1e-4, 0.0, 0.025, 0.0499, 0.0501, 0.2):
            want = deviation_rgb(np.array([d]))[0]
            assert np.all(np.abs(np.asarray(cmap(norm(d))[:3]) * 255 - want) <= 2), d
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
        # v1 (10, 0) is below target: its cell is red; v3 (10, 10) is above band: blue
        for vertex, colour in ((1, "red"), (3, "blue")):
            inside = 0.8 * uv[vertex] + 0.2 * uv[[0, 1, 2, 3, 4]].mean(axis=0)  # well inside its cell
            x, y = after.transData.transform(inside)
            r, g, b = img[img.shape[0] - round(y), round(x)]
            if colour == "red":
                assert r > 180 and g < 90 and b < 90, (vertex, (r, g, b))
            else:
                assert b > r + 50 and b > g + 30, (vertex, (r, g, b))
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
    path = plot_thickness_maps(rec, tmp_path / "thickness.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not list(tmp_path.glob(".*tmp"))


def test_a_recording_without_regions_or_summary_is_summarised_from_its_zones(tmp_path):
    rec = _tiny_recording()
    del rec.mesh["region"], rec.attrs["region_names"]
    loaded = load_recording(rec.save(tmp_path / "old.h5"))  # as written before the summary existed
    assert stored_summary(loaded) is None
    s = surface_summary(loaded, None)
    names = [r["region"] for r in s["regions"]]
    assert names == ["(no region)", "A", "B"]  # v4 lies in no zone and keeps its area
    assert s["area_below_target"] == pytest.approx(0.25) and s["wall_time_s"] is None
    assert s["regions"][0]["area_mm2"] == pytest.approx(200 / 3)
    path = plot_thickness_maps(loaded, tmp_path / "old.png")  # drawn on the cabin unroll
    assert path.stat().st_size > 1000
