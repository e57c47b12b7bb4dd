"""Compiled fixed-step integration of the robot twin (see :mod:`hw_adapter.sim.twin`).

One call advances the whole robot by ``n`` control periods of ``h`` s: per
period, the six drives' digital position loops compute their forces from the
measured motor state (held constant over the period, as a drive's output is),
then one classical Runge-Kutta step integrates the platform under those forces,
the brake or jam forces of held axes (evaluated at every stage: they are
mechanical, not sampled), friction and gravity.

State ``y`` (13): position of K* in N (3, m), unit quaternion of K in N (4,
scalar last), twist ``(v, omega)`` in N (6, m/s and rad/s). The motor centres
are not integrated: they are the inverse kinematics of the pose, so the loop
never drifts open.

The per-axis tables are float arrays with named columns (``A_*`` for the
mutable axis state, ``G_*`` for the constant gains); the caller owns them and
this module never allocates per step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from planner.dynamics import _kernels as dyn
from planner.dynamics.layout import N_LEG_OUT, N_PLATFORM_OUT
from planner.kinematics import _kernels as kin

# Axis modes ---------------------------------------------------------------
MODE_HELD = 0
"""Unpowered: the brake (static friction on the platen) holds the axis at its anchor."""
MODE_POSITION = 1
"""The position loop follows its target (first-order hold of position and velocity)."""
MODE_FORCE = 2
"""The drive applies its commanded force (clamped at the force limit)."""
MODE_FREE = 3
"""Unpowered and unbraked: only friction acts."""

# Columns of the axis state table (6 rows, one per motor axis) -------------
A_MODE = 0
A_TARGET_P = 1  # m, position target at A_TARGET_T (the reference is its first-order hold)
A_TARGET_V = 2  # m/s, velocity feed-forward (slope of the target)
A_TARGET_T = 3  # s, twin time of the target
A_FORCE_CMD = 4  # N, force-mode command
A_ANCHOR = 5  # m, where the brake or the jam holds the axis
A_BLOCKED = 6  # 1.0 when jammed (held at A_ANCHOR whatever the drive does)
A_INTEGRAL = 7  # m s, integral of the following error
A_FORCE = 8  # N, force the drive applied in the last period
A_SATURATED = 9  # 1.0 when the last period's force was clamped
A_ERROR = 10  # m, following error (reference - measured) at the last period's start
A_REFERENCE = 11  # m, the reference of the last period
A_PEAK_ERROR = 12  # m, largest |following error| since the statistics were reset
A_SATURATED_TIME = 13  # s, time with the force clamped since the reset
A_PEAK_FORCE = 14  # N, largest |force| since the reset
A_WINDOW = 15  # s, time since the reset
A_TARGET_F = 16  # N, force feed-forward at A_TARGET_T (the drive's force offset)
A_TARGET_FDOT = 17  # N/s, its slope (the feed-forward is a first-order hold too)
N_AXIS_COLUMNS = 18

# Columns of the gains table (6 rows) --------------------------------------
G_KP = 0  # N/m
G_KI = 1  # N/(m s)
G_KD = 2  # N s/m
G_FORCE_LIMIT = 3  # N
G_HORIZON = 4  # s, longest extrapolation of a target by its velocity
N_GAIN_COLUMNS = 5

# Twin status codes ---------------------------------------------------------
OK = 0
UNREACHABLE = 1
"""A link cannot reach its platform joint: the robot hit a mechanical limit."""
SINGULAR = 2
"""The mass matrix could not be solved, or a value became non-finite."""


@njit(cache=True)
def _rotation(q, rot):
    """Row-major rotation (9,) of the (normalised here) scalar-last quaternion ``q``."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    x = q[0] / n
    y = q[1] / n
    z = q[2] / n
    w = q[3] / n
    rot[0] = 1 - 2 * (y * y + z * z)
    rot[1] = 2 * (x * y - z * w)
    rot[2] = 2 * (x * z + y * w)
    rot[3] = 2 * (x * y + z * w)
    rot[4] = 1 - 2 * (x * x + z * z)
    rot[5] = 2 * (y * z - x * w)
    rot[6] = 2 * (x * z - y * w)
    rot[7] = 2 * (y * z + x * w)
    rot[8] = 1 - 2 * (x * x + y * y)


