"""The MuJoCo plant of the cell: arm, force actuator, spindle and disc against the cabin surface."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from cell import names
from cell.contact import TangentPlaneContact, friction_basis, plane_quat
from cell.hardware.plant_backend import PlantBackend, StepObserver
from cell.scene import CellScene
from models.errors import ConfigError, check_range

_FAR_M = 1.0
"""How far below the surface the proxy plane is parked when the disc is off the mesh [m]."""


@njit(cache=True)
def friction_wrench(touch_n: float, spin_rad_s: float, consts, per_newton, out) -> None:
    """Write the disc's Coulomb friction wrench: mu Fn tanh(w / w_s) times the wrench per newton.

    Args:
        touch_n: Normal contact force of the last step [N]; none, no friction (zeros written).
        spin_rad_s: Disc speed [rad/s].
        consts: mu, smoothing speed w_s [rad/s].
        per_newton: World wrench per newton of friction at the pressed edge, (6,).
        out: The disc's ``xfrc_applied`` row, (6,).
    """
    if touch_n > 0.0:
        s = consts[0] * touch_n * math.tanh(spin_rad_s / consts[1])
        for i in range(6):
            out[i] = per_newton[i] * s
    else:
        for i in range(6):
            out[i] = 0.0


@dataclass(frozen=True)
class PlantConfig:
    """Plant settings.

    Attributes:
        refresh_steps: Control steps between tangent-plane updates (10 steps = 20 ms at
            500 Hz; the disc moves 0.2 mm at 10 mm/s in that time).
        friction_coefficient: Coulomb friction of sandpaper on coating, 0-1.5.
        spin_smoothing_rad_s: Spindle speed over which friction ramps in (tanh) [rad/s].
        control_period_s: Period of one ``step`` call, the controllers' period [s] (500 Hz); a
            whole multiple of the MuJoCo time step, which it holds the commands over (two
            1 ms steps by default: the plant at 1 kHz under 500 Hz control).
    """

    refresh_steps: int = 10
    friction_coefficient: float = 0.5
    spin_smoothing_rad_s: float = 2.0
    control_period_s: float = 0.002


class CellPlant:
    """The simulated cell: apply commands, step MuJoCo, read the sensors.

    Ids are looked up once; the state views (``q_arm``, ``force_local``...) are numpy views
    into MjData, valid for the plant's life and updated by every step.
    """

    def __init__(self, scene: CellScene, config: PlantConfig | None = None):
        """Build the plant.

        Args:
            scene: Compiled cell (cell.scene.build_scene).
            config: Plant settings; defaults to PlantConfig().
        """
        cfg = config or PlantConfig()
        if isinstance(cfg.refresh_steps, bool) or not isinstance(cfg.refresh_steps, int):
            raise ConfigError(f"refresh_steps = {cfg.refresh_steps!r} must be an int in [1, 100]")
        check_range("refresh_steps", cfg.refresh_steps, 1, 100)

        self.mu = check_range("friction_coefficient", cfg.friction_coefficient, 0.0, 1.5)
        self.config = cfg
        self.scene = scene
        m = self.model = scene.model
        d = self.data = mujoco.MjData(m)
        period = check_range("control_period_s", cfg.control_period_s, 2.5e-4, 0.01, "s")
        ratio = period / float(m.opt.timestep)
        self.substeps = round(ratio)
        """MuJoCo steps per control step."""
        if self.substeps < 1 or abs(ratio - self.substeps) > 1e-6:
            raise ConfigError(
                f"control_period_s = {period:g} s must be a whole multiple of the MuJoCo time step {m.opt.timestep:g} s"
            )
        self.dt = self.substeps * float(m.opt.timestep)
        """Control period: one ``step`` call [s]."""
        qadr = [int(m.jnt_qposadr[m.joint(j).id]) for j in names.ARM_JOINTS]
        dadr = [int(m.jnt_dofadr[m.joint(j).id]) for j in names.ARM_JOINTS]
        if qadr != list(range(qadr[0], qadr[0] + 6)) or dadr != list(range(dadr[0], dadr[0] + 6)):
            raise ConfigError("arm joints must be contiguous in qpos and qvel")
        self._stroke_q = int(m.jnt_qposadr[m.joint(names.STROKE_JOINT).id])
        self._spin_v = int(m.jnt_dofadr[m.joint(names.SPINDLE_JOINT).id])
        self.spindle_qvel_index = self._spin_v
        """Position in ``qvel`` of the disc's rate."""
        self.q_arm = d.qpos[qadr[0] : qadr[0] + 6]
        self.dq_arm = d.qvel[dadr[0] : dadr[0] + 6]
        self.qpos = d.qpos
        """All joint coordinates (a view)."""
        self.qvel = d.qvel
        """All joint velocities (a view)."""
        self.arm_qpos_index, self.arm_qvel_index = qadr[0], dadr[0]
        self._ctrl = d.ctrl
        self.ctrl = d.ctrl
        """All actuator commands, applied by the next ``advance`` (a view)."""
        arm_u = [int(m.actuator(a).id) for a in names.ARM_JOINTS]
        if arm_u != list(range(arm_u[0], arm_u[0] + 6)):
            raise ConfigError("arm motors must be contiguous in ctrl")
        self._arm_ctrl = d.ctrl[arm_u[0] : arm_u[0] + 6]
        self._fca_u = int(m.actuator(names.FORCE_ACTUATOR).id)
        self._spin_u = int(m.actuator(names.SPINDLE_ACTUATOR).id)
        self.ctrl_index_arm, self.ctrl_index_force, self.ctrl_index_spindle = arm_u[0], self._fca_u, self._spin_u
        """Positions in ``ctrl`` of the first arm motor, the force actuator and the spindle motor."""
        self.qpos_index_stroke = self._stroke_q
        self.qpos_index_spindle = int(m.jnt_qposadr[m.joint(names.SPINDLE_JOINT).id])
        """Positions in ``qpos`` of the carriage and the disc coordinates."""
        self.stroke_range_m = tuple(float(x) for x in m.jnt_range[m.joint(names.STROKE_JOINT).id])

        def sensor(name: str) -> np.ndarray:
            """View of one sensor's readings in sensordata."""
            s = m.sensor(name)
            return d.sensordata[int(s.adr[0]) : int(s.adr[0]) + int(s.dim[0])]

        self.force_local = sensor(names.SENSOR_FORCE)
        """Force of the carriage on the spindle, sensor frame [N] (a view)."""
        self._touch = sensor(names.SENSOR_TOUCH)
        self.touch = self._touch
        """Touch sensor: normal contact force on the disc [N], (1,) (a view)."""
        self.sensordata = d.sensordata
        """All sensor readings, computed at the start of the last step (a view)."""
        self.sensor_index_stroke = int(m.sensor(names.SENSOR_STROKE).adr[0])
        self.sensor_index_spindle = int(m.sensor(names.SENSOR_SPINDLE_SPEED).adr[0])
        self.sensor_index_force = int(m.sensor(names.SENSOR_FORCE).adr[0])
        self.sensor_index_torque = int(m.sensor(names.SENSOR_TORQUE).adr[0])
        self.sensor_index_touch = int(m.sensor(names.SENSOR_TOUCH).adr[0])
        self._tcp = int(m.site(names.TCP_SITE).id)
        self.tcp_pos = d.site_xpos[self._tcp]
        """Tool-frame origin in the world [m] (a view)."""
        self.tcp_rot = d.site_xmat[self._tcp]
        """Tool-frame rotation, row-major (9,) (a view)."""
        self._spindle_b = int(m.body(names.SPINDLE_BODY).id)
        self._disc_b = int(m.body(names.DISC_BODY).id)
        self._xmat_spindle = d.xmat[self._spindle_b]
        self.xfrc_disc = d.xfrc_applied[self._disc_b]
        """The disc's applied wrench, world frame (a view of ``xfrc_applied``)."""
        self._mocap = int(m.body_mocapid[m.body(names.PROXY_BODY).id])
        self._mocap_pos, self._mocap_quat = d.mocap_pos[self._mocap], d.mocap_quat[self._mocap]
        self._plane_key: tuple | None = None  # (vertex, on_surface) the proxy plane sits at
        self._spin_smoothing = float(cfg.spin_smoothing_rad_s)
        self.contact = TangentPlaneContact(scene.to_world_m(scene.mesh_mm.vertices), scene.world_normals())
        self.plane = self.contact.plane_at(np.asarray(scene.config.apex_m))
        mujoco.mj_kinematics(m, d)
        r_sp = d.xmat[self._spindle_b].reshape(3, 3)
        edge = r_sp.T @ (d.site_xpos[self._tcp] - d.xpos[self._disc_b])
        axis = m.jnt_axis[m.joint(names.SPINDLE_JOINT).id]
        basis = friction_basis(edge, axis)  # (3, 2), spindle frame
        # xfrc = K @ vec(R_spindle) per newton: force_i = sum_j R_ij f_j, moment likewise
        self._friction = np.zeros((6, 9))
        for i in range(3):
            self._friction[i, 3 * i : 3 * i + 3] = basis[:, 0]
            self._friction[3 + i, 3 * i : 3 * i + 3] = basis[:, 1]
        self.friction_per_newton = self._friction @ self._xmat_spindle
        """World wrench on the disc per newton of friction, (6,), updated with the proxy plane."""
        self.friction_consts = np.array([self.mu, self._spin_smoothing])
        """What ``friction_wrench`` reads: mu, smoothing speed [rad/s]."""
        self.steps_since_refresh = 0
        """Control periods since the proxy plane last followed the tool."""
        self.refresh_steps = cfg.refresh_steps
        """Control periods between proxy-plane updates."""

    @property
    def time_s(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    def backend(self, removal: StepObserver | None = None) -> PlantBackend:
        """Return the plant behind the hardware boundary (its motors and sensors as slots).

        Args:
            removal: Observes every control period (removal in the loop); None for none.
        """
        return PlantBackend(self, removal)

    @property
    def stroke_m(self) -> float:
        """Carriage position on the compliant axis, 0 = retracted [m]."""
        return float(self.qpos[self._stroke_q])

    @property
    def spindle_rad_s(self) -> float:
        """Disc speed about the spindle axis [rad/s]."""
        return float(self.data.qvel[self._spin_v])

    @property
    def contact_force_n(self) -> float:
        """Normal force of the simulated disc-surface contact [N] (touch sensor)."""
        return float(self._touch[0])

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since the last reset (instability, contact overflow...)."""
        return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(self.data.warning) if w.number}

    def reset(self, q_arm: np.ndarray, stroke_m: float | None = None, spindle_rad_s: float = 0.0) -> None:
        """Put the plant at rest in a configuration.

        Args:
            q_arm: Arm joint angles [rad], (6,).
            stroke_m: Carriage position [m]; None puts it at the extended end stop.
            spindle_rad_s: Initial disc speed [rad/s].
        """
        q = np.asarray(q_arm, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ConfigError(f"q_arm must be 6 finite joint angles [rad], got shape {q.shape}")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._plane_key = None  # the reset put the mocap plane back at its model pose
        self.q_arm[:] = q
        lo, hi = self.stroke_range_m
        self.qpos[self._stroke_q] = hi if stroke_m is None else check_range("stroke_m", stroke_m, lo, hi, "m")
        d.qvel[self._spin_v] = spindle_rad_s
        mujoco.mj_kinematics(m, d)
        self.refresh_plane()
        mujoco.mj_forward(m, d)
        self.steps_since_refresh = 0

    def step(self, arm_torque: np.ndarray, actuator_force_n: float, spindle_torque_nm: float) -> None:
        """Apply the commands and advance one control period (``dt``: ``substeps`` MuJoCo steps).

        Args:
            arm_torque: Joint torques [N m], (6,); MuJoCo clips them to the torque limits.
            actuator_force_n: Force command to the pneumatic valve [N] (lagged in the model).
            spindle_torque_nm: Spindle motor torque [N m].
        """
        ctrl = self._ctrl
        self._arm_ctrl[:] = arm_torque
        ctrl[self._fca_u] = actuator_force_n
        ctrl[self._spin_u] = spindle_torque_nm
        self.advance()

    def advance(self) -> None:
        """Advance one control period under the commands already in ``ctrl``.

        The disc's friction wrench is set from the last step's touch force and the disc
        speed, then MuJoCo steps ``substeps`` times; the proxy plane follows the tool every
        ``refresh_steps`` calls.
        """
        touch, spin = self._touch.item(), self.qvel.item(self._spin_v)
        friction_wrench(touch, spin, self.friction_consts, self.friction_per_newton, self.xfrc_disc)
        mujoco.mj_step(self.model, self.data, self.substeps)
        self.steps_since_refresh += 1
        if self.steps_since_refresh >= self.refresh_steps:
            self.steps_since_refresh = 0
            self.refresh_plane()

    def refresh_plane(self) -> None:
        """Move the proxy plane to the tangent plane under the pressed rim; update the friction axes.

        The mocap pose is rewritten only when the plane's vertex (or its on/off-surface state)
        changed: the same vertex gives the same plane.
        """
        plane = self.contact.plane_at(self.tcp_pos)
        self.plane = plane
        key = (plane.vertex, plane.on_surface)
        if key != self._plane_key:
            self._plane_key = key
            origin = plane.origin_m if plane.on_surface else plane.origin_m - _FAR_M * plane.normal
            self._mocap_pos[:] = origin
            self._mocap_quat[:] = plane_quat(plane.normal)
        # friction wrench per newton in world axes; the tool turns little in one refresh period
        np.matmul(self._friction, self._xmat_spindle, out=self.friction_per_newton)
