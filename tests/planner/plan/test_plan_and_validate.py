"""The Plan type (its motion, sampling, serialization) and the validator's catches."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from planner import Pose, Robot
from planner.errors import PlanRejectedError
from planner.model.limits import Limits, LimitsError
from planner.model.payload import Payload
from planner.model.pose import rotation_about
from planner.plan.build import plan_from_states
from planner.plan.path_law import PathMotion
from planner.plan.plan import Plan, PlanFormatError
from planner.plan.time_law import TimeLaw
from planner.plan.validate import PEAK_RESOLUTION, TOLERANCES, validate
from planner.planning.jerk import JerkNotLimitedError
from planner.planning.toppra.planner import plan_path
from tests.support.poses import straight_quintic

ROBOT = Robot.paper()


@pytest.fixture(scope="module")
def plan() -> Plan:
    waypoints = [
        Pose(np.array([-0.08, 0.0, 0.13]), np.eye(3)),
        Pose(np.array([0.05, 0.05, 0.14]), rotation_about([0, 0, 1.0], 0.3)),
    ]
    return plan_path(ROBOT, waypoints)


@pytest.fixture(scope="module")
def hermite() -> Plan:
    """A plan without a law: a quintic time law along a line, sampled at 41 times."""
    a = Pose(np.array([-0.03, 0.0, 0.13]), np.eye(3))
    b = Pose(np.array([0.04, 0.02, 0.13]), np.eye(3))
    t, pose, twist, accel = straight_quintic(a, b, 0.25, 41)
    return plan_from_states(ROBOT, Limits(), "imported", t, pose, twist, accel)


def _corrupt(plan: Plan, **changes: object) -> Plan:
    return dataclasses.replace(plan, certificate=None, **changes)


def _rejected(plan: Plan, limits: Limits | None = None, robot: Robot = ROBOT) -> set[str]:
    with pytest.raises(PlanRejectedError) as info:
        validate(plan, robot, limits or Limits())
    return {r.check for r in info.value.rejections}


# The motion and its samples -----------------------------------------------------


def test_the_plan_carries_the_planners_law(plan: Plan) -> None:
    motion = plan.motion
    assert isinstance(motion, PathMotion) and motion.exact
    assert plan.certificate is not None and plan.certificate.exact
    assert "toppra" in plan.certificate.motion
    # Both sides of every interior knot are stored: two samples at each knot time.
    inner = motion.knots[1:-1]
    times, counts = np.unique(plan.times, return_counts=True)
    assert set(times[counts == 2]) == set(inner)
    assert counts.max() == 2


@pytest.mark.parametrize("side", ["middle", "Right", "", None, 1])
def test_an_unknown_side_is_refused_not_taken_as_left(plan: Plan, side: object) -> None:
    """It was silently "left": the acceleration of the segment ending at a knot."""
    knot = plan.motion.knots[1]
    for call in (
        lambda: plan.sample(knot, side=side),  # type: ignore[arg-type]
        lambda: plan.motion.state(np.array([knot]), side=side),  # type: ignore[arg-type]
        lambda: plan.motion.segment_of(np.array([knot]), side=side),  # type: ignore[arg-type]
    ):
        with pytest.raises(ValueError, match=r'side must be "left" or "right", got '):
            call()


def test_sample_never_interpolates_across_a_knot(plan: Plan) -> None:
    law = plan.motion.law
    k = int(np.argmax(np.abs(np.diff(law.s_ddot)))) + 1  # the knot with the largest step
    t = law.t[k]
    left, right = plan.sample(t, side="left"), plan.sample(t, side="right")
    np.testing.assert_allclose(left.pose.position, right.pose.position, atol=1e-15)
    np.testing.assert_allclose(left.twist, right.twist, atol=1e-12)
    # The accelerations are those of the two segments' laws: s_ddot of each.
    first = plan.motion.path.evaluate(np.array([law.s[k]])).first[0]
    np.testing.assert_allclose(left.accel, first * law.s_ddot[k - 1], atol=1e-9)
    np.testing.assert_allclose(right.accel, first * law.s_ddot[k], atol=1e-9)
    assert np.abs(left.motor_force - right.motor_force).max() > 1.0  # a real step
    # Just inside each segment, the sample approaches its side of the knot.
    eps = 1e-9
    np.testing.assert_allclose(plan.sample(t - eps).motor_force, left.motor_force, atol=1e-5)
    np.testing.assert_allclose(plan.sample(t + eps).motor_force, right.motor_force, atol=1e-5)


def test_sample_is_the_law_itself(plan: Plan) -> None:
    """Independently: s(t) by the quadratic of its interval, through the path."""
    law = plan.motion.law
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, plan.duration, 50))
    k = np.searchsorted(law.t, t, side="right") - 1
    tau = t - law.t[k]
    s = law.s[k] + law.s_dot[k] * tau + 0.5 * law.s_ddot[k] * tau**2
    a, b = plan.positions[0], plan.positions[-1]
    direction = plan.motion.path.evaluate(np.array([0.0])).first[0, :3]
    np.testing.assert_allclose(plan.sample(t).pose.position, a + s[:, None] * direction, atol=1e-14)
    np.testing.assert_allclose(plan.sample(plan.duration).pose.position, b, atol=1e-12)
    # The motor quantities are the model's at that state.
    smp = plan.sample(t)
    np.testing.assert_allclose(smp.motors, ROBOT.inverse_kinematics(smp.pose), atol=1e-15)
    force = ROBOT.inverse_dynamics(smp.pose, smp.twist, smp.accel)
    np.testing.assert_array_equal(smp.motor_force, force)


def test_resample_gives_the_same_motion_at_any_rate(plan: Plan) -> None:
    for rate in (100.0, 3333.0):
        uniform = plan.resample(rate)
        assert uniform.times[0] == 0 and uniform.duration == plan.duration
        np.testing.assert_allclose(np.diff(uniform.times[:-1]), 1 / rate, rtol=1e-9)
        assert uniform.motion is plan.motion
        t = np.linspace(0.0, plan.duration, 77)
        np.testing.assert_array_equal(uniform.sample(t).motor_force, plan.sample(t).motor_force)
        cert = validate(uniform, ROBOT, Limits())
        assert cert.ratio("force").ratio == pytest.approx(plan.certificate.ratio("force").ratio)
    # Never extrapolates past the plan.
    np.testing.assert_allclose(plan.sample(plan.duration + 5.0).pose.position, plan.positions[-1])


def test_json_and_binary_round_trips_re_evaluate_exactly(plan: Plan) -> None:
    t = np.random.default_rng(5).uniform(0.0, plan.duration, 200)
    for back in (Plan.from_json(plan.to_json()), Plan.from_bytes(plan.to_bytes())):
        for name in ("times", "positions", "rotations", "twists", "accels", "motor_force"):
            np.testing.assert_array_equal(getattr(back, name), getattr(plan, name))
        assert back.certificate == plan.certificate
        assert back.motion.kind == "path"
        np.testing.assert_array_equal(back.sample(t).motor_force, plan.sample(t).motor_force)
    doc = json.loads(plan.to_json())
    assert doc["version"] == 2 and doc["motion"]["kind"] == "path"
    assert doc["motion"]["path"] == "straight" and len(doc["motion"]["t"]) == len(
        doc["motion"]["s"]
    )
    assert Plan.from_json(plan.to_json()).to_json() == plan.to_json()
    assert len(plan.to_bytes()) < len(plan.to_json())


def test_a_resampled_hermite_plan_keeps_its_interpolation(hermite: Plan) -> None:
    assert hermite.law is None and not hermite.motion.exact
    uniform = hermite.resample(1000.0)
    back = Plan.from_json(uniform.to_json())
    assert back.motion.kind == "hermite"
    t = np.linspace(0.0, hermite.duration, 33)
    np.testing.assert_allclose(
        back.sample(t).motor_force, hermite.sample(t).motor_force, atol=1e-12
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("not json", "not JSON"),
        ('{"format": "other"}', "format"),
        ('{"format": "planar-robot/plan", "version": 99}', "version"),
        ('{"format": "planar-robot/plan", "version": true}', "version"),
        ('{"format": "planar-robot/plan", "version": 2}', "missing field"),
    ],
)
def test_malformed_json_is_refused(text: str, message: str) -> None:
    with pytest.raises(PlanFormatError, match=message):
        Plan.from_json(text)


@pytest.mark.parametrize(
    ("motion", "message"),
    [
        ({"kind": "teleport"}, "unknown motion kind"),
        ({"kind": "path", "path": "straight"}, "misses"),
        ({"kind": "control", "t": [0.0, 0.1], "nodes": [[0.0] * 12], "controls": [[0.0] * 6],
          "r0": np.eye(3).tolist()}, "nodes"),
        (["not", "an", "object"], "motion must be"),
    ],
)  # fmt: skip
def test_malformed_motion_is_refused(plan: Plan, motion: object, message: str) -> None:
    doc = {**plan.to_dict(), "motion": motion}
    with pytest.raises(PlanFormatError, match=message):
        Plan.from_dict(doc)


def test_binary_garbage_is_refused() -> None:
    with pytest.raises(PlanFormatError):
        Plan.from_bytes(b"\x00garbage")


# The validator -------------------------------------------------------------------


def test_plan_passes_its_own_validation(plan: Plan) -> None:
    cert = validate(plan, ROBOT, Limits())
    force = cert.ratio("force")
    assert force.tolerance == TOLERANCES["force"] == 0.001
    assert force.ratio <= force.bound <= force.ratio + 2e-5
    assert force.bound <= 1.001
    assert cert.min_work_volume_margin > 0 and cert.min_direct_singularity > 0.02
    assert "at" in cert.binding and cert.points > len(plan.motion.knots)


def test_the_certificate_finds_a_peak_between_samples() -> None:
    """A Hermite plan whose samples are within the force limit, but not its motion.

    Two samples 0.1 s apart at rest, 2 mm apart: the quintic between them needs
    its acceleration peak (5.77 s^-2 * 2 mm / 0.01 s^2) between the samples; the
    samples themselves say nothing of it.
    """
    a, b = np.array([0.0, 0.0, 0.13]), np.array([0.0, 0.002, 0.13])
    t = np.array([0.0, 0.1])
    pose = Pose(np.stack([a, b]), np.repeat(np.eye(3)[None], 2, axis=0))
    quiet = plan_from_states(
        ROBOT, Limits(), "imported", t, pose, np.zeros((2, 6)), np.zeros((2, 6))
    )
    static = np.abs(quiet.motor_force).max()
    cert = validate(quiet, ROBOT, Limits(force=20.0))
    dense = quiet.sample(np.linspace(0.0, 0.1, 100_001))
    peak = np.abs(dense.motor_force).max()
    assert peak > static + 0.05  # the motion between the samples pushes harder
    force = cert.ratio("force")
    assert peak - 20.0 * PEAK_RESOLUTION <= force.ratio * 20.0 <= peak + 1e-12
    assert peak <= force.bound * 20.0 <= peak + 20.0 * PEAK_RESOLUTION
    assert 0.001 < force.time < 0.099  # found between the samples
    with pytest.raises(PlanRejectedError, match="force"):
        validate(quiet, ROBOT, Limits(force=(static + peak) / 2))


def test_validator_catches_nan(plan: Plan) -> None:
    forces = plan.motor_force.copy()
    forces[10, 1, 0] = np.nan
    with pytest.raises(PlanRejectedError) as info:
        validate(_corrupt(plan, motor_force=forces), ROBOT, Limits())
    r = info.value.rejections[0]
    assert (r.check, r.sample) == ("finite", 10)


@pytest.mark.parametrize("which", ["plan", "hermite"])
def test_validator_catches_reversed_time(plan: Plan, hermite: Plan, which: str) -> None:
    p = plan if which == "plan" else hermite
    times = p.times.copy()
    times[20], times[21] = times[21], times[20] + 1e-3
    with pytest.raises(PlanRejectedError) as info:
        validate(_corrupt(p, times=times), ROBOT, Limits())
    assert info.value.rejections[0].check == "time"
    assert info.value.rejections[0].sample == 21


def test_validator_catches_force_over_limit(plan: Plan) -> None:
    # The plan is tight against 13 N somewhere: 12 N must fail with the force check.
    with pytest.raises(PlanRejectedError) as info:
        validate(plan, ROBOT, Limits(force=12.0))
    r = next(x for x in info.value.rejections if x.check == "force")
    assert "motor" in r.detail and "%" in r.detail and "tolerance 0.1 %" in r.detail


@pytest.mark.parametrize("factor", [0.5, 0.0, 1.0001])
def test_validator_compares_the_stored_forces_with_the_model(plan: Plan, factor: float) -> None:
    forces = plan.motor_force.copy()
    forces[40:] *= factor
    with pytest.raises(PlanRejectedError) as info:
        validate(_corrupt(plan, motor_force=forces), ROBOT, Limits())
    r = info.value.rejections[0]
    assert (r.check, r.sample) == ("consistency", 40)
    assert "motor_force" in r.detail and "motor" in r.detail


@pytest.mark.parametrize(
    "column", ["motors", "motor_velocity", "motor_acceleration", "positions", "twists", "accels"]
)
def test_validator_compares_every_stored_column(plan: Plan, column: str) -> None:
    values = getattr(plan, column).copy()
    values.reshape(len(values), -1)[33, 1] += 1e-4
    with pytest.raises(PlanRejectedError) as info:
        validate(_corrupt(plan, **{column: values}), ROBOT, Limits())
    r = info.value.rejections[0]
    assert (r.check, r.sample) == ("consistency", 33) and column in r.detail


def test_validator_catches_a_law_that_jumps(plan: Plan) -> None:
    law = plan.motion.law
    s_dot = law.s_dot.copy()
    s_dot[50:] *= 1.01  # the path speed jumps at knot 50
    broken = PathMotion(plan.motion.path, TimeLaw(law.s, s_dot, law.s_ddot, law.t))
    checks = _rejected(_corrupt(plan, law=broken))
    assert "continuity" in checks


def test_validator_catches_a_hermite_pose_off_the_table(hermite: Plan) -> None:
    positions = hermite.positions.copy()
    positions[20:25, 0] += 0.4  # a jump of the platform past the table edge
    checks = _rejected(_corrupt(hermite, positions=positions))
    assert "work_volume" in checks


def test_validator_refuses_another_robot_naming_the_parameter(plan: Plan) -> None:
    with pytest.raises(PlanRejectedError) as info:
        validate(plan, Robot.paper(link_length=0.21), Limits())
    (r,) = info.value.rejections
    assert r.check == "robot"
    assert "link_length = 0.2 (this robot: 0.21)" in r.detail


def test_a_payload_mismatch_names_both_payloads_as_json(plan: Plan) -> None:
    carried = Payload.from_dict({"mass_kg": 0.2, "com_m": [0.0, 0.0, 0.02]})
    with pytest.raises(PlanRejectedError) as info:
        validate(plan, ROBOT.with_payload(carried), Limits())
    (r,) = info.value.rejections
    assert r.check == "robot"
    # JSON, as the plan file and the API write it: null, double quotes; not Python's repr.
    theirs = json.dumps(carried.to_dict())
    assert f"payload = null (this robot: {theirs})" in r.detail
    assert "None" not in r.detail and "'" not in r.detail


def test_jerk_is_checked_when_limited(plan: Plan, hermite: Plan) -> None:
    # toppra's accelerations step at its knots: no jerk limit holds.
    with pytest.raises(PlanRejectedError, match="unbounded"):
        validate(plan, ROBOT, Limits(jerk=1e6))
    # The Hermite plan's acceleration is continuous; its jerk is bounded and
    # matches a finite difference of the motor accelerations at 200 kHz.
    cert = validate(hermite, ROBOT, Limits(jerk=1e4))
    jerk = cert.ratio("jerk")
    t = np.linspace(0.0, hermite.duration, 50_001)
    acc = hermite.sample(t).motor_acceleration.reshape(len(t), 6)
    fd = np.abs(np.diff(acc, axis=0) / np.diff(t)[:, None]).max()
    assert jerk.ratio * 1e4 == pytest.approx(fd, rel=1e-3)
    assert jerk.bound >= jerk.ratio
    with pytest.raises(PlanRejectedError, match="jerk"):
        validate(hermite, ROBOT, Limits(jerk=fd * 0.95))


def test_the_planners_refuse_a_jerk_limit() -> None:
    a = Pose(np.array([0.0, 0.0, 0.13]), np.eye(3))
    b = Pose(np.array([0.05, 0.0, 0.13]), np.eye(3))
    with pytest.raises(JerkNotLimitedError, match=r"limits\.jerk"):
        plan_path(ROBOT, [a, b], Limits(jerk=500.0))


def test_limits_are_validated() -> None:
    with pytest.raises(LimitsError, match="force"):
        Limits(force=-1.0)
    with pytest.raises(LimitsError, match="finite"):
        Limits(velocity=float("nan"))
    with pytest.raises(LimitsError, match="not a limit"):
        Limits.from_dict({"torque": 3.0})
    assert Limits.from_dict(Limits(jerk=100.0).to_dict()) == Limits(jerk=100.0)
