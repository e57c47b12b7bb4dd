"""The moving boundary states of an optimal plan: a start and an end twist, checked.

A twist ``(v, omega)`` (m/s of K*, rad/s of K, both in N) at the start or the
goal pose fixes the velocity part of the optimal-control problem's first or
last node. The problem's state carries the orientation as a rotation vector
``phi`` relative to the start (``R = exp(phi) R_0``), so the angular part of
the node is ``phi_dot = J_l(phi)^-1 omega`` (``J_l`` the left Jacobian of
SO(3); ``phi = 0`` at the start, so there ``phi_dot = omega``).

Before anything is solved, each twist is checked against the limits that hold
at a single state: the motor velocities ``J xi`` against ``limits.velocity``
and the optional platform speeds, with the validator's tolerance (a plan cut
where it cruises at a limit starts the next one). A boundary that breaks one
is refused with
:class:`~planner.errors.InfeasiblePlanError` naming the boundary, the limit,
the motor axis and both values.
"""

from __future__ import annotations

import numpy as np

from planner.errors import Infeasibility, InfeasiblePlanError, PlanningError
from planner.model import so3
from planner.model.labels import motor_axis
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan.validate import TOLERANCES
from planner.robot import Robot

__all__ = [
    "END_TOLERANCE",
    "boundary_state",
    "check_boundary_twist",
    "end_state_gap",
    "largest_motor_speed",
    "twist_or_rest",
]

END_TOLERANCE = 1e-6
"""Largest gap between the motion integrated under the solver's controls and its goal node.

Per state component, in that component's unit (m, rad, m/s, rad/s, m/s^2,
rad/s^2). IPOPT accepts a solution whose dynamics constraints hold to its
constraint tolerance only (and "solved to an acceptable level" to far less);
the motion is integrated from the start under the solved controls, so their
residual shows up as this gap at the end.
"""
_COMPONENTS = tuple((name, "m") for name in ("x", "y", "z")) + tuple(
    (name, "rad") for name in ("phi_x", "phi_y", "phi_z")
)
_ORDERS = (("", ""), ("_dot", "/s"), ("_ddot", "/s^2"))


def end_state_gap(
    integrated: np.ndarray, solved: np.ndarray, tolerance: float = END_TOLERANCE
) -> str | None:
    """Why a solved motion does not end at its goal node, or None where it does.

    Parameters
    ----------
    integrated : ndarray, shape (6 k,)
        The last node of the motion integrated from the start under the
        solver's controls: ``(p, phi, p_dot, phi_dot[, p_ddot, phi_ddot])``.
    solved : ndarray, shape (6 k,)
        The solver's last node (the goal state, fixed by its bounds).
    tolerance : float
        Largest gap per component, in the component's unit.
    """
    gap = np.abs(np.asarray(integrated, dtype=float) - np.asarray(solved, dtype=float))
    i = int(np.argmax(np.where(np.isnan(gap), np.inf, gap)))
    if gap[i] <= tolerance:
        return None
    (name, unit), (order, per) = _COMPONENTS[i % 6], _ORDERS[i // 6]
    return (
        f"the motion integrated under the solver's controls ends {gap[i]:.3g} {unit}{per} "
        f"from the goal state in {name}{order} (tolerance {tolerance:g}): the solver's "
        "dynamics constraints were not met"
    )


def largest_motor_speed(robot: Robot, pose: Pose, twist: np.ndarray) -> float:
    """The largest motor-axis speed ``max |J xi|`` of a twist at a pose, m/s."""
    return float(np.abs(robot.jacobian(pose) @ twist).max())


def twist_or_rest(twist: np.ndarray | None, name: str) -> np.ndarray:
    """A boundary twist as a finite array of shape (6,); zeros for None (at rest).

    Raises
    ------
    PlanningError
        Not six finite numbers.
    """
    if twist is None:
        return np.zeros(6)
    arr = np.asarray(twist, dtype=float)
    if arr.shape != (6,) or not np.all(np.isfinite(arr)):
        raise PlanningError(f"{name} must be six finite numbers (v m/s, omega rad/s), got {twist}")
    return arr


def check_boundary_twist(
    robot: Robot, pose: Pose, twist: np.ndarray, limits: Limits, boundary: str, s: float
) -> None:
    """Refuse a boundary twist that breaks a limit holding at a single state.

    Parameters
    ----------
    robot : Robot
    pose : Pose
        The boundary pose (single).
    twist : ndarray, shape (6,)
        ``(v, omega)`` in N, m/s and rad/s.
    limits : Limits
    boundary : {"start", "end"}
    s : float
        Where the boundary is along the straight path, m (0 at the start).

    Raises
    ------
    InfeasiblePlanError
        A limit exceeded by more than the validator's tolerance
        (:data:`~planner.plan.validate.TOLERANCES`): ``reason.boundary`` the
        end, ``reason.constraint`` the limit (``"velocity"``,
        ``"platform_speed"``, ``"platform_angular_speed"``),
        ``reason.required`` what the twist needs and ``reason.limit`` the limit.
    """
    motor = robot.jacobian(pose) @ twist
    worst = int(np.argmax(np.abs(motor)))
    checks = [("velocity", abs(float(motor[worst])), limits.velocity, motor_axis(worst))]
    if limits.platform_speed is not None:
        speed = float(np.linalg.norm(twist[:3]))
        checks.append(("platform_speed", speed, limits.platform_speed, ""))
    if limits.platform_angular_speed is not None:
        speed = float(np.linalg.norm(twist[3:]))
        checks.append(("platform_angular_speed", speed, limits.platform_angular_speed, ""))
    for constraint, required, limit, axis in checks:
        if required > limit * (1 + TOLERANCES[constraint]):
            time = 0.0 if boundary == "start" else None
            reason = Infeasibility(constraint, s, time, axis, required, limit, None, boundary)
            raise InfeasiblePlanError(reason)


def boundary_state(pose: Pose, twist: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """The problem's node state ``(p, phi, p_dot, phi_dot)`` (12,) of a pose and twist.

    Parameters
    ----------
    pose : Pose
        Single pose.
    twist : ndarray, shape (6,)
        ``(v, omega)`` in N.
    r0 : ndarray, shape (3, 3)
        The start orientation (``phi`` is relative to it).
    """
    phi = so3.log(pose.rotation @ r0.T)
    phi_dot = np.linalg.solve(so3.left_jacobian(phi), twist[3:])
    return np.concatenate([pose.position, phi, twist[:3], phi_dot])
