"""Exception hierarchy of the planner package.

Every failure the planner reports is an instance of :class:`PlanarRobotError`;
the subclasses carry structured fields (which link, which constraint, by how
much) so that callers, the service and the web page can act on them without
parsing messages.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

__all__ = [
    "LIMIT_UNITS",
    "BoundaryStateUnmetError",
    "Constraint",
    "DegenerateMotorsError",
    "ForwardKinematicsError",
    "Infeasibility",
    "InfeasiblePlanError",
    "ParameterError",
    "PathOutsideWorkVolumeError",
    "PlanRejectedError",
    "PlanTooLongError",
    "PlanarRobotError",
    "PlanningError",
    "PoseError",
    "PoseFailure",
    "Rejection",
    "UnreachablePoseError",
    "Violation",
]


class PlanarRobotError(Exception):
    """Base class of every error raised by :mod:`planner`."""


class ParameterError(PlanarRobotError, ValueError):
    """A robot parameter is missing, of the wrong shape, or physically impossible.

    Attributes
    ----------
    name : str
        Name of the offending parameter (the dataclass field).
    """

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"{name}: {message}")
        self.name = name


class PoseError(PlanarRobotError, ValueError):
    """A pose is malformed: wrong shape, not finite, not a rotation."""


class Constraint(StrEnum):
    """The work-volume constraints a pose or a motor placement must satisfy.

    The value is the name used in messages and over the API.
    """

    HEIGHT = "height"
    """Joint height beyond what the link can reach (m)."""
    TABLE = "table"
    """Motor footprint off the table (m)."""
    MOTOR_OVERLAP = "motor_overlap"
    """Two motor footprints overlapping (m)."""
    ELEVATION_LIMIT = "elevation_limit"
    """Link elevation outside its range (rad)."""
    CONE_LIMIT = "cone_limit"
    """Spherical joint beyond its cone half-angle (rad)."""
    PLATFORM_REVOLUTE_LIMIT = "platform_revolute_limit"
    """Platform-side revolute joint outside its range (rad), second joint order only."""
    LINK_INTERFERENCE = "link_interference"
    """Two links closer than the clearance (m)."""
    DIRECT_SINGULARITY = "direct_singularity"
    """Direct-singularity measure below the planner's margin (dimensionless)."""
    INVERSE_SINGULARITY = "inverse_singularity"
    """A link closer to an inverse singularity than the planner's margin (rad)."""

    @property
    def unit(self) -> str:
        """SI unit of the margin of this constraint (``"1"``: dimensionless)."""
        if self is Constraint.DIRECT_SINGULARITY:
            return "1"
        return "rad" if self in _ANGULAR else "m"


_MOTOR = {Constraint.TABLE, Constraint.MOTOR_OVERLAP}
_ANGULAR = {
    Constraint.ELEVATION_LIMIT,
    Constraint.CONE_LIMIT,
    Constraint.PLATFORM_REVOLUTE_LIMIT,
    Constraint.INVERSE_SINGULARITY,
}


@dataclass(frozen=True)
class Violation:
    """One violated constraint.

    Attributes
    ----------
    constraint : Constraint
        Which constraint.
    links : tuple of int
        The link (one index) or the pair of links/motors (two indices), 0-based.
    margin : float
        Signed margin in the constraint's unit (m or rad); negative means violated,
        its magnitude is by how much.
    """

    constraint: Constraint
    links: tuple[int, ...]
    margin: float

    def describe(self) -> str:
        """Human-readable sentence naming the link, the constraint and the amount."""
        noun = "motor" if self.constraint in _MOTOR else "link"
        if len(self.links) == 1:
            who = f"{noun} {self.links[0]}"
        elif len(self.links) == 2:
            who = f"{noun}s {self.links[0]} and {self.links[1]}"
        else:
            who = "platform"
        unit = self.constraint.unit
        amount = self.margin * 1e3 if unit == "m" else self.margin
        shown = {"m": " mm", "rad": " rad", "1": ""}[unit]
        return f"{who}: {self.constraint.value} violated by {-amount:.4g}{shown}"


@dataclass(frozen=True)
class PoseFailure:
    """Why one pose of a batch is unreachable.

    Attributes
    ----------
    index : int
        Index of the pose in the batch (0 for a single pose).
    violations : tuple of Violation
        Every violated constraint, in the order of :class:`Constraint`.
    hint : str
        The likely input mistake behind it (millimetres for metres, a
        scalar-first quaternion: :mod:`planner.model.units`), or ``""``.
    """

    index: int
    violations: tuple[Violation, ...]
    hint: str = ""

    def describe(self, noun: str = "pose") -> str:
        """Sentence naming the pose (a ``noun``: ``"waypoint"``), its violations and the hint."""
        text = f"{noun} {self.index}: " + "; ".join(v.describe() for v in self.violations)
        return f"{text} ({self.hint})" if self.hint else text


