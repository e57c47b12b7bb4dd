"""The jerk-limited minimum-time optimal-control problem (CasADi ``nlpsol`` + IPOPT).

The sibling of :mod:`planner.planning.optimal.problem` one derivative up.
Decision variables ``w = (T, Y, U, F)``: the final time ``T``; at ``N + 1``
nodes the platform state ``y = (p, phi, p_dot, phi_dot, p_ddot, phi_ddot)``
(columns of ``Y``, the orientation as a rotation vector relative to the start,
``R = exp(phi) R_0``); on each of the ``N`` intervals a constant jerk
``(p_dddot, phi_dddot) = jerk_ref * u`` (columns of ``U``, scaled by the jerk
limit ``jerk_ref``), so that ``p`` and ``phi`` are cubics between nodes
(:class:`planner.plan.jerk_law.JerkMotion`) and the accelerations are
continuous at every node; the motor forces at every check point (columns of
``F``, 6 rows) at the nodes and the fractions :data:`DYNAMIC_INTERIOR` of
every interval. The *check points* are the nodes and the fractions
:data:`INTERIOR` of every interval. Constraints:

* exact integration of the constant jerk over each interval;
* at the nodes and the fractions :data:`DYNAMIC_INTERIOR`, Kane's equations
  with the motor forces as unknowns (:mod:`planner.dynamics.casadi_form`);
* at every check point the motor velocities ``J xi``, the
  optional motor accelerations and platform speeds, and the motor jerk
  ``d^3/dt^3`` of the IK motor positions, ``J xi_ddot + 2 J_dot xi_dot +
  J_ddot xi`` (by forward AD twice, below); at a node the motor jerk under
  the incoming and the outgoing interval's jerk (it steps there);
* at the nodes the smooth work-volume constraints and the inverse-singularity
  margin (:mod:`planner.kinematics.casadi_form`).

**Between check points.** The motor jerk is bounded at the check points by
:data:`JERK_TIGHTENING` of the limit; the room up to the limit covers its
variation between them (the validator re-checks it densely). A motor
velocity ``v`` has ``|v''|`` = the motor jerk ``<= jerk``, so between two check
points ``delta`` apart it can rise above its larger end value by at most
``jerk delta^2 / 8`` (the chord bound): the velocity rows carry exactly that
margin (``delta = T / N`` times the largest gap between check fractions), so
the velocity limit holds in continuous time whenever the jerk limit does.
The force bounds are :data:`~planner.planning.optimal.problem.FORCE_TIGHTENING`
of the limit, as in the jerk-free problem.

Limits are bounds or parameters, not structure: one built problem serves
every :class:`~planner.model.limits.Limits` of one
:class:`~planner.planning.optimal.problem.Structure` (``jerk_ref`` is a
parameter), every move and every via node.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from planner.kinematics.casadi_form import casadi_inverse_kinematics, smooth_constraints
from planner.kinematics.inverse import Mode
from planner.model.limits import Limits
from planner.model.params import RobotParams
from planner.planning.optimal.compiled import compiled_solver, solver_from
from planner.planning.optimal.problem import (
    CACHED_PROBLEMS,
    FORCE_TIGHTENING,
    IPOPT_OPTIONS,
    RESIDUAL_SCALE,
    SMOOTHING,
    BlockBounds,
    Bounds,
    Structure,
    _pose_terms,
    _speeds,
    smooth_bounds,
    speed_bounds,
)

__all__ = [
    "CHECK_GAP",
    "DYNAMIC_INTERIOR",
    "INTERIOR",
    "JERK_TIGHTENING",
    "KINEMATIC_INTERIOR",
    "JerkProblem",
    "cached_jerk_problem",
]

DYNAMIC_INTERIOR = (0.5,)
"""Fractions of each interval with force variables and Kane's equations, besides the nodes."""
KINEMATIC_INTERIOR = (0.25, 0.75)
"""Further fractions where the velocities, accelerations, jerks and speeds are bounded."""
INTERIOR = tuple(sorted(DYNAMIC_INTERIOR + KINEMATIC_INTERIOR))
JERK_TIGHTENING = 0.998
"""The motor-jerk bound at the check points, as a fraction of the limit (room between them)."""
CHECK_GAP = float(np.max(np.diff([0.0, *INTERIOR, 1.0])))
"""Largest gap between neighbouring check points, as a fraction of an interval."""
_INF = np.inf


