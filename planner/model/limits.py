"""Motor and platform limits a plan must respect."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from planner.errors import PlanarRobotError

__all__ = ["Limits", "LimitsError"]


class LimitsError(PlanarRobotError, ValueError):
    """A limit is missing, non-finite, or of the wrong sign.

    Attributes
    ----------
    name : str
        The offending field of :class:`Limits`.
    """

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"limits.{name}: {message}")
        self.name = name


@dataclass(frozen=True)
class Limits:
    """Limits per motor axis (each motor has an x and a y axis) and of the platform.

    Attributes
    ----------
    force : float
        Largest force per motor axis, N (the paper's motors: about 13 N).
    velocity : float
        Largest speed per motor axis, m/s (about 1 m/s).
    acceleration : float or None
        Largest acceleration per motor axis, m/s^2; unlimited when None.
    jerk : float or None
        Largest jerk per motor axis, m/s^3; used by the ruckig motor-space
        profiles; None for no jerk limit.
    platform_speed : float or None
        Largest linear speed of K*, m/s.
    platform_angular_speed : float or None
        Largest angular speed of the platform, rad/s.
    table_margin : float
        Extra distance kept between the motor footprints and the table edge, m.
    singularity_margin : float
        Smallest allowed direct-singularity measure (``sigma_min / sigma_max`` of
        the constraint lines, dimensionless, in [0, 1)); and the smallest allowed
        angle of a link to an inverse singularity is ``singularity_margin`` rad.
    """

    force: float = 13.0
    velocity: float = 1.0
    acceleration: float | None = None
    jerk: float | None = None
    platform_speed: float | None = None
    platform_angular_speed: float | None = None
    table_margin: float = 0.0
    singularity_margin: float = 0.02

    def __post_init__(self) -> None:
        for name in ("force", "velocity"):
            _positive(name, getattr(self, name))
        for name in ("acceleration", "jerk", "platform_speed", "platform_angular_speed"):
            value = getattr(self, name)
            if value is not None:
                _positive(name, value)
        for name in ("table_margin", "singularity_margin"):
            _nonnegative(name, getattr(self, name))
        if self.singularity_margin >= 1:
            raise LimitsError("singularity_margin", "must be below 1")

    def to_dict(self) -> dict[str, float | None]:
        """JSON-ready form."""
        return asdict(self)

    def within(self, other: Limits) -> Limits:
        """The limits that keep a motion within both ``self`` and ``other``.

        Each bound is the tighter of the two (a bound only one of them sets is
        kept); the margins are the larger.
        """

        def tighter(a: float | None, b: float | None) -> float | None:
            return b if a is None else a if b is None else min(a, b)

        return Limits(
            force=min(self.force, other.force),
            velocity=min(self.velocity, other.velocity),
            acceleration=tighter(self.acceleration, other.acceleration),
            jerk=tighter(self.jerk, other.jerk),
            platform_speed=tighter(self.platform_speed, other.platform_speed),
            platform_angular_speed=tighter(
                self.platform_angular_speed, other.platform_angular_speed
            ),
            table_margin=max(self.table_margin, other.table_margin),
            singularity_margin=max(self.singularity_margin, other.singularity_margin),
        )

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> Limits:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise LimitsError(sorted(unknown)[0], "is not a limit")
        return cls(**data)  # type: ignore[arg-type]


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise LimitsError(name, f"must be a number, got {value!r}")
    if not math.isfinite(value):
        raise LimitsError(name, f"must be finite, got {value}")
    return float(value)


def _positive(name: str, value: object) -> None:
    if _number(name, value) <= 0:
        raise LimitsError(name, f"must be positive, got {value}")


def _nonnegative(name: str, value: object) -> None:
    if _number(name, value) < 0:
        raise LimitsError(name, f"must be non-negative, got {value}")