@njit(cache=True)
def _motors(y, rot, kin_geom, ik, b):
    """Motor centres ``b`` (6,) of the pose in ``y``; False where a link cannot close."""
    pos = ik.pos
    r3 = ik.rot
    for j in range(3):
        pos[0, j] = y[j]
        for i in range(3):
            r3[0, j, i] = rot[3 * j + i]
    kin.motor_positions(
        pos,
        r3,
        kin_geom.joints_k,
        kin_geom.yaw,
        kin_geom.variant,
        kin_geom.modes,
        kin_geom.link_length,
        ik.motors,
    )
    ok = True
    for i in range(3):
        for a in range(2):
            v = ik.motors[0, i, a]
            b[2 * i + a] = v
            if not math.isfinite(v):
                ok = False
    return ok


@njit(cache=True)
def _derivative(y, loop_force, axes, hold, dyn_model, kin_geom, ws, dy, b, bdot):
    """``dy = f(y)`` under the loop forces; also the motor state ``b``, ``bdot``.

    Returns a status code (``OK``, ``UNREACHABLE`` or ``SINGULAR``).
    """
    rot = ws.rot
    _rotation(y[3:7], rot)
    if not _motors(y, rot, kin_geom, ws.ik, b):
        return UNREACHABLE
    twist = y[7:13]
    dyn._terms_one(
        y[0:3],
        rot,
        twist,
        dyn_model.legs,
        dyn_model.inertial,
        dyn_model.variant,
        ws.leg_out,
        ws.plat_out,
        ws.m,
        ws.c,
        ws.g,
        ws.jac,
    )
    jac = ws.jac
    f = ws.f
    viscous = dyn_model.friction[0]
    coulomb = dyn_model.friction[1]
    k_hold = hold[0]
    c_hold = hold[1]
    for a in range(6):
        s = 0.0
        for j in range(6):
            s += jac[a, j] * twist[j]
        bdot[a] = s
        fa = loop_force[a]
        if axes[a, A_BLOCKED] > 0.5 or int(axes[a, A_MODE]) == MODE_HELD:
            fa += -k_hold * (b[a] - axes[a, A_ANCHOR]) - c_hold * s
        sgn = 0.0
        if s > 0.0:
            sgn = 1.0
        elif s < 0.0:
            sgn = -1.0
        f[a] = fa - viscous * s - coulomb * sgn
    rhs = ws.rhs
    for j in range(6):
        s = -ws.c[j] - ws.g[j]
        for a in range(6):
            s += jac[a, j] * f[a]
        rhs[j] = s
    # M is symmetric, so M^T x = rhs is M x = rhs.
    dyn._solve_transposed(ws.m, rhs, ws.acc)
    for j in range(6):
        if not math.isfinite(ws.acc[j]):
            return SINGULAR
    q = y[3:7]
    wx = twist[3]
    wy = twist[4]
    wz = twist[5]
    dy[0] = twist[0]
    dy[1] = twist[1]
    dy[2] = twist[2]
    # q_dot = (omega, 0) * q / 2, scalar last, omega in N.
    dy[3] = 0.5 * (q[3] * wx + wy * q[2] - wz * q[1])
    dy[4] = 0.5 * (q[3] * wy + wz * q[0] - wx * q[2])
    dy[5] = 0.5 * (q[3] * wz + wx * q[1] - wy * q[0])
    dy[6] = -0.5 * (wx * q[0] + wy * q[1] + wz * q[2])
    for j in range(6):
        dy[7 + j] = ws.acc[j]
    return OK


