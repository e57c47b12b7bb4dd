"""Units a new user gets wrong over HTTP: a 422 naming the member and saying metres."""

from __future__ import annotations

import pytest

from tests.support.api import GOAL, HOME, auth

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.mark.parametrize("com", [[0, 0, 30], [0, 0, 130], [20, 0, 0]])
def test_a_payload_centre_of_mass_in_mm_is_refused_naming_com_m(client, com) -> None:
    """[0, 0, 30] was planned and certified (done); 130 was refused only by the schema's 100."""
    body = {"waypoints": [HOME, GOAL], "payload": {"mass_kg": 0.2, "com_m": com}}
    r = client.post("/v1/plans", json=body, headers=auth())
    assert r.status_code == 422, r.text
    problem = r.json()
    assert problem["type"] == "urn:planar-robot:problem:validation"
    (error,) = problem["errors"]
    assert error["pointer"] == "/payload/com_m" and error["code"] == "not_metres"
    shown = ", ".join(f"{v:g}" for v in com)
    in_m = ", ".join(f"{v / 1000:g}" for v in com)
    assert error["detail"].startswith("payload.com_m: the centre of mass is in metres: ")
    assert f"if [{shown}] is in mm, it is [{in_m}] m" in error["detail"]
    assert problem["detail"] == error["detail"]


def test_a_payload_centre_of_mass_in_metres_is_still_planned(client) -> None:
    body = {"waypoints": [HOME, GOAL], "payload": {"mass_kg": 0.2, "com_m": [0, 0, 0.03]}}
    r = client.post("/v1/plans", json=body, headers=auth())
    assert r.status_code in (201, 202), r.text


@pytest.mark.parametrize("angle", [400.0, -361.0])
def test_an_angle_beyond_a_full_turn_is_refused_in_degrees(client, angle) -> None:
    """rpy_deg is degrees: beyond +-360 it is a 422 on the member, in degrees (up to 3600
    passed the schema and was then refused by the planner as radians typed for degrees)."""
    goal = {**GOAL, "rpy_deg": [0.0, 0.0, angle]}
    r = client.post("/v1/plans", json={"waypoints": [HOME, goal]}, headers=auth())
    assert r.status_code == 422, r.text
    (error,) = r.json()["errors"]
    assert error["pointer"] == "/waypoints/1/rpy_deg/2", error
    assert "360" in error["detail"] and "rad" not in error["detail"], error
