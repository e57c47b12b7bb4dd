"""The minimum-time optimal-control problem of a robot (CasADi ``nlpsol`` + IPOPT).

Decision variables ``w = (T, X, U, F)``: the final time ``T``; at ``N + 1``
nodes the platform state ``x = (p, phi, p_dot, phi_dot)`` (columns of ``X``)
with the orientation as a rotation vector relative to the start
(``R = exp(phi) R_0``); on each of the ``N`` intervals a constant
``u = (p_ddot, phi_ddot)`` (columns of ``U``), so that the state follows
exactly between nodes; at every node the motor forces under the incoming and
the outgoing interval's ``u`` (columns of ``F``, 12 rows). Constraints:

* exact integration of constant ``u`` over each interval;
* at both ends of every interval, Kane's equations with the motor forces as
  unknowns (:mod:`planner.dynamics.casadi_form`), and the optional motor
  acceleration limit;
* at the nodes and at the fractions :data:`INTERIOR` of every interval, the
  motor velocities ``J xi`` (a velocity peaks between nodes: the Jacobian
  turns while ``xi`` grows linearly); with a platform speed limit, the motor
  velocities and the platform speeds at the fractions :data:`SPEED_INTERIOR`;
* at the nodes the smooth work-volume constraints and the inverse-singularity
  margin (:mod:`planner.kinematics.casadi_form`).

``condensed=True`` (:func:`cached_problem`) builds the same problem without
``F``: the forces of the inverse dynamics ``J^-T (M a + c + g) + friction``
are bounded directly as rows. It is measured, not used: IPOPT's linear system
is as large (each force variable's bound becomes an inequality row with its
slack) and it took as many limited-memory iterations
(``benchmarks/bench_condensed.py``, ``docs/planning.md``).

**Limits are bounds, not structure.** Every limit enters as a bound on a
variable (forces, ``T``) or on a constraint (velocities, accelerations,
speeds, the work volume), and the start, the goal and the via points as bounds
on ``X``. So one built problem serves every :class:`Limits`, every move and
every via node: it is keyed by the robot's parameters, the IK mode, ``N``, the
number of via points and which optional limits exist (a ``None`` limit drops
its rows). IPOPT approximates the Hessian of the Lagrangian by its
limited-memory update (:data:`IPOPT_OPTIONS`, its terms as rows of the factored
system); CasADi's exact Hessian, compiled too, took 2.5 times the CPU on 24
moves (``benchmarks/bench_optimal.py --hessians``, ``docs/planning.md``).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from planner.dynamics.casadi_form import casadi_dynamics
from planner.kinematics.casadi_form import casadi_inverse_kinematics, smooth_constraints
from planner.kinematics.inverse import Mode
from planner.model.limits import Limits
from planner.model.params import RobotParams
from planner.planning.optimal.compiled import cached_library, compiled_solver, solver_from

__all__ = [
    "CACHED_PROBLEMS",
    "FORCE_TIGHTENING",
    "INTERIOR",
    "SPEED_INTERIOR",
    "BlockBounds",
    "Bounds",
    "Problem",
    "Structure",
    "cached_problem",
    "smooth_bounds",
    "speed_bounds",
]

FORCE_TIGHTENING = 0.995
"""The force bound the solver sees, as a fraction of the limit (room for rounding)."""
INTERIOR = (0.5,)
"""Fractions of each interval where the motor velocities hold too, besides the nodes
(without a platform speed limit; :data:`SPEED_INTERIOR` with one).

Velocities peak between the nodes (the Jacobian turns while the rates grow
linearly); where one goes over between these points, the planner's velocity
room tightens that interval's bounds (:func:`planner.planning.optimal.room.velocity_room`).
With rows at 1/4, 1/2 and 3/4 instead, warm plans took 1.3-1.8 times the CPU,
to durations equal to 1e-5 (``benchmarks/bench_condensed.py``, ``docs/planning.md``)."""
SPEED_INTERIOR = (0.25, 0.5, 0.75)
"""Fractions of each interval where the motor velocities and the platform speeds hold
when a platform speed limit is set (:data:`INTERIOR` is for problems without one).

