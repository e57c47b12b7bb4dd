"""Exact trajectories over HTTP: honest validation by upload and by id, bounded trajectories.

The app runs the real planner in its workers here: the plans are the planners'
own (toppra's and the optimal-control law), stored and validated by the service.
"""

from __future__ import annotations

import io
import json
import tracemalloc

import numpy as np
import pytest

from api.encoding import trajectory
from planner import Limits, Pose, Robot
from planner.model.payload import Payload
from planner.plan.plan import Plan
from planner.planning.toppra.planner import plan_path
from tests.support.api import auth, running_client, settings_for, sqlite_url, wait_plan

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

RATES_HZ = (100.0, 250.0, 1000.0, 4000.0, 10_000.0, 20_000.0)
MOVE = [
    {"position": [-0.06, 0.0, 0.13]},
    {"position": [0.05, 0.03, 0.14], "rpy_deg": [0.0, 0.0, 15.0]},
]


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    path = tmp_path_factory.mktemp("exact") / "plans.sqlite3"
    settings = settings_for(
        sqlite_url(path),
        planner="api.planning.jobs:run_plan",
        planning_processes=1,
        max_trajectory_bytes=4 * 1024 * 1024,
    )
    with running_client(settings) as (_, c):
        yield c


@pytest.fixture(scope="module")
def path_plan_id(client) -> str:
    r = client.post("/v1/plans", json={"waypoints": MOVE, "method": "path"}, headers=auth())
    assert r.status_code == 202, r.text
    done = wait_plan(client, r.json()["id"])
    assert done["status"] == "done", done
    assert done["certificate"]["exact"] is True
    assert done["method"] == done["plan_method"] == "path" and done["optimal_failure"] is None
    return done["id"]


def test_an_optimal_plan_that_fell_back_to_the_path_plan_says_so(client) -> None:
    # Three waypoints close together: the path plan through them is the faster.
    waypoints = [{"position": [0, 0, 0.13]}, {"position": [0.01, 0, 0.13]}]
    waypoints.append({"position": [0.03, 0, 0.13]})
    r = client.post("/v1/plans", json={"method": "optimal", "waypoints": waypoints}, headers=auth())
    assert r.status_code == 202, r.text
    done = wait_plan(client, r.json()["id"])
    assert done["status"] == "done", done
    assert done["method"] == "optimal"  # what was asked, as before
    assert done["plan_method"] == "path (optimal failed)"
    assert "is not below the path plan's" in done["optimal_failure"]
    # Independently: it is toppra's plan through the same waypoints, to the sample.
    poses = [Pose(np.array(w["position"], dtype=float), np.eye(3)) for w in waypoints]
    path = plan_path(Robot.paper(), poses, Limits())
    assert done["duration"] == pytest.approx(path.duration, rel=1e-9)
    assert done["samples"] == len(path.times)
    listed = client.get("/v1/plans", params={"method": "optimal"}, headers=auth()).json()
    assert [p["plan_method"] for p in listed["items"] if p["id"] == done["id"]] == [
        "path (optimal failed)"
    ]


def _document(**robot: object) -> dict:
    a = Pose(np.array([-0.05, 0.0, 0.13]), np.eye(3))
    b = Pose(np.array([0.04, 0.02, 0.13]), np.eye(3))
    return plan_path(Robot.paper(**robot), [a, b]).to_dict()


def _validate(client, doc: dict, **extra: object) -> dict:
    r = client.post("/v1/plans/validate", json={"plan": doc, **extra}, headers=auth())
    assert r.status_code == 200, r.text
    return r.json()


# validation by upload ----------------------------------------------------------


def test_an_uploaded_plan_is_valid_and_its_certificate_says_how(client) -> None:
    body = _validate(client, _document())
    assert body["valid"] is True
    cert = body["certificate"]
    assert cert["exact"] is True and "toppra" in cert["motion"]
    force = next(r for r in cert["ratios"] if r["name"] == "force")
    assert force["tolerance"] == 0.001 and force["bound"] >= force["ratio"]


