"""The simulated cell's control cycle compiled: controllers, friction, MuJoCo and removal bookkeeping in one call.

A control step of ``cell.loop.CellLoop`` against the MuJoCo plant is two MuJoCo steps (about
15 us) and, run through the hardware boundary in Python, some 40-50 us of Python around them:
the three controllers, the friction wrench, the removal hook's accumulation, the log. So the
cell ran at a quarter of bare MuJoCo. Here one compiled function (numba) does one whole step:
it runs the controllers' own laws (``controllers.joint_control.pid_torques``,
``controllers.force_control.force_update``, ``controllers.spindle.spindle_torque``), the
plant's ``cell.plant.friction_wrench`` and ``mj_step`` (called from the compiled code through
MuJoCo's C library, the one the ``mujoco`` module has loaded), the removal hook's
``cell.removal_hook.segment_closes``, and writes the log row. They read and write the same
arrays as the Python path: the controllers' state arrays, MjData's memory (the views the
hardware boundary exports), the hook's open segment. What stays in Python per step is the
Pinocchio gravity model of the joint controller (a real controller's model, 1.3 us a call)
and, when due, the plant's tangent-plane refresh (a KD-tree, every 10 steps) and the
removal of a closed segment (models/, every 10-100 steps): the same calls, in the same
order, as the Python path makes.

The compiled function reaches its arrays through a table of their addresses (one int64
array), since numba's cost to unbox an argument (about 0.15 us an array) would otherwise be
most of a step; the caller keeps every array alive while the table is used. Results agree
with the Python path to the last bit (``tests/test_fast_cycle.py``): the same IEEE operations
in the same order, without fast-math.
"""

from __future__ import annotations

import ctypes
import glob
import os
from functools import cache

import mujoco
import numba
import numpy as np
from llvmlite import binding as llvm
from numba import njit, types
from numba.extending import intrinsic

from cell.plant import friction_wrench
from cell.removal_hook import segment_closes
from controllers.force_control import MEASURED, SCALE, force_update
from controllers.joint_control import pid_torques
from controllers.spindle import COMMAND, spindle_torque

# positions in the address table (float64 arrays)
(
    _QARM,
    _DQARM,
    _SENSORS,
    _CTRL,
    _QVEL,
    _XFRC,
    _TCP,
    _ROT,
    _QREF,
    _VREF,
    _FSCALE,
    _SPIN,
    _JINT,
    _JGAIN,
    _FSTATE,
    _FCONST,
    _SSTATE,
    _SCONST,
    _FRIC,
    _FRCONST,
    _SEG,
    _SEGCONST,
    _LOGROW,
    _LOGTCP,
    _LOGQ,
) = range(25)
# positions in the integer table
(
    _N,
    _NSENS,
    _NCTRL,
    _NQVEL,
    _S_FORCE,
    _S_TOUCH,
    _S_STROKE,
    _S_SPEED,
    _U_ARM,
    _U_FORCE,
    _U_SPIN,
    _V_SPIN,
    _SUBSTEPS,
    _MODEL,
    _DATA,
    _HAS_SCALE,
    _HAS_SPIN,
    _HAS_REMOVAL,
) = range(18)


@cache
def _library() -> ctypes.CDLL | None:
    """MuJoCo's C library, the file the ``mujoco`` module links (the same loaded copy), or None."""
    found = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    return ctypes.CDLL(found[0]) if found else None


def available() -> bool:
    """Whether the compiled cycle can run here (MuJoCo's C library found beside the module)."""
    return _library() is not None


@intrinsic
def _f64(typingctx, address):
    """The float64 pointer at an integer address (numba has no public cast for it)."""
    sig = types.CPointer(types.float64)(types.int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.float64)))

    return sig, codegen


def _load_mj_step():
    """MuJoCo's ``mj_step`` for compiled code, linked by name against the loaded C library.

    Linked by symbol rather than through a ctypes pointer, so that the compiled cycle can be
    cached on disk (numba caches no function holding a process's pointers).
    """
    lib = _library()
    if lib is not None:
        llvm.load_library_permanently(lib._name)
    return types.ExternalFunction("mj_step", types.void(types.int64, types.int64))


