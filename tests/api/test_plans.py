"""The planning API against a real app: worker processes (fake planner), SQLite store."""

from __future__ import annotations

import io
import json
import re
import sys
import time

import numpy as np
import pytest

from api.encoding.trajectory import COLUMNS
from planner.errors import InfeasiblePlanError
from planner.model.limits import Limits
from tests.support.api import (
    GOAL,
    HOME,
    auth,
    wait_plan,
)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def create(client, name=None, waypoints=None, headers=None, **body):
    payload = {"waypoints": waypoints or [HOME, GOAL], **body}
    if name is not None:
        payload["name"] = name
    return client.post("/v1/plans", json=payload, headers={**auth(), **(headers or {})})


def assert_problem(r, status, kind=None):
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["status"] == status
    assert body["title"] and "detail" in body and body["instance"]
    if kind is not None:
        assert body["type"] == f"urn:planar-robot:problem:{kind}", body
    return body


# robot and kinematics ---------------------------------------------------------


def test_robot(client):
    r = client.get("/v1/robot", headers=auth())
    assert r.status_code == 200
    body = r.json()
    assert body["variant"] == "revolute_at_motor"
    assert body["default_limits"]["force"] == 13.0
    assert body["params"]["link_length"] > 0


def test_inverse_then_forward_round_trip(client):
    pose = {"position": [0.02, -0.01, 0.13], "rpy_deg": [3.0, -2.0, 15.0]}
    r = client.post("/v1/kinematics/inverse", json={"poses": [pose]}, headers=auth())
    assert r.status_code == 200, r.text
    answer = r.json()["poses"][0]
    assert answer["reachable"] and answer["violations"] == []
    motors = answer["motors"]
    assert np.asarray(motors).shape == (3, 2)
    r = client.post("/v1/kinematics/forward", json={"motors": motors}, headers=auth())
    assert r.status_code == 200, r.text
    first = r.json()["poses"][0]
    np.testing.assert_allclose(first["position"], pose["position"], atol=1e-9)
    np.testing.assert_allclose(first["rpy_deg"], pose["rpy_deg"], atol=1e-7)


def test_inverse_answers_pose_by_pose(client):
    """An unreachable pose is reported in its place; the others are answered as usual.

    The oracle is the planner's own ``Robot.solve_inverse`` on each pose alone.
    """
    from planner.model.pose import Pose
    from planner.robot import Robot

    poses = [
        HOME,
        {"position": [0.0, 0.0, 0.9]},  # too high: the links cannot reach
        GOAL,
        {"position": [0.4, 0.0, 0.13]},  # a motor off the table
    ]
    r = client.post("/v1/kinematics/inverse", json={"poses": poses}, headers=auth())
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["all_reachable"] is False and body["unreachable"] == [1, 3]
    robot = Robot.paper()
    for pose, answer in zip(poses, body["poses"], strict=True):
        alone = robot.solve_inverse(
            Pose.from_rpy(pose["position"], np.radians(pose.get("rpy_deg", [0, 0, 0])))
        )
        assert answer["reachable"] == bool(alone.reachable)
        expected = np.where(np.isfinite(alone.motors), alone.motors, np.nan)
        got = np.array([[np.nan if v is None else v for v in m] for m in answer["motors"]])
        np.testing.assert_allclose(got, expected, atol=1e-12)
        assert bool(answer["violations"]) != answer["reachable"]
    assert body["poses"][1]["violations"][0]["constraint"] == "height"
    assert body["poses"][1]["violations"][0]["margin"] < 0
    assert body["poses"][1]["motors"][0] == [None, None]  # undefined, not made up
    table = [v["constraint"] for v in body["poses"][3]["violations"]]
    assert "table" in table, body["poses"][3]


def test_forward_degenerate_motors(client):
    r = client.post("/v1/kinematics/forward", json={"motors": [[0, 0]] * 3}, headers=auth())
    assert_problem(r, 422, "invalid-geometry")


