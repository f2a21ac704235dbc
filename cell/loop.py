"""The cell's control loop at 500 Hz: joint tracking, force loop and spindle loop through the hardware boundary."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from cell import fast_cycle, names
from cell.hardware.interface import HardwareBackend
from cell.hardware.plant_backend import CONFIGURATION, TCP_POSITION, PlantBackend
from cell.plant import CellPlant
from cell.removal_hook import RemovalInLoop
from controllers.force_control import ForceController, ForceGains
from controllers.joint_control import JointController, JointGains
from controllers.robot_model import RobotModel, controller_model
from controllers.safety import SetpointLimits, check_joint_speeds
from controllers.spindle import SpindleController, SpindleGains
from models.errors import ConfigError


def joint_reference(times_s: np.ndarray, q_knots: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample a clamped cubic spline through joint knots at the control period.

    Args:
        times_s: Knot times, increasing [s], (K,).
        q_knots: Arm angles at the knots [rad], (K, 6).
        dt: Control period [s].

    Returns:
        References q [rad] and dq/dt [rad/s], each (N, 6), from times_s[0] to times_s[-1].
    """
    t = np.asarray(times_s, dtype=float)
    q = np.asarray(q_knots, dtype=float)
    if t.ndim != 1 or q.shape != (t.size, 6) or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ConfigError(f"need increasing times (K,) and knots (K, 6), got {t.shape} and {q.shape}")
    spline = CubicSpline(t, q, bc_type="clamped")
    ts = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return spline(ts), spline(ts, 1)


def tool_pose_on_surface(plant: CellPlant, point_m: np.ndarray, feed_dir: np.ndarray) -> tuple:
    """Tool pose pressing at the surface point nearest ``point_m``, feeding along ``feed_dir``.

    Args:
        plant: The plant (its tangent-plane index of the surface).
        point_m: Point near the surface [m], (3,).
        feed_dir: Desired feed direction, projected on the tangent plane, (3,).

    Returns:
        Tool rotation (3, 3) (z = -normal, x = feed), surface point [m] (3,), normal (3,).
    """
    plane = plant.contact.plane_at(point_m)
    n = plane.normal
    p = np.asarray(point_m, dtype=float)
    p = p - ((p - plane.origin_m) @ n) * n
    x = np.asarray(feed_dir, dtype=float) - (np.asarray(feed_dir, dtype=float) @ n) * n
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(-n, x), -n]), p, n


