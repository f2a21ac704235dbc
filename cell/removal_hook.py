"""Removal in the loop: the thickness field updated from the simulated contact, segment by segment.

The hook cuts the run into segments and, for each, takes the segment the pressed rim point
(the footprint's TCP) travelled on the surface, the mean simulated normal force (touch
sensor) and the mean spindle speed over it, and hands them to models/: the footprint
(models.footprint.contact_footprint, with the mesh's local curvature along and across the
feed), the removal law integrated along the stroke (models.removal.StrokeTable) and the
per-vertex update (models.field.ThicknessField.apply_stroke, which visits only the vertices
in the bucket index around the swept box). Nothing here is a removal law of its own.

Segments are adaptive: one closes after ``max_steps`` (default 100, 200 ms), or earlier, but
not before ``min_steps`` (10, 20 ms), when the force departs from the segment's mean by more
than ``force_step_n`` (touch-down, lift-off, a force change). While sliding steadily the
stroke integral is exact for the segment's constant parameters (the force varies by under
0.1 N std), so a segment's length does not limit accuracy: 200 ms is at most 2 mm of travel
at the top feed (10 mm/s), a chord that departs from a 1 m radius by 0.5 um (5 um at 100 mm),
along which the surface normal turns by 2 mrad. Each segment costs one models/ update (about
0.3 ms, mostly ThicknessField.apply_stroke), which is what sets the default.

To stay cheap, a stroke table is built once per (force bin, rpm bin, exponent, curvature bin)
for k = 1 at the reference feed, and scaled for the segment: depth is linear in k, and the
stroke integral C = (1/v_f) * integral rate du is inversely proportional to the feed v_f (the
feed's share of the sliding speed, under 0.2 %, is neglected there). Bins: 0.25 N, 1 rpm,
2e-5 1/mm; their error in removal is under 0.9 % at 15 N and 0.5 % at 100 rpm.
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np
from numba import njit

from cell import names
from cell.plant import CellPlant
from cell.scene import CellScene
from models.catalogue import Coating, Sandpaper
from models.errors import ConfigError, check_range
from models.field import ThicknessField
from models.footprint import DiscGeometry, contact_footprint
from models.removal import StrokeTable
from models.sandpaper import SandpaperState

_FEED_REF_MM_S = 10.0
"""Feed speed the cached stroke tables are built for [mm/s]."""
_KAPPA_BIN = 2e-5
"""Curvature bin of the cached tables [1/mm]."""


@lru_cache(maxsize=4096)
def _unit_table(force_n, rpm, exponent, kappa_feed, kappa_cross, disc) -> StrokeTable:
    """Stroke table of the footprint at k = 1 and the reference feed, cached across hooks."""
    fp = contact_footprint(force_n, disc, kappa_feed, kappa_cross)
    return StrokeTable.build(fp, 1.0, exponent, rpm, _FEED_REF_MM_S)


@njit(cache=True)
def segment_closes(force_n: float, spin_rad_s: float, acc, consts) -> bool:
    """Add one control step to the open segment; whether the segment closes with it.

    Args:
        force_n: Normal contact force of the step [N].
        spin_rad_s: Disc speed of the step [rad/s].
        acc: The open segment: steps, force sum [N], speed sum [rad/s], (3,).
        consts: Fewest steps, most steps, force departure from the mean that closes [N].
    """
    n = acc[0] + 1.0
    acc[0] = n
    acc[1] += force_n
    acc[2] += spin_rad_s
    return not (n < consts[0] or (n < consts[1] and abs(force_n * n - acc[1]) <= consts[2] * n))


class RemovalInLoop:
    """Applies removal from the cell's contact to a ThicknessField while the loop runs."""

    def __init__(
        self,
        scene: CellScene,
        field: ThicknessField,
        k_eff: float,
        exponent: float,
        disc: DiscGeometry | None = None,
        min_steps: int = 10,
        max_steps: int = 100,
        force_step_n: float = 1.0,
        min_force_n: float = 2.0,
        friction_coefficient: float = 0.5,
        paper: SandpaperState | None = None,
        sandpaper: Sandpaper | None = None,
        coating: Coating | None = None,
    ):
        """Set up the hook.

        Args:
            scene: The cell scene (for the cabin frame).
            field: Thickness field on the scene's surface mesh [mm].
            k_eff: Removal coefficient of coating, grit and task with a fresh paper
                [mm/mm at 1 MPa]; with ``paper``, ``sandpaper`` and ``coating`` given it is
                multiplied per segment by the paper's capability (wear and loading).
            exponent: Pressure exponent of the removal law [-].
            disc: Disc geometry for the footprint; the default 50 mm disc at 34 deg.
            min_steps: Fewest control steps in a segment.
            max_steps: Most control steps in a segment.
            force_step_n: Force departure from the segment mean that closes it early [N].
            min_force_n: Mean normal force below which a segment counts as off contact [N].
            friction_coefficient: Friction for the abrasion work the paper accumulates.
            paper: Sandpaper state to advance (usage, work, loading), or None.
            sandpaper: Catalogue entry of the fitted paper (for its capability).
            coating: Catalogue entry of the coating (for the paper's capability).
        """
        if len(field.vertices_mm) != len(scene.mesh_mm.vertices):
            raise ConfigError(
                f"the field has {len(field.vertices_mm)} vertices, the scene's surface "
                f"{len(scene.mesh_mm.vertices)}; build the field on scene.mesh_mm"
            )
        self.scene = scene
        self.field = field
        self.k_eff = check_range("k_eff", k_eff, 0.0, 1.0, "mm/mm")
        self.exponent = check_range("exponent", exponent, 0.1, 2.0)
        self.disc = disc or DiscGeometry()
        radius_mm = 1e3 * float(scene.model.geom(names.DISC_GEOM).size[0])
        if abs(radius_mm - self.disc.radius_mm) > 1e-6:
            raise ConfigError(f"disc.radius_mm = {self.disc.radius_mm:g} mm, but the cell's disc is {radius_mm:g} mm")
        self.max_steps = int(check_range("max_steps", max_steps, 1, 1000))
        self.min_steps = int(check_range("min_steps", min_steps, 1, self.max_steps))
        self.force_step_n = check_range("force_step_n", force_step_n, 0.0, 100.0, "N")
        self.min_force_n = float(min_force_n)
        self.mu = float(friction_coefficient)
        self.paper = paper
        wear = paper is not None and sandpaper is not None and coating is not None
        self._wear = (sandpaper, coating) if wear else None
        self.removed_mm3 = 0.0
        self.contact_s = 0.0
        self.work_kj = 0.0
        self.segments = 0
        self._start: np.ndarray | None = None
        self.segment = np.zeros(3)
        """The open segment: control steps, force sum [N], disc speed sum [rad/s]."""
        self.segment_consts = np.array([self.min_steps, self.max_steps, self.force_step_n], dtype=float)
        """What ``segment_closes`` reads: fewest steps, most steps, closing force departure [N]."""

    def observe(self, plant: CellPlant) -> None:
        """Accumulate one control step; apply the segment when it closes."""
        f = plant.touch.item()
        w = plant.sensordata.item(plant.sensor_index_spindle)
        if segment_closes(f, w, self.segment, self.segment_consts):
            self.close_segment(plant)

    def close_segment(self, plant: CellPlant) -> None:
        """Apply the segment that ``segment_closes`` closed, at the plant's present pose, and open the next."""
        n, fsum, wsum = self.segment.tolist()
        self.segment[:] = 0.0
        dt = n * plant.dt
        force = fsum / n
        omega = wsum / n
        plane = plant.plane
        tcp = np.asarray(plant.tcp_pos)
        point = tcp - ((tcp - plane.origin_m) @ plane.normal) * plane.normal
        end = self.scene.to_cabin_mm(point)
        start, self._start = self._start, end
        if force < self.min_force_n or not plane.on_surface or start is None:
            if force < self.min_force_n:
                self._start = None
            return
        rot = self.scene.rotation.T
        feed_dir = rot @ np.asarray(plant.tcp_rot)[0::3]  # tool x: the planned feed direction
        self._apply(start, end, rot @ plane.normal, feed_dir, plane.vertex, force, omega, dt)

    def _apply(self, start, end, normal, feed_dir, vertex, force, omega, dt) -> None:
        """Remove one segment through models/ and advance the paper.

        The stroke runs along the tool's x axis (the footprint is fixed to the tool, and that
        axis is the planned feed direction), over the travel's component along it. The
        chord's own direction would swing with the few-micrometre sideways jitter of the
        tracked tool (several mrad over a 0.4 mm segment), and with it the stroke frame of
        the footprint's outer columns, 15 mm off the line: the segment integrals would then
        no longer telescope and leave a 1-2 % pattern along each line. The sideways part of
        the travel moves the next segment's start, not this stroke.
        """
        eu = feed_dir - (feed_dir @ normal) * normal
        eu /= np.sqrt(eu @ eu)
        length = float((end - start) @ eu)
        if length < 0.0:  # travelling against the tool's x (a reversed lead): stroke along -x
            eu, length = -eu, -length
        end = start + length * eu
        rpm = abs(omega) * 60.0 / (2.0 * math.pi)
        work = self.mu * force * abs(omega) * self.disc.radius_mm * dt * 1e-6  # N mm -> kJ
        self.contact_s += dt
        self.work_kj += work
        removed = (
            0.0
            if length < 1e-6 or rpm < 1.0
            else self._remove(start, end, eu, normal, vertex, force, rpm, omega, length / dt)
        )
        self.removed_mm3 += removed
        if self.paper is not None:
            self.paper = self.paper.advance(dt, work, removed)

    def _remove(self, start, end, eu, normal, vertex, force, rpm, omega, feed) -> float:
        """Volume removed by one moving segment through the models/ stroke integral [mm^3].

        ``eu`` is the stroke's unit direction in the tangent plane (the tool's x axis, see
        ``_apply``); the curvatures along and across the feed are taken along it.
        """
        n0, n1, n2 = normal.tolist()
        e0, e1, e2 = eu.tolist()
        ew = np.array([n1 * e2 - n2 * e1, n2 * e0 - n0 * e2, n0 * e1 - n1 * e0])
        shape = self.field.shape_operator(vertex, normal)
        kf, kc = float(eu @ shape @ eu), float(ew @ shape @ ew)
        table = self._table(force, rpm, kf, kc, 1.0 if omega >= 0 else -1.0)
        k = self.k_eff if self._wear is None else self.k_eff * self.paper.capability(*self._wear)
        scaled = replace(
            table,
            cumulative_mm=table.cumulative_mm * (k * _FEED_REF_MM_S / feed),
            feed_mm_s=feed,
            volume_rate_mm3_s=table.volume_rate_mm3_s * k,
        )
        self.segments += 1
        return self.field.apply_stroke(scaled, start, end, normal)

    def _table(self, force: float, rpm: float, kf: float, kc: float, sign: float) -> StrokeTable:
        """Stroke table for k = 1 at the reference feed, from the binned parameters."""
        lim = 0.999 / self.disc.radius_mm
        disc = self.disc if sign == self.disc.spin_sign else replace(self.disc, spin_sign=sign)
        return _unit_table(
            round(4.0 * force) / 4.0,
            float(round(rpm)),
            self.exponent,
            round(min(lim, max(-lim, kf)) / _KAPPA_BIN) * _KAPPA_BIN,
            round(min(lim, max(-lim, kc)) / _KAPPA_BIN) * _KAPPA_BIN,
            disc,
        )