def test_an_upload_is_compared_with_the_requested_ends(client) -> None:
    doc = _document()  # from (-0.05, 0, 0.13) to (0.04, 0.02, 0.13), level, at rest
    start = {"position": [-0.05, 0.0, 0.13]}
    goal = {"position": [0.04, 0.02, 0.13]}
    body = _validate(client, doc, start=start, goal=goal)
    assert body["valid"] is True, body["rejections"]
    ends = body["certificate"]["ends"]
    assert [e["end"] for e in ends] == ["start", "goal"]
    assert max(e["position"] for e in ends) < 1e-12
    off = _validate(client, doc, start={"position": [-0.0501, 0.0, 0.13]}, goal=goal)
    assert off["valid"] is False
    (rejection,) = off["rejections"]
    assert rejection["check"] == "start" and rejection["sample"] == 0
    assert "in position by 0.0001 m" in rejection["detail"]
    turned = _validate(client, doc, goal={"position": goal["position"], "rpy_deg": [0, 0, 0.1]})
    assert [r["check"] for r in turned["rejections"]] == ["goal"]
    assert "rotation by 0.00175 rad" in turned["rejections"][0]["detail"]
    moving = _validate(client, doc, goal=goal, end_twist=[0.01, 0, 0, 0, 0, 0])
    assert "velocity by 0.01 m/s" in moving["rejections"][0]["detail"]
    r = client.post(
        "/v1/plans/validate", json={"plan": doc, "start_twist": [0.0] * 5}, headers=auth()
    )
    assert r.status_code == 422


def test_a_stored_plan_carries_its_requests_ends_and_validates_against_them(
    client, path_plan_id
) -> None:
    done = client.get(f"/v1/plans/{path_plan_id}", headers=auth()).json()
    assert [e["end"] for e in done["certificate"]["ends"]] == ["start", "goal"]
    body = {"start": MOVE[0], "goal": MOVE[1]}
    r = client.post(f"/v1/plans/{path_plan_id}/validate", json=body, headers=auth())
    assert r.status_code == 200 and r.json()["valid"] is True, r.text
    body = {"start": MOVE[1], "goal": MOVE[0]}  # the move backwards
    r = client.post(f"/v1/plans/{path_plan_id}/validate", json=body, headers=auth())
    assert [x["check"] for x in r.json()["rejections"]] == ["start", "goal"]


def test_a_tampered_force_column_is_rejected(client) -> None:
    doc = _document()
    doc["motor_force"] = (np.asarray(doc["motor_force"]) * 0.5).tolist()
    body = _validate(client, doc)
    assert body["valid"] is False
    (r,) = body["rejections"]
    assert r["check"] == "consistency" and "motor_force" in r["detail"] and r["sample"] == 0


def test_zeroed_forces_are_rejected(client) -> None:
    doc = _document()
    doc["motor_force"] = np.zeros_like(np.asarray(doc["motor_force"])).tolist()
    assert _validate(client, doc)["valid"] is False


def test_a_plan_for_a_foreign_robot_is_rejected_naming_the_parameter(client) -> None:
    body = _validate(client, _document(table_size=[10.0, 10.0]))
    assert body["valid"] is False
    (r,) = body["rejections"]
    assert r["check"] == "robot"
    assert "table_size = [10.0, 10.0] (this robot: [0.93, 0.66])" in r["detail"]


PAYLOAD = {"mass_kg": 0.2, "com_m": [0.0, 0.0, 0.02]}
OTHER_PAYLOAD = {"mass_kg": 0.3, "com_m": [0.0, 0.0, 0.02]}


def _robot_rejection(body: dict) -> str:
    assert body["valid"] is False
    (r,) = body["rejections"]
    assert r["check"] == "robot"
    return r["detail"]


def test_a_stored_plan_made_with_a_payload_validates_for_it(client) -> None:
    r = client.post(
        "/v1/plans", json={"waypoints": MOVE, "method": "path", "payload": PAYLOAD}, headers=auth()
    )
    assert r.status_code == 202, r.text
    done = wait_plan(client, r.json()["id"])
    assert done["status"] == "done", done
    url = f"/v1/plans/{done['id']}/validate"
    # Without a body: against the robot carrying the payload the plan was made for.
    r = client.post(url, headers=auth())
    assert r.status_code == 200 and r.json()["valid"] is True, r.text
    r = client.post(url, json={"payload": PAYLOAD}, headers=auth())
    assert r.status_code == 200 and r.json()["valid"] is True, r.text
    # Another payload stated: the mismatch, both payloads as JSON.
    detail = _robot_rejection(
        client.post(url, json={"payload": OTHER_PAYLOAD}, headers=auth()).json()
    )
    assert detail.startswith(
        'the plan was made for other robot parameters: payload = {"mass_kg": 0.2'
    )
    assert '(this robot: {"mass_kg": 0.3' in detail
    # A payload breaking a rule is a 422 naming the member, as in a plan request.
    r = client.post(url, json={"payload": {"mass_kg": -1.0, "com_m": [0, 0, 0]}}, headers=auth())
    assert r.status_code == 422
    assert r.json()["errors"][0]["pointer"] == "/payload/mass_kg"


