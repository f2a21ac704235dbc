"""The cell scene: the robot MJCF plus workbench, cabin section mesh and the contact proxy."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from cell import names
from models.cabin import cabin_mesh
from models.errors import check_range
from models.field import ThicknessField


@dataclass(frozen=True)
class SceneConfig:
    """Layout and contact parameters of the cell.

    Attributes:
        radius_mm: Cabin section radius at its first end [mm].
        length_mm: Section length along its axis [mm].
        arc_deg: Angular extent of the section [deg].
        end_radius_mm: Radius at the second end for a cone frustum [mm]; None for a cylinder.
        min_vertices: Fewest vertices of the generated surface.
        apex_m: World point where the top centre of the surface's bounding box lands [m]
            (the robot base is the world origin).
        yaw_deg: Turn of the section about world z [deg]; 90 puts its axis along world y.
        pad_stiffness_n_m: Linear stiffness of the disc's compliant pad in the contact [N/m].
        pad_damping_n_s_m: Damping of the pad [N s/m].
        visual_mesh: Whether the surface is added to the MJCF as a (non-colliding) visual mesh.
        timestep_s: MuJoCo time step [s]; 1 ms runs the plant at 1 kHz, two steps per 500 Hz
            control step (cell.plant.PlantConfig.control_period_s).
        rotation_deg: Rotation of the part frame in the world as turns about world x, then y,
            then z (extrinsic x-y-z) [deg], replacing ``yaw_deg``; None: the ``yaw_deg`` turn.
        position_m: World point of the part frame's origin [m], replacing the ``apex_m``
            placement; None: the top centre of the rotated surface's bounding box at ``apex_m``.
    """

    radius_mm: float = 1000.0
    length_mm: float = 400.0
    arc_deg: float = 30.0
    end_radius_mm: float | None = None
    min_vertices: int = 50_000
    apex_m: tuple[float, float, float] = (0.5, 0.0, 0.05)
    yaw_deg: float = 90.0
    pad_stiffness_n_m: float = 2.0e4
    pad_damping_n_s_m: float = 250.0
    visual_mesh: bool = True
    timestep_s: float = 0.001
    rotation_deg: tuple[float, float, float] | None = None
    position_m: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class CellScene:
    """A compiled cell and its cabin surface.

    Attributes:
        model: The compiled MuJoCo model.
        mesh_mm: The coated surface in its own frame [mm] (the frame models/ works in).
        rotation: Rotation of the cabin frame in the world, (3, 3).
        position_m: Origin of the cabin frame in the world [m], (3,).
        config: The configuration it was built from.
    """

    model: mujoco.MjModel
    mesh_mm: trimesh.Trimesh
    rotation: np.ndarray
    position_m: np.ndarray
    config: SceneConfig

    def to_world_m(self, points_mm: np.ndarray) -> np.ndarray:
        """Map points of the cabin frame [mm] to world points [m]."""
        return np.asarray(points_mm, dtype=float) @ self.rotation.T * 1e-3 + self.position_m

    def to_cabin_mm(self, points_m: np.ndarray) -> np.ndarray:
        """Map world points [m] to points of the cabin frame [mm]."""
        return (np.asarray(points_m, dtype=float) - self.position_m) @ self.rotation * 1e3

    def thickness_field(self, thickness_mm, zone=None) -> ThicknessField:
        """Per-vertex coating field on this surface, in the cabin frame [mm].

        Args:
            thickness_mm: Initial thickness, scalar or per vertex [mm].
            zone: Zone label per vertex, or None for one zone 0.

        Returns:
            A models.field.ThicknessField whose vertices are this scene's mesh vertices (the
            indexing cell.removal_hook.RemovalInLoop relies on).
        """
        return ThicknessField.from_mesh(self.mesh_mm, thickness_mm, zone)

    def world_normals(self) -> np.ndarray:
        """Unit vertex normals of the surface in the world frame, (V, 3)."""
        return np.asarray(self.mesh_mm.vertex_normals) @ self.rotation.T


def build_scene(config: SceneConfig | None = None, mesh_mm: trimesh.Trimesh | None = None) -> CellScene:
    """Compile the cell with a generated cabin section or a user mesh.

    Args:
        config: Layout; defaults to SceneConfig().
        mesh_mm: A validated surface (models.cabin.load_surface_mesh) [mm]; None generates
            one from the config's radius, length and arc.

    Returns:
        The compiled scene.
    """
    cfg = config or SceneConfig()
    check_range("pad_stiffness_n_m", cfg.pad_stiffness_n_m, 1e3, 1e6, "N/m")
    check_range("pad_damping_n_s_m", cfg.pad_damping_n_s_m, 0.0, 1e4, "N s/m")
    if mesh_mm is None:
        mesh_mm = cabin_mesh(cfg.radius_mm, cfg.length_mm, cfg.arc_deg, cfg.end_radius_mm, cfg.min_vertices)
    yaw = math.radians(cfg.yaw_deg)
    rot = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0, 0, 1]])
    quat = _yaw_quat(yaw)
    if cfg.rotation_deg is not None:
        rot = Rotation.from_euler("xyz", cfg.rotation_deg, degrees=True).as_matrix()
        q = Rotation.from_matrix(rot).as_quat()  # (x, y, z, w)
        quat = [float(q[3]), float(q[0]), float(q[1]), float(q[2])]
    verts_m = np.asarray(mesh_mm.vertices) @ rot.T * 1e-3
    lo, hi = verts_m.min(axis=0), verts_m.max(axis=0)
    top = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), hi[2]])
    pos = np.asarray(cfg.apex_m, dtype=float) - top
    if cfg.position_m is not None:
        pos = np.asarray(cfg.position_m, dtype=float)

    spec = mujoco.MjSpec.from_file(str(names.ROBOT_MJCF))
    spec.option.timestep = check_range("timestep_s", cfg.timestep_s, 2.5e-4, 0.004, "s")
    world = spec.worldbody
    spec.visual.global_.offwidth = 1280
    world.add_light(pos=[0.5, 0.0, 2.0], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    world.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[3, 3, 0.1],
        pos=[0, 0, -0.8],
        rgba=[0.5, 0.5, 0.5, 1],
        contype=0,
        conaffinity=0,
    )
    world.add_geom(
        name="pedestal",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.1, 0.4, 0],
        pos=[0, 0, -0.4],
        rgba=[0.3, 0.3, 0.3, 1],
        contype=0,
        conaffinity=0,
    )
    bench_top = max(float(pos[2] + lo[2]) - 0.05, -0.79)
    bench_xy = cfg.apex_m[:2] if cfg.position_m is None else pos[:2] + 0.5 * (lo[:2] + hi[:2])
    world.add_geom(
        name=names.BENCH_GEOM,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.4, 0.5, 0.5 * (bench_top + 0.8)],
        pos=[float(bench_xy[0]), float(bench_xy[1]), 0.5 * (bench_top - 0.8)],
        rgba=[0.55, 0.45, 0.35, 1],
        contype=0,
        conaffinity=0,
    )
    cabin = world.add_body(name=names.CABIN_BODY, pos=pos.tolist(), quat=quat)
    if cfg.visual_mesh:
        spec.add_mesh(
            name=names.CABIN_MESH,
            uservert=(np.asarray(mesh_mm.vertices) * 1e-3).ravel().tolist(),
            userface=np.asarray(mesh_mm.faces).ravel().tolist(),
            maxhullvert=8,  # never collides (see cell.contact); keeps the compile fast
        )
        cabin.add_geom(
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=names.CABIN_MESH,
            rgba=[0.85, 0.85, 0.8, 1],
            contype=0,
            conaffinity=0,
            group=1,
        )
    proxy = world.add_body(name=names.PROXY_BODY, mocap=True, pos=list(cfg.apex_m))
    proxy.add_geom(
        name=names.PROXY_GEOM,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.05, 0.05, 0.01],
        rgba=[0.2, 0.8, 0.2, 0.3],
        contype=0,
        conaffinity=0,
        group=3,
    )
    spec.add_pair(
        geomname1=names.DISC_GEOM,
        geomname2=names.PROXY_GEOM,
        condim=1,
        solref=[-cfg.pad_stiffness_n_m, -cfg.pad_damping_n_s_m],
        solimp=[0.95, 0.99, 0.001, 0.5, 2.0],
    )
    model = spec.compile()
    return CellScene(model=model, mesh_mm=mesh_mm, rotation=rot, position_m=pos, config=cfg)


def _yaw_quat(yaw: float) -> list[float]:
    """Quaternion (w, x, y, z) of a turn by ``yaw`` [rad] about z."""
    return [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