def test_forward_without_assembly_says_which_links_cannot_close_and_by_how_much(client):
    """A motor off the table (x = 0.9 m): 200, no poses, and why (it was a bare empty list)."""
    from planner.model.pose import Pose
    from planner.robot import Robot

    robot = Robot.paper()
    home = np.asarray(robot.inverse_kinematics(robot.home_pose()))
    motors = home.copy()
    motors[0] = [0.9, 0.0]
    r = client.post("/v1/kinematics/forward", json={"motors": motors.tolist()}, headers=auth())
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["poses"] == []
    # By hand: two rods of 0.2 m and the joints 0.06 * sqrt(3) m apart on the platform.
    reach = 2 * 0.2 + 0.06 * 3**0.5
    expected = sorted(
        (
            (i, j, float(np.hypot(*(motors[i] - motors[j]))))
            for i, j in ((0, 1), (0, 2), (1, 2))
            if np.hypot(*(motors[i] - motors[j])) > reach
        ),
        key=lambda e: -e[2],
    )
    assert [o["links"] for o in body["out_of_reach"]] == [[i, j] for i, j, _ in expected]
    assert len(expected) == 2  # motor 0 is too far from both others
    for o, (_, _, d) in zip(body["out_of_reach"], expected, strict=True):
        assert o["distance_m"] == pytest.approx(d, abs=1e-12)
        assert o["excess_m"] == pytest.approx(d - reach, abs=1e-12)
    first = body["out_of_reach"][0]
    assert body["reason"].startswith("the links cannot close: motors 0 and")
    assert f"{first['excess_m']:.4g} m more than links" in body["reason"]
    assert "motor 0 at (0.9, 0) m is off the 0.93 x 0.66 m table" in body["reason"]
    # The bound is a true necessary condition: no reachable pose puts two motors farther.
    rng = np.random.default_rng(7)
    base = robot.home_pose()
    n = 400
    poses = Pose.from_rpy(
        base.position + rng.uniform([-0.15, -0.15, -0.08], [0.15, 0.15, 0.06], (n, 3)),
        np.radians(rng.uniform(-30, 30, (n, 3))),
    )
    solved = robot.solve_inverse(poses)
    ok = solved.motors[np.atleast_1d(solved.reachable)]
    assert len(ok) > 50
    pair = np.linalg.norm(ok[:, [0, 0, 1]] - ok[:, [1, 2, 2]], axis=-1)
    assert pair.max() < reach
    # With an assembly, no reason.
    r = client.post("/v1/kinematics/forward", json={"motors": home.tolist()}, headers=auth())
    assert r.json()["poses"] and r.json()["reason"] is None and r.json()["out_of_reach"] == []


# plan lifecycle ---------------------------------------------------------------


def test_create_returns_202_queued_with_location_then_done(client):
    r = create(client, name="lifecycle")
    assert r.status_code == 202, r.text
    body = r.json()
    assert body["status"] in ("queued", "running")
    assert r.headers["location"] == f"/v1/plans/{body['id']}"
    done = wait_plan(client, body["id"])
    assert done["status"] == "done", done
    assert done["duration"] == pytest.approx(0.2)
    assert done["samples"] == 41
    assert done["certificate"]["binding"]
    assert done["started_at"] and done["finished_at"]


def test_a_plan_request_may_carry_a_payload(client):
    part = {"mass_kg": 0.2, "com_m": [0.0, 0.0, 0.02]}
    r = create(client, name="payload", payload=part)
    assert r.status_code == 202, r.text
    assert wait_plan(client, r.json()["id"])["status"] == "done"
    stored = client.get(f"/v1/plans/{r.json()['id']}/request", headers=auth()).json()
    assert stored["payload"] == {**part, "inertia_kg_m2": [[0.0] * 3] * 3}  # a point mass
    again = create(client, **{k: v for k, v in stored.items() if v is not None})
    assert again.status_code == 202, again.text  # the stored request is a body to send again
    plain = create(client).json()["id"]
    assert client.get(f"/v1/plans/{plain}/request", headers=auth()).json()["payload"] is None
    # GET /v1/plans/{id} and the list show it too (null for the empty platform).
    shown = client.get(f"/v1/plans/{r.json()['id']}", headers=auth()).json()
    assert shown["payload"] == stored["payload"]
    assert client.get(f"/v1/plans/{plain}", headers=auth()).json()["payload"] is None
    listed = client.get("/v1/plans", params={"name": "payload"}, headers=auth()).json()["items"]
    assert listed and all(p["payload"] == stored["payload"] for p in listed)
    for plan_id in (again.json()["id"], plain):  # leave the worker free for the next test
        assert wait_plan(client, plan_id)["status"] == "done"


def test_trajectory_formats_agree(client):
    plan_id = create(client).json()["id"]
    assert wait_plan(client, plan_id)["status"] == "done"
    url = f"/v1/plans/{plan_id}/trajectory"
    js = client.get(url, headers=auth()).json()
    csv = client.get(url, headers={**auth(), "Accept": "text/csv"})
    assert csv.headers["content-type"].startswith("text/csv")
    npy = client.get(url, headers={**auth(), "Accept": "application/x-npy"})
    octet = client.get(url, headers={**auth(), "Accept": "application/octet-stream"})
    assert npy.content == octet.content
    rec = np.load(io.BytesIO(npy.content), allow_pickle=False)
    assert rec.dtype.names == COLUMNS and len(rec) == 41
    rows = np.loadtxt(io.StringIO(csv.text), delimiter=",", skiprows=1)
    assert csv.text.splitlines()[0].split(",") == list(COLUMNS)
    np.testing.assert_array_equal(rows[:, 0], js["times"])
    np.testing.assert_array_equal(rec["t"], js["times"])
    np.testing.assert_array_equal(rec["m2y_f"], np.asarray(js["motor_force"])[:, 2, 1])
    assert np.asarray(js["motors"]).shape == (41, 3, 2)
    # CSV floats: exact, and no longer than the shortest %.{p}g that reads back exactly
    fields = [line.split(",") for line in csv.text.splitlines()[1:]]
    values = np.column_stack([rec[c] for c in COLUMNS])
    for row, expected in zip(fields, values, strict=True):
        for text, v in zip(row, expected, strict=True):
            assert float(text) == v, (text, v)
            shortest = next(f"{v:.{p}g}" for p in range(1, 18) if float(f"{v:.{p}g}") == v)
            assert len(text.removesuffix(".0")) <= len(shortest), (text, shortest)