def test_an_uploaded_plan_made_with_a_payload_validates_for_it(client) -> None:
    a = Pose(np.array([-0.05, 0.0, 0.13]), np.eye(3))
    b = Pose(np.array([0.04, 0.02, 0.13]), np.eye(3))
    carrying = Robot.paper().with_payload(Payload.from_dict(PAYLOAD))
    doc = plan_path(carrying, [a, b]).to_dict()  # as `planar-robot plan --payload-mass 0.2`
    assert _validate(client, doc)["valid"] is True
    assert _validate(client, doc, payload=PAYLOAD)["valid"] is True
    detail = _robot_rejection(_validate(client, doc, payload=OTHER_PAYLOAD))
    assert 'payload = {"mass_kg": 0.2' in detail and '(this robot: {"mass_kg": 0.3' in detail
    # A plan made for an empty platform, stated to carry one.
    detail = _robot_rejection(_validate(client, _document(), payload=PAYLOAD))
    assert 'payload = null (this robot: {"mass_kg": 0.2' in detail


def test_reversed_time_is_rejected(client) -> None:
    doc = _document()
    t = list(doc["times"])
    t[30], t[31] = t[31], t[30] - 1e-4
    doc["times"] = t
    body = _validate(client, doc)
    assert body["valid"] is False
    assert body["rejections"][0]["check"] == "time" and body["rejections"][0]["sample"] == 31


def test_a_long_plan_uploads_beyond_the_ordinary_body_limit(client) -> None:
    doc = Plan.from_dict(_document()).resample(20_000.0).to_dict()
    text = json.dumps({"plan": doc})
    assert len(text) > 2 * 1024 * 1024  # the other routes refuse bodies over 1 MiB
    r = client.post(
        "/v1/plans/validate", content=text, headers={**auth(), "Content-Type": "application/json"}
    )
    assert r.status_code == 200, r.text[:300]
    assert r.json()["valid"] is True
    big = client.post(
        "/v1/plans", content=text, headers={**auth(), "Content-Type": "application/json"}
    )
    assert big.status_code == 413


# validation by id ------------------------------------------------------------------


@pytest.mark.parametrize("rate", RATES_HZ)
def test_a_stored_path_plan_validates_by_id_at_every_rate(client, path_plan_id, rate) -> None:
    r = client.post(f"/v1/plans/{path_plan_id}/validate", json={"rate_hz": rate}, headers=auth())
    assert r.status_code == 200, r.text
    assert r.json()["valid"] is True, r.json()["rejections"]


def test_validate_by_id_takes_limits_and_no_body(client, path_plan_id) -> None:
    r = client.post(f"/v1/plans/{path_plan_id}/validate", headers=auth())
    assert r.status_code == 200 and r.json()["valid"] is True
    r = client.post(
        f"/v1/plans/{path_plan_id}/validate", json={"limits": {"force": 5.0}}, headers=auth()
    )
    body = r.json()
    assert body["valid"] is False and body["rejections"][0]["check"] == "force"


def test_validate_by_id_of_what_is_not_there(client) -> None:
    r = client.post("/v1/plans/no-such-plan/validate", headers=auth())
    assert r.status_code == 404
    r = client.post("/v1/plans/validate-nothing/validate", json={"rate_hz": 0}, headers=auth())
    assert r.status_code == 422


@pytest.mark.slow
def test_a_stored_optimal_plan_validates_by_id_at_every_rate(client) -> None:
    r = client.post("/v1/plans", json={"waypoints": MOVE, "method": "optimal"}, headers=auth())
    done = wait_plan(client, r.json()["id"], timeout=300)
    assert done["status"] == "done", done
    assert done["method"] == "optimal", done
    for rate in RATES_HZ:
        r = client.post(f"/v1/plans/{done['id']}/validate", json={"rate_hz": rate}, headers=auth())
        assert r.json()["valid"] is True, (rate, r.json()["rejections"])


# the trajectory route --------------------------------------------------------------


