"""Payloads: validation, JSON, the combined rigid body, and a robot carrying one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner import ParameterError, Pose, Robot, RobotParams
from planner.dynamics import inverse_dynamics
from planner.model.payload import COM_BOUND, INERTIA_RTOL, Payload, PayloadError, PayloadRule
from planner.model.rigid_body import RigidBody, combine_rigid_bodies
from tests.support.payloads import off_centre_payload

# ---------------------------------------------------------------------------
# Validation


@pytest.mark.parametrize(
    ("args", "field", "rule"),
    [
        ((0.0, [0, 0, 0]), "mass", PayloadRule.POSITIVE),
        ((-0.1, [0, 0, 0]), "mass", PayloadRule.POSITIVE),
        ((float("nan"), [0, 0, 0]), "mass", PayloadRule.FINITE),
        ((float("inf"), [0, 0, 0]), "mass", PayloadRule.FINITE),
        (("0.2", [0, 0, 0]), "mass", PayloadRule.NUMBER),
        ((True, [0, 0, 0]), "mass", PayloadRule.NUMBER),
        ((0.2, [0, 0]), "com", PayloadRule.SHAPE),
        ((0.2, [0, float("nan"), 0]), "com", PayloadRule.FINITE),
        ((0.2, "up"), "com", PayloadRule.NUMBER),
        ((0.2, [0, 0, 0], np.eye(2)), "inertia", PayloadRule.SHAPE),
        ((0.2, [0, 0, 0], np.full((3, 3), np.inf)), "inertia", PayloadRule.FINITE),
        ((0.2, [0, 0, 0], [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]), "inertia", PayloadRule.SYMMETRIC),
        ((0.2, [0, 0, 0], np.diag([1.0, 1.0, -0.1])), "inertia", PayloadRule.POSITIVE_SEMIDEFINITE),
        ((0.2, [0, 0, 0], np.diag([1.0, 1.0, 2.1])), "inertia", PayloadRule.TRIANGLE_INEQUALITY),
        ((0.2, [0, 0, 0], np.diag([0.0, 0.0, 1e-4])), "inertia", PayloadRule.TRIANGLE_INEQUALITY),
    ],
)
def test_every_field_is_validated_naming_the_field_and_rule(
    args: tuple, field: str, rule: PayloadRule
) -> None:
    with pytest.raises(PayloadError) as info:
        Payload(*args)
    assert (info.value.field, info.value.rule) == (field, rule)
    assert info.value.name == f"payload.{field}"
    assert info.value.key == {"mass": "mass_kg", "com": "com_m", "inertia": "inertia_kg_m2"}[field]
    assert str(info.value).startswith(f"payload.{field}: ")
    assert isinstance(info.value, ParameterError)


@pytest.mark.parametrize(
    ("com", "distance", "in_m"),
    [([0, 0, 30], "30", "0, 0, 0.03"), ([12, -8, 33], "36.0139", "0.012, -0.008, 0.033"),
     ([0.6, 0.6, 0.6], "1.03923", "0.0006, 0.0006, 0.0006")],
)  # fmt: skip
def test_a_centre_of_mass_metres_away_is_refused_as_not_metres(
    com: list, distance: str, in_m: str
) -> None:
    """It was accepted: a 0.2 kg part 30 m above K* planned in 2.37 s."""
    for make in (
        lambda: Payload(0.2, com),
        lambda: Payload.from_dict({"mass_kg": 0.2, "com_m": com}),
    ):
        with pytest.raises(PayloadError) as info:
            make()
        e = info.value
        assert (e.field, e.key, e.rule) == ("com", "com_m", PayloadRule.NOT_METRES)
        assert str(e).startswith("payload.com: the centre of mass is in metres: ")
        assert f"is {distance} m from K*, more than 1 m" in str(e)
        assert f"is in mm, it is [{in_m}] m" in str(e)
        assert e.reason == str(e).removeprefix("payload.com: ")


def test_the_centre_of_mass_bound_is_the_distance_from_k_star() -> None:
    assert COM_BOUND == 1.0
    Payload(0.2, [0.0, 0.0, 1.0])  # on the bound: accepted
    Payload(0.2, [0.57, 0.57, 0.57])  # |c| = 0.987 m
    with pytest.raises(PayloadError, match="more than 1 m"):
        Payload(0.2, [0.0, 0.0, -1.0001])
    with pytest.raises(PayloadError, match="more than 1 m"):
        Robot.paper().with_payload(Payload(0.2, [0.0, 0.0, 30.0]))


def test_inertia_checks_accept_rounding_within_the_stated_tolerance() -> None:
    # A thin rod's moments (0, 1, 1) meet the triangle inequality with equality.
    Payload(0.1, [0, 0, 0], np.diag([0.0, 1e-4, 1e-4]))
    # A rotated matrix whose asymmetry and triangle excess are rounding-sized.
    eps = 0.5 * INERTIA_RTOL
    Payload(0.1, [0, 0, 0], [[1e-4, 1e-5 * (1 + eps), 0], [1e-5, 1e-4, 0], [0, 0, 1e-4]])
    Payload(0.1, [0, 0, 0], np.diag([1e-4, 1e-4, 2e-4 * (1 + eps)]))
    with pytest.raises(PayloadError, match="triangle"):
        Payload(0.1, [0, 0, 0], np.diag([1e-4, 1e-4, 2e-4 * (1 + 4 * INERTIA_RTOL)]))


def test_point_mass_by_default_and_stored_read_only_and_symmetric() -> None:
    part = Payload(0.2, (0.0, 0.0, 0.03))
    assert part.inertia.shape == (3, 3) and not part.inertia.any()
    tilted = off_centre_payload()
    np.testing.assert_array_equal(tilted.inertia, tilted.inertia.T)
    for a in (part.com, part.inertia):
        with pytest.raises(ValueError):
            a[0] = 1.0


def test_compared_and_hashed_by_value() -> None:
    a, b = off_centre_payload(), off_centre_payload()
    assert a == b and hash(a) == hash(b) and a is not b
    assert a != Payload(0.2, a.com + 1e-9, a.inertia)
    assert a != Payload(0.2000001, a.com, a.inertia)
    assert len({a, b}) == 1


# ---------------------------------------------------------------------------
# JSON


def test_json_round_trip_with_si_named_keys() -> None:
    part = off_centre_payload()
    data = json.loads(json.dumps(part.to_dict()))
    assert set(data) == {"mass_kg", "com_m", "inertia_kg_m2"}
    assert Payload.from_dict(data) == part
    assert Payload.from_dict({"mass_kg": 0.1, "com_m": [0, 0, 0.02]}) == Payload(0.1, [0, 0, 0.02])


@pytest.mark.parametrize(
    ("data", "field", "rule"),
    [
        ({"mass_kg": 0.1, "com_m": [0, 0, 0], "mass": 1}, "mass", PayloadRule.KNOWN_KEYS),
        ({"com_m": [0, 0, 0]}, "mass", PayloadRule.REQUIRED),
        ({"mass_kg": 0.1}, "com", PayloadRule.REQUIRED),
        ({"mass_kg": -1, "com_m": [0, 0, 0]}, "mass", PayloadRule.POSITIVE),
        ([0.1, [0, 0, 0]], "payload", PayloadRule.SHAPE),
    ],
)
def test_from_dict_errors(data: object, field: str, rule: PayloadRule) -> None:
    with pytest.raises(PayloadError) as info:
        Payload.from_dict(data)  # type: ignore[arg-type]
    assert (info.value.field, info.value.rule) == (field, rule)


# ---------------------------------------------------------------------------
# One rigid body from two


def _cloud_inertia(masses: np.ndarray, points: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre and inertia about that centre of point masses, summed directly."""
    m = float(masses.sum())
    c = masses @ points / m
    d = points - c
    inertia = np.einsum("k,kij->ij", masses, (d**2).sum(1)[:, None, None] * np.eye(3))
    inertia -= np.einsum("k,ki,kj->ij", masses, d, d)
    return m, c, inertia


