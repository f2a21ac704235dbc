"""Heatmaps of the unrolled surface: thickness before, residual - target after, zones outlined.

Each vertex's cell (the third of each incident face nearest it: the quadrilateral from the
vertex to the two edge midpoints and the face's centroid, the same share the area figures
weigh it by) is filled with the vertex's value, so a single vertex below target shows as a
red patch of its own size rather than being averaged away, and the red area on the map is
the area the summary counts below target. The after-map uses the viewer's band-centred
colour map (cell.viewer.colormap).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from cell.area import UV_KEY, final_thickness, mesh_vertex_areas, surface_figures
from cell.episode_plan import unrolled
from cell.viewer.colormap import BAR_RANGE_MM, LUT_RANGE_MM, LUT_STEP_MM, UNCOATED_RGB, deviation_rgb
from models.process import BAND_MM

SURROUND_MM = 12.0
"""Uncoated surround drawn around the coated regions [mm]."""
SEAM_RATIO = 3.0
"""Faces whose unrolled edges are this many times longer than in 3-D straddle a seam; not drawn."""
UV_AXES_ATTR = "uv_axes"
"""Optional root attribute of a recording: names of the two UV_KEY coordinates (JSON list)."""
DPI = 120
"""Resolution of the PNG maps [dots per inch]."""
LABEL_BOX = {"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.7}
"""Background of the zone labels, so they read on any colour."""


def band_colormap(band_mm: float = BAND_MM):
    """The viewer's deviation colours as a matplotlib colour map and norm over BAR_RANGE_MM.

    deviation_rgb is tabulated at LUT_STEP_MM bins (0 and the band edge fall on bin edges for
    the default band), so the jump to red just below 0 is kept; as in DeviationLut, d exactly
    at the band's upper edge shows as just above it. Values beyond the range take the colours
    at the ends of the look-up range, NaN the uncoated grey.

    Returns:
        (ListedColormap, Normalize).
    """
    from matplotlib.colors import ListedColormap, Normalize

    lo, hi = BAR_RANGE_MM
    n = round((hi - lo) / LUT_STEP_MM)
    mids = lo + (np.arange(n) + 0.5) * (hi - lo) / n
    ends = deviation_rgb(np.array(LUT_RANGE_MM), band_mm) / 255.0
    cmap = ListedColormap(deviation_rgb(mids, band_mm) / 255.0, name="grindcell_band").with_extremes(
        under=ends[0], over=ends[1], bad=np.array(UNCOATED_RGB) / 255.0
    )
    return cmap, Normalize(lo, hi)


def surface_uv(rec) -> tuple[np.ndarray, tuple[str, str]]:
    """2-D surface coordinates per vertex [mm], (V, 2), and the names of their axes.

    The recording's UV_KEY dataset when it has one (an episode on any mesh may provide it);
    otherwise the generated cabin's unroll (axial, arc through the apex).
    """
    uv = rec.mesh.get(UV_KEY)
    if uv is not None:
        axes = rec.attrs.get(UV_AXES_ATTR)
        names = json.loads(axes) if isinstance(axes, str) else axes or ("u", "v")
        return np.asarray(uv, dtype=float), (str(names[0]), str(names[1]))
    return unrolled(np.asarray(rec.mesh["vertices_mm"], dtype=float)), ("axial", "arc")


def vertex_cells(uv: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each face cut into its vertices' cells, as 6 triangles per face.

    Args:
        uv: 2-D vertex coordinates, (V, 2).
        faces: Triangles, (F, 3).

    Returns:
        points (7F, 2) (per face: its 3 corners, the midpoints of edges 01, 12, 20, its
        centroid), triangles (6F, 3) into points, and the vertex each triangle belongs to (6F,).
    """
    f = np.asarray(faces)
    c = uv[f]  # (F, 3, 2)
    mids = 0.5 * (c + np.roll(c, -1, axis=1))  # midpoints of edges 01, 12, 20
    pts = np.concatenate([c, mids, c.mean(axis=1, keepdims=True)], axis=1).reshape(-1, 2)
    # corner k owns (k, mid k, centroid) and (k, centroid, mid k-1)
    local = np.array([[0, 3, 6], [0, 6, 5], [1, 4, 6], [1, 6, 3], [2, 5, 6], [2, 6, 4]])
    tri = (7 * np.arange(len(f)))[:, None, None] + local[None]
    owner = f[:, [0, 0, 1, 1, 2, 2]]
    return pts, tri.reshape(-1, 3), owner.reshape(-1)


def zone_borders(uv: np.ndarray, faces: np.ndarray, zone: np.ndarray) -> np.ndarray:
    """Segments between vertex cells of different zones: edge midpoint to face centroid.

    Args:
        uv: 2-D vertex coordinates, (V, 2).
        faces: Triangles, (F, 3).
        zone: Zone label per vertex, (V,) (-1: none; its border with a zone is drawn too).

    Returns:
        Segments, (S, 2, 2).
    """
    f = np.asarray(faces)
    z = zone[f]
    differ = z != np.roll(z, -1, axis=1)  # edge k runs from corner k to k + 1
    c = uv[f]
    mids = 0.5 * (c + np.roll(c, -1, axis=1))
    cent = np.broadcast_to(c.mean(axis=1, keepdims=True), c.shape)
    return np.stack([mids[differ], cent[differ]], axis=1)