class UnreachablePoseError(PlanarRobotError, ValueError):
    """One or more poses cannot be reached by the robot.

    Attributes
    ----------
    failures : tuple of PoseFailure
        One entry per failed pose, in batch order.
    batch_size : int
        Number of poses that were asked for.
    noun : str
        What the poses are to the caller, in the message: ``"pose"``, or
        ``"waypoint"`` for a planner's waypoints.
    """

    def __init__(
        self, failures: tuple[PoseFailure, ...], batch_size: int, noun: str = "pose"
    ) -> None:
        self.failures = failures
        self.batch_size = batch_size
        self.noun = noun
        shown = "; ".join(f.describe(noun) for f in failures[:5])
        more = f" (and {len(failures) - 5} more {noun}s)" if len(failures) > 5 else ""
        head = (
            f"unreachable {noun}"
            if batch_size == 1
            else f"{len(failures)} of {batch_size} {noun}s unreachable"
        )
        super().__init__(f"{head}: {shown}{more}")

    @property
    def failed_indices(self) -> tuple[int, ...]:
        """Indices of the failed poses."""
        return tuple(f.index for f in self.failures)

    @property
    def worst(self) -> Violation:
        """The most violated constraint of the first failed pose."""
        return self.failures[0].violations[0]


class DegenerateMotorsError(PlanarRobotError, ValueError):
    """Motor positions for which forward kinematics is undefined.

    Raised for coincident motors, non-finite input, or motors so far apart that
    the links cannot meet the platform.
    """


class ForwardKinematicsError(PlanarRobotError, RuntimeError):
    """Forward kinematics found no valid assembly, or tracking lost its branch."""


class PlanningError(PlanarRobotError):
    """Base class of the planner's failures to produce a plan."""


class PlanTooLongError(PlanningError, ValueError):
    """A motion would last longer than a plan may (its samples would not fit in memory).

    Raised before anything is sampled: limits far below what the path needs
    (a velocity limit of 1 um/s) give a time law of days, whose samples at
    1 kHz would take gigabytes.

    Attributes
    ----------
    duration : float
        What the motion would last, s.
    max_duration : float
        The longest a plan may last, s.
    rate_hz : float
        The rate its samples would be stored at, Hz.
    """

    def __init__(self, duration: float, max_duration: float, rate_hz: float) -> None:
        self.duration = duration
        self.max_duration = max_duration
        self.rate_hz = rate_hz
        super().__init__(
            f"the plan would last {duration:.4g} s ({duration * rate_hz:.3g} samples at "
            f"{rate_hz:g} Hz), longer than a plan may last ({max_duration:g} s): the limits "
            "are far below what this path needs (raise them), or split the path into "
            "several plans"
        )


class PathOutsideWorkVolumeError(PlanningError, ValueError):
    """A geometric path leaves the work volume or comes too close to a singularity.

    Attributes
    ----------
    s : float
        Path parameter of the worst violation, m.
    waypoint : int
        Index of the waypoint nearest to it.
    violation : Violation
        The constraint, the links and the margin.
    detail : str or None
        What was measured there against which limit, where the margin alone
        does not say it (the singularity margins).
    """

    def __init__(
        self,
        s: float,
        waypoint: int,
        violation: Violation,
        length: float,
        detail: str | None = None,
    ) -> None:
        self.s = s
        self.waypoint = waypoint
        self.violation = violation
        self.detail = detail
        super().__init__(
            f"path leaves the work volume at s = {s:.5g} m of {length:.5g} m "
            f"(nearest waypoint {waypoint}): {violation.describe()}"
            + (f" ({detail})" if detail else "")
        )


LIMIT_UNITS: dict[str, str] = {
    "force": "N",
    "velocity": "m/s",
    "acceleration": "m/s^2",
    "jerk": "m/s^3",
    "platform_speed": "m/s",
    "platform_angular_speed": "rad/s",
    "boundary_speed": "m/s",
}
"""Unit of each limit an :class:`Infeasibility` can name (path speeds in m/s of s)."""


