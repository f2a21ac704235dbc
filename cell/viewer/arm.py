"""The cell's MuJoCo geoms (arm, force actuator, spindle, disc, bench) drawn in viser, posed by FK."""

from __future__ import annotations

import mujoco
import numpy as np
import trimesh
import viser

from cell import names
from models.errors import ConfigError

PROXY_GROUP = 3
"""Geom group of the contact proxy plane, which is not drawn."""


def geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    """A triangle mesh of geom ``g`` in its own frame [m]; None for types not drawn (meshes, hfields).

    MuJoCo sizes are half-extents (box), radius and half-length (cylinder, capsule along z),
    radius (sphere), semi-axes (ellipsoid) and half-sizes (plane, drawn as a 2 mm slab whose
    top is the plane).
    """
    t, s = model.geom_type[g], model.geom_size[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * s)
    if t == G.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=s[0], height=2 * s[1], sections=32)
    if t == G.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * s[1], radius=s[0], count=[16, 16])
    if t == G.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=s[0])
    if t == G.mjGEOM_ELLIPSOID:
        m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        m.apply_scale(s)
        return m
    if t == G.mjGEOM_PLANE:
        m = trimesh.creation.box(extents=(2 * s[0], 2 * s[1], 0.002))
        m.apply_translation((0, 0, -0.001))
        return m
    return None


def joint_angles(q) -> np.ndarray:
    """The six arm joint angles as a float array, (6,) [rad]; a ConfigError unless there are six finite ones."""
    q = np.asarray(q, dtype=float).ravel()
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise ConfigError(f"expected 6 finite joint angles [rad]; got {q!r}")
    return q


class ArmDrawing:
    """Every drawable geom of the cell model as a viser mesh, re-posed from joint angles.

    Geoms welded to the world (pedestal, bench, floor) are placed once; the others (arm
    links, force actuator housing and carriage, spindle, disc) follow ``set_q``. The cabin's
    visual mesh and the contact proxy are skipped: the heatmap draws the cabin.

    Args:
        server: The viser server.
        model: The cell's compiled model (cell.scene.build_scene).
        root: Scene-tree name under which the geoms are added.
    """

    def __init__(self, server: viser.ViserServer, model: mujoco.MjModel, root: str = "/cell") -> None:
        self.server = server
        self.model = model
        self.data = mujoco.MjData(model)
        self._qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in names.ARM_JOINTS])
        self._stroke_adr = int(model.jnt_qposadr[model.joint(names.STROKE_JOINT).id])
        mujoco.mj_kinematics(model, self.data)
        self._moving: list[tuple[int, viser.MeshHandle]] = []
        for g in range(model.ngeom):
            if model.geom_group[g] == PROXY_GROUP:
                continue
            mesh = geom_mesh(model, g)
            if mesh is None:
                continue
            rgba = model.geom_rgba[g]
            name = model.geom(g).name or f"geom{g}"
            wxyz, pos = self._pose(g)
            handle = server.scene.add_mesh_simple(
                f"{root}/{name}",
                vertices=mesh.vertices,
                faces=mesh.faces,
                color=tuple(round(255 * float(c)) for c in rgba[:3]),
                opacity=None if rgba[3] >= 1.0 else float(rgba[3]),
                wxyz=wxyz,
                position=pos,
            )
            if model.body_weldid[model.geom_bodyid[g]] != 0:
                self._moving.append((g, handle))

    def _pose(self, g: int) -> tuple[np.ndarray, np.ndarray]:
        """World orientation (w, x, y, z) and position [m] of geom ``g`` from the last FK."""
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self.data.geom_xmat[g])
        return quat, self.data.geom_xpos[g].copy()

    def set_q(self, q, stroke_m: float = 0.0) -> None:
        """Pose the arm: forward kinematics at joint angles ``q`` and re-place the moving geoms.

        Args:
            q: The six arm joint angles, base to wrist 3 [rad].
            stroke_m: Force-actuator carriage stroke [m] (0 = retracted).
        """
        self.data.qpos[self._qadr] = joint_angles(q)
        self.data.qpos[self._stroke_adr] = float(stroke_m)
        mujoco.mj_kinematics(self.model, self.data)
        with self.server.atomic():
            for g, handle in self._moving:
                handle.wxyz, handle.position = self._pose(g)

    def site_position(self, site: str) -> np.ndarray:
        """World position of a site after the last ``set_q`` [m] (e.g. names.TCP_SITE)."""
        return self.data.site_xpos[self.model.site(site).id].copy()