def test_trajectory_resampled(client):
    plan_id = create(client).json()["id"]
    wait_plan(client, plan_id)
    r = client.get(f"/v1/plans/{plan_id}/trajectory?rate_hz=500", headers=auth())
    assert r.status_code == 200
    times = np.asarray(r.json()["times"])
    assert len(times) == 101 and times[-1] == pytest.approx(0.2)
    # The resampled motors agree with the stored ones at the shared instants.
    stored = client.get(f"/v1/plans/{plan_id}/trajectory", headers=auth()).json()
    np.testing.assert_allclose(
        np.asarray(r.json()["motors"])[::10], np.asarray(stored["motors"])[::4], atol=1e-9
    )


def test_trajectory_errors(client):
    plan_id = create(client, name="sleep:0.5").json()["id"]
    r = client.get(f"/v1/plans/{plan_id}/trajectory", headers=auth())
    assert_problem(r, 409, "plan-not-done")
    wait_plan(client, plan_id)
    url = f"/v1/plans/{plan_id}/trajectory"
    assert_problem(client.get(url, headers={**auth(), "Accept": "image/png"}), 406)
    for bad in ("0", "-1", "nan", "inf", "1e9"):
        assert_problem(client.get(f"{url}?rate_hz={bad}", headers=auth()), 422, "validation")
    assert_problem(client.get("/v1/plans/nope/trajectory", headers=auth()), 404, "not-found")


def test_list_filters_and_paging(client):
    ids = [create(client, name="listed").json()["id"] for _ in range(3)]
    for i in ids:
        wait_plan(client, i)
    r = client.get("/v1/plans?name=listed&limit=2", headers=auth())
    page = r.json()
    assert page["total"] == 3 and len(page["items"]) == 2
    assert [p["id"] for p in page["items"]] == ids[::-1][:2]  # newest first
    r = client.get("/v1/plans?name=listed&limit=2&offset=2", headers=auth())
    assert [p["id"] for p in r.json()["items"]] == [ids[0]]
    r = client.get("/v1/plans?status=done&method=path&name=listed", headers=auth())
    assert r.json()["total"] == 3
    assert client.get("/v1/plans?status=failed&name=listed", headers=auth()).json()["total"] == 0
    # the name filter is an exact match, as documented: no prefix, case or wildcard matches
    for near in ("liste", "Listed", "listed ", "list%", "list*", "%"):
        assert client.get("/v1/plans", params={"name": near}, headers=auth()).json()["total"] == 0
    assert_problem(client.get("/v1/plans?status=bogus", headers=auth()), 422, "validation")
    assert_problem(client.get("/v1/plans?limit=0", headers=auth()), 422, "validation")


def test_a_query_parameter_given_twice_is_refused_naming_it(client):
    """One value per parameter: FastAPI alone would use the last one silently."""
    for url, name in (
        ("/v1/plans?name=a&name=b", "name"),
        ("/v1/plans?limit=2&status=done&limit=3", "limit"),
        ("/v1/executions?plan_id=&plan_id=x&plan_id=%26", "plan_id"),
    ):
        r = client.get(url, headers=auth())
        assert_problem(r, 422, "validation")
        (error,) = r.json()["errors"]
        assert error["parameter"] == name and error["in"] == "query", error
        given = url.count(f"{name}=")
        assert error["detail"] == f"given {given} times; give it once", error
    assert client.get("/v1/plans?name=a&limit=2", headers=auth()).status_code == 200


def test_an_unknown_query_parameter_is_refused_naming_it(client):
    """A misspelt filter would otherwise be ignored: ?stauts=done listed every plan."""
    r = client.get("/v1/plans?stauts=done", headers=auth())
    assert_problem(r, 422, "validation")
    (error,) = r.json()["errors"]
    assert error["parameter"] == "stauts" and error["in"] == "query", error
    assert error["detail"] == "unknown query parameter; did you mean 'status'?", error
    r = client.get("/v1/executions?zzz=1", headers=auth())
    (error,) = r.json()["errors"]
    assert error["parameter"] == "zzz" and "this route takes: " in error["detail"], error
    assert "plan_id" in error["detail"]
    assert client.get("/v1/plans?status=done&limit=2", headers=auth()).status_code == 200


def test_idempotency_key_returns_the_same_plan(client):
    key = {"Idempotency-Key": "cell-7-job-42"}
    first = create(client, name="idem", headers=key)
    again = create(client, name="idem", headers=key)
    assert first.status_code == again.status_code == 202
    assert first.json()["id"] == again.json()["id"]
    assert again.headers["idempotency-replayed"] == "true"
    assert client.get("/v1/plans?name=idem", headers=auth()).json()["total"] == 1
    other = create(client, name="other body", headers=key)
    assert_problem(other, 409, "idempotency-conflict")


