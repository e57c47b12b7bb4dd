"""Both planners plan for what the platform carries (issue 16).

With the payload at K* and no rotation the mechanism still translates rigidly,
so the optimum of a horizontal translation is a bang-bang law whose
accelerations follow from the motor forces; here those forces come from
virtual work (:func:`tests.support.rigid_bodies.rigid_translation_forces`),
sharing no code with the model or the planners.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import Limits, Payload, Pose, Robot, validate
from planner.planning.optimal.planner import plan_time_optimal
from planner.planning.toppra.planner import plan_path
from tests.support.oracles import bang_bang_duration
from tests.support.rigid_bodies import rigid_translation_forces

START = Pose(np.array([-0.1, 0.0, 0.12]), np.eye(3))
GOAL = Pose(np.array([0.1, 0.0, 0.12]), np.eye(3))
PART = Payload(0.2, [0.0, 0.0, 0.0], np.diag([1e-4, 1e-4, 1.5e-4]))


@pytest.mark.parametrize("variant", ["revolute_at_motor", "spherical_at_motor"])
def test_plan_path_meets_the_bang_bang_optimum_with_a_payload(variant: str) -> None:
    empty = Robot.paper(variant)
    loaded = empty.with_payload(PART)
    limits = Limits()
    exact = bang_bang_duration(loaded, START, GOAL, limits, rigid_translation_forces)
    exact_empty = bang_bang_duration(empty, START, GOAL, limits, rigid_translation_forces)
    assert exact > 1.02 * exact_empty  # the part matters
    plan = plan_path(loaded, [START, GOAL], limits)
    assert plan.params.payload == PART
    assert plan.duration == pytest.approx(exact, rel=1e-4)  # the bound
    assert plan.duration >= exact * (1 - 1e-6)  # never faster than the optimum
    cert = validate(plan, loaded, limits)
    assert cert.ratio("force").ratio <= 1.01
    # Planned without the part, the same motion asks the motors for more than they have.
    blind = plan_path(empty, [START, GOAL], limits)
    t = np.linspace(0.0, blind.duration, 2001)
    state = blind.sample(t)
    force = loaded.inverse_dynamics(state.pose, state.twist, state.accel)
    assert np.abs(force).max() > 1.1 * limits.force


def test_plan_time_optimal_uses_the_payload() -> None:
    empty = Robot.paper()
    loaded = empty.with_payload(PART)
    limits = Limits()
    exact = bang_bang_duration(loaded, START, GOAL, limits, rigid_translation_forces)
    plan = plan_time_optimal(loaded, START, GOAL, limits)
    assert plan.method == "optimal", plan.stats.get("optimal_failure")
    assert plan.params.payload == PART
    # Free to leave the straight line, it is no slower than the line's optimum...
    assert plan.duration <= exact * (1 + 1e-6)
    validate(plan, loaded, limits)
    # ...and slower than the empty robot's optimum: it planned with the part.
    faster = plan_time_optimal(empty, START, GOAL, limits)
    assert plan.duration > 1.02 * faster.duration


def test_plan_many_sends_the_payload_to_its_workers() -> None:
    from planner.planning.batch import PlanRequest, plan_many

    loaded = Robot.paper().with_payload(PART)
    [outcome] = plan_many([PlanRequest([START, GOAL])], loaded, workers=1, progress=False)
    assert outcome.plan is not None, outcome.error
    assert outcome.plan.params.payload == PART
    assert outcome.plan.duration == pytest.approx(plan_path(loaded, [START, GOAL]).duration)


def test_the_validator_refuses_a_plan_made_for_another_payload() -> None:
    from planner.errors import PlanRejectedError

    empty = Robot.paper()
    loaded = empty.with_payload(PART)
    plan = plan_path(loaded, [START, GOAL])
    for other in (empty, empty.with_payload(Payload(0.3, [0.0, 0.0, 0.0]))):
        with pytest.raises(PlanRejectedError) as info:
            validate(plan, other, Limits())
        assert [r.check for r in info.value.rejections][:1] == ["robot"], info.value
        assert 'payload = {"mass_kg": 0.2' in info.value.rejections[0].detail  # the difference
    validate(plan, empty.with_payload(Payload(0.2, [0.0, 0.0, 0.0], PART.inertia)), Limits())
