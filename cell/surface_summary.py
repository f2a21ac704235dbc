"""An episode's whole-surface summary: summary.json and the copy its recording keeps.

The area figures weigh every vertex of the coated regions by its area (cell.area); the
gauge figures are read at the gauge points; both from the simulated true thickness after the
last pass. The episode calls ``finish_recording`` before saving its recording (the summary
goes into the recording's ``summary`` attribute) and ``write_summary_json`` after.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from cell.area import (
    AREA_KEYS,
    REGION_KEY,
    REGION_NAMES_ATTR,
    UV_KEY,
    area_figures,
    final_thickness,
    gauge_figures,
    mesh_vertex_areas,
    region_labels,
    surface_figures,
)
from cell.episode_plan import in_box, unrolled
from cell.maps import UV_AXES_ATTR
from cell.recording import LoadedRecording, Recording
from cell.summary import zone_summary
from models.process import BAND_MM

SUMMARY_FORMAT = "grindcell-summary"
"""``format`` of summary.json."""
SUMMARY_VERSION = 1
"""``version`` of summary.json."""
SUMMARY_ATTR = "summary"
"""Root attribute of a recording holding the summary (JSON)."""


def surface_summary(rec: LoadedRecording, wall_time_s: float | None, band_mm: float = BAND_MM) -> dict:
    """The episode's summary.json: whole-surface and gauge figures, per region and per zone.

    Top level: ``area_in_band``, ``area_below_target``, ``area_above_band`` (shares 0-1 of
    the coated area), ``worst_below_target_mm``, ``coated_area_mm2``, ``mean_dev_mm`` and
    ``std_dev_mm`` (area-weighted residual - target), ``gauge_points_in_band`` (share 0-1 of
    all gauge points), ``gauge_points``, ``gauge_mean_abs_dev_mm``, ``zones_overground``
    (zones with a gauge point below target), ``zones_held`` (zones the stop rule held: their
    lowest reading near the target, another above the band; models.stop_rule), ``zones``,
    ``passes``, ``wall_time_s``, and the lists ``regions`` and ``per_zone`` with the same area
    and gauge figures per region and per zone (``zones`` is the count the issue asks for, so
    the list has its own name).

    Args:
        rec: The loaded (or in-memory, Recording.as_loaded) recording.
        wall_time_s: Wall-clock time of the episode, as its runner measured it [s] (None: unknown).
        band_mm: Width of the tolerance band [mm].

    Returns:
        A JSON-ready dict.
    """
    final = final_thickness(rec)
    target = np.asarray(rec.mesh["target_mm"], dtype=float)
    areas = mesh_vertex_areas(rec.mesh)
    total, _ = surface_figures(rec, final, areas, band_mm)
    rows = zone_summary(rec, band_mm, areas)
    gz, gv = np.asarray(rec.gauge["zone"]), np.asarray(rec.gauge["vertex"])
    labels, names = region_labels(rec)
    zone = np.asarray(rec.mesh["zone"])
    zones = []
    for r in rows:
        mine = labels[(zone == r["zone"]) & (labels >= 0)]
        region = names[np.bincount(mine).argmax()] if len(mine) else r["region"]
        zones.append({**_zone_entry(r), "region": region})
    regions = []
    for i, name in enumerate(names):
        m = labels == i
        zr = [z for z in zones if z["region"] == name]
        pts = gv[np.isin(gz, [z["zone"] for z in zr])]
        regions.append(
            {
                "region": name,
                "target_mm": float(np.mean(target[m])) if m.any() else None,
                **_area_part(area_figures(final[m] - target[m], areas[m], band_mm)),
                **_gauge_part(gauge_figures(final[pts] - target[pts], band_mm)),
                "zones": len(zr),
                "zones_overground": sum(z["overground"] for z in zr),
                "zones_held": sum(z["held"] for z in zr),
                "passes": sum(z["passes"] for z in zr),
            }
        )
    gauge = gauge_figures(final[gv] - target[gv], band_mm)
    return {
        "format": SUMMARY_FORMAT,
        "version": SUMMARY_VERSION,
        "seed": rec.attrs.get("seed"),
        "band_mm": band_mm,
        **{k: total[k] for k in AREA_KEYS},
        "coated_area_mm2": total["area_mm2"],
        "coated_vertices": total["vertices"],
        "mean_dev_mm": total["mean_dev_mm"],
        "std_dev_mm": total["std_dev_mm"],
        **_gauge_part(gauge),
        "zones_overground": sum(r["overground"] for r in rows),
        "zones_held": sum(r["held"] for r in rows),
        "zones": len(rows),
        "passes": len(rec.passes["zone"]),
        "wall_time_s": None if wall_time_s is None else float(wall_time_s),
        "regions": regions,
        "per_zone": zones,
    }


def _area_part(a: dict) -> dict:
    keep = (*AREA_KEYS, "area_mm2", "vertices", "mean_dev_mm", "std_dev_mm")
    return {k: a[k] for k in keep}


def _gauge_part(g: dict) -> dict:
    keep = ("gauge_points", "gauge_points_in_band", "gauge_points_below_target", "gauge_mean_abs_dev_mm")
    return {k: g[k] for k in keep}


def _zone_entry(r: dict) -> dict:
    """A zone_summary row under summary.json's names (gauge figures prefixed ``gauge_``)."""
    return {
        "zone": r["zone"],
        "region": r["region"],
        **{k: r[k] for k in AREA_KEYS},
        "area_mm2": r["area_mm2"],
        "mean_dev_mm": r["mean_dev_area_mm"],
        "std_dev_mm": r["std_dev_area_mm"],
        "gauge_points": r["points"],
        "gauge_points_in_band": r["in_band"],
        "gauge_points_below_target": r["overground_points"],
        "gauge_mean_abs_dev_mm": r["mean_abs_dev_mm"],
        "overground": r["overground"],
        "held": r["held"],
        "passes": r["passes"],
        "grinding_time_s": r["grinding_time_s"],
        "sandpaper_changes": r["sandpaper_changes"],
    }


