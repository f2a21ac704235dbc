"""The viser server showing the cell: arm, bench and the cabin coloured by residual - target."""

from __future__ import annotations

import threading

import numpy as np
import trimesh
import viser

from cell.listen import DEFAULT_HOST, DEFAULT_PORT, check_bind
from cell.scene import CellScene, SceneConfig, build_scene
from cell.viewer.arm import ArmDrawing
from cell.viewer.colormap import DeviationLut, colour_bar_html
from cell.viewer.display_mesh import DisplayMesh
from cell.viewer.glb import ColouredMeshGlb
from models.errors import ConfigError
from models.process import BAND_MM

HOME_Q = (0.0, -1.9, 1.9, -1.57, -1.57, 0.0)
"""Joint angles shown before any are known [rad]: the tool above the part, pointing down."""
TILE_VERTICES = 8192
"""Vertices per heatmap tile: a recolour resends only the tiles whose colours changed."""


def mesh_tiles(vertices, faces, max_vertices: int = TILE_VERTICES) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cut a surface into compact tiles of about ``max_vertices`` vertices.

    Faces are binned by their centroids on a grid over the two longest extents of the
    mesh (quantile bins, so tiles hold similar face counts); vertices on tile borders are
    repeated in each tile they touch.

    Args:
        vertices: Vertex positions, (V, 3).
        faces: Triangles, (F, 3).
        max_vertices: Target vertex count of a tile.

    Returns:
        Per tile: its vertices' indices in the mesh, (Vt,), and its faces in those, (Ft, 3).
    """
    v, f = np.asarray(vertices, dtype=float), np.asarray(faces)
    n = max(1, -(-len(v) // max_vertices))
    ext = np.ptp(v, axis=0)
    a, b = np.argsort(ext)[::-1][:2]
    nb = int(np.clip(round(np.sqrt(n * ext[b] / max(ext[a], 1e-12))), 1, n))
    na = -(-n // nb)
    c = v[f].mean(axis=1)
    ia = np.searchsorted(np.quantile(c[:, a], np.linspace(0, 1, na + 1)[1:-1]), c[:, a])
    ib = np.searchsorted(np.quantile(c[:, b], np.linspace(0, 1, nb + 1)[1:-1]), c[:, b])
    tile = ia * nb + ib
    out = []
    for t in np.unique(tile):
        ids, local = np.unique(f[tile == t], return_inverse=True)
        out.append((ids, local.reshape(-1, 3)))
    return out


def check_thickness(thickness_mm, n_vertices: int) -> np.ndarray:
    """``thickness_mm`` as an array, not copied; a ConfigError unless its shape is (n_vertices,)."""
    t = np.asarray(thickness_mm)
    if t.shape != (n_vertices,):
        raise ConfigError(f"thickness_mm has shape {t.shape}; expected ({n_vertices},)")
    return t


def local_url(server: viser.ViserServer) -> str:
    """The address a browser on this machine opens for ``server``."""
    host = server.get_host()
    host = "127.0.0.1" if host in ("0.0.0.0", "", "::") else host
    return f"http://{host}:{server.get_port()}"


class CellViewer:
    """A viser server drawing one cell scene, with the cabin as a per-vertex heatmap.

    The heatmap colours residual - target (colormap.deviation_rgb). It is drawn as GLB tiles
    (mesh_tiles) whose geometry is packed once; ``set_thickness`` resends only the tiles
    holding a vertex whose thickness changed (during a pass, the few under the tool), their
    colours looked up in a table. A surface of more than ``display_mesh.DISPLAY_VERTICES``
    vertices is drawn decimated, each drawn vertex coloured by the worst of the surface
    vertices it stands for (``DisplayMesh``), so a push costs the same on a 1M-vertex scan as
    on a 200k-vertex surface. Clicking the cabin shows the thickness at the surface vertex
    nearest the click.

    Args:
        scene: The cell scene; None builds the default one (without the MuJoCo visual mesh).
        target_mm: Target residual per vertex [mm], (V,); NaN or None where uncoated.
        host: Interface to bind; DEFAULT_HOST keeps it to this machine.
        port: Port to listen on.
        band_mm: Width of the tolerance band [mm].
    """

    def __init__(
        self,
        scene: CellScene | None = None,
        target_mm=None,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        band_mm: float = BAND_MM,
    ) -> None:
        self.scene = scene if scene is not None else build_scene(SceneConfig(visual_mesh=False))
        n = len(self.scene.mesh_mm.vertices)
        target = np.full(n, np.nan) if target_mm is None else np.asarray(target_mm, dtype=float).copy()
        if target.shape != (n,):
            raise ConfigError(f"target_mm has shape {target.shape}; expected ({n},), one per cabin vertex")
        self.target_mm = target
        self.band_mm = band_mm
        self.thickness_mm = np.full(n, np.nan)
        self._changed = np.zeros(n, dtype=bool)
        self._lock = threading.Lock()
        check_bind(host, port)
        self.server = viser.ViserServer(host=host, port=port, label="grindcell", verbose=False)
        self.server.scene.set_up_direction("+z")
        apex = np.asarray(self.scene.config.apex_m, dtype=float)
        self.server.initial_camera.look_at = tuple(apex - np.array([0.0, 0.0, 0.05]))
        self.server.initial_camera.position = tuple(apex + np.array([0.55, -0.75, 0.75]))
        self.arm = ArmDrawing(self.server, self.scene.model)
        self.arm.set_q(HOME_Q)
        mesh = self.scene.mesh_mm
        self.display = DisplayMesh(mesh.vertices, mesh.faces)
        """The mesh the heatmap draws (the surface, or its decimated copy) and what each drawn vertex stands for."""
        verts = self.scene.to_world_m(self.display.vertices)
        self._lut = DeviationLut(band_mm)
        self._edge_mm = _median_edge(mesh.vertices, mesh.faces)
        self._tiles: list[tuple[tuple, ColouredMeshGlb, viser.GlbHandle]] = []
        tiles = mesh_tiles(self.display.vertices, self.display.faces)
        for i, (ids, faces) in enumerate(tiles):
            glb = ColouredMeshGlb(verts[ids], faces)
            members = self.display.members(ids, self.target_mm)
            rgba = self._lut.linear_rgba(self.display.deviation(self.thickness_mm, members, band_mm))
            handle = self.server.scene.add_glb(
                f"/cabin/heatmap/tile{i}", glb_data=glb.encode(rgba), cast_shadow=False, receive_shadow=False
            )
            handle.on_click(self._on_click)
            self._tiles.append((members, glb, handle))
        self._tiles_of = _tiles_of_vertices(len(verts), [ids for ids, _ in tiles])
        self.server.gui.add_html(colour_bar_html(band_mm), order=0)
        self.readout = self.server.gui.add_markdown("click the cabin to read the thickness there", order=1)

    @property
    def n_tiles(self) -> int:
        """Number of GLB tiles the heatmap is drawn in."""
        return len(self._tiles)

    @property
    def url(self) -> str:
        """The address to open in a browser on this machine."""
        return local_url(self.server)

    def set_thickness(self, thickness_mm) -> int:
        """Recolour the cabin for a new thickness field.

        Args:
            thickness_mm: Coating thickness per vertex [mm], (V,).

        Returns:
            Number of heatmap tiles resent (those holding a vertex whose thickness changed).
        """
        t = check_thickness(thickness_mm, len(self.thickness_mm))
        with self._lock, self.server.atomic():  # one wake-up of viser's loop, tiles shown together
            # in place, into buffers made once: a fresh 0.8 MB array per push costs its page faults
            idx = np.flatnonzero(np.not_equal(t, self.thickness_mm, out=self._changed))  # NaN counts as changed
            np.copyto(self.thickness_mm, t)
            if len(idx) > len(t) // 8:
                touched = np.arange(len(self._tiles))
            else:
                mark = np.zeros(len(self._tiles) + 1, dtype=bool)  # the extra last slot takes the -1 padding
                mark[self._tiles_of[self.display.cluster[idx]]] = True
                touched = np.flatnonzero(mark[:-1])
            for k in touched:
                members, glb, handle = self._tiles[k]
                d = self.display.deviation(self.thickness_mm, members, self.band_mm)
                handle.glb_data = glb.encode(self._lut.linear_rgba(d))
        return len(touched)

    def pick_vertex(self, origin_m, direction) -> int | None:
        """The cabin vertex a pointer ray hits first, or None if it passes the surface.

        Vertices within 1.5 median edges of the ray count as hit; the one nearest the ray's
        origin along it wins, so the front sheet is picked on a part seen through itself.

        Args:
            origin_m: Ray origin in the world [m].
            direction: Ray direction in the world.

        Returns:
            Vertex index or None.
        """
        o = self.scene.to_cabin_mm(np.asarray(origin_m, dtype=float))
        d = np.asarray(direction, dtype=float) @ self.scene.rotation
        d = d / np.linalg.norm(d)
        rel = np.asarray(self.scene.mesh_mm.vertices) - o
        along = rel @ d
        off = np.linalg.norm(rel - along[:, None] * d, axis=1)
        hit = np.flatnonzero((off < 1.5 * self._edge_mm) & (along > 0))
        return int(hit[np.argmin(along[hit])]) if len(hit) else None

    def describe_vertex(self, k: int) -> str:
        """Markdown readout of thickness, target and residual - target at vertex ``k``."""
        p = np.asarray(self.scene.mesh_mm.vertices[k])
        t, h = self.thickness_mm[k], self.target_mm[k]
        head = f"**clicked point** (vertex {k}, x {p[0]:.0f} y {p[1]:.0f} z {p[2]:.0f} mm)  \n"
        if not np.isfinite(t):
            return head + "no thickness known here"
        if not np.isfinite(h):
            return head + f"thickness **{t:.3f} mm** (uncoated region, no target)"
        d = t - h
        verdict = "over-ground" if d < 0 else "in band" if d <= self.band_mm else "above band"
        return (
            head + f"thickness **{t:.3f} mm**, target {h:.3f} mm, residual - target **{1e3 * d:+.1f} um** ({verdict})"
        )

    def _on_click(self, event) -> None:
        k = self.pick_vertex(event.ray_origin, event.ray_direction)
        if k is not None:
            self.readout.content = self.describe_vertex(k)

    def close(self) -> None:
        """Stop the server and free its port."""
        self.server.stop()


def _tiles_of_vertices(n_vertices: int, tile_ids: list[np.ndarray]) -> np.ndarray:
    """Table of the tiles each vertex is in, (V, K), padded with -1 (K: most tiles sharing one vertex)."""
    counts = np.zeros(n_vertices, dtype=int)
    for ids in tile_ids:
        counts[ids] += 1
    table = np.full((n_vertices, max(int(counts.max()), 1)), -1, dtype=np.int64)
    fill = np.zeros(n_vertices, dtype=int)
    for k, ids in enumerate(tile_ids):
        table[ids, fill[ids]] = k
        fill[ids] += 1
    return table


def _median_edge(vertices, faces) -> float:
    """Median length of the faces' edges (each inner edge counted from both of its faces)."""
    v, f = np.asarray(vertices, dtype=float), np.asarray(faces)
    d = v[np.roll(f, -1, axis=1)] - v[f]
    return float(np.median(np.sqrt((d * d).sum(axis=2))))


def cabin_trimesh(vertices_mm, faces) -> trimesh.Trimesh:
    """A recording's cabin surface as a trimesh in the cabin frame [mm], unprocessed."""
    return trimesh.Trimesh(vertices=np.asarray(vertices_mm, dtype=float), faces=np.asarray(faces), process=False)
