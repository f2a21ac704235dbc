"""Whole-surface figures of an episode: area-weighted shares in band, below target and above band.

The gauge reads a zone at a few points; the simulated true field is known at every vertex.
These figures weigh every vertex of the coated regions (those with a finite target) by the
surface area it represents, a third of the areas of its incident faces, so that they are
shares of the coated area and not of a sampling grid: a vertex of a region that belongs to
no zone counts as much as one inside a zone.
"""

from __future__ import annotations

import json

import numpy as np
import trimesh

from models.process import BAND_MM
from models.surface import vertex_areas

UV_KEY = "uv_mm"
"""Optional /mesh dataset: 2-D surface coordinates per vertex [mm], (V, 2), for the maps."""
REGION_KEY = "region"
"""Optional /mesh dataset: region index per vertex, (V,) int32, -1 outside every region."""
REGION_NAMES_ATTR = "region_names"
"""Optional root attribute: the region names (JSON list) that REGION_KEY indexes."""
AREA_KEYS = ("area_in_band", "area_below_target", "area_above_band", "worst_below_target_mm")
"""Area figures every zone row, region row and the summary's top level carry."""
NO_REGION = "(no region)"
"""Name reported for coated vertices that no stored region or zone claims (old recordings)."""


def mesh_vertex_areas(mesh: dict) -> np.ndarray:
    """Area each vertex of a recording's mesh represents [mm^2], (V,).

    Args:
        mesh: A recording's mesh dict (vertices_mm (V, 3), faces (F, 3)).

    Returns:
        A third of the areas of each vertex's incident faces (models.surface.vertex_areas).
    """
    tm = trimesh.Trimesh(
        vertices=np.asarray(mesh["vertices_mm"], dtype=float), faces=np.asarray(mesh["faces"]), process=False
    )
    return vertex_areas(tm)


def final_thickness(rec) -> np.ndarray:
    """Simulated true thickness after the last pass (the initial one without passes) [mm], (V,)."""
    return rec.after_pass_mm[-1] if len(rec.after_pass_mm) else rec.initial_mm


def region_labels(rec) -> tuple[np.ndarray, list[str]]:
    """Region index per vertex and the region names, (V,) int and names.

    From the recording's REGION_KEY dataset and REGION_NAMES_ATTR when it has them; otherwise
    (recordings written before them) from each zone's ``zone{N}_region`` attribute, with
    coated vertices of no zone under NO_REGION. Vertices without a target get -1.

    Args:
        rec: A LoadedRecording (or any object with ``mesh`` and ``attrs`` dicts).

    Returns:
        (labels, names): labels index names; -1 outside every region.
    """
    coated = np.isfinite(np.asarray(rec.mesh["target_mm"], dtype=float))
    stored = rec.mesh.get(REGION_KEY)
    names_attr = rec.attrs.get(REGION_NAMES_ATTR)
    if stored is not None and names_attr is not None:
        names = json.loads(names_attr) if isinstance(names_attr, str) else list(names_attr)
        labels = np.where(coated, np.asarray(stored, dtype=np.int64), -1)
        if np.any(coated & (labels < 0)):
            names = [*names, NO_REGION]
            labels[coated & (labels < 0)] = len(names) - 1
        return labels, [str(n) for n in names]
    zone = np.asarray(rec.mesh["zone"])
    names: list[str] = []
    labels = np.full(len(zone), -1, dtype=np.int64)
    for z in np.unique(zone[coated]):
        name = str(rec.attrs.get(f"zone{int(z)}_region", "")) if z >= 0 else ""
        name = name or NO_REGION
        if name not in names:
            names.append(name)
        labels[coated & (zone == z)] = names.index(name)
    return labels, names