_mj_step = _load_mj_step()


@njit(cache=True)
def _cycle(k, g, ptr, ints) -> int:
    """One control step k of a run (see the module docstring); 1 when a removal segment closed with it."""
    n = ints[_N]
    qarm = numba.carray(_f64(ptr[_QARM]), 6)
    dqarm = numba.carray(_f64(ptr[_DQARM]), 6)
    sens = numba.carray(_f64(ptr[_SENSORS]), ints[_NSENS])
    ctrl = numba.carray(_f64(ptr[_CTRL]), ints[_NCTRL])
    qvel = numba.carray(_f64(ptr[_QVEL]), ints[_NQVEL])
    rot = numba.carray(_f64(ptr[_ROT]), 9)
    tcp = numba.carray(_f64(ptr[_TCP]), 3)
    q_ref = numba.carray(_f64(ptr[_QREF]), (n, 6))
    v_ref = numba.carray(_f64(ptr[_VREF]), (n, 6))
    fstate = numba.carray(_f64(ptr[_FSTATE]), 6)
    sstate = numba.carray(_f64(ptr[_SSTATE]), 2)
    if ints[_HAS_SCALE]:
        fstate[SCALE] = numba.carray(_f64(ptr[_FSCALE]), n)[k]
    if ints[_HAS_SPIN]:
        sstate[COMMAND] = numba.carray(_f64(ptr[_SPIN]), n)[k]
    # the controllers, in the Python path's order: joints, force, spindle
    u_arm = ints[_U_ARM]
    pid_torques(
        qarm,
        dqarm,
        q_ref[k],
        v_ref[k],
        g,
        numba.carray(_f64(ptr[_JINT]), 6),
        numba.carray(_f64(ptr[_JGAIN]), (5, 6)),
        ctrl[u_arm : u_arm + 6],
    )
    sf, stroke = ints[_S_FORCE], sens[ints[_S_STROKE]]
    fconst = numba.carray(_f64(ptr[_FCONST]), 14)
    ctrl[ints[_U_FORCE]] = force_update(sens[sf], sens[sf + 1], sens[sf + 2], rot[8], stroke, fstate, fconst)
    ctrl[ints[_U_SPIN]] = spindle_torque(sens[ints[_S_SPEED]], sstate, numba.carray(_f64(ptr[_SCONST]), 4))
    # the plant's advance: friction from the last step's touch force, then MuJoCo
    friction_wrench(
        sens[ints[_S_TOUCH]],
        qvel[ints[_V_SPIN]],
        numba.carray(_f64(ptr[_FRCONST]), 2),
        numba.carray(_f64(ptr[_FRIC]), 6),
        numba.carray(_f64(ptr[_XFRC]), 6),
    )
    model, data = ints[_MODEL], ints[_DATA]
    for _ in range(ints[_SUBSTEPS]):
        _mj_step(model, data)
    closed = 0
    if ints[_HAS_REMOVAL]:
        seg = numba.carray(_f64(ptr[_SEG]), 3)
        if segment_closes(sens[ints[_S_TOUCH]], sens[ints[_S_SPEED]], seg, numba.carray(_f64(ptr[_SEGCONST]), 3)):
            closed = 1
    rows = numba.carray(_f64(ptr[_LOGROW]), (n, 4))
    rows[k, 0] = fstate[MEASURED]
    rows[k, 1] = sens[ints[_S_TOUCH]]
    rows[k, 2] = sens[ints[_S_STROKE]]
    rows[k, 3] = sens[ints[_S_SPEED]]
    log_tcp = numba.carray(_f64(ptr[_LOGTCP]), (n, 3))
    log_q = numba.carray(_f64(ptr[_LOGQ]), (n, 6))
    for i in range(3):
        log_tcp[k, i] = tcp[i]
    for i in range(6):
        log_q[k, i] = qarm[i]
    return closed