@njit(cache=True)
def _clamp(u, limit):
    """``(force, saturated)``: ``u`` clamped at ``+-limit``, and 1.0 when it was."""
    if u > limit:
        return limit, 1.0
    if u < -limit:
        return -limit, 1.0
    return u, 0.0


@njit(cache=True)
def _loop_forces(t, h, axes, gains, b, bdot, out):
    """The drives' outputs for the period starting at ``t``, from the measured state."""
    for a in range(6):
        mode = int(axes[a, A_MODE])
        limit = gains[a, G_FORCE_LIMIT]
        force = 0.0
        saturated = 0.0
        if mode == MODE_POSITION:
            tau = t - axes[a, A_TARGET_T]
            horizon = gains[a, G_HORIZON]
            v_ref = axes[a, A_TARGET_V]
            # The feed-forward over this step: its hold at the step's middle.
            f_ff = axes[a, A_TARGET_F] + axes[a, A_TARGET_FDOT] * min(tau + 0.5 * h, horizon)
            if tau > horizon:  # a command too old: the reference stops, and its force
                tau = horizon
                v_ref = 0.0
                f_ff = 0.0
            p_ref = axes[a, A_TARGET_P] + axes[a, A_TARGET_V] * tau
            e = p_ref - b[a]
            u = (
                f_ff
                + gains[a, G_KP] * e
                + gains[a, G_KD] * (v_ref - bdot[a])
                + gains[a, G_KI] * axes[a, A_INTEGRAL]
            )
            force, saturated = _clamp(u, limit)
            if saturated == 0.0:
                axes[a, A_INTEGRAL] += e * h  # conditional integration: no wind-up
            axes[a, A_ERROR] = e
            axes[a, A_REFERENCE] = p_ref
            if abs(e) > axes[a, A_PEAK_ERROR]:
                axes[a, A_PEAK_ERROR] = abs(e)
        elif mode == MODE_FORCE:
            force, saturated = _clamp(axes[a, A_FORCE_CMD], limit)
            axes[a, A_ERROR] = 0.0
            axes[a, A_REFERENCE] = b[a]
        else:
            axes[a, A_ERROR] = 0.0
            axes[a, A_REFERENCE] = b[a]
        out[a] = force
        axes[a, A_FORCE] = force
        axes[a, A_SATURATED] = saturated
        if saturated > 0.5:
            axes[a, A_SATURATED_TIME] += h
        if abs(force) > axes[a, A_PEAK_FORCE]:
            axes[a, A_PEAK_FORCE] = abs(force)
        axes[a, A_WINDOW] += h


