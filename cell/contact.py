"""Disc-surface contact: a frictionless MuJoCo contact on the local tangent plane plus own friction.

Why this scheme (measured on this stack, MuJoCo 4.0):

* MuJoCo collides a mesh geom as its convex hull, so the cabin mesh itself works only on an
  exterior convex surface; concave regions (or a user mesh with a saddle) would be bridged.
* Its soft contact with friction makes the light force-controlled carriage chatter while
  the disc slides (about 20 N standard deviation at 40 N, friction 0.6).
* A contact computed in Python from the mesh every step costs about 150 us, several times
  a MuJoCo step, which would sink the 50x real-time goal.

So the disc (a cylinder: disc plus pad) collides, through one explicit frictionless
(``condim=1``) contact pair, with a plane carried by a mocap body. The plane is the tangent
plane of the surface at the mesh vertex nearest to the disc's pressed edge (KD-tree, vertex
normal), moved every few steps (default 20 ms). MuJoCo solves the contact implicitly in C, so
it is stable and cheap, and the tangent plane is right on convex and concave surfaces alike.
The pad's compliance is the contact's direct stiffness and damping (negative ``solref``).
Errors: the plane departs from the surface by s^2 / (2 R) at a distance s from its vertex,
at most about 1 um for 2 mm vertex spacing on R = 1 m; the jump when the nearest vertex
changes is of that order, a few hundredths of a newton through the pad.

Friction is Coulomb, mu * Fn, applied by the plant as an external wrench on the disc
(``xfrc_applied``): it acts at the pressed edge against the disc's surface velocity there,
which the spin dominates (about 1 m/s at 400 rpm against a 10 mm/s feed), so its direction
is fixed in the spindle frame and its size follows the normal force smoothly; it loads the
spindle motor with mu * Fn * r and pushes the arm sideways, as a real disc does.

Measured with this scheme (tests/test_force_control.py): force error std 0.06-0.08 N, peak
under 0.5 N, sliding 100 mm at 10 mm/s and 400 rpm over a 1 m radius; the same on a concave
trough. Limits: the plane is local, so a surface curving up within the disc's reach (radius of
concave curvature comparable to the disc) could touch the disc's far rim unseen; the pad is
linear here while the footprint's Winkler pad is not, which shapes only the touch-down
transient, since the actuator, not the pad, sets the force.

Removal never uses this contact's penetration (F / k_pad, 1-3 mm over 15-65 N at the default
20 N/mm, a pad deformation): removal depth comes from models/ (footprint and removal law)
with the measured normal force.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from models.errors import MeshError

_LOCAL_SLACK_M = 0.002
"""Least distance the query point may move before the local candidates are gathered anew [m]."""
_LOCAL_REACH_M = 0.025
"""Farthest nearest vertex for which local candidates are kept; beyond it each query asks the tree [m]."""


class TangentPlane(NamedTuple):
    """A local tangent plane of the surface.

    Attributes:
        origin_m: Point of the plane: the nearest mesh vertex [m], (3,).
        normal: Unit outward normal, (3,).
        on_surface: False when the query point lies beyond the mesh border (no contact).
        vertex: Index of the vertex the plane touches.
    """

    origin_m: np.ndarray
    normal: np.ndarray
    on_surface: bool
    vertex: int


class TangentPlaneContact:
    """Tangent planes of a surface mesh under a query point, from a KD-tree of its vertices.

    The plant asks every 20 ms for the plane under a tool that has moved a fraction of a
    millimetre, and a KD-tree query of one point costs tens of microseconds of call overhead.
    So the vertices within ``d0 + slack`` of the last point asked of the tree (``d0``: its
    nearest vertex's distance; ``slack``: 2 mm or four vertex spacings, the larger) are kept,
    and a new point ``p`` is answered from them alone while ``d + |p - c| <= d0 + slack``
    (``d``: its nearest kept vertex, ``c``: the point the set was gathered for): every vertex
    left out is then farther from ``p`` than ``d``, so the answer is the tree's. The cost of a
    query does not grow with the mesh, only with the vertices within a few millimetres.
    """

    def __init__(self, vertices_m: np.ndarray, normals: np.ndarray, border_factor: float = 3.0):
        """Index the surface.

        Args:
            vertices_m: Surface vertices in the world frame [m], (V, 3).
            normals: Unit outward vertex normals in the world frame, (V, 3).
            border_factor: A query farther than this many vertex spacings from the nearest
                vertex, measured in its tangent plane, is off the surface.
        """
        v = np.array(vertices_m, dtype=float)
        n = np.array(normals, dtype=float)
        if v.ndim != 2 or v.shape[1] != 3 or n.shape != v.shape or len(v) < 3:
            raise MeshError(f"expected (V, 3) vertices and normals, got {v.shape} and {n.shape}")
        norm = np.linalg.norm(n, axis=1)
        if not np.all(np.isfinite(v)) or not np.all(norm > 0.5):
            raise MeshError("surface vertices must be finite and every vertex normal non-zero")
        self.vertices_m = v
        self.normals = n / norm[:, None]
        self._tree = cKDTree(v)
        d, _ = self._tree.query(v[:: max(1, len(v) // 2000)], k=2)
        self.spacing_m = float(np.median(d[:, 1]))
        """Median distance between neighbouring vertices [m]."""
        self._border_m = border_factor * self.spacing_m
        self._slack_m = max(_LOCAL_SLACK_M, 4.0 * self.spacing_m)
        # local candidates: centre [m] (3 floats), radius [m], indices, 2 (v - centre), |v - centre|^2
        self._local: tuple | None = None

    def nearest_vertex(self, point_m: np.ndarray) -> int:
        """Index of the mesh vertex nearest to a point (the KD-tree's answer; see the class docstring).

        Args:
            point_m: Query point in the world frame [m], (3,).
        """
        p = np.asarray(point_m, dtype=float)
        px, py, pz = p.tolist()
        local = self._local
        if local is not None:
            (cx, cy, cz), radius, idx, twice, sq = local
            x, y, z = px - cx, py - cy, pz - cz
            rel = np.array((x, y, z))
            d2 = sq - twice @ rel  # |v - p|^2 - |p - c|^2, centred to keep the digits
            j = int(d2.argmin())
            moved2 = x * x + y * y + z * z
            d = math.sqrt(max(float(d2[j]) + moved2, 0.0))
            if d + math.sqrt(moved2) <= radius - 1e-9:
                return int(idx[j])
        d0, i = self._tree.query(p)
        if d0 <= _LOCAL_REACH_M:
            radius = float(d0) + self._slack_m
            idx = np.asarray(self._tree.query_ball_point(p, radius), dtype=np.intp)
            rel = self.vertices_m[idx] - p
            self._local = ((px, py, pz), radius, idx, 2.0 * rel, np.einsum("ij,ij->i", rel, rel))
        else:
            self._local = None
        return int(i)

    def plane_at(self, point_m: np.ndarray) -> TangentPlane:
        """Return the tangent plane of the surface nearest to a point.

        Args:
            point_m: Query point in the world frame [m], (3,).

        Returns:
            The plane at the nearest vertex; ``on_surface`` is False beyond the mesh border.
        """
        p = np.asarray(point_m, dtype=float)
        i = self.nearest_vertex(p)
        origin, normal = self.vertices_m[i], self.normals[i]
        ox, oy, oz = (p - origin).tolist()
        nx, ny, nz = normal.tolist()
        h = ox * nx + oy * ny + oz * nz
        on = ox * ox + oy * oy + oz * oz - h * h <= self._border_m * self._border_m
        return TangentPlane(origin, normal, on, i)


def plane_quat(normal: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of the shortest turn taking +z to ``normal`` (a unit vector)."""
    nx, ny, nz = np.asarray(normal, dtype=float).tolist()
    if nz < -0.999999:
        return np.array([0.0, 1.0, 0.0, 0.0])
    w = 1.0 + nz
    r = math.sqrt(w * w + ny * ny + nx * nx)
    return np.array([w / r, -ny / r, nx / r, 0.0])


def friction_basis(edge_in_disc_m: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Unit friction wrench per newton of normal force, in the spindle frame, for +spin.

    The disc material at the pressed edge e (relative to the disc centre) moves along
    axis x e for a positive spin; friction on the disc opposes it: f = -(axis x e)/|axis x e|
    per newton, with moment e x f about the disc centre.

    Args:
        edge_in_disc_m: Pressed edge point relative to the disc centre, spindle frame [m].
        axis: Spin axis, spindle frame (unit).

    Returns:
        (3, 2) matrix: column 0 the force [N/N], column 1 the moment [N m/N].
    """
    e = np.asarray(edge_in_disc_m, dtype=float)
    t = np.cross(np.asarray(axis, dtype=float), e)
    f = -t / np.linalg.norm(t)
    return np.column_stack([f, np.cross(e, f)])