def test_combination_equals_the_union_of_two_point_clouds() -> None:
    """The parallel-axis combination against one cloud of point masses summed directly."""
    rng = np.random.default_rng(43)
    for trial in range(20):
        ma, mb = rng.uniform(0.01, 1.0, 7), rng.uniform(0.01, 1.0, 5)
        pa = rng.normal([0.0, 0.0, 0.0], 0.02, (7, 3))
        pb = rng.normal(rng.normal(0, 0.05, 3), 0.01, (5, 3))
        a = RigidBody(*_cloud_inertia(ma, pa))
        b = RigidBody(*_cloud_inertia(mb, pb))
        mass, com, inertia = _cloud_inertia(np.r_[ma, mb], np.r_[pa, pb])
        both = combine_rigid_bodies(a, b)
        msg = f"trial {trial}"
        assert both.mass == pytest.approx(mass, rel=1e-14), msg
        np.testing.assert_allclose(both.com, com, rtol=0, atol=1e-15, err_msg=msg)
        np.testing.assert_allclose(both.inertia, inertia, rtol=0, atol=1e-14 * mass, err_msg=msg)
        np.testing.assert_allclose(
            both.inertia_about_origin,
            _cloud_inertia(np.r_[ma, mb], np.r_[pa, pb] - com)[2]
            + mass * ((com @ com) * np.eye(3) - np.outer(com, com)),
            rtol=0,
            atol=1e-14 * mass,
        )
        # Valid payload inertias stay valid payload inertias.
        Payload(both.mass, both.com, both.inertia)


