"""Arm kinematics of the dry run: the model protocol, a DH stand-in, Jacobian, IK and the retract."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from models.errors import ConfigError, UnreachablePose


class ToolKinematics(Protocol):
    """What the dry run needs of a robot model."""

    def tool_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (3,) [m] and rotation (3, 3) in the base frame for joint angles (6,) [rad]."""
        ...

    def tool_position(self, q) -> np.ndarray:
        """Tool position (3,) [m] for joint angles (6,) [rad]."""
        ...


#: Home pose of the stand-in arm: tool axis pointing down, elbow up [rad].
HOME_Q = (0.0, -1.9, 1.9, -1.5708, -1.5708, 0.0)

# UR5e standard DH: d [m], a [m], alpha [rad] per joint.
_UR5E_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
_UR5E_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
_UR5E_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


@dataclass(frozen=True)
class DHArm:
    """A serial arm in standard Denavit-Hartenberg form with a tool offset.

    The supervisor needs the tool position (workspace box) and the safe stop a retract along
    the tool normal. By default these come from ``ControllerKinematics`` (the controller's
    Pinocchio model, same joint convention, the MJCF's own tool offsets); this standard-DH
    6-DOF arm (UR5e parameters by default, Universal Robots' published DH table) is the
    dependency-free stand-in (``--kinematics stand-in``) for arms without an MJCF.

    Attributes:
        d: Link offsets (6,) [m].
        a: Link lengths (6,) [m].
        alpha: Link twists (6,) [rad].
        tool_z: Tool-centre-point offset along the flange z axis [m] (spindle + disc).
    """

    d: tuple[float, ...] = _UR5E_D
    a: tuple[float, ...] = _UR5E_A
    alpha: tuple[float, ...] = _UR5E_ALPHA
    tool_z: float = 0.15
    _ca: np.ndarray = field(init=False, repr=False, compare=False)
    _sa: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (len(self.d) == len(self.a) == len(self.alpha) == 6):
            raise ConfigError("DHArm needs 6 entries in each of d, a, alpha")
        object.__setattr__(self, "_ca", np.cos(self.alpha))
        object.__setattr__(self, "_sa", np.sin(self.alpha))

    def tool_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Return the tool position [m] and rotation matrix in the base frame.

        Args:
            q: Joint angles (6,) [rad].

        Returns:
            ``(p, R)``: position (3,) [m] and rotation (3, 3); the tool axis is ``R[:, 2]``.
        """
        q = np.asarray(q, dtype=float)
        t = np.eye(4)
        for i in range(6):
            ct, st = np.cos(q[i]), np.sin(q[i])
            ca, sa = self._ca[i], self._sa[i]
            link = np.array(
                [
                    [ct, -st * ca, st * sa, self.a[i] * ct],
                    [st, ct * ca, -ct * sa, self.a[i] * st],
                    [0.0, sa, ca, self.d[i]],
                    [0.0, 0.0, 0.0, 1.0],
                ]
            )
            t = t @ link
        p = t[:3, 3] + t[:3, 2] * self.tool_z
        return p, t[:3, :3]

    def tool_position(self, q) -> np.ndarray:
        """Return the tool-centre-point position (3,) [m] for joint angles ``q`` [rad]."""
        return self.tool_pose(q)[0]


def pose_error(p, r, p_goal, r_goal) -> np.ndarray:
    """Return the 6-vector (position [m], rotation vector [rad]) from ``(p, r)`` to the goal."""
    dr = r_goal @ r.T
    w = 0.5 * np.array([dr[2, 1] - dr[1, 2], dr[0, 2] - dr[2, 0], dr[1, 0] - dr[0, 1]])
    return np.concatenate([np.asarray(p_goal) - p, w])


def jacobian(arm: ToolKinematics, q, eps: float = 1e-6) -> np.ndarray:
    """Return the (6, 6) geometric Jacobian by central differences of ``tool_pose``."""
    q = np.asarray(q, dtype=float)
    jac = np.zeros((6, 6))
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        p1, r1 = arm.tool_pose(q + dq)
        p0, r0 = arm.tool_pose(q - dq)
        jac[:, i] = pose_error(p0, r0, p1, r1) / (2 * eps)
    return jac


def solve_ik(
    arm: ToolKinematics, p_goal, r_goal, q_seed, tol_m: float = 1e-6, iters: int = 50, damping: float = 1e-3
) -> np.ndarray:
    """Damped least-squares IK for a full tool pose.

    Args:
        arm: The kinematic model.
        p_goal: Goal tool position (3,) [m].
        r_goal: Goal tool rotation (3, 3).
        q_seed: Starting joint angles (6,) [rad].
        tol_m: Convergence tolerance on the pose error norm [m, rad].
        iters: Iteration cap.
        damping: DLS damping lambda [-].

    Returns:
        Joint angles (6,) [rad].
    """
    q = np.array(q_seed, dtype=float)
    for _ in range(iters):
        p, r = arm.tool_pose(q)
        e = pose_error(p, r, p_goal, r_goal)
        if np.linalg.norm(e) < tol_m:
            return q
        jac = jacobian(arm, q)
        q += jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(6), e)
    raise UnreachablePose(
        f"IK did not converge to {np.round(p_goal, 4).tolist()} m within {iters} iterations "
        f"(residual {np.linalg.norm(e):.2e})"
    )


def retract_target(arm: ToolKinematics, q, normal, distance_m: float) -> np.ndarray:
    """Return joint angles [rad] that move the tool ``distance_m`` [m] along ``normal``.

    The tool orientation is kept; ``normal`` is the surface normal (3,) pointing away from
    the part in the base frame.
    """
    n = np.asarray(normal, dtype=float)
    norm = np.linalg.norm(n)
    if not np.isfinite(norm) or norm < 1e-9:
        raise ConfigError(f"retract normal {n.tolist()} must be a non-zero finite vector")
    p, r = arm.tool_pose(q)
    return solve_ik(arm, p + n / norm * distance_m, r, q, tol_m=1e-7)