def _address(a: np.ndarray, length: int) -> int:
    """Address of a C-contiguous float64 array of at least ``length`` values (checked: a wrong table crashes)."""
    if a.dtype != np.float64 or not a.flags.c_contiguous or a.size < length:
        raise ValueError(f"the compiled cycle needs C-contiguous float64 arrays of >= {length} values, got {a.dtype}")
    return int(a.ctypes.data)


def run_compiled(loop, q_ref: np.ndarray, v_ref: np.ndarray, scale: np.ndarray | None, spin: np.ndarray | None):
    """Run a ``CellLoop`` over its references with the compiled cycle.

    Args:
        loop: The loop (its plant backend, controllers and removal hook); its references
            and set-point schedules already checked.
        q_ref: Arm angle references [rad], float64 (N, 6).
        v_ref: Arm rate references [rad/s], float64 (N, 6).
        scale: Force share per step, (N,), or None.
        spin: Spindle speed command per step [rad/s], (N,), or None.

    Returns:
        The log's arrays: rows (N, 4) (measured force, touch force, stroke, disc speed), TCP
        positions (N, 3) and arm angles (N, 6).
    """
    plant = loop.hardware.plant
    removal = loop.hardware.removal
    joint, force, spindle = loop.joint, loop.force, loop.spindle
    n = len(q_ref)
    q_ref = np.ascontiguousarray(q_ref, dtype=float)
    v_ref = np.ascontiguousarray(v_ref, dtype=float)
    scale = None if scale is None else np.ascontiguousarray(scale, dtype=float)
    spin = None if spin is None else np.ascontiguousarray(spin, dtype=float)
    rows, tcp, q_log = np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 6))
    empty = np.zeros(1)
    seg, seg_consts = (removal.segment, removal.segment_consts) if removal is not None else (empty, empty)
    d = plant.data
    sens, ctrl, qvel = plant.sensordata, plant.ctrl, plant.qvel
    arrays = [
        (plant.q_arm, 6),
        (plant.dq_arm, 6),
        (sens, sens.size),
        (ctrl, ctrl.size),
        (qvel, qvel.size),
        (plant.xfrc_disc, 6),
        (plant.tcp_pos, 3),
        (plant.tcp_rot, 9),
        (q_ref, 6 * n),
        (v_ref, 6 * n),
        (empty if scale is None else scale, 1 if scale is None else n),
        (empty if spin is None else spin, 1 if spin is None else n),
        (joint.integral, 6),
        (joint.gains, 30),
        (force.state, 6),
        (force.consts, 14),
        (spindle.state, 2),
        (spindle.consts, 4),
        (plant.friction_per_newton, 6),
        (plant.friction_consts, 2),
        (seg, 3 if removal is not None else 1),
        (seg_consts, 3 if removal is not None else 1),
        (rows, 4 * n),
        (tcp, 3 * n),
        (q_log, 6 * n),
    ]
    ptr = np.array([_address(a, size) for a, size in arrays], dtype=np.int64)
    ints = np.array(
        [
            n,
            sens.size,
            ctrl.size,
            qvel.size,
            plant.sensor_index_force,
            plant.sensor_index_touch,
            plant.sensor_index_stroke,
            plant.sensor_index_spindle,
            plant.ctrl_index_arm,
            plant.ctrl_index_force,
            plant.ctrl_index_spindle,
            plant.spindle_qvel_index,
            plant.substeps,
            plant.model._address,
            d._address,
            scale is not None,
            spin is not None,
            removal is not None,
        ],
        dtype=np.int64,
    )
    gravity, q_model = joint.robot.gravity, joint.configuration
    refresh_every, count = plant.refresh_steps, plant.steps_since_refresh
    cycle = _cycle
    for k in range(n):
        closed = cycle(k, gravity(q_model), ptr, ints)
        count += 1
        if count >= refresh_every:  # the plant's advance: the proxy plane follows the tool
            count = 0
            plant.refresh_plane()
        if closed:  # then the hook's observe: the closed segment is removed at the pose reached
            removal.close_segment(plant)
    plant.steps_since_refresh = count
    return rows, tcp, q_log