def area_figures(deviation_mm: np.ndarray, areas_mm2: np.ndarray, band_mm: float = BAND_MM) -> dict:
    """Area-weighted figures of residual - target over a set of vertices.

    Args:
        deviation_mm: Residual - target at the vertices [mm], (N,), all finite.
        areas_mm2: Area each vertex represents [mm^2], (N,).
        band_mm: Width of the tolerance band [mm].

    Returns:
        ``area_mm2`` (their total area), ``area_in_band`` (share with 0 <= d <= band),
        ``area_below_target`` (d < 0), ``area_above_band`` (d > band), all shares 0-1 of
        ``area_mm2``; ``worst_below_target_mm`` (-min d where it is below 0, else 0);
        ``mean_dev_mm`` and ``std_dev_mm`` (area-weighted mean and standard deviation of d).
        Shares, mean and std are None for an empty set.
    """
    d = np.asarray(deviation_mm, dtype=float)
    w = np.asarray(areas_mm2, dtype=float)
    total = float(w.sum())
    out = {"vertices": len(d), "area_mm2": total}
    if len(d) == 0 or total <= 0.0:
        keys = ("area_in_band", "area_below_target", "area_above_band", "mean_dev_mm", "std_dev_mm")
        return {**out, **dict.fromkeys(keys), "worst_below_target_mm": 0.0}
    below, above = d < 0.0, d > band_mm
    mean = float(w @ d / total)
    return {
        **out,
        "area_in_band": float(w[~below & ~above].sum() / total),
        "area_below_target": float(w[below].sum() / total),
        "area_above_band": float(w[above].sum() / total),
        "worst_below_target_mm": float(max(-d.min(), 0.0)),
        "mean_dev_mm": mean,
        "std_dev_mm": float(np.sqrt(w @ (d - mean) ** 2 / total)),
    }


def gauge_figures(deviation_mm: np.ndarray, band_mm: float = BAND_MM) -> dict:
    """Figures of residual - target at gauge points (true thickness, each point counted once).

    Args:
        deviation_mm: Residual - target at the gauge points [mm], (G,).
        band_mm: Width of the tolerance band [mm].

    Returns:
        ``gauge_points``, ``gauge_points_in_band`` (share 0-1), ``gauge_points_below_target``
        (share), ``gauge_mean_abs_dev_mm``, ``gauge_mean_dev_mm`` (None without points) and
        ``overground`` (any point below target).
    """
    d = np.asarray(deviation_mm, dtype=float)
    if len(d) == 0:
        keys = ("gauge_points_in_band", "gauge_points_below_target", "gauge_mean_abs_dev_mm", "gauge_mean_dev_mm")
        return {"gauge_points": 0, **dict.fromkeys(keys), "overground": False}
    return {
        "gauge_points": len(d),
        "gauge_points_in_band": float(((d >= 0.0) & (d <= band_mm)).mean()),
        "gauge_points_below_target": float((d < 0.0).mean()),
        "gauge_mean_abs_dev_mm": float(np.abs(d).mean()),
        "gauge_mean_dev_mm": float(d.mean()),
        "overground": bool((d < 0.0).any()),
    }


def surface_figures(rec, thickness_mm: np.ndarray, areas_mm2: np.ndarray, band_mm: float = BAND_MM) -> tuple:
    """Area figures of the whole coated surface and of each zone, for one thickness field.

    Args:
        rec: A LoadedRecording (its mesh's target_mm and zone are used).
        thickness_mm: Thickness per vertex [mm], (V,).
        areas_mm2: Area per vertex [mm^2], (V,) (mesh_vertex_areas).
        band_mm: Width of the tolerance band [mm].

    Returns:
        (total, per_zone): area_figures over every coated vertex, and a dict from each zone
        label >= 0 that holds coated vertices to area_figures over them.
    """
    target = np.asarray(rec.mesh["target_mm"], dtype=float)
    zone = np.asarray(rec.mesh["zone"])
    coated = np.isfinite(target)
    d = np.asarray(thickness_mm, dtype=float) - target
    total = area_figures(d[coated], areas_mm2[coated], band_mm)
    per_zone = {}
    for z in np.unique(zone[coated & (zone >= 0)]):
        m = coated & (zone == z)
        per_zone[int(z)] = area_figures(d[m], areas_mm2[m], band_mm)
    return total, per_zone


__all__ = [
    "AREA_KEYS",
    "REGION_KEY",
    "REGION_NAMES_ATTR",
    "UV_KEY",
    "area_figures",
    "final_thickness",
    "gauge_figures",
    "mesh_vertex_areas",
    "region_labels",
    "surface_figures",
]
