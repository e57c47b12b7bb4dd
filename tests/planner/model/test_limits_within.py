"""``Limits.within``: a motion held to it is held to both limits, bound by bound."""

from __future__ import annotations

import dataclasses

import pytest

from planner.model.limits import Limits

CELL = Limits(force=13.0, velocity=1.0, acceleration=20.0, table_margin=0.01)
PLAN = Limits(force=6.0, velocity=1.5, jerk=1000.0, platform_speed=0.3, singularity_margin=0.05)


@pytest.mark.parametrize(("a", "b"), [(CELL, PLAN), (PLAN, CELL)], ids=["cell-plan", "plan-cell"])
def test_each_bound_is_the_tighter_one_and_a_bound_set_once_is_kept(a, b) -> None:
    both = a.within(b)
    assert both == Limits(
        force=6.0,
        velocity=1.0,
        acceleration=20.0,
        jerk=1000.0,
        platform_speed=0.3,
        platform_angular_speed=None,
        table_margin=0.01,
        singularity_margin=0.05,
    )


def test_every_field_is_decided() -> None:
    """A field added to Limits and forgotten in ``within`` would keep its default."""
    odd = {
        "force": 1.0,
        "velocity": 0.5,
        "acceleration": 2.0,
        "jerk": 30.0,
        "platform_speed": 0.2,
        "platform_angular_speed": 0.4,
        "table_margin": 0.03,
        "singularity_margin": 0.07,
    }
    assert set(odd) == {f.name for f in dataclasses.fields(Limits)}
    tight = Limits(**odd)
    assert Limits().within(tight) == tight == tight.within(Limits())
