"""The force room: tighter node bounds only where a solution's force went over its limit.

Forces inside the intervals are given (a stand-in robot whose inverse
dynamics returns them), so each expectation is worked out by hand from the
numbers below: the limit 13 N, the solver's bound 99.5 % of it.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from planner.model.limits import Limits
from planner.planning.optimal.problem import FORCE_TIGHTENING
from planner.planning.optimal.room import ROOM_SAMPLES, Interior, force_room

LIMIT = 13.0
SEGMENTS = 3


class _Forces:
    """Inverse dynamics that answers the forces it was given, (segments * samples, 6)."""

    def __init__(self, peaks: dict[tuple[int, int], float]) -> None:
        self.f = np.full((SEGMENTS, ROOM_SAMPLES, 6), 0.5 * LIMIT)
        for (segment, axis), value in peaks.items():
            self.f[segment, ROOM_SAMPLES // 2, axis] = value  # one sample inside the interval

    def inverse_dynamics(self, *_state: object) -> np.ndarray:
        return -self.f.reshape(-1, 6)  # the sign does not matter


def _room(peaks: dict[tuple[int, int], float]) -> np.ndarray | None:
    inside = Interior(SimpleNamespace(pose=None, twist=None, accel=None), SEGMENTS)  # type: ignore[arg-type]
    scale = np.ones((12, SEGMENTS + 1))
    return force_room(_Forces(peaks), Limits(force=LIMIT), inside, scale)  # type: ignore[arg-type]


def test_forces_within_the_limit_get_no_room_even_above_the_solvers_bound() -> None:
    assert FORCE_TIGHTENING == 0.995
    assert _room({(1, 2): 0.998 * LIMIT, (0, 4): 0.996 * LIMIT}) is None


def test_a_force_over_the_limit_tightens_the_ends_of_every_interval_over_the_bound() -> None:
    out = _room({(1, 2): 1.01 * LIMIT, (0, 4): 0.998 * LIMIT})
    assert out is not None
    expected = np.ones((12, SEGMENTS + 1))
    over = 0.995 / 1.01  # axis 2 in interval 1: 1.01 of the limit against 0.995
    near = 0.995 / 0.998  # axis 4 in interval 0: under the limit, over the solver's bound
    expected[6 + 2, 1], expected[2, 2] = over, over  # outgoing at node 1, incoming at node 2
    expected[6 + 4, 0], expected[4, 1] = near, near
    np.testing.assert_allclose(out, expected, rtol=1e-12)