def sweep_reference(
    plant: CellPlant,
    robot: RobotModel,
    start_m: np.ndarray,
    feed_dir: np.ndarray,
    length_m: float,
    speed_m_s: float,
    force_n: float,
    q_arm0: np.ndarray,
    approach_s: float = 0.6,
    dwell_s: float = 0.4,
    ramp_s: float = 0.2,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Joint reference for touch-down, dwell and one straight line over the surface.

    The tool starts 3 mm above the surface with the carriage at its extended stop, comes down
    in ``approach_s`` until the carriage would sit at mid-stroke with the pad pressed by
    F / k_pad, dwells, then follows the surface (tangent plane of the nearest vertex every
    2 mm, IK at each knot, clamped cubic spline) at ``speed_m_s`` with ``ramp_s`` ramps.

    Args:
        plant: The plant.
        robot: Controller model (for IK).
        start_m: Start point near the surface [m], (3,).
        feed_dir: Feed direction, (3,).
        length_m: Line length along the surface [m].
        speed_m_s: Feed speed [m/s].
        force_n: Force the pressed pose is planned for [N].
        q_arm0: Initial guess of the arm angles [rad], (6,).
        approach_s: Duration of the touch-down motion [s].
        dwell_s: Time held in contact before the line [s].
        ramp_s: Acceleration and deceleration time of the line [s].

    Returns:
        q_ref (N, 6) [rad], v_ref (N, 6) [rad/s], the arm angles to reset the plant to, and
        the index of the first step of the line.
    """
    lo, hi = plant.stroke_range_m
    mid = 0.5 * (lo + hi)
    press = force_n / plant.scene.config.pad_stiffness_n_m
    rot, p, n = tool_pose_on_surface(plant, start_m, feed_dir)
    qa = robot.inverse_kinematics(rot, p + 0.003 * n, q_arm0, hi)
    qb = robot.inverse_kinematics(rot, p - press * n, qa, mid)
    total = length_m / speed_m_s + ramp_s
    tk = np.linspace(0.0, total, max(3, int(np.ceil(length_m / 0.002)) + 1))
    v = speed_m_s
    s = np.where(
        tk < ramp_s,
        0.5 * v * tk**2 / ramp_s,
        np.where(tk > total - ramp_s, length_m - 0.5 * v * (total - tk) ** 2 / ramp_s, v * (tk - 0.5 * ramp_s)),
    )
    knots, q, point, direction = [], qb, p, rot[:, 0]
    for ds in np.diff(s, prepend=0.0):
        rot, point, n = tool_pose_on_surface(plant, point + ds * direction, direction)
        direction = rot[:, 0]
        q = robot.inverse_kinematics(rot, point - press * n, q, mid)
        knots.append(q)
    dt = plant.dt
    q1, v1 = joint_reference([0.0, approach_s, approach_s + dwell_s], [qa, qb, qb], dt)
    q2, v2 = joint_reference(tk, np.array(knots), dt)
    return np.vstack([q1, q2[1:]]), np.vstack([v1, v2[1:]]), qa, len(q1)


@dataclass(frozen=True)
class LoopLog:
    """Signals of one run, one row per control step.

    Attributes:
        time_s: Simulated time at the end of the step [s].
        force_command_n: Force setpoint: command x scale [N] (0 while released).
        force_measured_n: Gravity-compensated sensor force along the tool axis [N].
        contact_force_n: Simulated normal contact force (touch sensor) [N].
        stroke_m: Carriage position, from the stroke sensor (read at the step's start) [m].
        spindle_rad_s: Disc speed, from the spindle speed sensor [rad/s].
        tcp_m: Tool-frame origin [m], (N, 3).
        q_error_rad: Largest joint tracking error |q_ref - q| [rad].
    """

    time_s: np.ndarray
    force_command_n: np.ndarray
    force_measured_n: np.ndarray
    contact_force_n: np.ndarray
    stroke_m: np.ndarray
    spindle_rad_s: np.ndarray
    tcp_m: np.ndarray
    q_error_rad: np.ndarray


class CellLoop:
    """Runs the controllers against the plant, one control step (2 ms) per backend write.

    The controllers see the cell only through the hardware boundary
    (``cell.hardware.interface.HardwareBackend``): each claims its state and command
    interfaces once (``assign``) from the backend's slot tables (for the MuJoCo plant,
    zero-copy views into its memory), and every step is the ros2_control cycle
    ``read_slots`` - update - ``write_slots``. The loop itself reads its log from the same
    state interfaces; its time stamps are the backend's clock at the start plus ``dt`` per
    write (MuJoCo's own clock, a step-by-step sum, differs from it by that sum's rounding:
    1e-12 s after 11 s).

    Against the simulated plant a step runs compiled (``cell.fast_cycle``): the same
    controllers' laws on the same arrays, MuJoCo stepped from the compiled code, Python only
    for the Pinocchio gravity model and the plane and removal updates when due; the result is
    the Python path's to the last bit. Against any other backend (a hardware link, a dry run's
    emulators), or with ``compiled=False``, each step runs in Python through the boundary:
    the controllers' methods and views fetched once per run, the plant stepping MuJoCo
    ``nstep`` times in one call. Either way the set-point log follows from the run's inputs.
    """

    def __init__(
        self,
        plant: CellPlant | HardwareBackend,
        robot: RobotModel | None = None,
        limits: SetpointLimits | None = None,
        joint_gains: JointGains | None = None,
        force_gains: ForceGains | None = None,
        spindle_gains: SpindleGains | None = None,
        removal: RemovalInLoop | None = None,
        compiled: bool = True,
    ):
        """Wire the controllers to a plant.

        Args:
            plant: The simulated cell (its backend is taken, ``CellPlant.backend``), or a
                backend exporting the cell's torque-level interfaces (whose step observer
                ``removal`` replaces when given).
            robot: Controller model; built from the MJCF when None.
            limits: Set-point limits of every command.
            joint_gains: Joint tracking gains.
            force_gains: Force-loop settings.
            spindle_gains: Spindle-loop gains.
            removal: Removal in the loop, or None for none.
            compiled: Run the steps compiled where the backend is the simulated plant
                (False: through the boundary in Python, as for hardware).
        """
        if isinstance(plant, HardwareBackend):
            hw = plant
            if removal is not None:
                hw.removal = removal
        else:
            hw = plant.backend(removal)
        self.hardware = hw
        """The boundary the controllers talk to."""
        simulated = isinstance(hw, PlantBackend) and isinstance(hw.plant, CellPlant)
        self.compiled = bool(compiled) and simulated and fast_cycle.available()
        """Whether ``run`` steps through the compiled cycle."""
        self.robot = robot or controller_model()
        self.limits = limits or SetpointLimits()
        dt = hw.dt
        if dt is None:
            raise ConfigError(f"CellLoop steps a simulation; backend {hw.name!r} has no control period dt")
        self.joint = JointController(self.robot, joint_gains, dt)
        self.force = ForceController(dt, self.robot.tool, force_gains, self.limits)
        self.spindle = SpindleController(dt, spindle_gains, self.limits)
        state, command = hw.slot_tables()
        for c in (self.joint, self.force, self.spindle):
            c.assign(state.view, command.view)
        view = state.view
        self._log_views = (
            view(*CONFIGURATION[:6]),
            view("disc/contact_force"),
            view("actuator/position"),
            view("spindle/velocity"),
            view(*TCP_POSITION),
        )

    @property
    def removal(self) -> RemovalInLoop | None:
        """Removal in the loop (the backend's step observer), or None."""
        return getattr(self.hardware, "removal", None)

    @removal.setter
    def removal(self, removal: RemovalInLoop | None) -> None:
        self.hardware.removal = removal

    def check_path(self, q_ref: np.ndarray, v_ref: np.ndarray) -> None:
        """Refuse a joint path too fast for the joints or leaving the workspace (SafetyLimitError).

        Every 10th reference (20 ms; under 1 mm of tool travel at the arm's speeds near the
        part) and the last one are checked with the controller's forward kinematics.
        """
        check_joint_speeds(v_ref, self.robot.velocity_limit, names.ARM_JOINTS)
        for q in (*q_ref[::10], q_ref[-1]):
            _, p = self.robot.frame_pose(self.robot.full_q(q, 0.0))
            self.limits.check_pose(p)

    def run(
        self,
        q_ref: np.ndarray,
        v_ref: np.ndarray,
        force_n: float | None = None,
        force_scale: np.ndarray | None = None,
        spindle_scale: np.ndarray | None = None,
    ) -> LoopLog:
        """Track a sampled joint path while the force and spindle loops hold their commands.

        Args:
            q_ref: Arm angle reference per control step [rad], (N, 6).
            v_ref: Arm velocity reference [rad/s], (N, 6).
            force_n: Force command for this run [N] (checked against the safety limits);
                None keeps the force loop's current command.
            force_scale: Share of the force command per step, 0-1, (N,) (ramps on the leads;
                0 retracts the carriage); None applies the whole command throughout.
            spindle_scale: Multiplier of the spindle speed command per step, > 0, (N,) (the
                paper-wear trim along a pass; the trimmed speeds are checked against the
                safety limits); None holds the command set before the run.

        Returns:
            The run's signals.
        """
        q_ref = np.asarray(q_ref, dtype=float)
        v_ref = np.asarray(v_ref, dtype=float)
        if q_ref.ndim != 2 or q_ref.shape[1] != 6 or v_ref.shape != q_ref.shape:
            raise ConfigError(f"q_ref and v_ref must be (N, 6) alike, got {q_ref.shape}, {v_ref.shape}")
        scale = None
        if force_scale is not None:
            arr = np.asarray(force_scale, dtype=float)
            if arr.shape != (len(q_ref),) or not np.all((arr >= 0.0) & (arr <= 1.0)):
                raise ConfigError(f"force_scale must be (N,) = ({len(q_ref)},) values in [0, 1], got {arr.shape}")
            scale = arr
        spin = None
        if spindle_scale is not None:
            arr = np.asarray(spindle_scale, dtype=float)
            if arr.shape != (len(q_ref),) or not np.all(arr > 0.0):
                raise ConfigError(f"spindle_scale must be (N,) = ({len(q_ref)},) values > 0, got {arr.shape}")
            rpm = self.spindle.command_rad_s * 60.0 / (2.0 * np.pi)
            speeds = rpm * arr
            # a trim to an end of the speed range lands on it, not past it by the rpm <-> rad/s rounding
            for end in self.limits.spindle_rpm:
                at = np.abs(speeds - end) <= 1e-9 * end
                speeds[at], arr = end, np.where(at, end / rpm, arr)
            self.limits.check_spindle(float(speeds.max()))
            self.limits.check_spindle(float(speeds.min()))
            spin = arr * self.spindle.command_rad_s
        self.check_path(q_ref, v_ref)
        if force_n is not None:
            self.force.set_force(force_n)
        self.force.scale = 1.0 if scale is None else scale[0]
        hw, force = self.hardware, self.force
        t0 = hw.time_s
        # the compiled cycle knows the removal hook's bookkeeping; any other step observer (a
        # live viewer's tap, a probe) is called every step from Python
        if self.compiled and (self.removal is None or type(self.removal) is RemovalInLoop):
            log, tcp, q_log = fast_cycle.run_compiled(self, q_ref, v_ref, scale, spin)
        else:
            log, tcp, q_log = self._run_python(q_ref, v_ref, scale, spin)
        n = len(q_ref)
        if not (np.all(np.isfinite(log)) and np.all(np.isfinite(q_log))):
            raise FloatingPointError("the simulation produced NaN or inf")
        # the set-point and the clock follow from the run's inputs: the force loop's command
        # does not change within a run, and a simulated backend's clock advances dt per write
        command = force.command_n if force.active else 0.0
        setpoint = command * (np.ones(n) if scale is None else scale)
        time_s = t0 + hw.dt * np.arange(1, n + 1)
        return LoopLog(time_s, setpoint, *log.T, tcp_m=tcp, q_error_rad=np.abs(q_ref - q_log).max(axis=1))

    def _run_python(self, q_ref: np.ndarray, v_ref: np.ndarray, scale, spin) -> tuple:
        """The steps of ``run`` through the boundary in Python: log rows (N, 4), TCP (N, 3), arm angles (N, 6).

        ``scale`` and ``spin`` (force share and spindle speed [rad/s] per step, or None) are read
        as Python floats: a numpy scalar costs more to index than the step's arithmetic.
        """
        hw, force, spindle = self.hardware, self.force, self.spindle
        scale = None if scale is None else scale.tolist()
        spin = None if spin is None else spin.tolist()
        # bound methods and views fetched once; log rows as Python floats (a numpy row costs
        # more to make than the scalar arithmetic of a step)
        read, write = hw.read_slots, hw.write_slots
        joint_control, force_control, spindle_control = self.joint.control, force.control, spindle.control
        q, touch, stroke, speed, tcp_pos = self._log_views
        rows, tcp, q_log = [], [], []
        log_row, log_tcp, log_q = rows.append, tcp.append, q_log.append
        for k in range(len(q_ref)):
            if scale is not None:
                force.scale = scale[k]
            if spin is not None:
                spindle.command_rad_s = spin[k]
            read()
            joint_control(q_ref[k], v_ref[k])
            force_control()
            spindle_control()
            write()
            log_row((force.measured_n, touch.item(), stroke.item(), speed.item()))
            log_tcp(tcp_pos.tolist())
            log_q(q.tolist())
        return np.array(rows).reshape(-1, 4), np.array(tcp).reshape(-1, 3), np.array(q_log).reshape(-1, 6)