def surface_layout(vertices_mm: np.ndarray, regions) -> tuple[dict, list[str]]:
    """Mesh datasets an episode adds to its recording: region index and unrolled coordinates.

    Args:
        vertices_mm: Cabin-frame vertices [mm], (V, 3).
        regions: The episode's RegionSpecs.

    Returns:
        ({REGION_KEY: (V,) int32, UV_KEY: (V, 2) float32 (axial, arc) [mm]}, region names).
    """
    v = np.asarray(vertices_mm, dtype=float)
    label = np.full(len(v), -1, dtype=np.int32)
    uv = unrolled(v)
    for i, r in enumerate(regions):
        label[in_box(uv, r)] = i
    return {REGION_KEY: label, UV_KEY: uv.astype(np.float32)}, [r.name for r in regions]


def finish_recording(
    rec: Recording, regions, wall_time_s: float, vertices_mm=None, band_mm: float = BAND_MM, layout=None
) -> dict:
    """Add the region layout and the summary to an episode's recording before it is saved.

    Args:
        rec: The episode's recording, every pass added.
        regions: The episode's RegionSpecs.
        wall_time_s: Wall-clock time of the episode so far [s].
        vertices_mm: The part's vertices at the precision the plan used [mm], (V, 3), so that
            a vertex on a region's edge falls on the same side as in the plan (the recording
            keeps float32); None uses the recording's.
        band_mm: Width of the tolerance band [mm].
        layout: (datasets, region names, uv axis names) of a part that is not the generated
            section (cell.part.MeshPart.layout); None: the section's unroll (surface_layout).

    Returns:
        The summary (surface_summary), also stored as the recording's ``summary`` attribute.
    """
    if layout is None:
        v = rec.mesh["vertices_mm"] if vertices_mm is None else vertices_mm
        layout = (*surface_layout(v, regions), ["axial", "arc"])
    datasets, names, axes = layout
    rec.mesh.update(datasets)
    rec.attrs[REGION_NAMES_ATTR] = names
    rec.attrs[UV_AXES_ATTR] = list(axes)
    summary = surface_summary(rec.as_loaded(), wall_time_s, band_mm)
    rec.attrs[SUMMARY_ATTR] = summary
    return summary


def stored_summary(rec: LoadedRecording) -> dict | None:
    """The summary an episode stored in its recording, or None (recordings made before it)."""
    s = rec.attrs.get(SUMMARY_ATTR)
    return json.loads(s) if isinstance(s, str) else s


def write_summary_json(summary: dict, path: str | Path) -> Path:
    """Write a surface_summary atomically (temporary file in the same folder, then rename).

    Args:
        summary: The summary (surface_summary or finish_recording).
        path: The JSON file to write; its folder is created if missing.

    Returns:
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(summary, indent=2) + "\n")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


__all__ = ["finish_recording", "stored_summary", "surface_layout", "surface_summary", "write_summary_json"]
