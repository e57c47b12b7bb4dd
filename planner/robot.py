"""The robot: immutable parameters and an IK mode, with the kinematics and dynamics on them.

A facade: every method passes the parameters and mode to the functions of
:mod:`planner.kinematics` and :mod:`planner.dynamics`, which never see a ``Robot``.
"""

from __future__ import annotations

import numpy as np

from planner.dynamics import DynamicTerms, dynamic_terms, inverse_dynamics, mass_matrix
from planner.errors import ParameterError, UnreachablePoseError
from planner.kinematics import forward
from planner.kinematics.geometry import geometry_of
from planner.kinematics.inverse import (
    InverseKinematicsSolution,
    Mode,
    check_mode,
    motor_positions,
    solve_inverse_kinematics,
)
from planner.kinematics.jacobian import SingularityMeasures, motor_jacobian, singularity_measures
from planner.kinematics.motion import motor_state
from planner.kinematics.once import PoseKinematics, motor_state_of, pose_kinematics, singularity_of
from planner.model.params import JointOrder, RobotParams
from planner.model.payload import Payload
from planner.model.pose import Pose
from planner.model.units import with_hints

__all__ = ["Robot"]


class Robot:
    """A planarly actuated parallel robot.

    Parameters
    ----------
    params : RobotParams, optional
        Physical parameters; the paper's prototype when omitted.
    mode : tuple of 3 int, optional
        Default inverse-kinematics branch per link, +1 or -1 (see
        :mod:`planner.kinematics.inverse`); ``(1, 1, 1)`` is the working mode of
        the paper's robot.

    Examples
    --------
    >>> robot = Robot.paper()
    >>> motors = robot.inverse_kinematics(robot.home_pose())
    >>> motors.shape
    (3, 2)
    """

    def __init__(self, params: RobotParams | None = None, mode: Mode = (1, 1, 1)) -> None:
        if params is None:
            params = RobotParams()
        if not isinstance(params, RobotParams):
            raise ParameterError("params", f"must be a RobotParams, got {type(params).__name__}")
        self._params = params
        self._mode = check_mode(mode)
        self._mode_tuple: Mode = tuple(int(v) for v in self._mode)  # type: ignore[assignment]
        self._geom = geometry_of(params)

    @classmethod
    def paper(cls, variant: str | JointOrder = "revolute_at_motor", **overrides: object) -> Robot:
        """The paper's prototype, in either joint order.

        Parameters
        ----------
        variant : {"revolute_at_motor", "spherical_at_motor"}
            Joint order: the built robot (revolute joint at the motor) or the
            paper's second variant (spherical joint at the motor).
        **overrides
            Any :class:`RobotParams` field to change.
        """
        try:
            order = JointOrder(variant)
        except ValueError:
            raise ParameterError(
                "variant", f"must be one of {[o.value for o in JointOrder]}, got {variant!r}"
            ) from None
        return cls(RobotParams(joint_order=order, **overrides))  # type: ignore[arg-type]

    @property
    def params(self) -> RobotParams:
        """The robot's immutable parameters."""
        return self._params

    @property
    def mode(self) -> Mode:
        """Default IK branch per link."""
        return self._mode_tuple

    @property
    def payload(self) -> Payload | None:
        """What the platform carries (``params.payload``); None for nothing."""
        return self._params.payload

    def with_payload(self, payload: Payload | None) -> Robot:
        """The same robot carrying ``payload`` instead of what it carries now.

        Parameters
        ----------
        payload : Payload or None
            The payload, fixed to the platform; None for an empty platform.

        Returns
        -------
        Robot
            A new robot with the same IK mode. When ``payload`` equals the
            current one (None for None), its ``params`` is this robot's own
            object, so an empty robot's ``with_payload(None)`` is today's robot
            exactly, dynamics included.

        Raises
        ------
        ParameterError
            ``payload`` is neither a :class:`Payload` nor None.
        """
        if payload is not None and not isinstance(payload, Payload):
            raise ParameterError(
                "payload", f"must be a Payload or None, got {type(payload).__name__}"
            )
        if payload == self._params.payload:
            return Robot(self._params, self._mode_tuple)
        return Robot(self._params.replace(payload=payload), self._mode_tuple)

    def home_pose(self) -> Pose:
        """Platform level, K* above the table centre, links at ``home_elevation``."""
        return Pose(np.array([0.0, 0.0, self._params.home_height]), np.eye(3))

    def __repr__(self) -> str:
        carried = "" if self.payload is None else f", payload={self.payload!r}"
        return f"Robot({self._params.joint_order.value}, mode={self.mode}{carried})"

    # Inverse kinematics ---------------------------------------------------

    def solve_inverse(self, pose: Pose, mode: Mode | None = None) -> InverseKinematicsSolution:
        """Inverse kinematics with every derived quantity and constraint margin.

        Never raises for unreachable poses: inspect ``reachable`` and
        ``failures()``.

        Parameters
        ----------
        pose : Pose
            Single or batched pose.
        mode : tuple of 3 int, optional
            IK branch per link; the robot's default mode when omitted.
        """
        m = self._mode if mode is None else check_mode(mode)
        return solve_inverse_kinematics(self._geom, _as_pose(pose), m)

    def inverse_kinematics(
        self, pose: Pose, mode: Mode | None = None, check: bool = True
    ) -> np.ndarray:
        """Motor centres in the table plane for a pose, closed form (eqs. 1-6).

        Parameters
        ----------
        pose : Pose
            Single or batched pose.
        mode : tuple of 3 int, optional
            IK branch per link.
        check : bool
            Raise for poses outside the work volume (default). With ``False``,
            rows of links whose height is unreachable are NaN and the other
            constraints are not checked.

        Returns
        -------
        ndarray, shape (3, 2) or (N, 3, 2)
            Motor centres ``(x, y)`` in N, m.

        Raises
        ------
        UnreachablePoseError
            Naming, for every failed pose, the link, the constraint and the margin,
            and the likely mistake where a pose looks mistyped (millimetres for
            metres, a scalar-first quaternion: :func:`planner.model.units.with_hints`).
        """
        m = self._mode if mode is None else check_mode(mode)
        pose = _as_pose(pose)
        try:
            return motor_positions(self._geom, pose, m, check)
        except UnreachablePoseError as exc:
            raise with_hints(exc, pose, self._params) from None

    def link_elevations(self, pose: Pose, mode: Mode | None = None) -> np.ndarray:
        """Link elevations (rad), shape (3,) or (N, 3); see ``InverseKinematicsSolution``."""
        return self.solve_inverse(pose, mode).elevations

    # Jacobians and singularities -----------------------------------------

    def jacobian(self, pose: Pose, mode: Mode | None = None) -> np.ndarray:
        """Motor-velocity Jacobian ``b_dot = J @ (v, omega)``, shape (6, 6) or (N, 6, 6).

        Twist ``(v, omega)``: velocity of K* and angular velocity of K, in N.
        Rows ``(b0x, b0y, b1x, b1y, b2x, b2y)``.
        """
        pose = _as_pose(pose)
        return motor_jacobian(self._geom, pose, self.solve_inverse(pose, mode))

    def motor_velocities(
        self, pose: Pose, twist: np.ndarray, mode: Mode | None = None
    ) -> np.ndarray:
        """Motor velocities for a platform twist.

        Parameters
        ----------
        pose : Pose
        twist : ndarray, shape (6,) or (N, 6)
            ``(v, omega)`` in N, m/s and rad/s.

        Returns
        -------
        ndarray, shape (3, 2) or (N, 3, 2), m/s
        """
        jac = self.jacobian(pose, mode)
        xi = np.asarray(twist, dtype=float)
        out = np.einsum("...ij,...j->...i", jac, xi)
        return out.reshape((*out.shape[:-1], 3, 2))

    def singularity(self, pose: Pose, mode: Mode | None = None) -> SingularityMeasures:
        """Inverse and direct singularity measures (see :mod:`planner.kinematics.jacobian`)."""
        pose = _as_pose(pose)
        return singularity_measures(
            self._geom, pose, self.solve_inverse(pose, mode), self._params.platform_radius
        )

    def motor_state(
        self, pose: Pose, twist: np.ndarray, accel: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Motor centres (m), velocities (m/s), accelerations (m/s^2), each (N, 3, 2).

        For a batch of N poses with twists and accelerations (N, 6) in N; see
        :func:`planner.kinematics.motion.motor_state` (``UnreachablePoseError``
        where a pose is outside the work volume).
        """
        return motor_state(self._params, self.mode, _as_pose(pose), twist, accel)

    # The same, from kinematics solved once ------------------------------

    def pose_kinematics(self, pose: Pose) -> PoseKinematics:
        """Inverse kinematics and Jacobian of a batch of poses, once, for the ``*_of`` methods.

        Never raises for unreachable poses (see ``ik.reachable``).
        """
        return pose_kinematics(self._geom, _as_pose(pose), self._mode)

    def motor_state_of(
        self, kin: PoseKinematics, twist: np.ndarray, accel: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`motor_state` of the poses of ``kin`` (:meth:`pose_kinematics`), each (N, 3, 2).

        Solves only the kinematics a step ahead and behind along the twist
        (the Jacobian's rate); ``UnreachablePoseError`` as :meth:`motor_state`.
        """
        return motor_state_of(self._geom, self._mode, kin, twist, accel)

    def singularity_of(self, kin: PoseKinematics) -> SingularityMeasures:
        """:meth:`singularity` of the poses of ``kin`` (:meth:`pose_kinematics`), batched."""
        return singularity_of(kin, self._params.platform_radius)

    # Dynamics ------------------------------------------------------------

    def inverse_dynamics(self, pose: Pose, twist: np.ndarray, accel: np.ndarray) -> np.ndarray:
        """Motor forces for a platform motion (Kane's method, eqs. 19-61).

        Parameters
        ----------
        pose : Pose
            Single or batched pose.
        twist : ndarray, shape (6,) or (N, 6)
            ``(v, omega)``: velocity of K* and angular velocity of K, in N.
        accel : ndarray, shape (6,) or (N, 6)
            ``(a, alpha)``: acceleration of K* and angular acceleration of K, in N.

        Returns
        -------
        ndarray, shape (3, 2) or (N, 3, 2)
            Force on each motor along x and y of N, N (friction included).
        """
        return inverse_dynamics(self._params, self.mode, pose, twist, accel)

    def dynamic_terms(self, pose: Pose, twist: np.ndarray | None = None) -> DynamicTerms:
        """Mass matrix, Coriolis and gravity terms and J, in platform-twist coordinates.

        See :func:`planner.dynamics.dynamic_terms`: ``J^T f = M u_dot + c + g``.
        """
        return dynamic_terms(self._params, self.mode, pose, twist)

    def mass_matrix(self, pose: Pose) -> np.ndarray:
        """Mass matrix in platform-twist coordinates, shape (6, 6) or (N, 6, 6)."""
        return mass_matrix(self._params, self.mode, pose)

    # Forward kinematics ---------------------------------------------------

    def forward_kinematics(self, motors: np.ndarray) -> list[Pose]:
        """Every real assembly mode for given motor centres.

        Parameters
        ----------
        motors : array_like, shape (3, 2)
            Motor centres in N, m.

        Returns
        -------
        list of Pose
            Platform above the table first (by decreasing height of K*), then the
            mirror solutions below it. Empty when the links cannot close.

        Raises
        ------
        DegenerateMotorsError
            Non-finite input, coincident motors, or a wrong shape.
        """
        return forward.all_assemblies(self._params, motors)

    def track_forward_kinematics(self, motors: np.ndarray, previous: Pose) -> Pose:
        """The assembly mode continuous with ``previous`` (Newton from it).

        Parameters
        ----------
        motors : array_like, shape (3, 2)
            Motor centres in N, m.
        previous : Pose
            Pose at the previous instant, close to the answer.

        Raises
        ------
        ForwardKinematicsError
            Newton did not converge (the motors jumped, or a singularity is near).
        """
        return forward.track(self._params, motors, previous)


def _as_pose(pose: object) -> Pose:
    if not isinstance(pose, Pose):
        raise TypeError(f"expected a Pose, got {type(pose).__name__}")
    return pose