def test_failed_plan_carries_the_planners_explanation(client):
    plan_id = create(client, name="infeasible").json()["id"]
    failed = wait_plan(client, plan_id)
    assert failed["status"] == "failed"
    err = failed["error"]
    assert err["type"] == "urn:planar-robot:problem:infeasible"
    inf = err["infeasibility"]
    assert inf["constraint"] == "force" and inf["motor_axis"] == "motor 1 x"
    assert inf["required"] == 20.5 and inf["limit"] == 13.0 and inf["smallest_feasible"] == 20.6
    assert inf["unit"] == "N"
    assert "needs 20.5 N, limit 13 N; feasible from a limit of 20.6 N" in err["detail"], err
    # a complete problem document: the status it stands for, and where
    assert err["status"] == 422 and err["instance"] == f"/v1/plans/{plan_id}"
    assert failed["links"]["request"] == f"/v1/plans/{plan_id}/request"
    r = client.get(failed["links"]["request"], headers=auth())
    assert r.status_code == 200, r.text
    request = r.json()
    assert request["name"] == "infeasible" and request["method"] == "path"
    assert request["waypoints"] == [HOME, GOAL] and request["limits"]["force"] == 13.0
    # ... which is a body to send again
    again = client.post("/v1/plans", json=request, headers=auth())
    assert again.status_code == 202, again.text
    assert_problem(client.get("/v1/plans/missing/request", headers=auth()), 404, "not-found")


def test_planner_bug_and_worker_crash_fail_the_plan_not_the_service(client):
    bug = wait_plan(client, create(client, name="bug").json()["id"])
    assert bug["status"] == "failed" and "RuntimeError" in bug["error"]["detail"]
    crash = wait_plan(client, create(client, name="crash").json()["id"])
    assert crash["status"] == "failed"
    assert crash["error"]["type"] == "urn:planar-robot:problem:worker-crashed"
    for failed in (bug, crash):  # the service's fault, not the request's
        assert failed["error"]["status"] == 500
        assert failed["error"]["instance"] == f"/v1/plans/{failed['id']}"
    # The worker is replaced: the next plan succeeds.
    assert wait_plan(client, create(client).json()["id"], timeout=60)["status"] == "done"


def test_time_budget(client):
    r = create(client, name="sleep:10", time_budget_s=0.5)
    failed = wait_plan(client, r.json()["id"])
    assert failed["status"] == "failed"
    assert failed["error"]["type"] == "urn:planar-robot:problem:time-budget-exceeded"
    assert "0.5 s" in failed["error"]["detail"]
    assert "(its time_budget_s)" in failed["error"]["detail"]
    assert failed["error"]["status"] == 422


def test_time_budget_above_the_cap_is_refused_naming_the_cap(client):
    """Above the server's cap (120 s, settings_for) is a 422 at submission, nothing stored;
    it used to be accepted, stored as asked, and cut to the cap when planning."""
    body = assert_problem(create(client, name="over-cap", time_budget_s=121), 422, "validation")
    for word in ("time_budget_s", "121 s", "120 s", "PLANAR_PLAN_TIME_BUDGET_S"):
        assert word in body["detail"], body["detail"]
    (error,) = body["errors"]
    assert error["pointer"] == "/time_budget_s"
    assert (error["value"], error["limit"]) == (121, 120)
    assert error["setting"] == "PLANAR_PLAN_TIME_BUDGET_S"
    stored = client.get("/v1/plans", params={"name": "over-cap"}, headers=auth()).json()
    assert stored["total"] == 0
    # At the cap is accepted and kept as asked.
    r = create(client, name="at-cap", time_budget_s=120)
    assert r.status_code == 202, r.text
    request = client.get(f"/v1/plans/{r.json()['id']}/request", headers=auth()).json()
    assert request["time_budget_s"] == 120


def test_delete_cancels_running_plan(client):
    plan_id = create(client, name="sleep:20").json()["id"]
    end = time.monotonic() + 60  # a precondition: a worker may still be starting on a busy host
    while client.get(f"/v1/plans/{plan_id}", headers=auth()).json()["status"] != "running":
        assert time.monotonic() < end
        time.sleep(0.02)
    r = client.delete(f"/v1/plans/{plan_id}", headers=auth())
    assert r.status_code == 204
    assert_problem(client.get(f"/v1/plans/{plan_id}", headers=auth()), 404)
    assert_problem(client.delete(f"/v1/plans/{plan_id}", headers=auth()), 404)
    # The worker was freed: a new plan runs promptly.
    assert wait_plan(client, create(client).json()["id"], timeout=60)["status"] == "done"


def test_delete_done_plan(client):
    plan_id = create(client).json()["id"]
    wait_plan(client, plan_id)
    assert client.delete(f"/v1/plans/{plan_id}", headers=auth()).status_code == 204
    assert_problem(client.get(f"/v1/plans/{plan_id}/trajectory", headers=auth()), 404)