With the motor velocities at the middle only, the x benchmark move on 40
intervals and the combined one on 20 under a 0.8 m/s and 6 rad/s platform
speed limit ran out of IPOPT's 300 iterations (optimal with these rows)."""
CACHED_PROBLEMS = 16
"""Problems kept built in a process (by robot, mode, size and structure)."""
RESIDUAL_SCALE = 0.1
"""Kane's residuals (N) are scaled by this for IPOPT."""
FORCE_ROW_SCALE = 0.1
"""The condensed problem's force rows (N) are scaled by this for IPOPT."""
SMOOTHING = 1e-7
"""Weight of the squared control steps in the cost (picks one optimum among equals)."""
_SMALL = 1e-8
_INF = np.inf


def _so3_coefficients(phi: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """Coefficients ``sin t / t``, ``(1 - cos t) / t^2``, ``(t - sin t) / t^3`` and ``[phi]x``.

    Taylor series near ``t = |phi| = 0``.
    """
    t2 = ca.dot(phi, phi)
    small = t2 < _SMALL
    t = ca.sqrt(ca.if_else(small, 1.0, t2))
    a = ca.if_else(small, 1 - t2 / 6 + t2**2 / 120, ca.sin(t) / t)
    b = ca.if_else(small, 0.5 - t2 / 24 + t2**2 / 720, (1 - ca.cos(t)) / t**2)
    c = ca.if_else(small, 1 / 6 - t2 / 120 + t2**2 / 5040, (t - ca.sin(t)) / t**3)
    return a, b, c, ca.skew(phi)  # the symbolic twin of so3.hat


@dataclass(frozen=True)
class Structure:
    """What decides a problem's rows: which optional limits exist.

    Attributes
    ----------
    acceleration, platform_speed, platform_angular_speed : bool
        Whether that limit is set (its rows exist).
    """

    acceleration: bool
    platform_speed: bool
    platform_angular_speed: bool

    @classmethod
    def of(cls, limits: Limits) -> Structure:
        """The structure a set of limits needs."""
        return cls(
            limits.acceleration is not None,
            limits.platform_speed is not None,
            limits.platform_angular_speed is not None,
        )


_dynamics = functools.lru_cache(maxsize=8)(casadi_dynamics)
"""The CasADi dynamics of a robot, built once (every node and velocity function uses them)."""


def _pose_terms(
    params: RobotParams, mode: Mode, x: ca.SX, r0: ca.SX
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """Rotation, angular velocity, mass, bias terms and Jacobian of a symbolic state."""
    dyn = _dynamics(params, tuple(int(v) for v in mode))
    p, phi, dp, dphi = x[0:3], x[3:6], x[6:9], x[9:12]
    a, b, c, k = _so3_coefficients(phi)
    eye = ca.SX.eye(3)
    rot = (eye + a * k + b * (k @ k)) @ r0
    omega = (eye + b * k + c * (k @ k)) @ dphi
    twist = ca.vertcat(dp, omega)
    mass, coriolis, gravity, jac = dyn.terms(p, rot, twist)
    return rot, omega, twist, mass, coriolis + gravity, jac


def _node_function(
    params: RobotParams, mode: Mode, structure: Structure, condensed: bool = False
) -> ca.Function:
    """The per-node constraint function.

    ``node(x, u_in, u_out, f, r0) -> (residuals[12], motor velocity[6],
    [motor accelerations[12]], [speeds], smooth g)``: the state at a node with
    the constant accelerations of the interval ending there (``in``) and of
    the one starting there (``out``), and the motor forces under each
    (``f = (f_in, f_out)``). ``r0`` is the start orientation, row-major (9,).
    """
    x = ca.SX.sym("x", 12)
    u_in = ca.SX.sym("u_in", 6)
    u_out = ca.SX.sym("u_out", 6)
    f = ca.SX.sym("f", 12)
    r0_flat = ca.SX.sym("r0", 9)
    r0 = ca.reshape(r0_flat, 3, 3).T  # row-major input
    dp, dphi = x[6:9], x[9:12]
    rot, omega, twist, mass, bias, jac = _pose_terms(params, mode, x, r0)
    motor_velocity = jac @ twist
    friction = params.friction_viscous * motor_velocity
    if params.friction_coulomb:
        # Smoothed sign for the solver; the validator applies the exact law.
        friction = friction + params.friction_coulomb * ca.tanh(motor_velocity / 1e-4)
    residuals, accelerations = [], []
    rhs = []
    for u, force in ((u_in, f[0:6]), (u_out, f[6:12])):
        xdot = ca.vertcat(dp, dphi, u)
        # omega depends on phi and phi_dot, so its time derivative along the
        # motion is its directional derivative in x along x_dot.
        accel = ca.vertcat(u[0:3], ca.jtimes(omega, x, xdot))
        # Kane's equations with the motor forces as unknowns: J^T (f - friction) = M a + c + g.
        residuals.append(jac.T @ (force - friction) - (mass @ accel + bias))
        rhs.append(mass @ accel + bias)
        accelerations.append(ca.jtimes(motor_velocity, x, xdot))
    if condensed:
        # The inverse dynamics: f = J^-T (M a + c + g) + friction, both sides in one solve.
        solved = ca.solve(jac.T, ca.horzcat(*rhs))
        forces_out = ca.vertcat(solved[:, 0] + friction, solved[:, 1] + friction)
        outputs = [forces_out * FORCE_ROW_SCALE, motor_velocity]
    else:
        outputs = [ca.vertcat(*residuals) * RESIDUAL_SCALE, motor_velocity]
    if structure.acceleration:
        outputs.append(ca.vertcat(*accelerations))
    outputs.append(_speeds(structure, dp, omega))
    legs = casadi_inverse_kinematics(params, x[0:3], rot, mode)
    outputs.append(smooth_constraints(params, legs, rot, Limits())[0])
    inputs = [x, u_in, u_out, r0_flat] if condensed else [x, u_in, u_out, f, r0_flat]
    return ca.Function("node", inputs, outputs)


def _speeds(structure: Structure, dp: ca.SX, omega: ca.SX) -> ca.SX:
    rows = []
    if structure.platform_speed:
        rows.append(ca.dot(dp, dp))
    if structure.platform_angular_speed:
        rows.append(ca.dot(omega, omega))
    return ca.vertcat(*rows) if rows else ca.SX(0, 1)


def _velocity_function(params: RobotParams, mode: Mode, structure: Structure) -> ca.Function:
    """``velocity(x, r0) -> (motor velocity, [speeds])`` of a state (no dynamics)."""
    x = ca.SX.sym("x", 12)
    r0_flat = ca.SX.sym("r0", 9)
    _, omega, twist, _, _, jac = _pose_terms(params, mode, x, ca.reshape(r0_flat, 3, 3).T)
    return ca.Function("velocity", [x, r0_flat], [jac @ twist, _speeds(structure, x[6:9], omega)])


@dataclass(frozen=True)
class Bounds:
    """Inputs of one solve: variable and constraint bounds, parameters, initial point."""

    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    p: np.ndarray


@dataclass(eq=False)
class Problem:
    """A built minimum-time problem on ``n`` intervals (see the module docstring).

    Attributes
    ----------
    source : str or dict
        The compiled library's path, or the NLP (evaluated by CasADi's ``SX``
        virtual machine).
    n : int
    structure : Structure
    n_smooth : int
        Rows of the smooth work-volume constraints per node.
    block_shapes : list of (int, int)
        Shapes of the constraint blocks, in the order of ``g`` (column-major).
    params : RobotParams
    mode : tuple of 3 int
    """

    source: str | dict[str, Any]
    n: int
    structure: Structure
    n_smooth: int
    block_shapes: list[tuple[int, int]]
    params: RobotParams
    mode: tuple[int, ...]
    condensed: bool = False
    _solvers: dict[tuple[tuple[str, object], ...], ca.Function] = field(default_factory=dict)

    @property
    def compiled(self) -> bool:
        """Whether IPOPT evaluates generated, compiled C."""
        return isinstance(self.source, str)

    def solver(self, options: tuple[tuple[str, object], ...] = ()) -> ca.Function:
        """The IPOPT solver with :data:`IPOPT_OPTIONS` updated by ``options`` (kept)."""
        if options not in self._solvers:
            self._solvers[options] = solver_from(self.source, {**IPOPT_OPTIONS, **dict(options)})
        return self._solvers[options]

    @property
    def n_variables(self) -> int:
        """Length of ``w``."""
        forces = 0 if self.condensed else 12 * (self.n + 1)
        return 1 + 12 * (self.n + 1) + 6 * self.n + forces

    def split(self, w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray | None]:
        """``T``, ``X`` (12, n+1), ``U`` (6, n), ``F`` (12, n+1) of a decision vector.

        ``F`` is None in a condensed problem (the forces are rows, not variables).
        """
        n = self.n
        i = 1
        x = w[i : i + 12 * (n + 1)].reshape(n + 1, 12).T
        i += 12 * (n + 1)
        u = w[i : i + 6 * n].reshape(n, 6).T
        i += 6 * n
        if self.condensed:
            return float(w[0]), x, u, None
        f = w[i : i + 12 * (n + 1)].reshape(n + 1, 12).T
        return float(w[0]), x, u, f

    def join(
        self, duration: float, x: np.ndarray, u: np.ndarray, f: np.ndarray | None
    ) -> np.ndarray:
        """Inverse of :meth:`split` (``f`` is ignored by a condensed problem)."""
        parts: list[np.ndarray] = [np.array([duration]), x.T.ravel(), u.T.ravel()]
        if not self.condensed:
            assert f is not None
            parts.append(f.T.ravel())
        return np.concatenate(parts)

    def bounds(
        self,
        limits: Limits,
        start: np.ndarray,
        goal: np.ndarray,
        via: list[tuple[int, np.ndarray]],
        r0: np.ndarray,
        t_ref: float,
        force_scale: np.ndarray | None = None,
        smooth_room: np.ndarray | None = None,
        velocity_scale: np.ndarray | None = None,
    ) -> Bounds:
        """Bounds and parameters of one solve.

        Parameters
        ----------
        limits : Limits
            Must have this problem's :class:`Structure`.
        start, goal : ndarray, shape (12,)
            States at the ends.
        via : list of (int, ndarray (6,))
            Node index and ``(p, phi)`` of each via point.
        r0 : ndarray, shape (3, 3)
            Start orientation.
        t_ref : float
            Reference duration (the path plan's), s: ``T`` is bounded to
            ``[0.05, 2] t_ref`` and the cost is ``T / t_ref``.
        force_scale : ndarray, shape (12, n+1), optional
            Factors (<= 1) on the force bound of each force variable: room
            for a force that peaks between the nodes.
        smooth_room : ndarray, shape (2, n_smooth, n+1), optional
            How far each node's lower (``[0]``) and upper (``[1]``) bound of
            every smooth work-volume row is tightened (>= 0, in the row's
            unit): room for a motion that leaves the work volume between the
            nodes.
        velocity_scale : ndarray, shape (6, n), optional
            Factors (<= 1) on the motor-velocity bound of each axis inside
            each interval (its :data:`INTERIOR` rows) and at its two nodes (a
            node takes the smaller of its two intervals'): room for a velocity
            that peaks between the checked points.
        """
        if Structure.of(limits) != self.structure:
            raise ValueError("the limits do not have this problem's structure")
        n = self.n
        x_lo = np.full((12, n + 1), -_INF)
        x_hi = np.full((12, n + 1), _INF)
        x_lo[:, 0] = x_hi[:, 0] = start
        x_lo[:, n] = x_hi[:, n] = goal
        for k, pose in via:
            x_lo[0:6, k] = x_hi[0:6, k] = pose
        f_max = np.full((12, n + 1), limits.force * FORCE_TIGHTENING)
        if force_scale is not None:
            f_max = f_max * force_scale
        lbx_parts: list[np.ndarray] = [
            np.array([0.05 * t_ref]),
            x_lo.T.ravel(),
            np.full(6 * n, -_INF),
        ]
        ubx_parts: list[np.ndarray] = [
            np.array([2.0 * t_ref]),
            x_hi.T.ravel(),
            np.full(6 * n, _INF),
        ]
        if not self.condensed:
            lbx_parts.append(-f_max.T.ravel())
            ubx_parts.append(f_max.T.ravel())
        lbx, ubx = np.concatenate(lbx_parts), np.concatenate(ubx_parts)
        rows = BlockBounds()
        block, lo, hi = rows.block, rows.lo, rows.hi
        s = self.structure
        speed_hi = speed_bounds(s, limits)
        v = limits.velocity
        block(12, n, 0.0, 0.0)  # integration
        if self.condensed:  # the forces of the inverse dynamics, scaled
            lo.append(-f_max.T.ravel() * FORCE_ROW_SCALE)
            hi.append(f_max.T.ravel() * FORCE_ROW_SCALE)
        else:
            block(12, n + 1, 0.0, 0.0)  # Kane's residuals
        inner_v = np.full((6, n), v)
        node_v = np.full((6, n + 1), v)
        if velocity_scale is not None:
            inner_v = inner_v * velocity_scale
            node_v[:, :-1] = np.minimum(node_v[:, :-1], inner_v)
            node_v[:, 1:] = np.minimum(node_v[:, 1:], inner_v)
        lo.append(-node_v.T.ravel())  # motor velocities at nodes
        hi.append(node_v.T.ravel())
        if s.acceleration:
            assert limits.acceleration is not None
            block(12, n + 1, -limits.acceleration, limits.acceleration)
        if speed_hi:
            block(len(speed_hi), n + 1, -_INF, np.array(speed_hi))
        g_lo, g_hi = smooth_bounds(self.params, self.mode, limits)
        if smooth_room is None:
            block(self.n_smooth, n + 1, g_lo, g_hi)
        else:
            lo.append((g_lo[:, None] + smooth_room[0]).T.ravel())
            hi.append((g_hi[:, None] - smooth_room[1]).T.ravel())
        for _, motors, speed in _interior_rows(bool(speed_hi)):
            if motors:
                lo.append(-inner_v.T.ravel())
                hi.append(inner_v.T.ravel())
            if speed:
                block(len(speed_hi), n, -_INF, np.array(speed_hi))
        p = np.concatenate([r0.ravel(), [t_ref]])
        return Bounds(lbx, ubx, np.concatenate(lo), np.concatenate(hi), p)

    def with_end_velocities(self, bounds: Bounds, start: float, end: float) -> Bounds:
        """``bounds`` with the motor-velocity bound at the first and the last node widened.

        A moving boundary state is fixed, and may sit on the velocity limit
        (a plan cut where it cruises at it, up to rounding): the bound at that
        node becomes at least the state's own largest motor speed, m/s.
        """
        n = self.n
        first = 12 * n + 12 * (n + 1)  # after the integration and Kane's blocks
        assert self.block_shapes[2] == (6, n + 1), "motor velocities are the third block"
        lbg, ubg = bounds.lbg.copy(), bounds.ubg.copy()
        for offset, need in ((first, start), (first + 6 * n, end)):
            ubg[offset : offset + 6] = np.maximum(ubg[offset : offset + 6], need)
            lbg[offset : offset + 6] = np.minimum(lbg[offset : offset + 6], -need)
        return dataclasses.replace(bounds, lbg=lbg, ubg=ubg)


@dataclass
class BlockBounds:
    """Constraint bounds collected block by block, in the order of ``g``.

    A block is ``rows x cols`` constraints (column-major, as ``ca.vec``), each
    column with the same bounds per row.
    """

    lo: list[np.ndarray] = field(default_factory=list)
    hi: list[np.ndarray] = field(default_factory=list)

    def block(
        self, rows: int, cols: int, low: float | np.ndarray, high: float | np.ndarray
    ) -> None:
        """Append a block's bounds (scalars, or one value per row)."""
        low_arr = np.broadcast_to(np.asarray(low, dtype=float).reshape(-1, 1), (rows, cols))
        high_arr = np.broadcast_to(np.asarray(high, dtype=float).reshape(-1, 1), (rows, cols))
        self.lo.append(low_arr.T.ravel())
        self.hi.append(high_arr.T.ravel())


def speed_bounds(structure: Structure, limits: Limits) -> list[float]:
    """Upper bounds of the squared platform speeds a structure has rows for."""
    out = []
    if structure.platform_speed:
        assert limits.platform_speed is not None
        out.append(limits.platform_speed**2)
    if structure.platform_angular_speed:
        assert limits.platform_angular_speed is not None
        out.append(limits.platform_angular_speed**2)
    return out


@functools.lru_cache(maxsize=64)
def smooth_bounds(
    params: RobotParams, mode: tuple[int, ...], limits: Limits
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the smooth work-volume constraints under ``limits`` (margins)."""
    p = ca.SX.sym("p", 3)
    r = ca.SX.sym("r", 3, 3)
    legs = casadi_inverse_kinematics(params, p, r, mode)  # type: ignore[arg-type]
    _, lo, hi = smooth_constraints(params, legs, r, limits)
    return lo, hi


def cached_problem(
    params: RobotParams, mode: Mode, limits: Limits, n: int, condensed: bool = False
) -> Problem:
    """The optimal-control problem of a robot on ``n`` intervals, built once per process.

    Kept in a small cache keyed by the parameter set, the IK mode, ``n`` and
    the :class:`Structure` of ``limits``: the limits' values, the move and the
    via points (their number too) are bounds set per solve
    (:meth:`Problem.bounds`). A problem holds solver state: solve it from one
    thread at a time.

    Parameters
    ----------
    params : RobotParams
    mode : tuple of 3 int
        IK branch per link (``Robot.mode``).
    limits : Limits
        Only which optional limits are set matters here.
    n : int
        Number of control intervals.
    """
    return _build(params, tuple(int(v) for v in mode), Structure.of(limits), n, condensed)


def _interior_rows(speeds: bool) -> list[tuple[float, bool, bool]]:
    """``(fraction, motor velocity rows, speed rows)`` inside every interval, in order."""
    if speeds:
        return [(f, True, True) for f in SPEED_INTERIOR]
    return [(f, True, False) for f in INTERIOR]


def _block_shapes(structure: Structure, n: int, n_smooth: int) -> list[tuple[int, int]]:
    """Shapes of the constraint blocks of ``g``, in order (see :func:`_nlp`)."""
    speeds = int(structure.platform_speed) + int(structure.platform_angular_speed)
    shapes = [(12, n), (12, n + 1), (6, n + 1)]
    if structure.acceleration:
        shapes.append((12, n + 1))
    if speeds:
        shapes.append((speeds, n + 1))
    shapes.append((n_smooth, n + 1))
    for _, motors, speed in _interior_rows(bool(speeds)):
        if motors:
            shapes.append((6, n))
        if speed:
            shapes.append((speeds, n))
    return shapes


@functools.lru_cache(maxsize=CACHED_PROBLEMS)
def _build(
    params: RobotParams, mode: tuple[int, ...], structure: Structure, n: int, condensed: bool
) -> Problem:
    # The interior fractions decide rows too (a benchmark compares others).
    rows = (INTERIOR, SPEED_INTERIOR, "condensed" if condensed else "forces")
    key = repr((params, mode, structure, n, *rows))
    hessian = str(IPOPT_OPTIONS["hessian_approximation"])
    n_smooth = len(smooth_bounds(params, mode, Limits())[0])
    shapes = _block_shapes(structure, n, n_smooth)
    # A library compiled earlier needs none of the expressions (seconds to build).
    source: str | dict[str, Any] | None = cached_library(key, hessian)
    if source is None:
        nlp, built = _nlp(params, mode, structure, n, condensed)
        if built != shapes:  # the layout the bounds and the warm start assume
            raise RuntimeError(f"constraint blocks {built} are not the expected {shapes}")
        source = compiled_solver(nlp, key, hessian)
    return Problem(source, n, structure, n_smooth, shapes, params, mode, condensed)


def _nlp(
    params: RobotParams, mode: tuple[int, ...], structure: Structure, n: int, condensed: bool
) -> tuple[dict[str, Any], list[tuple[int, int]]]:
    """The NLP over ``MX`` (see the module docstring) and the shapes of its blocks."""
    node = _node_function(params, mode, structure, condensed)  # type: ignore[arg-type]
    velocity = _velocity_function(params, mode, structure)  # type: ignore[arg-type]
    big_t = ca.MX.sym("T")
    x = ca.MX.sym("X", 12, n + 1)
    u = ca.MX.sym("U", 6, n)
    forces = ca.MX.sym("F", 12, n + 1)
    r0 = ca.MX.sym("r0", 9)
    t_ref = ca.MX.sym("t_ref")
    w = ca.vertcat(big_t, ca.vec(x), ca.vec(u))
    if not condensed:
        w = ca.vertcat(w, ca.vec(forces))
    h = big_t / n
    blocks: list[ca.MX] = []
    # Exact integration of constant u over each interval.
    blocks.append(
        ca.vertcat(
            x[0:6, 1:] - (x[0:6, :-1] + h * x[6:12, :-1] + 0.5 * h**2 * u),
            x[6:12, 1:] - (x[6:12, :-1] + h * u),
        )
    )
    # The first node has no incoming interval, the last no outgoing one: they
    # repeat their neighbour's (a harmless duplicate).
    u_in = ca.horzcat(u[:, 0], u)
    u_out = ca.horzcat(u, u[:, n - 1])
    node_inputs = [x, u_in, u_out] + ([] if condensed else [forces])
    outs = node.map(n + 1)(*node_inputs, ca.repmat(r0, 1, n + 1))
    blocks += [o for o in outs if o.size1() > 0]
    inner_map = velocity.map(n)
    speeds = structure.platform_speed or structure.platform_angular_speed
    for frac, motors, speed in _interior_rows(speeds):
        tau = frac * h
        inner = ca.vertcat(
            x[0:6, :-1] + tau * x[6:12, :-1] + 0.5 * tau**2 * u, x[6:12, :-1] + tau * u
        )
        mv, sp = inner_map(inner, ca.repmat(r0, 1, n))
        if motors:
            blocks.append(mv)
        if speed:
            blocks.append(sp)
    g = ca.vertcat(*[ca.vec(b) for b in blocks])
    cost = big_t / t_ref + SMOOTHING / n * ca.sumsqr(u[:, 1:] - u[:, :-1])
    nlp = {"x": w, "p": ca.vertcat(r0, t_ref), "f": cost, "g": g}
    return nlp, [(int(b.size1()), int(b.size2())) for b in blocks]


IPOPT_OPTIONS: dict[str, object] = {
    "print_level": 0,
    "sb": "yes",
    "max_iter": 300,
    "tol": 1e-8,
    "acceptable_tol": 1e-6,
    "hessian_approximation": "limited-memory",
    # The limited-memory terms as extra rows of the one factored KKT system instead
    # of Sherman-Morrison back-solves (about 11 per iteration), and MUMPS ordered by
    # AMD: the same iterates for 20 % less CPU on 24 moves, 35-43 % on the three
    # benchmark moves; the jerk problem's too ("IPOPT's linear algebra", docs/planning.md).
    "limited_memory_aug_solver": "extended",
    "mumps_pivot_order": 0,
}