# ---------------------------------------------------------------------------
# In the parameters and the robot


def test_params_carry_the_payload_and_round_trip_through_their_dict() -> None:
    part = off_centre_payload()
    p = RobotParams(payload=part, platform_com=(0.0, 0.001, -0.002))
    assert p.payload is part
    assert p.total_moving_mass == pytest.approx(0.673 + 0.2)
    data = json.loads(json.dumps(p.to_dict()))
    assert data["payload"] == part.to_dict()
    assert data["platform_com"] == [0.0, 0.001, -0.002]
    again = RobotParams(**data)
    assert again.payload == part and again.platform_com == p.platform_com
    plain = RobotParams().to_dict()
    assert "payload" not in plain and "platform_com" not in plain  # as before payloads
    assert RobotParams(**plain).payload is None
    assert "platform_com" not in RobotParams(payload=part).to_dict()
    body = p.loaded_platform
    assert body.mass == pytest.approx(0.493 + 0.2, rel=1e-15)
    np.testing.assert_allclose(
        body.com, (0.493 * np.array(p.platform_com) + 0.2 * part.com) / 0.693, atol=1e-16
    )
    empty = RobotParams()
    assert empty.loaded_platform is empty.platform_body


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"payload": 0.2}, "payload"),
        ({"payload": {"mass_kg": 0.0, "com_m": [0, 0, 0]}}, "payload.mass"),
        ({"platform_com": (0.0, 0.0)}, "platform_com"),
        ({"platform_com": (0.0, float("nan"), 0.0)}, "platform_com"),
    ],
)
def test_params_reject_a_bad_payload_or_platform_centre(changes: dict, name: str) -> None:
    with pytest.raises(ParameterError) as info:
        RobotParams(**changes)
    assert info.value.name == name


def test_with_payload_returns_a_new_robot_and_replaces_the_payload() -> None:
    robot = Robot.paper("spherical_at_motor")
    same = robot.with_payload(None)
    assert same is not robot and same.params is robot.params and same.mode == robot.mode
    part = off_centre_payload()
    loaded = robot.with_payload(part)
    assert loaded.payload == part and robot.payload is None
    assert loaded.params.joint_order is robot.params.joint_order
    heavier = loaded.with_payload(Payload(0.5, [0, 0, 0.02]))
    assert heavier.payload == Payload(0.5, [0, 0, 0.02])  # replaced, not added
    assert heavier.params.total_moving_mass == pytest.approx(robot.params.total_moving_mass + 0.5)
    assert loaded.with_payload(off_centre_payload()).params is loaded.params
    with pytest.raises(ParameterError, match="payload"):
        robot.with_payload({"mass_kg": 0.2, "com_m": [0, 0, 0]})  # type: ignore[arg-type]
    assert "payload=Payload(mass=0.2" in repr(loaded)


def test_unloading_gives_the_empty_robots_dynamics_bit_for_bit() -> None:
    empty = Robot.paper()
    unloaded = empty.with_payload(off_centre_payload()).with_payload(None)
    assert unloaded.params is not empty.params and unloaded.payload is None
    pose = Pose(np.array([0.02, -0.01, 0.13]), np.eye(3))
    twist = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    accel = np.array([1.0, 2.0, -0.5, 3.0, -2.0, 1.0])
    f_empty = inverse_dynamics(empty.params, empty.mode, pose, twist, accel)
    f_unloaded = inverse_dynamics(unloaded.params, unloaded.mode, pose, twist, accel)
    np.testing.assert_array_equal(f_unloaded, f_empty)
    f_loaded = inverse_dynamics(
        empty.with_payload(off_centre_payload()).params, empty.mode, pose, twist, accel
    )
    assert np.abs(f_loaded - f_empty).max() > 0.1