def test_the_stored_samples_hold_both_sides_of_every_knot(client, path_plan_id) -> None:
    url = f"/v1/plans/{path_plan_id}/trajectory"
    stored = client.get(url, headers=auth()).json()
    t = np.asarray(stored["times"])
    assert np.all(np.diff(t) >= 0) and np.sum(np.diff(t) == 0) > 50
    with_knots = client.get(f"{url}?rate_hz=500&knots=true", headers=auth()).json()
    tk = np.asarray(with_knots["times"])
    assert np.sum(np.diff(tk) == 0) == np.sum(np.diff(t) == 0)
    uniform = client.get(f"{url}?rate_hz=500", headers=auth()).json()
    tu = np.asarray(uniform["times"])
    assert np.all(np.diff(tu) > 0) and tu[-1] == t[-1]
    np.testing.assert_allclose(np.diff(tu)[:-1], 1 / 500, rtol=1e-9)
    r = client.get(f"{url}?knots=true", headers=auth())
    assert r.status_code == 422


def test_an_oversize_trajectory_names_the_highest_rate(client, path_plan_id) -> None:
    url = f"/v1/plans/{path_plan_id}/trajectory"
    r = client.get(f"{url}?rate_hz=20000", headers=auth())  # JSON: 4 MiB allow ~3600 rows
    assert r.status_code == 422, r.status_code
    problem = r.json()
    assert problem["type"] == "urn:planar-robot:problem:trajectory-too-large"
    highest = problem["max_rate_hz"]
    assert 0 < highest < 20_000 and f"rate_hz up to {highest:g}" in problem["detail"]
    ok = client.get(f"{url}?rate_hz={highest}", headers=auth())
    assert ok.status_code == 200
    assert len(ok.content) <= 4 * 1024 * 1024
    over = client.get(f"{url}?rate_hz={highest + 1}", headers=auth())
    assert over.status_code == 422
    # The binary encoding takes less per row: the same rate fits.
    npy = client.get(f"{url}?rate_hz=20000", headers={**auth(), "Accept": "application/x-npy"})
    assert npy.status_code == 200
    rec = np.load(io.BytesIO(npy.content), allow_pickle=False)
    assert rec.dtype.names == trajectory.COLUMNS and rec["t"][-1] == pytest.approx(rec["t"].max())


def test_every_encoding_stays_within_its_bound_per_row() -> None:
    plan = plan_path(
        Robot.paper(),
        [
            Pose(np.array([-0.05, 0.0, 0.13]), np.eye(3)),
            Pose(np.array([0.05, 0.02, 0.14]), np.eye(3)),
        ],
        Limits(),
    )
    rows = trajectory.grid(plan, 3000.0, knots=True)
    for media in trajectory.BYTES_PER_ROW:
        size = sum(len(b) for b in trajectory.encode(plan, rows, media))
        assert size <= trajectory.bytes_bound(len(rows), media), media
    # And the JSON parses to the same numbers as the NumPy form.
    text = b"".join(trajectory.encode(plan, rows, "application/json"))
    npy = b"".join(trajectory.encode(plan, rows, "application/x-npy"))
    rec = np.load(io.BytesIO(npy), allow_pickle=False)
    js = json.loads(text)
    np.testing.assert_array_equal(js["times"], rec["t"])
    np.testing.assert_array_equal(np.asarray(js["motor_force"])[:, 1, 0], rec["m1x_f"])


def _peak_while_streaming(plan: Plan, rows: int, media: str) -> tuple[int, int]:
    grid = trajectory.grid(plan, (rows - 1) / plan.duration, knots=False)
    tracemalloc.start()
    try:
        size = sum(len(chunk) for chunk in trajectory.encode(plan, grid, media))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return size, peak


@pytest.mark.parametrize("media", ["text/csv", "application/x-npy"])
def test_streaming_memory_does_not_grow_with_the_rows(media: str) -> None:
    """Three times the rows: the same peak memory (one block of text at a time)."""
    plan = plan_path(
        Robot.paper(),
        [
            Pose(np.array([-0.05, 0.0, 0.13]), np.eye(3)),
            Pose(np.array([0.05, 0.02, 0.14]), np.eye(3)),
        ],
        Limits(),
    )
    small, small_peak = _peak_while_streaming(plan, 12_000, media)
    large, large_peak = _peak_while_streaming(plan, 36_000, media)
    assert large > 2.9 * small
    assert large_peak < 1.5 * small_peak, (small_peak, large_peak)