def zone_label_points(uv: np.ndarray, zone: np.ndarray) -> dict[int, np.ndarray]:
    """Where each zone's label goes: its vertex nearest the zone's mean position, (2,) per label >= 0."""
    out = {}
    for z in np.unique(zone[zone >= 0]):
        p = uv[zone == z]
        out[int(z)] = p[np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1))]
    return out


def drawn_faces(uv: np.ndarray, vertices_mm: np.ndarray, faces: np.ndarray, coated: np.ndarray) -> np.ndarray:
    """Faces near the coated regions (corners within SURROUND_MM of a coated vertex), seams left out."""
    f = np.asarray(faces)
    edge = lambda p: np.linalg.norm(p[f] - np.roll(p[f], -1, axis=1), axis=-1).max(axis=1)  # noqa: E731
    keep = edge(uv) <= SEAM_RATIO * edge(np.asarray(vertices_mm, dtype=float)) + 1e-6
    if coated.any():  # every corner within SURROUND_MM along both surface axes (a box-shaped surround)
        dist, _ = cKDTree(uv[coated]).query(uv, p=np.inf, distance_upper_bound=SURROUND_MM)
        keep &= np.isfinite(dist)[f].all(axis=1)
    return keep


def map_figure(rec, band_mm: float = BAND_MM):
    """The before/after heatmap figure of a recording (see the module docstring).

    Args:
        rec: A LoadedRecording.
        band_mm: Width of the tolerance band [mm].

    Returns:
        (figure, (before_axes, after_axes), uv (V, 2)); the caller saves and closes it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    mesh = rec.mesh
    target = np.asarray(mesh["target_mm"], dtype=float)
    coated = np.isfinite(target)
    final = final_thickness(rec)
    uv, names = surface_uv(rec)
    faces = np.asarray(mesh["faces"])[drawn_faces(uv, mesh["vertices_mm"], mesh["faces"], coated)]
    pts, tri, owner = vertex_cells(uv, faces)
    borders = zone_borders(uv, faces, np.where(coated, np.asarray(mesh["zone"]), -1))
    total, _ = surface_figures(rec, final, mesh_vertex_areas(mesh), band_mm)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    w, h = max(hi[0] - lo[0], 1.0), max(hi[1] - lo[1], 1.0)
    rows = 2 if w >= h else 1
    pw = 9.0 if rows == 2 else 6.0
    ph = float(np.clip(pw * h / w, 1.5, 8.0))
    size = (pw + 1.6, rows * (ph + 0.8)) if rows == 2 else (2 * (pw + 1.6), ph + 1.0)
    fig, axes = plt.subplots(rows, 3 - rows, figsize=size, dpi=DPI, layout="constrained")
    band_cmap, band_norm = band_colormap(band_mm)
    thick = np.where(coated, rec.initial_mm, np.nan)[owner]
    dev = (final - target)[owner]
    viridis = plt.get_cmap("viridis").with_extremes(bad=np.array(UNCOATED_RGB) / 255.0)
    shown = (
        (axes[0], thick, {"cmap": viridis}, "thickness before [mm]", {}),
        (axes[1], dev, {"cmap": band_cmap, "norm": band_norm}, "residual - target after [mm]", {"extend": "both"}),
    )
    g = np.asarray(rec.gauge.get("vertex", np.zeros(0, int)))
    for ax, values, colours, label, bar in shown:
        art = ax.tripcolor(
            pts[:, 0],
            pts[:, 1],
            tri,
            facecolors=values,
            shading="flat",
            edgecolors="none",
            antialiased=False,
            **colours,
        )
        ax.add_collection(LineCollection(borders, colors="k", linewidths=0.8))
        ax.plot(uv[g, 0], uv[g, 1], "k.", markersize=2.5, label="gauge points")
        for z, (x, y) in zone_label_points(uv, np.where(coated, np.asarray(mesh["zone"]), -1)).items():
            ax.text(x, y, f"zone {z}", fontsize=7, ha="center", va="center", bbox=LABEL_BOX)
        ax.set_aspect("equal")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel(f"{names[0]} [mm]")
        ax.set_ylabel(f"{names[1]} [mm]")
        fig.colorbar(art, ax=ax, label=label, shrink=0.9, **bar)
    axes[0].set_title("as sprayed")
    axes[1].set_title(
        f"after the last pass: {_pct(total['area_in_band'])} of the area in band, "
        f"{_pct(total['area_below_target'])} below target, {_pct(total['area_above_band'])} above band",
        fontsize=9,
    )
    return fig, (axes[0], axes[1]), uv


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def plot_thickness_maps(rec, path: Path, band_mm: float = BAND_MM) -> Path:
    """Write the before/after heatmaps of a recording (map_figure) as a PNG.

    Args:
        rec: A LoadedRecording.
        path: PNG to write (atomically: a temporary file beside it, then renamed).
        band_mm: Width of the tolerance band [mm].

    Returns:
        ``path``.
    """
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, _, _ = map_figure(rec, band_mm)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        fig.savefig(tmp, dpi=DPI, format="png")
        tmp.replace(path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return path


__all__ = ["band_colormap", "map_figure", "plot_thickness_maps", "surface_uv", "vertex_cells", "zone_borders"]
