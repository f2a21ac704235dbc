"""The controller's own robot model: Pinocchio built from the cell's MJCF (FK, Jacobians, gravity)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from controllers import robot_names
from models.errors import ConfigError, UnreachablePose, unknown_name


@dataclass(frozen=True)
class ToolParams:
    """Force-actuator parameters the controller reads from the MJCF.

    Attributes:
        spring_n_m: Return-spring stiffness of the compliant axis [N/m].
        spring_ref_m: Stroke at which the spring is relaxed [m].
        stroke_range_m: End stops of the compliant axis (retracted, extended) [m].
        moving_mass_kg: Mass carried by the compliant axis [kg].
        sensed_mass_kg: Mass below the force sensor (spindle and disc) [kg].
        axis_in_sensor: Actuator axis (tool z) in the sensor frame, (3,).
        actuator_range_n: Force the pneumatic actuator can produce (low, high) [N].
    """

    spring_n_m: float
    spring_ref_m: float
    stroke_range_m: tuple[float, float]
    moving_mass_kg: float
    sensed_mass_kg: float
    axis_in_sensor: np.ndarray
    actuator_range_n: tuple[float, float]


class RobotModel:
    """Kinematics and gravity of the arm and tool, as the real controller would hold them.

    Configurations are full MJCF configurations (6 arm joints, stroke, spindle angle), in
    the same order as MuJoCo's qpos; ``full_q`` builds one from arm angles and a stroke.
    """

    def __init__(
        self,
        mjcf_path: str | Path,
        arm_joints: Sequence[str],
        tool_frame: str,
        stroke_joint: str,
        sensor_frame: str,
    ):
        """Parse the MJCF and build the model.

        Args:
            mjcf_path: MJCF of the robot (``robot_names.ROBOT_MJCF``).
            arm_joints: The six arm joint names, base to flange.
            tool_frame: Site of the tool frame (becomes a Pinocchio frame).
            stroke_joint: Prismatic joint of the force actuator.
            sensor_frame: Site of the force sensor.
        """
        path = Path(mjcf_path)
        self.model = pin.buildModelFromMJCF(str(path))
        self.data = self.model.createData()
        known = list(self.model.names)
        for j in (*arm_joints, stroke_joint):
            if not self.model.existJointName(j):
                raise unknown_name("joint", j, known)
        for f in (tool_frame, sensor_frame):
            if not self.model.existFrame(f):
                raise unknown_name("frame", f, [fr.name for fr in self.model.frames])
        ids = [self.model.getJointId(j) for j in arm_joints]
        self.arm_q = np.array([self.model.joints[i].idx_q for i in ids])
        self.arm_v = np.array([self.model.joints[i].idx_v for i in ids])
        self.stroke_q = self.model.joints[self.model.getJointId(stroke_joint)].idx_q
        self.tool_frame = self.model.getFrameId(tool_frame)
        self.sensor_frame = self.model.getFrameId(sensor_frame)
        self.lower = self.model.lowerPositionLimit[self.arm_q].copy()
        self.upper = self.model.upperPositionLimit[self.arm_q].copy()
        self.torque_limit = self.model.effortLimit[self.arm_v].copy()
        root = ET.parse(path).getroot()
        self.velocity_limit = _numeric(root, "joint_velocity_limit", 6)
        self.tool = self._tool_params(root, stroke_joint, sensor_frame)

    def full_q(self, q_arm: np.ndarray, stroke_m: float = 0.0) -> np.ndarray:
        """Full configuration from arm angles [rad] and a stroke [m] (spindle angle 0)."""
        q = pin.neutral(self.model)
        q[self.arm_q] = q_arm
        q[self.stroke_q] = stroke_m
        return q

    def frame_pose(self, q: np.ndarray, frame: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Pose of a frame in the world.

        Args:
            q: Full configuration, (nq,).
            frame: Pinocchio frame id; None for the tool frame.

        Returns:
            Rotation (3, 3) and position [m] (3,).
        """
        fid = self.tool_frame if frame is None else frame
        pin.forwardKinematics(self.model, self.data, q)
        placement = pin.updateFramePlacement(self.model, self.data, fid)
        return placement.rotation.copy(), placement.translation.copy()

    def frame_jacobian(self, q: np.ndarray, frame: int | None = None) -> np.ndarray:
        """Jacobian of a frame, rows (linear [m/s], angular [rad/s]) in world axes at the frame.

        Args:
            q: Full configuration, (nq,).
            frame: Pinocchio frame id; None for the tool frame.

        Returns:
            (6, nv) Jacobian (LOCAL_WORLD_ALIGNED).
        """
        fid = self.tool_frame if frame is None else frame
        return pin.computeFrameJacobian(self.model, self.data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Generalized gravity torques g(q) [N m or N], (nv,)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def inverse_kinematics(
        self,
        rotation: np.ndarray,
        position_m: np.ndarray,
        q_arm0: np.ndarray,
        stroke_m: float = 0.0,
        tol_m: float = 1e-9,
        max_iter: int = 200,
    ) -> np.ndarray:
        """Arm angles placing the tool frame at a pose (damped least squares, Newton steps).

        A small solver for setting up poses and paths; the raster planner uses mink.

        Args:
            rotation: Target tool rotation (3, 3).
            position_m: Target tool position [m], (3,).
            q_arm0: Starting arm angles [rad], (6,).
            stroke_m: Stroke held fixed during the solve [m].
            tol_m: Convergence tolerance on the pose error [m, rad].
            max_iter: Largest number of iterations.

        Returns:
            Arm angles [rad], (6,), within the joint limits.
        """
        target = pin.SE3(np.asarray(rotation, dtype=float), np.asarray(position_m, dtype=float))
        q = self.full_q(np.asarray(q_arm0, dtype=float), stroke_m)
        for _ in range(max_iter):
            current = self.frame_pose_se3(q)
            err = pin.log6(current.actInv(target)).vector
            if np.linalg.norm(err) < tol_m:
                break
            jac = pin.computeFrameJacobian(self.model, self.data, q, self.tool_frame, pin.LOCAL)
            j = jac[:, self.arm_v]
            dq = j.T @ np.linalg.solve(j @ j.T + 1e-10 * np.eye(6), err)
            q[self.arm_q] += dq
        else:
            raise UnreachablePose(
                f"tool pose at {np.round(position_m, 4).tolist()} m not reached; error {np.linalg.norm(err):.3g}"
            )
        q0 = np.asarray(q_arm0, dtype=float)
        qa = q0 + np.remainder(q[self.arm_q] - q0 + np.pi, 2.0 * np.pi) - np.pi  # nearest to q0
        qa = np.where(qa > self.upper, qa - 2.0 * np.pi, np.where(qa < self.lower, qa + 2.0 * np.pi, qa))
        if np.any(qa < self.lower) or np.any(qa > self.upper):
            raise UnreachablePose(
                f"tool pose at {np.round(position_m, 4).tolist()} m needs joints outside their limits"
            )
        return qa.copy()

    def frame_pose_se3(self, q: np.ndarray, frame: int | None = None) -> pin.SE3:
        """Pose of a frame as a pinocchio SE3 (see frame_pose)."""
        fid = self.tool_frame if frame is None else frame
        pin.forwardKinematics(self.model, self.data, q)
        return pin.SE3(pin.updateFramePlacement(self.model, self.data, fid))

    def _tool_params(self, root: ET.Element, stroke_joint: str, sensor_site: str) -> ToolParams:
        """Read spring, masses and sensor axis of the force actuator from the MJCF tree."""
        joint_body = _find_parent(root, "joint", stroke_joint)
        sensor_body = _find_parent(root, "site", sensor_site)
        jnt = joint_body.find(f"joint[@name='{stroke_joint}']")
        stroke_range = tuple(float(x) for x in jnt.get("range", "0 0").split())
        fid = self.sensor_frame
        q = self.full_q(np.zeros(6), 0.0)
        r_sensor, _ = self.frame_pose(q, fid)
        r_tool, _ = self.frame_pose(q)
        return ToolParams(
            spring_n_m=float(jnt.get("stiffness", 0.0)),
            spring_ref_m=float(jnt.get("springref", 0.0)),
            stroke_range_m=(stroke_range[0], stroke_range[1]),
            moving_mass_kg=_subtree_mass(joint_body),
            sensed_mass_kg=_subtree_mass(sensor_body),
            axis_in_sensor=r_sensor.T @ r_tool[:, 2],
            actuator_range_n=_actuator_range(root, stroke_joint),
        )


def _numeric(root: ET.Element, name: str, size: int) -> np.ndarray:
    """Read a ``<custom><numeric>`` array of the MJCF."""
    el = root.find(f"custom/numeric[@name='{name}']")
    if el is None:
        raise ConfigError(f"MJCF has no custom numeric {name!r}")
    data = np.array([float(x) for x in el.get("data", "").split()])
    if data.shape != (size,):
        raise ConfigError(f"custom numeric {name!r} must hold {size} values, got {data.size}")
    return data


def _actuator_range(root: ET.Element, joint: str) -> tuple[float, float]:
    """Control range of the actuator driving ``joint`` [N]."""
    for el in root.find("actuator") or []:
        if el.get("joint") == joint and el.get("ctrlrange"):
            lo, hi = (float(x) for x in el.get("ctrlrange").split())
            return lo, hi
    raise ConfigError(f"MJCF has no actuator with a ctrlrange on joint {joint!r}")


def _find_parent(root: ET.Element, tag: str, name: str) -> ET.Element:
    """The body element holding the ``tag`` element named ``name``."""
    for body in root.iter("body"):
        if body.find(f"{tag}[@name='{name}']") is not None:
            return body
    raise ConfigError(f"MJCF has no {tag} named {name!r}")


def _subtree_mass(body: ET.Element) -> float:
    """Sum of the ``inertial`` masses of a body and its descendants [kg]."""
    return sum(float(el.get("mass", 0.0)) for b in body.iter("body") for el in b.findall("inertial"))


def controller_model() -> RobotModel:
    """The controller's Pinocchio model of the cell's robot (the same MJCF as the plant)."""
    n = robot_names
    return RobotModel(n.ROBOT_MJCF, n.ARM_JOINTS, n.TCP_SITE, n.STROKE_JOINT, n.FT_SITE)