def _functions(
    params: RobotParams, mode: Mode, structure: Structure
) -> tuple[ca.Function, ca.Function, ca.Function, ca.Function]:
    """The per-point functions of a symbolic state.

    ``kinematic(y, u, r0, jerk_ref) -> (motor velocity[6], [motor
    acceleration[6]], motor jerk / jerk_ref [6], [speeds])``;
    ``dynamic(y, f, r0) -> residuals[6]`` (Kane's equations, scaled);
    ``jerk(y, u, r0, jerk_ref) -> motor jerk / jerk_ref [6]``;
    ``volume(y, r0) -> smooth g``. ``y`` is the 18-state, ``u`` the scaled
    platform jerk, ``f`` the motor forces, ``r0`` the start orientation
    (row-major, (9,)).
    """
    y = ca.SX.sym("y", 18)
    u = ca.SX.sym("u", 6)
    f = ca.SX.sym("f", 6)
    r0_flat = ca.SX.sym("r0", 9)
    jerk_ref = ca.SX.sym("jerk_ref")
    r0 = ca.reshape(r0_flat, 3, 3).T  # row-major input
    x = y[0:12]
    dp, dphi, ddq = y[6:9], y[9:12], y[12:18]
    rot, omega, twist, mass, bias, jac = _pose_terms(params, mode, x, r0)
    xdot = ca.vertcat(dp, dphi, ddq)  # the rate of x = (p, phi, p_dot, phi_dot)
    ydot = ca.vertcat(xdot, jerk_ref * u)
    motor_velocity = jac @ twist
    # omega and the motor velocity depend on x alone: their rates are
    # directional derivatives along x_dot; the motor acceleration depends on
    # y, so the motor jerk is its directional derivative along y_dot.
    accel = ca.vertcat(ddq[0:3], ca.jtimes(omega, x, xdot))
    motor_acceleration = ca.jtimes(motor_velocity, x, xdot)
    motor_jerk = ca.jtimes(motor_acceleration, y, ydot) / jerk_ref
    friction = params.friction_viscous * motor_velocity
    if params.friction_coulomb:
        # Smoothed sign for the solver; the validator applies the exact law.
        friction = friction + params.friction_coulomb * ca.tanh(motor_velocity / 1e-4)
    # Kane's equations with the motor forces as unknowns: J^T (f - friction) = M a + c + g.
    residuals = (jac.T @ (f - friction) - (mass @ accel + bias)) * RESIDUAL_SCALE
    outputs = [motor_velocity]
    if structure.acceleration:
        outputs.append(motor_acceleration)
    outputs += [motor_jerk, _speeds(structure, dp, omega)]
    kinematic = ca.Function("kinematic", [y, u, r0_flat, jerk_ref], outputs)
    dynamic = ca.Function("dynamic", [y, f, r0_flat], [residuals])
    jerk = ca.Function("jerk", [y, u, r0_flat, jerk_ref], [motor_jerk])
    legs = casadi_inverse_kinematics(params, y[0:3], rot, mode)
    volume = ca.Function(
        "volume", [y, r0_flat], [smooth_constraints(params, legs, rot, Limits())[0]]
    )
    return kinematic, dynamic, jerk, volume


def _advance(y: ca.MX, u: ca.MX, tau: ca.MX) -> ca.MX:
    """States ``tau`` after the columns of ``y`` under the constant jerks ``u`` (exact cubics)."""
    q, dq, ddq = y[0:6, :], y[6:12, :], y[12:18, :]
    return ca.vertcat(
        q + tau * dq + tau**2 / 2 * ddq + tau**3 / 6 * u,
        dq + tau * ddq + tau**2 / 2 * u,
        ddq + tau * u,
    )


