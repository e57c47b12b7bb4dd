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
    "Constraint",
    "DegenerateMotorsError",
    "ForwardKinematicsError",
    "ParameterError",
    "PlanarRobotError",
    "PoseError",
    "PoseFailure",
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

    @property
    def unit(self) -> str:
        """SI unit of the margin of this constraint."""
        return "rad" if self in _ANGULAR else "m"


_MOTOR = {Constraint.TABLE, Constraint.MOTOR_OVERLAP}
_ANGULAR = {Constraint.ELEVATION_LIMIT, Constraint.CONE_LIMIT, Constraint.PLATFORM_REVOLUTE_LIMIT}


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
        who = (
            f"{noun} {self.links[0]}"
            if len(self.links) == 1
            else f"{noun}s {self.links[0]} and {self.links[1]}"
        )
        amount = self.margin * 1e3 if self.constraint.unit == "m" else self.margin
        unit = "mm" if self.constraint.unit == "m" else "rad"
        return f"{who}: {self.constraint.value} violated by {-amount:.4g} {unit}"


@dataclass(frozen=True)
class PoseFailure:
    """Why one pose of a batch is unreachable.

    Attributes
    ----------
    index : int
        Index of the pose in the batch (0 for a single pose).
    violations : tuple of Violation
        Every violated constraint, in the order of :class:`Constraint`.
    """

    index: int
    violations: tuple[Violation, ...]

    def describe(self) -> str:
        """Sentence naming the pose and its worst violation."""
        return f"pose {self.index}: " + "; ".join(v.describe() for v in self.violations)


class UnreachablePoseError(PlanarRobotError, ValueError):
    """One or more poses cannot be reached by the robot.

    Attributes
    ----------
    failures : tuple of PoseFailure
        One entry per failed pose, in batch order.
    batch_size : int
        Number of poses that were asked for.
    """

    def __init__(self, failures: tuple[PoseFailure, ...], batch_size: int) -> None:
        self.failures = failures
        self.batch_size = batch_size
        shown = "; ".join(f.describe() for f in failures[:5])
        more = f" (and {len(failures) - 5} more poses)" if len(failures) > 5 else ""
        head = (
            "unreachable pose"
            if batch_size == 1
            else f"{len(failures)} of {batch_size} poses unreachable"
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
