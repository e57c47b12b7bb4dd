"""What a simulated drive moves: the :class:`Plant` seam and a loopback plant.

A simulated drive sees the robot through a :class:`MotorPort` per motor, the
subset of :class:`hw_adapter.sim.twin.RobotTwin`'s ports it needs:
``command_position(p, v, force=f, force_rate=df)`` (the position loop's target
at now, its feed-forward slope, and the force feed-forward), ``hold()`` (power
off, brake on) and ``read()`` (the measured motor centre and velocity). A
:class:`Plant` hands out the three ports and advances time (``advance()``);
the digital twin is one, and :class:`LoopbackPlant` is the other: a perfect
position loop whose motor is where it is told (LinuxCNC's ``motor-pos-cmd =>
motor-pos-fb``; a force feed-forward changes nothing there), for tests of the
protocol that must not depend on dynamics.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["LoopbackPlant", "MotorPort", "MotorReading", "Plant", "PlantReading"]


class MotorReading(Protocol):
    """A measurement of one motor."""

    @property
    def position(self) -> np.ndarray:
        """Motor centre in N, shape (2,), m."""

    @property
    def velocity(self) -> np.ndarray:
        """Its velocity, shape (2,), m/s."""


class MotorPort(Protocol):
    """One motor's two axes as a drive sees them."""

    def command_position(
        self,
        position: np.ndarray,
        velocity: np.ndarray | None = None,
        *,
        force: np.ndarray | None = None,
        force_rate: np.ndarray | None = None,
    ) -> None:
        """Follow ``position + velocity (t - now)``: target (2,) m, feed-forward (2,) m/s.

        ``force + force_rate (t - now)``, (2,) N and N/s, is added to the loop's output.
        """

    def hold(self) -> None:
        """Power off; the brake holds the motor where it is."""

    def read(self) -> MotorReading:
        """The measured state (after :meth:`Plant.advance`)."""


class Plant(Protocol):
    """The robot the simulated drives move."""

    def motor(self, index: int) -> MotorPort:
        """The port of motor ``index`` (0, 1, 2)."""

    def now(self) -> float:
        """The plant's clock, s."""

    @property
    def time(self) -> float:
        """The time the plant's state is at, on :meth:`now`'s clock, s (at most now)."""

    def advance(self, until: float | None = None) -> None:
        """Bring the plant up to ``until`` on :meth:`now` (the clock's now by default), s."""


@dataclass(frozen=True, eq=False)
class PlantReading:
    """A :class:`MotorReading` of the loopback plant.

    Attributes
    ----------
    position, velocity : ndarray, shape (2,)
        m, m/s.
    """

    position: np.ndarray
    velocity: np.ndarray


class _LoopbackPort:
    def __init__(self, plant: LoopbackPlant, start: np.ndarray) -> None:
        self._plant = plant
        self._p = np.array(start, dtype=float)
        self._v = np.zeros(2)
        self._at = plant.now()
        self._powered = False

    def command_position(
        self,
        position: np.ndarray,
        velocity: np.ndarray | None = None,
        *,
        force: np.ndarray | None = None,
        force_rate: np.ndarray | None = None,
    ) -> None:
        p = np.asarray(position, dtype=float).reshape(2)
        v = np.zeros(2) if velocity is None else np.asarray(velocity, dtype=float).reshape(2)
        if not (np.isfinite(p).all() and np.isfinite(v).all()):
            raise ValueError(f"a motor target must be finite, got {p}, {v}")
        with self._plant.lock:
            self._p, self._v, self._at, self._powered = p, v, self._plant.now(), True

    def hold(self) -> None:
        with self._plant.lock:
            self._p = self._reference()
            self._v = np.zeros(2)
            self._at = self._plant.now()
            self._powered = False

    def _reference(self) -> np.ndarray:
        ahead = min(max(self._plant.now() - self._at, 0.0), self._plant.horizon)
        return self._p + self._v * ahead

    def read(self) -> PlantReading:
        with self._plant.lock:
            ahead = self._plant.now() - self._at
            v = self._v if ahead <= self._plant.horizon else np.zeros(2)
            return PlantReading(self._reference(), v.copy())


class LoopbackPlant:
    """Motors that are exactly where their drives put them.

    The position follows the drive's target with a first-order hold
    (``p + v (t - t_command)``) for at most ``horizon`` s, like the twin's
    position loop with infinite bandwidth.

    Parameters
    ----------
    motors : array_like, shape (3, 2)
        Motor centres at start, m.
    clock : callable, optional
        s (``time.monotonic``).
    horizon : float
        Longest extrapolation of a target by its velocity, s.
    """

    def __init__(
        self,
        motors: np.ndarray,
        clock: Callable[[], float] = time.monotonic,
        horizon: float = 0.004,
    ) -> None:
        if not (math.isfinite(horizon) and horizon >= 0):
            raise ValueError(f"the horizon must be non-negative, got {horizon}")
        m = np.asarray(motors, dtype=float).reshape(3, 2)
        self._clock = clock
        self.horizon = horizon
        self.lock = threading.RLock()
        self._ports = tuple(_LoopbackPort(self, m[i]) for i in range(3))

    def now(self) -> float:
        """The clock, s."""
        return self._clock()

    @property
    def time(self) -> float:
        """See :attr:`Plant.time`: always now (the position is a function of the clock)."""
        return self._clock()

    def motor(self, index: int) -> _LoopbackPort:
        """See :meth:`Plant.motor`."""
        return self._ports[index]

    def advance(self, until: float | None = None) -> None:
        """Nothing to integrate: the position is a function of the clock."""

    @property
    def motors(self) -> np.ndarray:
        """Motor centres now, (3, 2) m."""
        return np.array([p.read().position for p in self._ports])