# refused input ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("body", "pointer"),
    [
        ({"waypoints": [HOME]}, "/waypoints"),
        ({"waypoints": [HOME, {"position": [0, 0]}]}, "/waypoints/1/position"),
        ({"waypoints": [HOME, GOAL], "method": "magic"}, "/method"),
        ({"waypoints": [HOME, GOAL], "limits": {"force": -1}}, "/limits/force"),
        ({"waypoints": [HOME, GOAL], "limits": {"torque": 1}}, "/limits/torque"),
        ({"waypoints": [HOME, {"position": [0, 0, 0.1], "quaternion": [0, 0, 0, 0]}]},
         "/waypoints/1/quaternion"),
        ({"waypoints": [HOME, {**GOAL, "quaternion": [0, 0, 0, 1]}]}, "/waypoints/1"),
        ({"waypoints": [HOME, GOAL], "payload": {"mass_kg": 0, "com_m": [0, 0, 0]}},
         "/payload/mass_kg"),
        ({"waypoints": [HOME, GOAL], "payload": {"mass_kg": 0.2}}, "/payload/com_m"),
        ({"waypoints": [HOME, GOAL], "payload": {"mass_kg": 0.2, "com_m": [0, 0, 0], "v": 1}},
         "/payload/v"),
        ({"waypoints": [HOME, GOAL], "payload": {"mass_kg": 0.2, "com_m": [0, 0, 0],
          "inertia_kg_m2": [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 3e-4]]}},
         "/payload/inertia_kg_m2"),
        ({"waypoints": [HOME, GOAL], "payload": {"mass_kg": 0.2, "com_m": [0, 0, 0],
          "inertia_kg_m2": [[1e-4, 5e-5, 0], [0, 1e-4, 0], [0, 0, 1e-4]]}},
         "/payload/inertia_kg_m2"),
    ],
)  # fmt: skip
def test_validation_errors_point_at_the_field(client, body, pointer):
    r = client.post("/v1/plans", json=body, headers=auth())
    problem = assert_problem(r, 422, "validation")
    assert pointer in [e.get("pointer") for e in problem["errors"]], problem


# almost right ---------------------------------------------------------------------


def problem_of(client, body, path="/v1/plans"):
    r = client.post(path, json=body, headers=auth())
    return assert_problem(r, 422, "validation")


@pytest.mark.parametrize(
    ("quaternion", "norm"),
    [([0, 0, 0, 2], "2.0"), ([0, 0, 0, 0], "0.0"), ([0, 0, 90, 1], "90.00556"),
     ([10, 0, 0, 0], "10.0"), ([0, 0, 0, 1 + 2e-6], "1.000002")],
)  # fmt: skip
def test_quaternion_not_unit_length_is_refused(client, quaternion, norm):
    """Not normalised silently; degrees typed into a quaternion get this message too."""
    body = {"waypoints": [HOME, {"position": [0, 0, 0.13], "quaternion": quaternion}]}
    problem = problem_of(client, body)
    (error,) = problem["errors"]
    assert error["pointer"] == "/waypoints/1/quaternion"
    assert error["code"] == "quaternion_not_unit"
    assert f"quaternion is not unit length (|q| = {norm})" in error["detail"], error
    assert "cone" not in problem["detail"]


def test_quaternion_within_1e6_of_unit_length_is_accepted(client):
    q = [0.0, 0.0, np.sin(0.05), np.cos(0.05) * (1 + 9e-7)]
    r = create(client, waypoints=[HOME, {"position": [0.03, 0.01, 0.13], "quaternion": q}])
    assert r.status_code == 202, r.text


@pytest.mark.parametrize(
    ("body", "pointer"),
    [
        ({"waypoints": [HOME, GOAL], "limits": {"force": True}}, "/limits/force"),
        ({"waypoints": [HOME, GOAL], "limits": {"velocity": "1"}}, "/limits/velocity"),
        ({"waypoints": [HOME, {"position": [0, 0, True]}]}, "/waypoints/1/position/2"),
        ({"waypoints": [HOME, GOAL], "time_budget_s": False}, "/time_budget_s"),
    ],
)
def test_booleans_and_strings_are_not_numbers(client, body, pointer):
    problem = problem_of(client, body)
    assert [e["pointer"] for e in problem["errors"]] == [pointer], problem
    assert problem["errors"][0]["code"] == "float_type"


@pytest.mark.parametrize("method", ["path", "optimal"])
def test_same_start_and_goal_refused_at_once(client, method):
    same = {"position": [0.0, 0.0, 0.13], "rpy_deg": [0, 0, 0]}
    problem = problem_of(client, {"method": method, "waypoints": [HOME, same]})
    assert problem["errors"][0]["pointer"] == "/waypoints/1"
    assert "start equals the goal" in problem["detail"]
    # a pose given twice in a row, too; a loop back to the start is a motion
    problem = problem_of(client, {"method": method, "waypoints": [HOME, GOAL, GOAL]})
    assert problem["errors"][0]["pointer"] == "/waypoints/2"
    assert "waypoint 2 equals waypoint 1" in problem["detail"]
    r = create(client, method=method, waypoints=[HOME, GOAL, HOME])
    assert r.status_code == 202, r.text


def test_positions_in_millimetres_are_named(client):
    robot_height = client.get("/v1/robot", headers=auth()).json()["params"]["link_length"]
    for path, key in (("/v1/plans", "waypoints"), ("/v1/kinematics/inverse", "poses")):
        body = {key: [HOME, {"position": [30, 10, 130]}]}
        problem = problem_of(client, body, path)
        assert problem["errors"][0]["pointer"] == f"/{key}/1/position"
        detail = problem["detail"]
        assert "metres" in detail and "z = 130 m" in detail, detail
        assert "[30, 10, 130] is in mm, it is [0.03, 0.01, 0.13] m" in detail, detail
        low, high = map(float, re.search(r"heights ([\d.]+) to ([\d.]+) m", detail).groups())
        assert 0 < low < 0.13 < high <= robot_height + 0.06, detail