@njit(cache=True, nogil=True)  # other threads (the host's loop) run while it integrates
def advance(n, h, t, y, axes, gains, hold, dyn_model, kin_geom, ws, b, bdot):
    """Advance ``n`` periods of ``h`` s from twin time ``t`` (arrays updated in place).

    Parameters
    ----------
    n : int
    h : float
        Control period and integration step, s.
    t : float
        Twin time at the start, s.
    y : (13,) float
        State (see the module docstring); on return, the state after the last
        completed step.
    axes : (6, N_AXIS_COLUMNS) float
        Axis state table.
    gains : (6, N_GAIN_COLUMNS) float
    hold : (2,) float
        Stiffness (N/m) and damping (N s/m) of a brake or a jam.
    dyn_model, kin_geom, ws
        Named tuples of kernel arrays and scratch space (see :mod:`hw_adapter.sim.twin`).
    b, bdot : (6,) float
        Measured motor state at ``t``; on return, after the last completed step.

    Returns
    -------
    (int, int)
        Steps completed and a status code; a step that fails leaves the state as
        it was before that step.
    """
    k1 = ws.k1
    k2 = ws.k2
    k3 = ws.k3
    k4 = ws.k4
    ys = ws.ys
    force = ws.loop_force
    bs = ws.bs
    bds = ws.bds
    for step in range(n):
        _loop_forces(t + step * h, h, axes, gains, b, bdot, force)
        st = _derivative(y, force, axes, hold, dyn_model, kin_geom, ws, k1, bs, bds)
        if st != OK:
            return step, st
        for j in range(13):
            ys[j] = y[j] + 0.5 * h * k1[j]
        st = _derivative(ys, force, axes, hold, dyn_model, kin_geom, ws, k2, bs, bds)
        if st != OK:
            return step, st
        for j in range(13):
            ys[j] = y[j] + 0.5 * h * k2[j]
        st = _derivative(ys, force, axes, hold, dyn_model, kin_geom, ws, k3, bs, bds)
        if st != OK:
            return step, st
        for j in range(13):
            ys[j] = y[j] + h * k3[j]
        st = _derivative(ys, force, axes, hold, dyn_model, kin_geom, ws, k4, bs, bds)
        if st != OK:
            return step, st
        for j in range(13):
            ys[j] = y[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        qn = math.sqrt(ys[3] ** 2 + ys[4] ** 2 + ys[5] ** 2 + ys[6] ** 2)
        for j in range(3, 7):
            ys[j] /= qn
        # The measured motor state after the step (also checks the new pose closes).
        st = _derivative(ys, force, axes, hold, dyn_model, kin_geom, ws, k1, bs, bds)
        if st != OK:
            return step, st
        for j in range(13):
            y[j] = ys[j]
        for a in range(6):
            b[a] = bs[a]
            bdot[a] = bds[a]
    return n, OK


class DynamicModel(NamedTuple):
    """The dynamics kernel's arrays of one robot (see :mod:`planner.dynamics.model`)."""

    legs: np.ndarray
    inertial: np.ndarray
    variant: int
    friction: np.ndarray


class KinematicModel(NamedTuple):
    """The inverse-kinematics kernel's arrays of one robot and its IK branch."""

    joints_k: np.ndarray
    yaw: np.ndarray
    variant: int
    modes: np.ndarray
    link_length: float


class _IkScratch(NamedTuple):
    pos: np.ndarray
    rot: np.ndarray
    motors: np.ndarray


class Workspace(NamedTuple):
    """Scratch arrays of :func:`advance` (one set per twin; nothing allocated per step)."""

    rot: np.ndarray
    leg_out: np.ndarray
    plat_out: np.ndarray
    m: np.ndarray
    c: np.ndarray
    g: np.ndarray
    jac: np.ndarray
    f: np.ndarray
    rhs: np.ndarray
    acc: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    k4: np.ndarray
    ys: np.ndarray
    loop_force: np.ndarray
    bs: np.ndarray
    bds: np.ndarray
    ik: _IkScratch


def make_workspace() -> Workspace:
    """Fresh scratch arrays for :func:`advance`."""
    ik = _IkScratch(
        np.empty((1, 3)),
        np.empty((1, 3, 3)),
        np.empty((1, 3, 2)),
    )
    return Workspace(
        np.empty(9),
        np.empty(N_LEG_OUT),
        np.empty(N_PLATFORM_OUT),
        np.empty((6, 6)),
        np.empty(6),
        np.empty(6),
        np.empty((6, 6)),
        np.empty(6),
        np.empty(6),
        np.empty(6),
        np.empty(13),
        np.empty(13),
        np.empty(13),
        np.empty(13),
        np.empty(13),
        np.empty(6),
        np.empty(6),
        np.empty(6),
        ik,
    )


def entry_point(kernel: Any, args: tuple[object, ...]) -> Callable[..., Any]:
    """The compiled function ``kernel`` runs for arguments of the types of ``args``.

    Calling it skips the dispatcher's typing of every argument (about 10 us for
    :func:`advance`'s two dozen arrays, as much as a step); it must only get
    arguments of those same types (the twin's own arrays, always). The
    dispatcher itself when no compiled version matches (a pure-Python run).
    """
    try:
        sig = tuple(kernel.typeof_pyval(a) for a in args)
        return kernel.overloads[sig].entry_point
    except (AttributeError, KeyError):
        return kernel
