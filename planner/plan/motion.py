"""The ``Motion`` seam: a plan's platform motion as the law that made it, at any time.

A motion is a sequence of segments between *knots* (the times where its
acceleration law changes). Inside a segment it is one smooth law; at a knot
the pose and the twist are continuous and the acceleration may step, so a
time exactly on a knot has two accelerations: that of the segment ending
there (its left side) and that of the segment starting there (its right
side). :meth:`Motion.state` evaluates the law of a chosen segment, never
interpolating across a knot.

Implementations (each serialises the data that re-evaluates it exactly):

* :class:`planner.plan.path_law.PathMotion`: toppra's law, ``s(t)``
  piecewise quadratic on the grid mapped through the geometric path;
* :class:`planner.plan.control_law.ControlMotion`: the optimal-control law,
  constant accelerations of the position and of the rotation vector per
  interval;
* :class:`planner.plan.jerk_law.JerkMotion`: the jerk-limited optimal-control
  law, constant jerks per interval (accelerations continuous at the knots);
* :class:`planner.plan.hermite.HermiteMotion`: quintic Hermite between stored
  samples, for plans that carry nothing better (imported, or format version 1).

Motor quantities and forces follow from the platform motion through the
kinematics and the inverse dynamics at any time (:meth:`planner.plan.plan.Plan.sample`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from planner.model.pose import Pose

__all__ = ["Motion", "MotionRecord", "MotionState", "Side"]

Side = Literal["left", "right"]
"""Which side of a knot a time on it is taken from: the segment ending or starting there."""


@dataclass(frozen=True, eq=False)
class MotionState:
    """The platform's state at a batch of times.

    Attributes
    ----------
    pose : Pose
        Batch of N poses.
    twist : ndarray, shape (N, 6)
        ``(v, omega)`` in N, m/s and rad/s.
    accel : ndarray, shape (N, 6)
        ``(a, alpha)`` in N, m/s^2 and rad/s^2.
    """

    pose: Pose
    twist: np.ndarray
    accel: np.ndarray


@dataclass(frozen=True, eq=False)
class MotionRecord:
    """A motion as the plan formats carry it: its kind, metadata and arrays.

    Attributes
    ----------
    kind : str
        :attr:`Motion.kind`.
    meta : dict
        JSON-ready scalars and strings.
    arrays : dict of str to ndarray
        Float arrays (JSON lists in the JSON form, npz members in the binary form).
    """

    kind: str
    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]


class Motion(ABC):
    """A platform motion: segments between knots, each one smooth law.

    Subclasses set :attr:`kind`, :attr:`exact` and :attr:`knots`, and implement
    :meth:`_evaluate` and :meth:`to_record`.

    Attributes
    ----------
    kind : str
        ``"path"``, ``"control"``, ``"jerk"`` or ``"hermite"`` (the key of its record).
    exact : bool
        Whether this is the planner's own law (False for Hermite interpolation).
    knots : ndarray, shape (K+1,)
        Segment boundaries, s: 0, the times where the law changes, the duration.
    """

    kind: ClassVar[str]
    exact: ClassVar[bool]
    knots: np.ndarray

    @property
    def duration(self) -> float:
        """Time of the last knot, s."""
        return float(self.knots[-1])

    @property
    def segments(self) -> int:
        """Number of segments."""
        return len(self.knots) - 1

    @property
    def description(self) -> str:
        """One line saying what the law is."""
        return f"{self.kind} law, {self.segments} segments"

    def segment_of(self, t: np.ndarray, side: Side = "right") -> np.ndarray:
        """Index of the segment whose law gives time ``t``.

        Parameters
        ----------
        t : ndarray, shape (N,)
            s, within ``[0, duration]``.
        side : {"right", "left"}
            For a time on a knot: the segment starting there (right) or ending
            there (left). At 0 and at the duration the only segment there.

        Returns
        -------
        ndarray of int, shape (N,)

        Raises
        ------
        ValueError
            ``side`` is neither ``"left"`` nor ``"right"``.
        """
        if side not in ("left", "right"):
            raise ValueError(f'side must be "left" or "right", got {side!r}')
        k = np.searchsorted(self.knots, np.asarray(t, dtype=float), side=side) - 1
        return np.clip(k, 0, self.segments - 1)

    def state(
        self, t: np.ndarray, side: Side = "right", segment: np.ndarray | None = None
    ) -> MotionState:
        """Pose, twist and acceleration at times ``t``.

        Parameters
        ----------
        t : ndarray, shape (N,)
            s; clipped to ``[0, duration]`` (never extrapolates past the ends).
        side : {"right", "left"}
            Which side of a knot a time on it is taken from (see
            :meth:`segment_of`); ignored when ``segment`` is given.
        segment : ndarray of int, shape (N,), optional
            The segment whose law to evaluate at each time (a time just
            outside its segment evaluates that segment's law there).

        Returns
        -------
        MotionState
        """
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        if not np.isfinite(ts).all():
            raise ValueError("motion times must be finite")
        k = self.segment_of(ts, side) if segment is None else np.asarray(segment, dtype=int)
        return self._evaluate(ts, k)

    @abstractmethod
    def _evaluate(self, t: np.ndarray, segment: np.ndarray) -> MotionState:
        """The law of segment ``segment[i]`` at time ``t[i]``."""

    @abstractmethod
    def to_record(self) -> MotionRecord:
        """The data that re-evaluates this motion exactly."""
