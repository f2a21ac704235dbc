"""Zone outlines and labels, gauge points, raster paths and the TCP trace over the cabin."""

from __future__ import annotations

import numpy as np
import viser

from cell.scene import CellScene
from controllers.raster import KIND_GRIND, KIND_LEAD_IN, KIND_LEAD_OUT, ZonePath

RASTER_KEY = "raster_segments_mm"
"""Optional /mesh dataset of a recording: raster-path segments in the cabin frame [mm], (S, 2, 3)."""
LIFT_MM = 1.5
"""Height of the overlays above the surface along its normal, so they are not hidden in it [mm]."""


def raster_segments(paths: list[ZonePath]) -> np.ndarray:
    """Line segments of the tool paths on the surface (lead-in, grind and lead-out motions).

    The episode runner may store this as ``mesh[RASTER_KEY]`` in a recording; the viewer
    draws it when present.

    Args:
        paths: Planned raster passes (controllers.raster.ZonePath).

    Returns:
        Segments in the cabin frame [mm], (S, 2, 3).
    """
    segs = []
    for p in paths:
        keep = np.isin(p.kinds[1:], (KIND_LEAD_IN, KIND_GRIND, KIND_LEAD_OUT))
        segs.append(np.stack([p.points_mm[:-1][keep], p.points_mm[1:][keep]], axis=1))
    return np.concatenate(segs) if segs else np.zeros((0, 2, 3))


def zone_outline_edges(faces: np.ndarray, zone: np.ndarray) -> np.ndarray:
    """Edges on the border of each zone: edges of exactly one face whose three vertices share a zone.

    Args:
        faces: Triangles, (F, 3).
        zone: Zone label per vertex, (V,); labels < 0 are uncoated and get no outline.

    Returns:
        Vertex index pairs, (E, 2).
    """
    faces = np.asarray(faces)
    fz = zone[faces]
    same = (fz[:, 0] == fz[:, 1]) & (fz[:, 1] == fz[:, 2]) & (fz[:, 0] >= 0)
    f, z = faces[same], fz[same, 0]
    edges = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    keyed = np.column_stack([np.repeat(z, 3), edges])
    uniq, counts = np.unique(keyed, axis=0, return_counts=True)
    return uniq[counts == 1, 1:]


def zone_anchors(vertices_mm: np.ndarray, zone: np.ndarray) -> dict[int, int]:
    """For each zone label >= 0, its vertex nearest the zone's centroid (where its label goes)."""
    out = {}
    for z in np.unique(zone[zone >= 0]):
        idx = np.flatnonzero(zone == z)
        c = vertices_mm[idx].mean(axis=0)
        out[int(z)] = int(idx[np.argmin(np.linalg.norm(vertices_mm[idx] - c, axis=1))])
    return out


def draw_overlays(server: viser.ViserServer, scene: CellScene, mesh: dict, gauge: dict, tcp_m=None) -> None:
    """Add zone outlines and labels, gauge points, raster paths (if given) and the TCP trace.

    Args:
        server: The viser server.
        scene: The cell scene (its to_world_m places cabin-frame points).
        mesh: A recording's mesh dict: vertices_mm, faces, zone and optionally RASTER_KEY.
        gauge: A recording's gauge dict: vertex (G,) (may be empty).
        tcp_m: Recorded TCP positions in the world [m], (N, 3), or None.
    """
    v = np.asarray(mesh["vertices_mm"], dtype=float)
    zone = np.asarray(mesh["zone"])
    normals = np.asarray(scene.mesh_mm.vertex_normals)
    lifted = v + LIFT_MM * normals
    edges = zone_outline_edges(mesh["faces"], zone)
    if len(edges):
        pts = scene.to_world_m(lifted[edges.reshape(-1)]).reshape(-1, 2, 3)
        server.scene.add_line_segments(
            "/overlays/zone_outlines", pts, (20, 20, 20), thickness=2.0, thickness_units="screen"
        )
    for z, k in zone_anchors(v, zone).items():
        server.scene.add_label(
            f"/overlays/zone_labels/{z}",
            f"zone {z}",
            position=scene.to_world_m(v[k] + 15.0 * normals[k]),
            anchor="center-center",
        )
    if len(gauge.get("vertex", ())):
        g = np.asarray(gauge["vertex"])
        server.scene.add_point_cloud(
            "/overlays/gauge_points",
            scene.to_world_m(lifted[g]),
            (0, 0, 0),
            point_size=0.003,
            point_shape="circle",
            precision="float32",
        )
    raster = mesh.get(RASTER_KEY)
    if raster is not None and len(raster):
        r = np.asarray(raster, dtype=float).reshape(-1, 3)
        server.scene.add_line_segments(
            "/overlays/raster_paths",
            scene.to_world_m(r).reshape(-1, 2, 3),
            (255, 140, 0),
            thickness=1.0,
            thickness_units="screen",
        )
    if tcp_m is not None and len(tcp_m) > 1:
        t = np.asarray(tcp_m, dtype=float)
        server.scene.add_line_segments(
            "/overlays/tcp_trace",
            np.stack([t[:-1], t[1:]], axis=1),
            (90, 40, 160),
            thickness=1.0,
            thickness_units="screen",
        )