@pytest.mark.parametrize(
    ("body", "pointer", "suggestion"),
    [
        ({"waypoints": [HOME, {"position": [0, 0, 0.13], "rpy": [0, 0, 5]}]},
         "/waypoints/1/rpy", "rpy_deg"),
        ({"waypoints": [HOME, GOAL], "limits": {"forces": 5}}, "/limits/forces", "force"),
        ({"waypoints": [HOME, GOAL], "time_budget": 5}, "/time_budget", "time_budget_s"),
        ({"waypoint": [HOME, GOAL]}, "/waypoint", "waypoints"),
    ],
)  # fmt: skip
def test_misspelt_members_get_a_suggestion(client, body, pointer, suggestion):
    problem = problem_of(client, body)
    error = next(e for e in problem["errors"] if e["pointer"] == pointer)
    assert error["code"] == "extra_forbidden"
    assert f"did you mean {suggestion!r}?" in error["detail"], error


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_refused(client, token):
    text = f'{{"waypoints": [{{"position": [{token}, 0, 0.13]}}, {{"position": [0, 0, 0.13]}}]}}'
    r = client.post(
        "/v1/plans", content=text, headers={**auth(), "Content-Type": "application/json"}
    )
    problem = assert_problem(r, 422, "validation")
    assert problem["errors"][0]["pointer"] == "/waypoints/0/position/0"


def test_malformed_json_refused(client):
    r = client.post(
        "/v1/plans", content=b"{not json", headers={**auth(), "Content-Type": "application/json"}
    )
    assert_problem(r, 422, "validation")


def test_malformed_json_says_where_the_parser_stopped(client):
    text = '{"method": "path", "waypoints": ['
    r = client.post(
        "/v1/plans", content=text, headers={**auth(), "Content-Type": "application/json"}
    )
    problem = assert_problem(r, 422, "validation")
    # The offset where a value is missing: the end of the text (json.loads says the same).
    with pytest.raises(json.JSONDecodeError) as info:
        json.loads(text)
    assert info.value.pos == len(text)
    (error,) = problem["errors"]
    assert error["position"] == len(text) and error["pointer"] == ""
    assert (
        error["detail"] == f"the body is not valid JSON: Expecting value at character {len(text)}"
    )
    assert problem["detail"] == f"body: {error['detail']}"


@pytest.mark.parametrize("path", ["/v1/plans", "/v1/kinematics/inverse", "/v1/plans/validate"])
def test_json_body_that_is_not_utf8_is_a_json_invalid_422_with_its_position(client, path):
    """A raw Latin-1 byte in the body: FastAPI answered a bare 400 "error parsing the body"."""
    prefix = '{"name": "caf\u00e9 ok", "method": "path", "x": "caf'.encode()  # 2-byte é
    raw = prefix + b"\xe9" + b'"}'
    # Independently: where Python's own UTF-8 decoder stops, in bytes and in characters.
    with pytest.raises(UnicodeDecodeError) as info:
        raw.decode("utf-8")
    assert info.value.start == len(prefix)
    characters = len(prefix.decode("utf-8"))
    assert characters == len(prefix) - 1  # the earlier é is two bytes, one character
    headers = {**auth(), "Content-Type": "application/json"}
    problem = assert_problem(client.post(path, content=raw, headers=headers), 422, "validation")
    (error,) = problem["errors"]
    assert error["code"] == "json_invalid" and error["pointer"] == ""
    assert error["position"] == characters and error["byte_offset"] == len(prefix)
    assert error["detail"].startswith("the body is not valid JSON: it is not UTF-8 text")
    assert "0xe9" in error["detail"] and error["detail"].endswith(f"at character {characters}")
    assert problem["detail"] == f"body: {error['detail']}"


@pytest.mark.parametrize("path", ["/v1/plans", "/v1/kinematics/inverse", "/v1/plans/validate"])
@pytest.mark.parametrize("depth", [10_000, 400_000])
def test_json_nested_too_deep_is_a_422_naming_the_limit(client, path, depth):
    text = "[" * depth + "]" * depth  # under 1 MiB: not a 413
    # The parser itself gives up on it (a RecursionError, not a JSONDecodeError).
    with pytest.raises(RecursionError):
        json.loads(text)
    headers = {**auth(), "Content-Type": "application/json"}
    problem = assert_problem(client.post(path, content=text, headers=headers), 422, "validation")
    (error,) = problem["errors"]
    assert error["code"] == "json_too_deep" and error["pointer"] == ""
    assert error["nesting_limit"] == sys.getrecursionlimit()
    assert error["detail"] == (
        "the body is not valid JSON: its arrays and objects nest deeper than the JSON parser "
        f"reads (about {sys.getrecursionlimit()} levels, Python's recursion limit)"
    )
    assert problem["detail"] == f"body: {error['detail']}"
    # Nested within the limit, the same kind of body is read and refused for its shape.
    shallow = "[" * 50 + "]" * 50
    refused = assert_problem(client.post(path, content=shallow, headers=headers), 422, "validation")
    assert refused["errors"][0]["code"] != "json_too_deep"
    assert client.get("/v1/robot", headers=auth()).status_code == 200