@dataclass(frozen=True)
class Infeasibility:
    """Why no trajectory exists along a path within the limits.

    Attributes
    ----------
    constraint : str
        The binding limit: ``"force"``, ``"velocity"``, ``"boundary_speed"``, ...
    s : float
        Path parameter where it binds, m.
    time : float or None
        Time along the best partial profile, s, when known.
    motor_axis : str
        ``"motor 2 x"``, or ``""`` when not per axis.
    required : float
        What the motion needs there, in the limit's unit.
    limit : float
        The limit, same unit.
    smallest_feasible : float or None
        The smallest value of the limit that would make the request feasible,
        when it can be computed (for example the static force along the path).
    boundary : str
        For ``constraint = "boundary_speed"``: ``"start"`` or ``"end"``, the end
        of the path whose requested speed (``required``) is above the largest
        feasible one (``limit``). For another constraint: the end whose
        requested twist (:func:`~planner.planning.optimal.planner.plan_time_optimal`)
        needs ``required`` of that limit. ``""`` otherwise.
    """

    constraint: str
    s: float
    time: float | None
    motor_axis: str
    required: float
    limit: float
    smallest_feasible: float | None
    boundary: str = ""

    @property
    def unit(self) -> str:
        """Unit of ``required``, ``limit`` and ``smallest_feasible`` (``""`` when unknown)."""
        return LIMIT_UNITS.get(self.constraint, "")

    def describe(self) -> str:
        """Sentence naming the constraint, where, and by how much, with units."""
        where = f" ({self.motor_axis})" if self.motor_axis else ""
        unit = f" {self.unit}" if self.unit else ""
        if self.boundary and self.constraint != "boundary_speed":
            return (
                f"{self.boundary} twist needs {self.required:.5g}{unit}{where}, above the "
                f"{self.constraint} limit {self.limit:.5g}{unit}"
            )
        if self.boundary:
            return (
                f"{self.boundary} speed {self.required:.5g}{unit} is above the largest "
                f"feasible {self.limit:.5g}{unit} at s = {self.s:.5g} m"
            )
        text = (
            f"{self.constraint} limit binds at s = {self.s:.5g} m{where}: "
            f"needs {self.required:.5g}{unit}, limit {self.limit:.5g}{unit}"
        )
        if self.smallest_feasible is not None:
            text += f"; feasible from a limit of {self.smallest_feasible:.5g}{unit}"
        return text


class InfeasiblePlanError(PlanningError, ValueError):
    """No trajectory along the path satisfies the limits.

    Attributes
    ----------
    reason : Infeasibility
        Which constraint binds, where, and by how much.
    """

    def __init__(self, reason: Infeasibility) -> None:
        self.reason = reason
        super().__init__(f"infeasible: {reason.describe()}")


class BoundaryStateUnmetError(PlanningError, ValueError):
    """No optimal motion was found between moving boundary states.

    From a moving start (or to a moving goal) there is no path plan to fall
    back to: the optimal planner refuses rather than return a plan that does
    not start in the given state.

    Attributes
    ----------
    failure : str
        Why the optimal solve gave no plan (IPOPT's status, or the validator's
        rejection of its solution).
    start_twist, end_twist : tuple of 6 float
        The requested boundary twists ``(v, omega)`` in N, m/s and rad/s.
    """

    def __init__(
        self, failure: str, start_twist: tuple[float, ...], end_twist: tuple[float, ...]
    ) -> None:
        self.failure = failure
        self.start_twist = start_twist
        self.end_twist = end_twist
        super().__init__(
            f"no optimal motion between the moving boundary states (start twist "
            f"{[round(v, 6) for v in start_twist]}, end twist {[round(v, 6) for v in end_twist]}):"
            f" {failure}; the start may not be brought to the goal within the limits"
        )


@dataclass(frozen=True)
class Rejection:
    """One reason a plan fails validation.

    Attributes
    ----------
    check : str
        ``"finite"``, ``"time"``, ``"continuity"``, ``"consistency"``,
        ``"force"``, ``"velocity"``, ``"acceleration"``, ``"jerk"``,
        ``"work_volume"``, ``"singularity"``, ``"robot"``, ``"platform_speed"``,
        ``"platform_angular_speed"``, and ``"start"`` / ``"goal"`` (an end of
        the motion away from the requested pose or twist).
    time : float or None
        When, s.
    sample : int or None
        Index of the stored sample, when it is one.
    detail : str
        What is wrong there, with the values.
    ratio : float or None
        For a limit check, the largest value over the limit (1.0 = at the limit).
    axis : str
        For a limit check, where that value is: ``"motor 2 x"`` or
        ``"platform"``; ``""`` otherwise.
    """

    check: str
    time: float | None
    sample: int | None
    detail: str
    ratio: float | None = None
    axis: str = ""

    def describe(self) -> str:
        """Sentence with the check, where and what."""
        where = []
        if self.sample is not None:
            where.append(f"sample {self.sample}")
        if self.time is not None:
            where.append(f"t = {self.time:.6g} s")
        loc = f" at {', '.join(where)}" if where else ""
        return f"{self.check}{loc}: {self.detail}"


class PlanRejectedError(PlanningError, ValueError):
    """A plan failed :func:`planner.plan.validate.validate`.

    Attributes
    ----------
    rejections : tuple of Rejection
        Every reason found (first ones first; at most one per check kind).
    """

    def __init__(self, rejections: tuple[Rejection, ...]) -> None:
        self.rejections = rejections
        shown = "; ".join(r.describe() for r in rejections[:4])
        more = f" (and {len(rejections) - 4} more)" if len(rejections) > 4 else ""
        super().__init__(f"plan rejected: {shown}{more}")