@dataclass(eq=False)
class JerkProblem:
    """A built jerk-limited minimum-time problem on ``n`` intervals (see the module docstring).

    Attributes
    ----------
    source : str or dict
        The compiled library's path, or the NLP.
    n : int
    structure : Structure
    n_smooth : int
        Rows of the smooth work-volume constraints per node.
    params : RobotParams
    mode : tuple of 3 int
    """

    source: str | dict[str, Any]
    n: int
    structure: Structure
    n_smooth: int
    params: RobotParams
    mode: tuple[int, ...]
    _solvers: dict[tuple[tuple[str, object], ...], ca.Function] = field(default_factory=dict)

    def solver(self, options: tuple[tuple[str, object], ...] = ()) -> ca.Function:
        """The IPOPT solver with the jerk-free problem's options updated by ``options`` (kept)."""
        if options not in self._solvers:
            self._solvers[options] = solver_from(self.source, {**IPOPT_OPTIONS, **dict(options)})
        return self._solvers[options]

    @property
    def points(self) -> int:
        """Points with force variables: the nodes and :data:`DYNAMIC_INTERIOR` of every interval."""
        return self.n + 1 + len(DYNAMIC_INTERIOR) * self.n

    def split(self, w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """``T``, ``Y`` (18, n+1), ``U`` (6, n), ``F`` (6, points) of a decision vector."""
        n = self.n
        i = 1
        y = w[i : i + 18 * (n + 1)].reshape(n + 1, 18).T
        i += 18 * (n + 1)
        u = w[i : i + 6 * n].reshape(n, 6).T
        i += 6 * n
        f = w[i : i + 6 * self.points].reshape(self.points, 6).T
        return float(w[0]), y, u, f

    @staticmethod
    def join(duration: float, y: np.ndarray, u: np.ndarray, f: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`split`."""
        return np.concatenate([[duration], y.T.ravel(), u.T.ravel(), f.T.ravel()])

    def bounds(
        self,
        limits: Limits,
        start: np.ndarray,
        goal: np.ndarray,
        via: list[tuple[int, np.ndarray]],
        r0: np.ndarray,
        t_ref: float,
        t_max: float,
        force_scale: np.ndarray | None = None,
    ) -> Bounds:
        """Bounds and parameters of one solve.

        Parameters
        ----------
        limits : Limits
            With ``jerk`` set, and this problem's :class:`Structure`.
        start, goal : ndarray, shape (18,)
            States at the ends.
        via : list of (int, ndarray (6,))
            Node index and ``(p, phi)`` of each via point.
        r0 : ndarray, shape (3, 3)
            Start orientation.
        t_ref : float
            Reference duration, s: the cost is ``T / t_ref``, and ``T`` is at
            least ``0.05 t_ref``.
        t_max : float
            Upper bound of ``T``, s.
        force_scale : ndarray, shape (6, points), optional
            Factors on the force bounds at each force point (1 by default;
            :func:`~planner.planning.optimal.room.jerk_force_room`).
        """
        if limits.jerk is None:
            raise ValueError("a jerk-limited problem needs limits.jerk")
        if Structure.of(limits) != self.structure:
            raise ValueError("the limits do not have this problem's structure")
        n, points = self.n, self.points
        y_lo = np.full((18, n + 1), -_INF)
        y_hi = np.full((18, n + 1), _INF)
        y_lo[:, 0] = y_hi[:, 0] = start
        y_lo[:, n] = y_hi[:, n] = goal
        for k, pose in via:
            y_lo[0:6, k] = y_hi[0:6, k] = pose
        scale = np.ones((6, points)) if force_scale is None else force_scale
        f_max = limits.force * FORCE_TIGHTENING * scale.T.ravel()
        lbx = np.concatenate([[0.05 * t_ref], y_lo.T.ravel(), np.full(6 * n, -_INF), -f_max])
        ubx = np.concatenate([[t_max], y_hi.T.ravel(), np.full(6 * n, _INF), f_max])
        rows = BlockBounds()
        block, lo, hi = rows.block, rows.lo, rows.hi
        s = self.structure
        speed_hi = speed_bounds(s, limits)
        v, jt = limits.velocity, JERK_TIGHTENING
        block(18, n, 0.0, 0.0)  # integration
        block(6, points, 0.0, 0.0)  # Kane's residuals
        for cols in (n + 1, *([n] * len(INTERIOR))):  # nodes, then each interior fraction
            block(6, cols, -_INF, v)  # motor velocity plus its margin
            block(6, cols, -v, _INF)  # motor velocity minus its margin
            if s.acceleration:
                assert limits.acceleration is not None
                block(6, cols, -limits.acceleration, limits.acceleration)
            block(6, cols, -jt, jt)  # motor jerk (outgoing side at nodes)
            if speed_hi:
                block(len(speed_hi), cols, -_INF, np.array(speed_hi))
        block(6, n, -jt, jt)  # motor jerk at nodes 1..n, incoming side
        g_lo, g_hi = smooth_bounds(self.params, self.mode, limits)
        block(self.n_smooth, n + 1, g_lo, g_hi)
        p = np.concatenate([r0.ravel(), [t_ref, limits.jerk]])
        return Bounds(lbx, ubx, np.concatenate(lo), np.concatenate(hi), p)


def cached_jerk_problem(params: RobotParams, mode: Mode, limits: Limits, n: int) -> JerkProblem:
    """The jerk-limited problem of a robot on ``n`` intervals, built once per process.

    Keyed like :func:`~planner.planning.optimal.problem.cached_problem`: by the
    parameter set, the IK mode, ``n`` and the :class:`Structure` of ``limits``
    (the jerk limit's value is a parameter). Solve a problem from one thread
    at a time.
    """
    return _build(params, tuple(int(v) for v in mode), Structure.of(limits), n)


@functools.cache
def _module_digest() -> str:
    """A digest of the source of this module (the compiled cache's key changes with it)."""
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]


@functools.lru_cache(maxsize=CACHED_PROBLEMS)
def _build(params: RobotParams, mode: tuple[int, ...], structure: Structure, n: int) -> JerkProblem:
    kinematic, dynamic, jerk, volume = _functions(params, mode, structure)  # type: ignore[arg-type]
    big_t = ca.MX.sym("T")
    y = ca.MX.sym("Y", 18, n + 1)
    u = ca.MX.sym("U", 6, n)
    m = n + 1 + len(DYNAMIC_INTERIOR) * n
    forces = ca.MX.sym("F", 6, m)
    r0 = ca.MX.sym("r0", 9)
    t_ref = ca.MX.sym("t_ref")
    jerk_ref = ca.MX.sym("jerk_ref")
    w = ca.vertcat(big_t, ca.vec(y), ca.vec(u), ca.vec(forces))
    h = big_t / n
    # The chord bound of a velocity between check points (see the module docstring).
    margin = jerk_ref * (CHECK_GAP * h) ** 2 / 8
    blocks: list[ca.MX] = [y[:, 1:] - _advance(y[:, :-1], jerk_ref * u, h)]
    # At the nodes the outgoing interval's jerk (the last node repeats the
    # last interval's: a harmless duplicate of its incoming side).
    columns = [(y, ca.horzcat(u, u[:, n - 1]))]
    columns += [(_advance(y[:, :-1], jerk_ref * u, frac * h), u) for frac in INTERIOR]
    dynamic_states = ca.horzcat(y, *[columns[1 + INTERIOR.index(f)][0] for f in DYNAMIC_INTERIOR])
    blocks.append(dynamic.map(m)(dynamic_states, forces, ca.repmat(r0, 1, m)))
    for states, controls in columns:
        cols = states.size2()
        outs = kinematic.map(cols)(
            states, controls, ca.repmat(r0, 1, cols), ca.repmat(jerk_ref, 1, cols)
        )
        blocks += [outs[0] + margin, outs[0] - margin]
        blocks += [o for o in outs[1:] if o.size1() > 0]
    blocks.append(jerk.map(n)(y[:, 1:], u, ca.repmat(r0, 1, n), ca.repmat(jerk_ref, 1, n)))
    smooth = volume.map(n + 1)(y, ca.repmat(r0, 1, n + 1))
    blocks.append(smooth)
    g = ca.vertcat(*[ca.vec(b) for b in blocks])
    cost = big_t / t_ref + SMOOTHING / n * ca.sumsqr(u[:, 1:] - u[:, :-1])
    nlp = {"x": w, "p": ca.vertcat(r0, t_ref, jerk_ref), "f": cost, "g": g}
    key = repr(("jerk", params, mode, structure, n, _module_digest()))
    return JerkProblem(
        compiled_solver(nlp, key, str(IPOPT_OPTIONS["hessian_approximation"])),
        n,
        structure,
        int(smooth.size1()),
        params,
        mode,
    )
