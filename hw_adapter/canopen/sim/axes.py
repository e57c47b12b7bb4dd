"""One motor's two axes shared by the drive axes that move them.

A motor is driven by one two-axis node or by two single-axis nodes; either way
each drive axis commands one component and the motor's port gets both.
:class:`MotorAxes` keeps the latest command of each component (a target and
its slope at a time, with a force feed-forward and its slope, or "unpowered,
held where it stopped") and sends the port the pair, the other component
extrapolated to now, so that one axis's command never disturbs the other's.
(The port extrapolates a pair from one time, so a component re-sent this way
is extrapolated by its slope for up to the horizon plus the time since its own
command: the few microseconds between the two axes' commands of one SYNC,
normally.)
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from hw_adapter.canopen.sim.plant import MotorPort

__all__ = ["MotorAxes"]


class MotorAxes:
    """The x and y axes of one motor port.

    Parameters
    ----------
    port : MotorPort
    clock : callable
        The plant's time source, s.
    horizon : float
        Longest extrapolation of a component's target by its slope, s.
    state_age : callable, optional
        How long ago the plant's state was (its readings' time before the
        clock's now), s: 0 for a plant that is always up to the clock.
    """

    def __init__(
        self,
        port: MotorPort,
        clock: Callable[[], float],
        horizon: float = 0.004,
        state_age: Callable[[], float] = lambda: 0.0,
    ):
        self.port = port
        self._clock = clock
        self._state_age = state_age
        self.horizon = horizon
        self._lock = threading.RLock()
        self._cmd: list[tuple[float, float, float, float, float] | None] = [None, None]
        start = np.asarray(port.read().position, dtype=float)
        self._held = [float(start[0]), float(start[1])]

    def _component(self, axis: int, now: float) -> tuple[float, float, float, float]:
        c = self._cmd[axis]
        if c is None:
            return self._held[axis], 0.0, 0.0, 0.0
        p, v, f, df, at = c
        ahead = min(max(now - at, 0.0), self.horizon)
        return p + v * ahead, v, f + df * ahead, df

    def command(
        self,
        axis: int,
        position: float,
        velocity: float,
        force: float = 0.0,
        force_rate: float = 0.0,
        at: float | None = None,
    ) -> None:
        """Axis ``axis`` (0 x, 1 y) follows ``position + velocity (t - at)``, m and m/s.

        ``force + force_rate (t - at)`` (N, N/s) is its force feed-forward.
        ``at`` is the command's time on the clock, s (now by default; earlier
        for a drive cycle handled late: the port gets the command as it is
        now).
        """
        with self._lock:
            now = self._clock()
            t = now if at is None else min(float(at), now)
            self._cmd[axis] = (float(position), float(velocity), float(force), float(force_rate), t)
            self._push(now)

    def hold(self, axis: int) -> None:
        """Axis ``axis`` unpowered: held where it is."""
        with self._lock:
            if self._cmd[axis] is None:
                return
            self._held[axis] = self.measured(axis)[0]
            self._cmd[axis] = None
            self._push(self._clock())

    def _push(self, now: float) -> None:
        if self._cmd[0] is None and self._cmd[1] is None:
            self.port.hold()
            return
        p0, v0, f0, df0 = self._component(0, now)
        p1, v1, f1, df1 = self._component(1, now)
        self.port.command_position(
            np.array([p0, p1]),
            np.array([v0, v1]),
            force=np.array([f0, f1]),
            force_rate=np.array([df0, df1]),
        )

    def reference(self, axis: int, at: float | None = None) -> tuple[float, float]:
        """What axis ``axis`` is told to be at ``at`` (now by default), and its slope (m, m/s)."""
        with self._lock:
            p, v, _, _ = self._component(axis, self._clock() if at is None else at)
            return p, v

    def powered(self, axis: int) -> bool:
        """Axis ``axis`` follows a command."""
        return self._cmd[axis] is not None

    def measured(self, axis: int, at: float | None = None) -> tuple[float, float]:
        """Measured position and velocity of axis ``axis``, m and m/s.

        At ``at`` on the clock (s) when given: the plant's state carried there
        by its velocity (a state a little older or newer than ``at``: the plant
        integrates in whole steps, and may have been brought past a SYNC that
        its drive handled late); the plant's state as it is otherwise.
        """
        r = self.port.read()
        p, v = float(r.position[axis]), float(r.velocity[axis])
        if at is not None:
            p += v * (at - (self._clock() - self._state_age()))
        return p, v