@pytest.mark.parametrize(
    "content_type", [None, "application/x-www-form-urlencoded", "text/plain; charset=utf-8"]
)
def test_a_body_not_sent_as_json_is_told_the_content_type(client, content_type):
    headers = auth() if content_type is None else {**auth(), "Content-Type": content_type}
    body = json.dumps({"waypoints": [HOME, GOAL]})
    r = client.post("/v1/plans", content=body, headers=headers)
    problem = assert_problem(r, 422, "validation")
    (error,) = problem["errors"]
    assert error["pointer"] == "" and error["code"] == "content_type"
    assert "must be JSON sent with Content-Type: application/json" in error["detail"]
    assert (content_type or "no Content-Type") in error["detail"]
    # The same body as JSON is a plan; a JSON body of the wrong shape keeps its own message.
    ok = client.post(
        "/v1/plans", content=body, headers={**auth(), "Content-Type": "application/json"}
    )
    assert ok.status_code == 202, ok.text
    wrong = client.post("/v1/plans", json=[1], headers=auth())
    assert "Content-Type" not in assert_problem(wrong, 422, "validation")["detail"]
    assert wait_plan(client, ok.json()["id"])["status"] == "done"


def test_body_over_one_mib_refused(client):
    big = json.dumps({"waypoints": [HOME] * 60_000}).encode()
    assert len(big) > 1024 * 1024
    r = client.post(
        "/v1/plans", content=big, headers={**auth(), "Content-Type": "application/json"}
    )
    assert_problem(r, 413, "body-too-large")

    def chunks():  # no Content-Length: counted while read
        for i in range(0, len(big), 65536):
            yield big[i : i + 65536]

    r = client.post(
        "/v1/plans", content=chunks(), headers={**auth(), "Content-Type": "application/json"}
    )
    assert_problem(r, 413, "body-too-large")


def test_more_than_10000_waypoints_refused(client):
    body = {"waypoints": [{"position": [0, 0, 0.13]}] * 10_001}
    r = client.post("/v1/plans", json=body, headers=auth())
    problem = assert_problem(r, 422, "validation")
    assert problem["errors"][0]["pointer"] == "/waypoints"


def test_unreachable_waypoint_refused_at_once(client):
    r = create(client, waypoints=[HOME, GOAL, {"position": [0.4, 0, 0.13]}])
    problem = assert_problem(r, 422, "unreachable-pose")
    assert problem["errors"][0]["pointer"] == "/waypoints/2"


def test_unknown_route_is_a_problem(client):
    assert_problem(client.get("/v2/nothing", headers=auth()), 404)
    assert_problem(client.put("/v1/robot", headers=auth()), 405)


# validate -----------------------------------------------------------------------


def _plan_document():
    from tests.support.api import fake_plan

    request = {
        "method": "path",
        "waypoints": [HOME, GOAL],
        "limits": {"force": 13.0, "velocity": 1.0},
        "robot_variant": "revolute_at_motor",
    }
    return fake_plan(request).to_dict()


def test_validate_uploaded_plan(client):
    doc = _plan_document()
    r = client.post("/v1/plans/validate", json={"plan": doc}, headers=auth())
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["valid"] is True and body["certificate"]["ratios"]
    # Tight limits: the same plan is rejected, with reasons.
    r = client.post(
        "/v1/plans/validate", json={"plan": doc, "limits": {"force": 0.01}}, headers=auth()
    )
    body = r.json()
    assert body["valid"] is False
    assert "force" in [x["check"] for x in body["rejections"]]


@pytest.mark.parametrize(
    "plan", [{}, {"format": "planar-robot/plan", "version": 99}, {"format": "x"}]
)
def test_validate_refuses_what_is_not_a_plan(client, plan):
    r = client.post("/v1/plans/validate", json={"plan": plan}, headers=auth())
    problem = assert_problem(r, 422, "validation")
    assert problem["errors"][0]["pointer"] == "/plan"


def test_validate_refuses_nan_inside_the_plan(client):
    doc = _plan_document()
    text = json.dumps({"plan": doc}).replace('"times": [0.0', '"times": [NaN', 1)
    r = client.post(
        "/v1/plans/validate", content=text, headers={**auth(), "Content-Type": "application/json"}
    )
    assert_problem(r, 422, "validation")


# health and metrics -------------------------------------------------------------


def test_health_and_readiness_are_open(client):
    assert client.get("/healthz").json() == {"status": "ok", "checks": {}}
    r = client.get("/readyz")
    assert r.status_code == 200 and r.json()["checks"]["store"] == "ok"


def test_metrics(client):
    client.get("/v1/robot", headers=auth())
    r = client.get("/metrics", headers=auth())
    assert r.status_code == 200
    text = r.text
    assert 'planar_http_requests_total{method="GET",route="/v1/robot",status="200"}' in text
    assert "planar_plans_total" in text and "planar_plans_outstanding" in text


