"""Whole-path inverse kinematics with mink, checked before any motion (reach, limits, singularity).

Each waypoint's TCP pose is solved by differential IK (mink: a frame task on the TCP site, a
posture task, configuration and velocity limits, collision avoidance between the arm links
and the bench and cabin), warm-started from the previous waypoint, with daqp as the QP solver.
The force actuator's stroke is held at its nominal working point (mid-stroke) and the spindle
angle is free of cost, so only the six arm joints move. After solving, the path is checked
with the controller's own Pinocchio model: pose error, joint-limit margin and the smallest
singular value of the TCP Jacobian (manipulability margin). Any failing waypoint raises
UnreachablePose naming the zone, line and position, before anything moves.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from controllers.raster import ZonePath
from models.errors import UnreachablePose


@dataclass(frozen=True)
class IKConfig:
    """Settings of the path IK.

    Attributes:
        solver: QP solver name for mink (daqp: about 0.1 ms a solve).
        dt: Integration step of the differential IK [s].
        max_iterations: Iterations allowed per waypoint.
        position_tolerance_m: Converged when the TCP is this close [m].
        orientation_tolerance_rad: And its orientation this close [rad].
        posture_cost: Weight of the posture task (keeps the arm near its start posture).
        min_singular_value: Smallest allowed singular value of the 6x6 TCP Jacobian [-].
        joint_margin_rad: Smallest allowed distance from a joint limit [rad].
        stroke_m: Stroke the force actuator is planned at (its working point) [m].
    """

    solver: str = "daqp"
    dt: float = 0.02
    max_iterations: int = 600
    position_tolerance_m: float = 2e-5
    orientation_tolerance_rad: float = 2e-4
    posture_cost: float = 1e-3
    min_singular_value: float = 0.03
    joint_margin_rad: float = 0.02
    stroke_m: float = 0.0125


def target_rotation(normal: np.ndarray, x_axis: np.ndarray) -> np.ndarray:
    """TCP orientation: z into the surface (-normal), x along the tilt direction, (3, 3)."""
    z = -np.asarray(normal, dtype=float)
    z /= np.linalg.norm(z)
    x = np.asarray(x_axis, dtype=float) - z * (np.dot(x_axis, z))
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


class PathIK:
    """mink IK over a cell model's arm, with the checks a real controller would make."""

    def __init__(
        self,
        model: mujoco.MjModel,
        arm_joints,
        tcp_site: str,
        stroke_joint: str,
        collision_pairs=(),
        velocity_limits: dict | None = None,
        cfg: IKConfig | None = None,
    ):
        """Set up tasks and limits.

        Args:
            model: The cell's MuJoCo model (plant and controller share the MJCF).
            arm_joints: Names of the six arm joints.
            tcp_site: Name of the TCP site.
            stroke_joint: Name of the force actuator's prismatic joint.
            collision_pairs: mink geom pairs ((geoms...), (geoms...)) to keep apart.
            velocity_limits: Joint velocity limits by joint name [rad/s]; pi for all when None.
            cfg: IK settings.
        """
        self.cfg = cfg or IKConfig()
        self.model = model
        self.conf = mink.Configuration(model)
        self.arm_qpos = np.array([model.joint(j).qposadr[0] for j in arm_joints])
        self.arm_dof = np.array([model.joint(j).dofadr[0] for j in arm_joints])
        self.stroke_qpos = model.joint(stroke_joint).qposadr[0]
        self.tcp_site = tcp_site
        self.task = mink.FrameTask(tcp_site, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=0.1)
        cost = np.zeros(model.nv)
        cost[self.arm_dof] = self.cfg.posture_cost
        cost[model.joint(stroke_joint).dofadr[0]] = 1e3
        self.posture = mink.PostureTask(model, cost=cost)
        # velocity limits also bound each IK step, which keeps the solution on its branch
        vel = velocity_limits or dict.fromkeys(arm_joints, np.pi)
        self.limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, vel)]
        if collision_pairs:
            self.limits.append(
                mink.CollisionAvoidanceLimit(
                    model,
                    list(collision_pairs),
                    minimum_distance_from_collisions=0.01,
                    collision_detection_distance=0.05,
                )
            )

    def solve_pose(
        self, rotation: np.ndarray, position_m: np.ndarray, q_arm0: np.ndarray
    ) -> tuple[np.ndarray, float, float]:
        """Solve one TCP pose from a start posture.

        Returns:
            Arm joint angles [rad] (6,), position error [m], orientation error [rad].
        """
        q = self.conf.q.copy()
        q[self.arm_qpos] = q_arm0
        q[self.stroke_qpos] = self.cfg.stroke_m
        self.conf.update(q)
        self.posture.set_target(q)
        target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), np.asarray(position_m))
        self.task.set_target(target)
        for _ in range(self.cfg.max_iterations):
            err = self.task.compute_error(self.conf)
            if (
                np.linalg.norm(err[:3]) < self.cfg.position_tolerance_m
                and np.linalg.norm(err[3:]) < self.cfg.orientation_tolerance_rad
            ):
                break
            vel = mink.solve_ik(
                self.conf, [self.task, self.posture], self.cfg.dt, self.cfg.solver, damping=1e-9, limits=self.limits
            )
            self.conf.integrate_inplace(vel, self.cfg.dt)
        err = self.task.compute_error(self.conf)
        return self.conf.q[self.arm_qpos].copy(), float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))

    def solve_path(
        self,
        path: ZonePath,
        to_world_m,
        rotate_world,
        q_arm0: np.ndarray,
        robot=None,
        position_limit_m: float = 5e-4,
        angle_limit_rad: float = np.deg2rad(0.5),
    ) -> np.ndarray:
        """Solve and check every waypoint of a zone path; raise before any motion on failure.

        Args:
            path: The zone path (part frame, mm).
            to_world_m: Maps part points [mm] to world points [m].
            rotate_world: Rotation of the part frame in the world, (3, 3).
            q_arm0: Start posture [rad], (6,).
            robot: controllers.robot_model.RobotModel for the manipulability and limit checks.
            position_limit_m: Largest accepted pose error [m].
            angle_limit_rad: Largest accepted orientation error [rad].

        Returns:
            Arm joint angles per waypoint [rad], (P, 6).
        """
        pos = to_world_m(path.points_mm)
        nrm = path.normals @ rotate_world.T
        xax = path.x_axes @ rotate_world.T
        out = np.empty((len(pos), 6))
        q = np.asarray(q_arm0, dtype=float)
        for i in range(len(pos)):
            q, e_pos, e_rot = self.solve_pose(target_rotation(nrm[i], xax[i]), pos[i], q)
            xyz = ", ".join(f"{1e3 * c:.1f}" for c in pos[i])
            where = f"zone {path.zone}, line {path.line[i]}, waypoint {i} at ({xyz}) mm"
            if e_pos > position_limit_m or e_rot > angle_limit_rad:
                raise UnreachablePose(
                    f"{where}: unreachable, pose error {1e3 * e_pos:.2f} mm / {np.rad2deg(e_rot):.2f} deg "
                    f"(allowed {1e3 * position_limit_m:.2f} mm / {np.rad2deg(angle_limit_rad):.2f} deg)"
                )
            if robot is not None:
                self._check(robot, q, where)
            out[i] = q
        return out

    def _check(self, robot, q_arm: np.ndarray, where: str) -> None:
        margin = np.minimum(q_arm - robot.lower, robot.upper - q_arm)
        if margin.min() < self.cfg.joint_margin_rad:
            j = int(np.argmin(margin))
            raise UnreachablePose(
                f"{where}: joint {j + 1} within {margin[j]:.3f} rad of its limit "
                f"(margin needed {self.cfg.joint_margin_rad:.3f} rad)"
            )
        jac = robot.frame_jacobian(robot.full_q(q_arm, self.cfg.stroke_m))[:, robot.arm_v]
        sigma = float(np.linalg.svd(jac, compute_uv=False).min())
        if sigma < self.cfg.min_singular_value:
            raise UnreachablePose(
                f"{where}: near a singularity, smallest Jacobian singular value {sigma:.4f} "
                f"(margin needed {self.cfg.min_singular_value:.4f})"
            )
