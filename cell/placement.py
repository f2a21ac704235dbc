"""Reach of a zone for the part's placement, and a placement that would reach it when it is out of reach.

Every zone's raster is solved with the path IK before anything moves (controllers.ik); a
waypoint out of reach raises UnreachablePose naming it. Before that error is raised, a small
search looks for a move of the part that would bring the zone within reach: the zone's centre
is moved along the straight line towards the cell's work point (WORK_POINT_DISTANCE_M from the
robot base at the zone's own bearing, at WORK_POINT_HEIGHT_M, where the shipped default part
lies), first all the way, then by bisection towards the smallest move along that line that is
still reached, each step a full path IK of the zone with the part moved. The part keeps its
orientation; the message gives the move and the setting with the new placement. It also says
where the zone lies on the part, in the coordinates the episode file gives its regions in
(cell.part.span_words: axial and arc on the generated section, the mesh's x, y, z on a user mesh),
since the failing waypoint is named in the cell's frame.
"""

from __future__ import annotations

import math

import numpy as np

from cell.part import span_words
from controllers.raster import KIND_GRIND, ZonePath
from models.errors import UnreachablePose

WORK_POINT_DISTANCE_M = 0.5
"""Horizontal distance of the cell's work point from the robot base [m] (the shipped apex)."""
WORK_POINT_HEIGHT_M = 0.05
"""Height of the work point above the robot base [m] (the shipped apex)."""
BISECTIONS = 3
"""Bisection steps of the search after the full move is found to reach (1/8 of the move)."""


def solve_reachable(ik, path: ZonePath, scene, robot, q_start: np.ndarray, cfg) -> np.ndarray:
    """The zone path's joint angles, or UnreachablePose naming the waypoint, the zone and a placement that reaches it.

    Args:
        ik: The cell's path IK (controllers.ik.PathIK).
        path: The zone path (part frame) [mm].
        scene: The cell scene (its placement of the part).
        robot: The controller's robot model (limit and manipulability checks).
        q_start: Start posture [rad], (6,).
        cfg: The episode config (which placement setting the message names).

    Returns:
        Joint angles per waypoint [rad], (P, 6).
    """
    try:
        return ik.solve_path(path, scene.to_world_m, scene.rotation, q_start, robot)
    except UnreachablePose as exc:
        where = (
            f"zone {path.zone} covers {span_words(_grind_points(path), cfg.mesh)} (the waypoint is in the cell's frame)"
        )
        raise UnreachablePose(f"{exc}; {where}; {suggest_placement(ik, path, scene, robot, q_start, cfg)}") from None


def _grind_points(path: ZonePath) -> np.ndarray:
    """The path's grinding waypoints (all of them if it has none) [mm], part frame."""
    return path.points_mm[path.kinds == KIND_GRIND] if np.any(path.kinds == KIND_GRIND) else path.points_mm


def suggest_placement(ik, path: ZonePath, scene, robot, q_start: np.ndarray, cfg) -> str:
    """Search a move of the part that brings an unreachable zone within reach; say what to set.

    Args:
        ik: The cell's path IK.
        path: The zone path that failed [mm].
        scene: The cell scene.
        robot: The controller's robot model.
        q_start: Start posture [rad], (6,).
        cfg: The episode config.

    Returns:
        The sentence to add to the error: the move [m] and the new setting, or that none was found.
    """
    centre = scene.to_world_m(_grind_points(path)).mean(axis=0)
    bearing = math.atan2(centre[1], centre[0])
    goal = np.array(
        [WORK_POINT_DISTANCE_M * math.cos(bearing), WORK_POINT_DISTANCE_M * math.sin(bearing), WORK_POINT_HEIGHT_M]
    )
    full = goal - centre

    def reaches(t: float) -> bool:
        return reaches_move(t * full)

    def reaches_move(move: np.ndarray) -> bool:
        try:
            ik.solve_path(path, lambda p: scene.to_world_m(p) + move, scene.rotation, q_start, robot)
        except UnreachablePose:
            return False
        return True

    if not reaches(1.0):
        turn = (
            "turn the part so that the zone faces up (episode.mesh_rotation_deg)"
            if cfg.mesh is not None
            else "move the region towards the section's apex (its arc range)"
        )
        return (
            f"no placement found: even with its centre moved to {WORK_POINT_DISTANCE_M:g} m from the robot base at "
            f"z = {WORK_POINT_HEIGHT_M:g} m the zone is out of reach; {turn} or make the region smaller"
        )
    lo, hi = 0.0, 1.0
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        if reaches(mid):
            hi = mid
        else:
            lo = mid
    move = np.round(hi * full, 3)
    while not reaches_move(move) and hi < 1.0:  # the rounded move fell just short: go further along the line
        hi = min(1.0, hi + 0.5 * (1.0 - hi) + 1e-3)
        move = np.round(hi * full, 3)
    if cfg.mesh is None:
        key, value = "episode.cabin_apex_m", np.asarray(cfg.cabin_apex_m, dtype=float) + move
    else:
        key, value = "episode.mesh_position_m", scene.position_m + move
    shown = ", ".join(f"{x:.3f}" for x in value)
    return (
        f"moving the part by ({move[0]:+.3f}, {move[1]:+.3f}, {move[2]:+.3f}) m, towards the cell's work point, "
        f"brings zone {path.zone} within reach: set {key} = [{shown}]"
    )


__all__ = ["BISECTIONS", "WORK_POINT_DISTANCE_M", "WORK_POINT_HEIGHT_M", "solve_reachable", "suggest_placement"]
