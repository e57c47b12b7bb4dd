"""Drive dynamics of one simulated two-axis controller.

Each axis is a mass ``m`` driven by a force-saturated PD position loop with
velocity and acceleration feed-forward::

    F = m a_ref + m w^2 (p_ref - p) + 2 zeta m w (v_ref - v),   |F| <= F_max
    v <- clip(v + F / m dt, -v_max, v_max),   p <- p + v dt

(semi-implicit Euler on sub-steps). The lag of the loop is the following error;
a blocked axis does not move whatever the force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["AxisPair", "DriveParams"]


@dataclass(frozen=True)
class DriveParams:
    """Parameters of a simulated drive (per axis, both axes alike).

    Attributes
    ----------
    mass : float
        Moving mass per axis, kg.
    force_limit : float
        Largest force per axis, N.
    velocity_limit : float
        Largest speed per axis, m/s.
    bandwidth : float
        Natural frequency of the position loop, Hz.
    damping : float
        Damping ratio of the position loop.
    substep : float
        Integration step, s.
    following_limit : float
        The controller's own following-error limit, m (a fault beyond it).
    stop_acceleration, stop_jerk : float
        Limits of the controller's own controlled stops, m/s^2 and m/s^3.
    homing_time : float
        Duration of the homing sequence, s.
    """

    mass: float = 0.5
    force_limit: float = 13.0
    velocity_limit: float = 1.0
    bandwidth: float = 40.0
    damping: float = 1.0
    substep: float = 5e-4
    following_limit: float = 0.02
    stop_acceleration: float = 15.0
    stop_jerk: float = 750.0
    homing_time: float = 0.05


class AxisPair:
    """State of the two axes: position (2,) m and velocity (2,) m/s.

    Parameters
    ----------
    params : DriveParams
    position : ndarray, shape (2,)
        Initial position, m.
    """

    def __init__(self, params: DriveParams, position: np.ndarray) -> None:
        self.params = params
        self.position = np.array(position, dtype=float)
        self.velocity = np.zeros(2)
        self.force = np.zeros(2)
        self.blocked = np.zeros(2, dtype=bool)
        w = 2 * math.pi * params.bandwidth
        self._kp = params.mass * w * w
        self._kd = 2 * params.damping * params.mass * w

    def step(
        self,
        dt: float,
        ref_p: np.ndarray | None,
        ref_v: np.ndarray | None = None,
        ref_a: np.ndarray | None = None,
    ) -> None:
        """Advance ``dt`` s toward the reference; ``ref_p`` None means unpowered.

        Parameters
        ----------
        dt : float
            s (split into sub-steps of at most ``params.substep``).
        ref_p, ref_v, ref_a : ndarray, shape (2,)
            Reference position (m), velocity (m/s) and acceleration (m/s^2).
        """
        p = self.params
        n = max(1, math.ceil(dt / p.substep - 1e-9))
        h = dt / n
        zero = np.zeros(2)
        rv = zero if ref_v is None else ref_v
        ra = zero if ref_a is None else ref_a
        for _ in range(n):
            if ref_p is None:
                self.force = zero
                self.velocity = self.velocity * math.exp(-h / 0.01)  # unpowered: friction
            else:
                f = (
                    p.mass * ra
                    + self._kp * (ref_p - self.position)
                    + self._kd * (rv - self.velocity)
                )
                self.force = np.clip(f, -p.force_limit, p.force_limit)
                v = self.velocity + self.force / p.mass * h
                self.velocity = np.clip(v, -p.velocity_limit, p.velocity_limit)
            self.velocity = np.where(self.blocked, 0.0, self.velocity)
            self.position = self.position + self.velocity * h