def test_a_path_plan_request_may_start_and_end_moving(client):
    r = create(client, name="moving", start_speed=0.2, end_speed=0.1)
    assert r.status_code == 202, r.text
    assert wait_plan(client, r.json()["id"])["status"] == "done"
    stored = client.get(f"/v1/plans/{r.json()['id']}/request", headers=auth()).json()
    assert (stored["start_speed"], stored["end_speed"]) == (0.2, 0.1)
    plain = create(client).json()["id"]
    request = client.get(f"/v1/plans/{plain}/request", headers=auth()).json()
    assert (request["start_speed"], request["end_speed"]) == (None, None)
    optimal = create(client, method="optimal", start_speed=0.2)
    assert optimal.status_code == 422, optimal.text
    assert optimal.json()["errors"][0]["pointer"] == "/start_speed"
    negative = create(client, start_speed=-0.1)
    assert negative.status_code == 422, negative.text
    assert wait_plan(client, plain)["status"] == "done"  # leave the worker free


def test_an_optimal_plan_request_may_start_and_end_with_a_twist(client):
    twist = [0.3, 0.0, 0.0, 0.0, 0.0, 0.5]
    r = create(client, name="twist", method="optimal", start_twist=twist)
    assert r.status_code == 202, r.text
    assert wait_plan(client, r.json()["id"])["status"] == "done"
    stored = client.get(f"/v1/plans/{r.json()['id']}/request", headers=auth()).json()
    assert (stored["start_twist"], stored["end_twist"]) == (twist, None)
    path = create(client, end_twist=twist)
    assert path.status_code == 422, path.text
    assert path.json()["errors"][0]["pointer"] == "/end_twist"
    short = create(client, method="optimal", start_twist=twist[:5])
    assert short.status_code == 422, short.text


def test_the_planning_job_plans_from_the_requested_twist():
    request = {
        "method": "optimal",
        "waypoints": [{"position": [-0.05, 0.0, 0.13]}, {"position": [0.05, 0.02, 0.13]}],
        "limits": Limits().to_dict(),
        "robot_variant": "revolute_at_motor",
        "start_twist": [0.3, 0.1, 0.0, 0.0, 0.0, 0.5],
        "end_twist": [0.0, 0.2, 0.0, 0.0, 0.0, 0.0],
    }
    from api.planning.jobs import run_plan

    plan = run_plan(request)
    assert plan.method == "optimal"
    np.testing.assert_allclose(plan.twists[0], request["start_twist"], atol=1e-12)
    np.testing.assert_allclose(plan.twists[-1], request["end_twist"], atol=1e-6)
    with pytest.raises(InfeasiblePlanError) as info:
        run_plan({**request, "start_twist": [3.0, 0, 0, 0, 0, 0]})
    assert (info.value.reason.boundary, info.value.reason.constraint) == ("start", "velocity")


def test_an_unmet_moving_boundary_is_a_problem_naming_both_twists():
    from api.errors import problem_from_error
    from planner.errors import BoundaryStateUnmetError

    start, end = (0.3, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0,) * 6
    exc = BoundaryStateUnmetError("IPOPT: Maximum_CpuTime_Exceeded", start, end)
    problem = problem_from_error(exc)
    assert problem["type"] == "urn:planar-robot:problem:boundary-state-unmet"
    assert problem["failure"] == "IPOPT: Maximum_CpuTime_Exceeded"
    assert problem["start_twist"] == [0.3, 0, 0, 0, 0, 0] and problem["end_twist"] == [0.0] * 6
    assert "start twist [0.3, 0.0" in problem["detail"]


def test_the_planning_job_plans_from_the_requested_speed():
    from api.planning.jobs import run_plan  # the job itself, in this process

    request = {
        "method": "path",
        "waypoints": [{"position": [-0.01, 0.0, 0.12]}, {"position": [0.01, 0.0, 0.12]}],
        "limits": Limits().to_dict(),
        "robot_variant": "revolute_at_motor",
        "start_speed": 0.4,
    }
    plan = run_plan(request)
    np.testing.assert_allclose(plan.twists[0], [0.4, 0, 0, 0, 0, 0], atol=1e-12)
    with pytest.raises(InfeasiblePlanError) as info:
        run_plan({**request, "start_speed": 0.99})
    assert info.value.reason.boundary == "start"
    assert 0.8 < info.value.reason.limit < 0.9


def test_a_path_refusal_points_at_its_nearest_waypoint():
    from api.errors import problem_from_error
    from planner.errors import Constraint, PathOutsideWorkVolumeError, Violation

    violation = Violation(Constraint.DIRECT_SINGULARITY, (0, 1, 2), -0.0066)
    exc = PathOutsideWorkVolumeError(0.0, 0, violation, 0.25, "the measure is 0.0134")
    problem = problem_from_error(exc, pointer_base="/waypoints")
    assert problem["errors"][0]["pointer"] == "/waypoints/0"
    assert "the measure is 0.0134" in problem["errors"][0]["detail"]
    assert "the measure is 0.0134" in problem["detail"]


def test_an_id_in_another_uuid_form_is_told_the_form_to_use(client):
    plan_id = create(client).json()["id"]
    assert client.get(f"/v1/plans/{plan_id}", headers=auth()).status_code == 200
    for other in (plan_id.upper(), plan_id.replace("-", "")):
        r = client.get(f"/v1/plans/{other}", headers=auth())
        assert_problem(r, 404, "not-found")
        assert f"lower-case UUIDs with dashes: '{plan_id}'?" in r.json()["detail"]
    r = client.get("/v1/plans/no-such-plan", headers=auth())
    assert r.json()["detail"] == "there is no plan 'no-such-plan'"
