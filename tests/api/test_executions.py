"""Executions through the API on the mock controller (the simulator, in the adapter process).

The app starts its adapter process (:mod:`api.adapter`) as the service does;
faults are injected through it (the simulator's ``SIM`` commands). Plans are
made with the real planner (``plan_path``) and stored directly, so that the
tests need no planning round trip; the planning workers run the fast fake
planner as in the other API tests. Every wait is bounded.
"""

from __future__ import annotations

import json
import os
import signal
import time
import uuid
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from api.client import ApiError, ExecutionTimeoutError, PlanningClient
from api.errors import with_next_steps
from api.schemas import ControllerResource, EStopResult, ExecutionResource
from api.settings import Settings
from api.store import ExecutionStore, PlanStore, make_engine, run_migrations
from hw_adapter.errors import AdapterUnavailableError
from planner.model.limits import Limits
from planner.model.payload import Payload
from planner.model.pose import Pose
from planner.plan.plan import Plan
from planner.planning.toppra.planner import plan_path
from planner.robot import Robot
from tests.support.api import (
    ADMIN,
    PLANNER,
    READER,
    auth,
    live_server,
    running_client,
    settings_for,
    sqlite_url,
)
from tests.support.processes import HOST_TIMING_REASONS, WALL_CLOCK_FEEDBACK_TIMEOUT_S

TIMEOUT = 20.0
GENTLE = Limits(velocity=0.25, acceleration=2.0)
SLOW = Limits(velocity=0.05, acceleration=0.5)
FINAL = ("completed", "stopped", "aborted")


def _pose(x: float, y: float) -> Pose:
    home = Robot.paper().home_pose()
    return Pose(np.array([x, y, home.position[2]]), np.eye(3))


@cache
def short_plan() -> Plan:
    """From the home pose, 3 cm in about a quarter of a second."""
    robot = Robot.paper()
    return plan_path(robot, [robot.home_pose(), _pose(0.03, 0.01)], GENTLE)


@cache
def long_plan() -> Plan:
    """From the home pose, loops lasting several seconds (time to stop it)."""
    robot = Robot.paper()
    a, b = _pose(0.03, 0.01), _pose(-0.02, -0.02)
    return plan_path(robot, [robot.home_pose(), a, b, a, b, robot.home_pose()], SLOW)


PART = {"mass_kg": 0.2, "com_m": [0.0, 0.0, 0.03]}
"""The payload the loaded plan is made for (a point mass 3 cm above K*)."""


@cache
def loaded_plan() -> Plan:
    """The short move planned for the platform carrying :data:`PART`."""
    robot = Robot.paper().with_payload(Payload.from_dict(PART))
    return plan_path(robot, [robot.home_pose(), _pose(0.03, 0.01)], GENTLE)


def exec_settings(url: str, **overrides: Any) -> Settings:
    # Watchdogs wider than the defaults: the machine is shared (as in
    # tests/hw_adapter/test_execution.py), and the mock's simulator is a process of
    # its own whose clock, unlike a drive's, the hypervisor stops for 50-100 ms
    # (WALL_CLOCK_FEEDBACK_TIMEOUT_S). The watchdogs themselves are tested on virtual time.
    values: dict[str, Any] = {
        "planning_processes": 1,
        "controller_watchdog_s": 0.035,
        "feedback_timeout_s": WALL_CLOCK_FEEDBACK_TIMEOUT_S,
    }
    values.update(overrides)
    return settings_for(url, **values)


def store_plan(store: PlanStore, plan: Plan) -> str:
    """Store ``plan`` as a done plan; its id."""
    plan_id = str(uuid.uuid4())
    store.create(
        plan_id=plan_id,
        name="stored by the test",
        method="path",
        request={},
        waypoint_count=2,
        limits={"force": 13.0, "velocity": 1.0},
        idempotency_key=None,
        request_hash="0" * 64,
        owner="test",
        lease_s=60.0,
    )
    assert store.mark_running(plan_id)
    assert store.mark_done(
        plan_id,
        blob=plan.to_bytes(),
        duration=plan.duration,
        samples=len(plan.times),
        certificate=None,
        planning_time=0.0,
    )
    return plan_id


def wait_execution(
    client, eid: str, timeout: float = TIMEOUT, until=FINAL, token: str = READER
) -> dict[str, Any]:
    end = time.monotonic() + timeout
    while True:
        r = client.get(f"/v1/executions/{eid}", headers=auth(token))
        assert r.status_code == 200, r.text
        body = r.json()
        if body["state"] in until or time.monotonic() > end:
            return body
        time.sleep(0.02)


def wait_progress(client, eid: str, progress: float, timeout: float = TIMEOUT) -> dict[str, Any]:
    end = time.monotonic() + timeout
    while True:
        body = client.get(f"/v1/executions/{eid}", headers=auth()).json()
        if (body["progress"] or 0) >= progress or body["state"] in FINAL:
            return body
        assert time.monotonic() < end, body
        time.sleep(0.02)


def execute(client, plan_id: str, approach: bool = True, token: str = ADMIN, **body: Any):
    return client.post(
        "/v1/executions",
        json={"plan_id": plan_id, "approach": approach, **body},
        headers=auth(token),
    )


@pytest.fixture(scope="module")
def app_client(tmp_path_factory):
    url = sqlite_url(tmp_path_factory.mktemp("executions") / "store.sqlite3")
    with running_client(exec_settings(url)) as (app, client):
        yield app, client


@pytest.fixture(scope="module")
def client(app_client):
    return app_client[1]


@pytest.fixture(scope="module")
def plans(app_client):
    store = app_client[0].state.services.store
    return {
        "short": store_plan(store, short_plan()),
        "long": store_plan(store, long_plan()),
        "loaded": store_plan(store, loaded_plan()),
    }


def adapter_of(app_client):
    """The app's handle on its adapter process (the current one: see :func:`_telemetry`)."""
    return app_client[0].state.services.executions.client


def _telemetry(app_client, end: float):
    """The adapter's newest telemetry, through the app's current handle.

    The app replaces a handle whose telemetry is a second old by a new
    connection (its crash watch); a thread of this process starved that long
    on a loaded machine does that, and the old handle then never updates (a
    teardown read it, "no telemetry for 2.6 s", 1 loaded run in 20). Asked
    again through the app until ``end`` (a liveness bound).
    """
    while True:
        try:
            return adapter_of(app_client).telemetry()
        except AdapterUnavailableError:
            if time.monotonic() > end:
                raise
            time.sleep(0.05)


@pytest.fixture(autouse=True)
def _controller_free(app_client):
    """Each test starts with nothing running and no e-stop latched."""
    yield
    end = time.monotonic() + TIMEOUT
    while (adapter := adapter_of(app_client)).running is not None and time.monotonic() < end:
        adapter.stop(adapter.running)
        time.sleep(0.05)
    controller = _telemetry(app_client, end).controller
    if controller.estop_latched or controller.faults:
        adapter_of(app_client).reset()


def _queued_plan(store) -> str:
    """A plan that is queued, not done (its lease held by nobody here): its id."""
    queued = str(uuid.uuid4())
    store.create(
        plan_id=queued,
        name=None,
        method="path",
        request={},
        waypoint_count=2,
        limits={},
        idempotency_key=None,
        request_hash="0" * 64,
        owner="nobody",
        lease_s=3600.0,
    )
    return queued


def test_execute_a_real_plan_to_completed(client, plans) -> None:
    r = execute(client, plans["short"])
    assert r.status_code == 202, r.text
    body = r.json()
    eid = body["id"]
    assert r.headers["Location"] == f"/v1/executions/{eid}"
    assert body["plan_id"] == plans["short"]
    assert body["state"] in ("pending", "approaching", "running", "completed")
    assert body["links"]["tracking"] == f"/v1/executions/{eid}/tracking"

    done = wait_execution(client, eid)
    assert done["state"] == "completed", done
    assert done["reason"] == "completed"
    assert done["progress"] == 1.0
    assert done["duration"] == pytest.approx(short_plan().duration)
    assert done["finished_at"] is not None
    assert 0 < done["max_tracking_error"] < 0.01  # the following-error limit
    assert done["timing"]["cycles"] > 0
    # Buffered (the default), but the whole 0.24 s plan was queued before it started:
    # no queue could run dry, and no least look-ahead is shown (virtual-time tests
    # check its value on longer plans: tests/hw_adapter/test_execution.py).
    assert short_plan().duration < 0.35 and done["min_lookahead"] is None

    tracking = client.get(f"/v1/executions/{eid}/tracking", headers=auth(READER))
    assert tracking.status_code == 200
    series = tracking.json()
    assert series["state"] == "completed"
    assert len(series["t"]) == len(series["tracking_error"]) >= 10
    assert series["t"] == sorted(series["t"])
    # Decimated per 10 ms keeping each bucket's peak: the largest error survives.
    assert max(series["tracking_error"]) == pytest.approx(done["max_tracking_error"], rel=1e-5)
    assert len(series["t"]) <= short_plan().duration * 100 + 50

    listed = client.get("/v1/executions", params={"plan_id": plans["short"]}, headers=auth())
    assert listed.status_code == 200
    assert eid in [e["id"] for e in listed.json()["items"]]

    controller = client.get("/v1/controller", headers=auth(READER)).json()
    assert controller["controller"] == "mock"
    assert controller["connected"] and controller["homed"]
    assert controller["running"] is None
    # It ended at the plan's last set-point.
    last = short_plan().motors[-1]
    assert np.allclose(controller["positions"], last, atol=1e-3)


def test_stop_midway(client, plans) -> None:
    r = execute(client, plans["long"])
    assert r.status_code == 202, r.text
    eid = r.json()["id"]
    running = wait_progress(client, eid, 0.1)
    assert running["state"] == "running", running

    busy = execute(client, plans["short"])
    assert busy.status_code == 409, busy.text
    assert busy.headers["content-type"].startswith("application/problem+json")
    assert busy.json()["running"] == eid
    (refusal,) = busy.json()["refusals"]  # and what to do: wait for it, or stop it
    assert refusal["check"] == "busy" and f"GET /v1/executions/{eid} " in refusal["next"]
    assert f"POST /v1/executions/{eid}/stop" in refusal["next"]
    # Homing meanwhile is refused the same way, through the service's error handler.
    home = client.post("/v1/controller/home", headers=auth())
    assert home.status_code == 409, home.text
    (refusal,) = home.json()["refusals"]
    assert refusal["check"] == "busy" and f"GET /v1/executions/{eid} " in refusal["next"]
    assert "{" not in refusal["next"], refusal["next"]

    # A read token stops it too (whoever can see the robot can stop it); the answer
    # shows the stop taken (it showed "running", the state before the stop).
    stop = client.post(f"/v1/executions/{eid}/stop", headers=auth(READER))
    assert stop.status_code == 202, stop.text
    assert stop.json()["state"] in ("stopping", "stopped"), stop.json()
    ended = wait_execution(client, eid)
    assert ended["state"] == "stopped", ended
    assert ended["reason"] == "stop_requested"
    assert 0.1 <= ended["progress"] < 1.0
    # Stopping what has ended is a conflict that says so, and changes nothing.
    again = client.post(f"/v1/executions/{eid}/stop", headers=auth())
    assert again.status_code == 409, again.text
    problem = again.json()
    assert problem["type"] == "urn:planar-robot:problem:execution-not-running"
    assert "not running" in problem["detail"] and "stopped" in problem["detail"]
    assert problem["state"] == "stopped" and problem["reason"] == "stop_requested"
    assert wait_execution(client, eid) == ended


def _refused_for_the_payload(client, plan_id: str, **body: Any) -> dict[str, Any]:
    """POST an execution expected to be refused for its payload; the problem, nothing moved."""
    before = client.get("/v1/controller", headers=auth(READER)).json()["positions"]
    r = execute(client, plan_id, **body)
    assert r.status_code == 409, r.text
    problem = r.json()
    assert problem["type"] == "urn:planar-robot:problem:payload-mismatch"
    listed = client.get("/v1/executions", params={"plan_id": plan_id}, headers=auth()).json()
    assert all(e["state"] in FINAL for e in listed["items"])  # none started by this request
    controller = client.get("/v1/controller", headers=auth(READER)).json()
    assert controller["running"] is None
    assert np.allclose(controller["positions"], before, atol=1e-6)  # a motion would be mm
    return problem


def test_an_execution_refuses_a_plan_made_for_another_payload(client, plans) -> None:
    # Nothing stated: the cell's configured payload (none) against the plan's 0.2 kg.
    problem = _refused_for_the_payload(client, plans["loaded"])
    assert problem["expected_from"] == "cell" and problem["expected_payload"] is None
    assert problem["planned_payload"] == {**PART, "inertia_kg_m2": [[0.0] * 3] * 3}
    assert "mass 0.2 kg planned, 0 kg expected (by 0.2 kg)" in problem["differences"]
    assert "the cell's configured payload" in problem["detail"]
    # The right mass a centimetre off: only the centre of mass differs, by 0.01 m.
    off = {"mass_kg": 0.2, "com_m": [0.0, 0.0, 0.04]}
    problem = _refused_for_the_payload(client, plans["loaded"], payload=off)
    assert problem["expected_from"] == "request"
    assert problem["differences"] == [
        "centre of mass [0, 0, 0.03] m planned, [0, 0, 0.04] m expected (by 0.01 m)"
    ]
    # A plan for the empty platform, with a part on it.
    problem = _refused_for_the_payload(client, plans["short"], payload=PART)
    assert problem["planned_payload"] is None and problem["expected_payload"]["mass_kg"] == 0.2


def test_an_execution_runs_a_plan_made_for_its_payload_and_records_it(client, plans) -> None:
    r = execute(client, plans["loaded"], payload=PART)
    assert r.status_code == 202, r.text
    done = wait_execution(client, r.json()["id"])
    assert done["state"] == "completed", done
    assert done["payload"] == {**PART, "inertia_kg_m2": [[0.0] * 3] * 3}
    assert done["payload_from"] == "request"
    # Nothing stated: the cell's payload (none), recorded at the start.
    plain = execute(client, plans["short"])
    assert plain.status_code == 202, plain.text
    assert (plain.json()["payload"], plain.json()["payload_from"]) == (None, "cell")
    ended = wait_execution(client, plain.json()["id"])
    assert (ended["payload"], ended["payload_from"]) == (None, "cell")


def test_execution_and_plan_ids_have_one_form(client, plans) -> None:
    r = execute(client, plans["short"])
    assert r.status_code == 202, r.text
    eid = r.json()["id"]
    wait_execution(client, eid)
    for some_id in (eid, plans["short"]):
        assert str(uuid.UUID(some_id)) == some_id  # canonical: 8-4-4-4-12 lower-case hex
    assert r.json()["plan_id"] == plans["short"]


def test_refusals_name_the_next_call(client, plans) -> None:
    client.post("/v1/controller/estop", json={"reason": "next"}, headers=auth())
    r = execute(client, plans["short"])
    assert r.status_code == 422, r.text
    problem = r.json()
    assert "reset: POST /v1/controller/reset" in problem["detail"], problem
    assert problem["next_steps"] == ["reset: POST /v1/controller/reset"]
    estop = next(x for x in problem["refusals"] if x["check"] == "estop")
    assert estop["next"] == "reset: POST /v1/controller/reset"
    home = client.post("/v1/controller/home", headers=auth())
    assert home.status_code == 409 and "POST /v1/controller/reset" in home.json()["detail"]
    assert client.post("/v1/controller/reset", headers=auth()).status_code == 200


def test_a_homing_refusal_names_the_homing_call() -> None:
    # Homing is required only after an adapter crash (tested in
    # test_a_killed_adapter_is_replaced_and_its_execution_aborted); its answer here.
    from api.errors import problem_from_hardware
    from hw_adapter.errors import ExecutionRefusedError, Refusal

    status, problem, _ = problem_from_hardware(
        ExecutionRefusedError((Refusal("homing", "controllers not homed"),))
    )
    assert status == 422 and problem["next_steps"] == ["not homed: POST /v1/controller/home"]
    assert "not homed: POST /v1/controller/home" in problem["detail"]


def test_fault_texts_hold_no_python_internals(app_client, client, plans) -> None:
    adapter_of(app_client).simulate(1, "FAULT", "WATCHDOG")
    try:
        r = execute(client, plans["short"])
        assert r.status_code == 422, r.text
        text = r.text
        for internal in ("frozenset", "{'", "set(", "<Fault", "Fault."):
            assert internal not in text, text
        assert "faults latched (motor 1: WATCHDOG)" in r.json()["detail"], r.json()
        assert "reset: POST /v1/controller/reset" in r.json()["detail"]
        status = client.get("/v1/controller", headers=auth()).text
        assert "frozenset" not in status
    finally:
        reset = client.post("/v1/controller/reset", headers=auth())
        assert reset.status_code == 200, reset.text


def test_estop_latches_until_reset(app_client, client, plans) -> None:
    r = execute(client, plans["long"])
    assert r.status_code == 202, r.text
    eid = r.json()["id"]
    wait_progress(client, eid, 0.05)

    estop = client.post("/v1/controller/estop", json={"reason": "test"}, headers=auth())
    assert estop.status_code == 200, estop.text
    assert estop.json()["reason"] == "test" and estop.json()["execution"] == eid
    assert estop.json()["controller"]["estop_latched"]
    assert estop.json()["controller"]["estop_reason"] == "test"
    ended = wait_execution(client, eid)
    assert ended["state"] == "aborted" and ended["reason"] == "estop", ended
    assert ended["detail"].startswith("e-stop: test"), ended  # the body's reason, recorded

    refused = execute(client, plans["short"])
    assert refused.status_code == 422, refused.text
    assert "estop" in {x["check"] for x in refused.json()["refusals"]}

    # A cause that persists: reset refused, naming it; nothing cleared.
    adapter = adapter_of(app_client)
    adapter.simulate(1, "ESTOPIN", "1")
    try:
        persists = client.post("/v1/controller/reset", headers=auth())
        assert persists.status_code == 409, persists.text
        problem = persists.json()
        assert problem["type"] == "urn:planar-robot:problem:reset-refused"
        assert any("ESTOP_INPUT" in p for p in problem["persisting"])
        assert client.get("/v1/controller", headers=auth()).json()["estop_latched"]
    finally:
        adapter.simulate(1, "ESTOPIN", "0")

    reset = client.post("/v1/controller/reset", headers=auth())
    assert reset.status_code == 200, reset.text
    assert not reset.json()["estop_latched"]
    again = execute(client, plans["short"])
    assert again.status_code == 202, again.text
    assert wait_execution(client, again.json()["id"])["state"] == "completed"


def test_estop_without_body_and_when_idle(client) -> None:
    r = client.post("/v1/controller/estop", headers=auth())
    assert r.status_code == 200, r.text
    done = r.json()
    assert done["latched"] and done["reason"] == "operator" and done["body"] == "none"
    assert done["execution"] is None and done["controllers"] == ["latched"] * 3
    assert done["controller"]["estop_latched"] and done["controller"]["estop_reason"] == "operator"
    reset = client.post("/v1/controller/reset", headers=auth())
    assert reset.status_code == 200 and not reset.json()["estop_latched"]


MIB = 1024 * 1024
FORM = {"Content-Type": "application/x-www-form-urlencoded"}  # what curl -d sends
JSON = {"Content-Type": "application/json"}


IMPERFECT_ESTOPS = [
    # body, headers, reason recorded, what the answer says of the body (its start)
    pytest.param(b"reason=door+open", FORM, "door open", "reason read", id="curl-d-form"),
    pytest.param(b'{"reason": ""}', JSON, "operator", "ignored: reason", id="empty-reason"),
    pytest.param(
        json.dumps({"reason": "x" * 201}).encode(),
        JSON,
        "operator",
        "ignored: reason",
        id="over-long-reason",
    ),
    pytest.param(
        b'{"reason": "door", "by": "cell 3"}',
        JSON,
        "door",
        "reason read; ignored members by",
        id="extra-member",
    ),
    pytest.param(b'{"reason": "do', JSON, "operator", "ignored: not JSON", id="truncated-json"),
    pytest.param(b"x" * (2 * MIB), JSON, "operator", "ignored: longer than", id="over-1-MiB"),
    pytest.param(
        b"[" * 4000,  # within the 4 KiB read, deeper than json.loads reads
        JSON,
        "operator",
        "ignored: not JSON (its arrays and objects nest deeper than the JSON parser reads",
        id="nested-too-deep",
    ),
    pytest.param(b"\x89PNG\r\n", {"Content-Type": "image/png"}, "operator", "ignored", id="png"),
    pytest.param(b"[1, 2]", JSON, "operator", "ignored: not a JSON object", id="not-an-object"),
]


@pytest.mark.parametrize(("content", "headers", "reason", "body"), IMPERFECT_ESTOPS)
def test_every_imperfect_estop_latches_and_stops_the_motion(
    app_client, client, plans, content, headers, reason, body
) -> None:
    eid = execute(client, plans["long"]).json()["id"]
    wait_progress(client, eid, 0.05)
    r = client.post("/v1/controller/estop", content=content, headers={**auth(), **headers})
    assert r.status_code == 200, r.text
    done = r.json()
    assert done["latched"] and done["execution"] == eid and not done["already_latched"]
    assert done["reason"] == reason and done["body"].startswith(body), done["body"]
    assert done["controllers"] == ["latched"] * 3  # the controllers received it
    assert done["controller"]["estop_latched"]
    ended = wait_execution(client, eid)
    assert ended["state"] == "aborted" and ended["reason"] == "estop", ended
    assert ended["detail"] == f"e-stop: {reason}"
    controller = adapter_of(app_client).telemetry().controller
    assert all("ESTOP" in controller.faults.get(i, []) for i in range(3)), controller.faults


def test_a_later_estop_escalates_a_stop_in_progress(app_client, client, plans) -> None:
    """The e-stop's answer over HTTP says what it escalated.

    Whether the controlled stop is still under way when the e-stop arrives is
    up to the scheduler (a stop of this plan lasts tens of ms): both ends are
    checked exactly. The escalation itself is shown without a clock in
    tests/hw_adapter/test_supervision.py and, at a chosen cycle, in
    tests/hw_adapter/test_execution.py.
    """
    eid = execute(client, plans["long"]).json()["id"]
    wait_progress(client, eid, 0.1)
    assert client.post(f"/v1/executions/{eid}/stop", headers=auth()).status_code == 202
    r = client.post("/v1/controller/estop", json={"reason": "after the stop"}, headers=auth())
    assert r.status_code == 200, r.text
    done = r.json()
    assert done["controllers"] == ["latched"] * 3 and not done["already_latched"]
    ended = wait_execution(client, eid)
    if done["execution"] is None:  # the stop had ended: nothing to escalate
        assert done["escalated"] is None
        assert ended["state"] == "stopped" and ended["reason"] == "stop_requested", ended
    else:
        assert done["execution"] == eid and done["escalated"] == "stop_requested", done
        assert ended["state"] == "aborted" and ended["reason"] == "estop", ended
        assert "during a stop for stop_requested" in ended["detail"]
    again = client.post("/v1/controller/estop", headers=auth()).json()
    assert again["already_latched"] and again["reason"] == "after the stop"


def test_a_controller_that_stops_answering_is_a_503_naming_it(app_client, client) -> None:
    adapter_of(app_client).simulate(2, "MUTE", "1500")
    r = client.post("/v1/controller/reset", headers=auth())
    assert r.status_code == 503, r.text
    problem = r.json()
    assert problem["type"] == "urn:planar-robot:problem:controller-unavailable"
    assert problem["controller"] == "motor2" and problem["error"] == "ReplyTimeoutError"
    time.sleep(1.6)


def _children(pid: int) -> list[int]:
    """The child processes of ``pid`` (Linux: every thread's ``children`` list)."""
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids += [int(k) for k in (task / "children").read_text().split()]
    return kids


def test_a_reset_reconnects_the_mock_after_its_simulator_died(app_client, client, plans) -> None:
    """``kill -9`` of the mock's simulator (the rig lost power): ``GET /v1/controller``
    says the controllers are not connected; ``POST /v1/controller/reset`` connects them
    again (a new simulator) and asks for homing, which the next execution needs; after
    ``POST /v1/controller/home`` a plan runs. Before, only a restart of the service
    brought the controllers back."""
    pid = adapter_of(app_client).telemetry().info.pid
    (sim,) = _children(pid)
    os.kill(sim, signal.SIGKILL)
    end = time.monotonic() + TIMEOUT  # a liveness bound: the links see the EOF
    while (lost := client.get("/v1/controller", headers=auth()).json())["connected"]:
        assert time.monotonic() < end, lost
        time.sleep(0.05)
    assert "TransportError" in lost["error"], lost
    r = client.post("/v1/controller/reset", headers=auth())
    assert r.status_code == 200, r.text
    assert r.json()["connected"] and r.json()["homing_required"], r.json()
    assert _children(pid) != [sim]  # a new simulator, under the same adapter
    refused = execute(client, plans["short"])
    assert refused.status_code == 422, refused.text
    assert [x["check"] for x in refused.json()["refusals"]] == ["homing"], refused.json()
    home = client.post("/v1/controller/home", headers=auth())
    assert home.status_code == 200 and not home.json()["homing_required"], home.text
    again = execute(client, plans["short"])
    assert again.status_code == 202, again.text
    done = wait_execution(client, again.json()["id"])
    ran = done["state"] == "completed" or (
        done["state"] == "aborted" and done["reason"] in HOST_TIMING_REASONS
    )
    assert ran, done


def test_refused_beyond_start_tolerance_without_approach(client, plans) -> None:
    # After the short plan the motors are at its end, far from the long plan's start.
    first = execute(client, plans["short"])
    assert wait_execution(client, first.json()["id"])["state"] == "completed"
    r = execute(client, plans["long"], approach=False)
    assert r.status_code == 422, r.text
    problem = r.json()
    assert problem["type"] == "urn:planar-robot:problem:execution-refused"
    assert problem["refusals"][0]["check"] == "start_tolerance"
    assert problem["refusals"][0]["detail"]


def test_read_token_cannot_execute_but_may_stop(client, plans) -> None:
    """Starting, resetting and homing need ``execute``; stopping and the e-stop take any
    valid token (and none is still a 401)."""
    for token in (READER, PLANNER):
        assert execute(client, plans["short"], token=token).status_code == 403
        for path in ("/v1/controller/reset", "/v1/controller/home"):
            r = client.post(path, headers=auth(token))
            assert r.status_code == 403, (path, r.text)
            assert r.json()["required_scope"] == "execute"
        stop = client.post("/v1/executions/x/stop", headers=auth(token))
        assert stop.status_code == 404, stop.text  # admitted: there is no such execution
        estop = client.post("/v1/controller/estop", json={"reason": token[:4]}, headers=auth(token))
        assert estop.status_code == 200 and estop.json()["reason"], estop.text
        assert client.post("/v1/controller/reset", headers=auth()).status_code == 200
    assert client.post("/v1/controller/estop").status_code == 401
    assert client.post("/v1/executions/x/stop").status_code == 401
    assert client.get("/v1/controller", headers=auth(READER)).status_code == 200
    assert client.get("/v1/executions", headers=auth(READER)).status_code == 200
    assert client.get("/v1/controller").status_code == 401


def test_unknown_ids_are_404(app_client, client) -> None:
    for path in ("/v1/executions/nope", "/v1/executions/nope/tracking"):
        r = client.get(path, headers=auth())
        assert r.status_code == 404, path
        assert r.headers["content-type"].startswith("application/problem+json")
    assert client.post("/v1/executions/nope/stop", headers=auth()).status_code == 404
    assert execute(client, "no-such-plan").status_code == 404
    # A plan that is not done has no trajectory to execute.
    store = app_client[0].state.services.store
    queued = _queued_plan(store)
    try:
        r = execute(client, queued)
        assert r.status_code == 409, r.text  # as its trajectory and validate answer
        assert r.json()["type"].endswith("plan-not-done")
        assert r.json()["status_of_plan"] == "queued"
        assert "the plan is queued" in r.json()["detail"]
        assert "once done" in r.json()["detail"]
    finally:
        store.delete(queued)


def test_executing_a_failed_plan_says_it_failed_and_to_make_a_new_one(client, app_client):
    """A failed plan never becomes done: the 409 names its failure, not "once done"."""
    store = app_client[0].state.services.store
    failed = _queued_plan(store)
    error = {
        "type": "urn:planar-robot:problem:infeasible",
        "title": "No feasible plan",
        "detail": "force: needs 26 N, limit 13 N",
        "status": 422,
    }
    assert store.mark_failed(failed, error=error, planning_time=0.1)
    try:
        r = execute(client, failed)
        assert r.status_code == 409, r.text
        body = r.json()
        assert body["type"].endswith("plan-not-done") and body["status_of_plan"] == "failed"
        assert "once done" not in body["detail"]
        assert "the plan failed (No feasible plan: infeasible)" in body["detail"], body
        assert "make a new plan with POST /v1/plans" in body["detail"]
        assert body["plan_error"] == {k: error[k] for k in ("type", "title", "detail")}
        # Its trajectory says the same.
        r = client.get(f"/v1/plans/{failed}/trajectory", headers=auth())
        assert r.status_code == 409, r.text
        assert "the plan failed (No feasible plan: infeasible)" in r.json()["detail"]
        assert "once done" not in r.json()["detail"]
        assert r.json()["plan_error"]["type"] == error["type"]
    finally:
        store.delete(failed)


def test_home(client) -> None:
    r = client.post("/v1/controller/home", headers=auth())
    assert r.status_code == 200, r.text
    assert r.json()["homed"] and not r.json()["homing_required"]
    adapter = r.json()["adapter"]
    assert adapter["mode"] == "BUFFERED" and adapter["pid"] != os.getpid()


def test_homing_with_a_latched_fault_is_refused_before_any_motor_moves(app_client, client) -> None:
    adapter_of(app_client).simulate(1, "FAULT", "FOLLOWING")
    r = client.post("/v1/controller/home", headers=auth())
    assert r.status_code == 409, r.text
    assert r.json()["type"] == "urn:planar-robot:problem:homing-refused"
    assert r.json()["problems"] == ["motor 1: faults FOLLOWING; reset first"]
    states = client.get("/v1/controller", headers=auth()).json()["states"]
    assert "HOMING" not in states


# The Python client (api.client.PlanningClient) on the same app --------------------------


@pytest.fixture
def api(client) -> PlanningClient:
    return PlanningClient("http://testserver", ADMIN, transport=client._transport)


def _problem_type(err: pytest.ExceptionInfo[ApiError]) -> str:
    return err.value.problem["type"].removeprefix("urn:planar-robot:problem:")


def test_client_executes_a_plan_and_waits_for_its_end(api, plans) -> None:
    started = api.execute(plans["short"], approach=True)
    assert isinstance(started, ExecutionResource) and started.plan_id == plans["short"]
    assert started.payload_from == "cell" and started.payload is None  # none stated
    done = api.wait_for_execution(started.id, timeout=TIMEOUT)
    assert (done.state, done.reason) == ("completed", "completed"), done
    assert done.progress == 1.0 and done.finished_at is not None
    assert done.duration == pytest.approx(short_plan().duration)
    assert api.get_execution(started.id) == done  # the record, once ended
    listed = api.list_executions(plan_id=plans["short"], limit=200)
    assert started.id in [e.id for e in listed.items] and listed.limit == 200
    tracking = api.tracking(started.id)
    assert tracking.state == "completed" and tracking.execution_id == started.id
    plan_times = [t for t in tracking.setpoints.plan_time if t is not None]
    assert plan_times == sorted(plan_times) and 0.0 <= plan_times[0] <= plan_times[-1]
    assert plan_times[-1] <= short_plan().duration + 1e-6
    # The decimation keeps each bucket's peak: the largest error survives.
    assert max(tracking.tracking_error) == pytest.approx(done.max_tracking_error, rel=1e-5)
    controller = api.controller()
    assert controller.controller == "mock" and controller.running is None
    # It ended at the plan's last set-point.
    assert np.allclose(controller.positions, short_plan().motors[-1], atol=1e-3)


def test_client_stops_a_long_execution_midway(api, plans) -> None:
    eid = api.execute(plans["long"], approach=True).id
    end = time.monotonic() + TIMEOUT
    while (running := api.get_execution(eid)).state not in FINAL:
        if (running.progress or 0.0) >= 0.1:
            break
        assert time.monotonic() < end, running
        time.sleep(0.02)
    assert running.state == "running", running
    # Waiting no time at all gives up at once, saying where it was; nothing is stopped.
    with pytest.raises(ExecutionTimeoutError) as late:
        api.wait_for_execution(eid, timeout=0.0)
    assert isinstance(late.value, TimeoutError) and late.value.execution.state == "running"
    assert "still running" in str(late.value)
    stopping = api.stop_execution(eid)
    assert stopping.id == eid and stopping.state in ("running", "stopping", "stopped")
    ended = api.wait_for_execution(eid, timeout=TIMEOUT)
    assert (ended.state, ended.reason) == ("stopped", "stop_requested"), ended
    assert ended.progress is not None and 0.1 <= ended.progress < 1.0
    with pytest.raises(ApiError) as again:
        api.stop_execution(eid)
    assert again.value.status == 409 and _problem_type(again) == "execution-not-running"
    assert again.value.problem["state"] == "stopped"


def test_client_estop_aborts_and_latches_until_reset(api, plans) -> None:
    eid = api.execute(plans["long"], approach=True).id
    end = time.monotonic() + TIMEOUT
    while api.get_execution(eid).state in ("pending", "approaching"):
        assert time.monotonic() < end
        time.sleep(0.02)
    stopped = api.estop(reason="client test")
    assert isinstance(stopped, EStopResult) and stopped.latched and not stopped.already_latched
    assert stopped.reason == "client test" and stopped.controller.estop_latched
    aborted = api.wait_for_execution(eid, timeout=TIMEOUT)
    assert (aborted.state, aborted.reason) == ("aborted", "estop"), aborted
    # Latched: a new execution is refused (a 422 whose refusals name the e-stop and the
    # call that clears it), homing is a 409, a second e-stop keeps the first reason.
    with pytest.raises(ApiError) as refused:
        api.execute(plans["short"], approach=True)
    assert refused.value.status == 422 and _problem_type(refused) == "execution-refused"
    assert "estop" in {x["check"] for x in refused.value.problem["refusals"]}
    assert "reset: POST /v1/controller/reset" in refused.value.problem["next_steps"]
    with pytest.raises(ApiError) as home:
        api.home()
    assert home.value.status == 409 and _problem_type(home) == "estop-latched"
    second = api.estop()
    assert second.already_latched and second.reason == "client test"
    assert api.controller().estop_latched
    released = api.reset()
    assert isinstance(released, ControllerResource) and not released.estop_latched
    again = api.wait_for_execution(api.execute(plans["short"], approach=True).id, timeout=TIMEOUT)
    assert again.state == "completed", again
    homed = api.home()
    assert homed.homed and not homed.homing_required


def test_client_errors_are_api_errors_with_the_problem(app_client, client, api) -> None:
    for call in (api.get_execution, api.tracking, api.stop_execution, api.execute):
        with pytest.raises(ApiError) as err:
            call("no-such-id")
        assert err.value.status == 404 and _problem_type(err) == "not-found", call
    store = app_client[0].state.services.store
    queued = _queued_plan(store)
    try:
        with pytest.raises(ApiError) as not_done:
            api.execute(queued)
        assert not_done.value.status == 409 and _problem_type(not_done) == "plan-not-done"
        assert not_done.value.problem["status_of_plan"] == "queued"
    finally:
        store.delete(queued)
    stranger = PlanningClient("http://testserver", "not-a-token-" * 2, transport=client._transport)
    with pytest.raises(ApiError) as refused:
        stranger.estop()
    assert refused.value.status == 401
    assert not api.controller().estop_latched  # a refused e-stop latched nothing
    reader = PlanningClient("http://testserver", READER, transport=client._transport)
    assert reader.estop().reason  # any valid token may e-stop
    assert api.controller().estop_latched
    api.reset()


def adapter_gone(settings: Settings, timeout: float = TIMEOUT) -> None:
    """Wait until the adapter of ``settings`` has exited (its app closed, nothing moving)."""
    from api.adapter import adapter_address
    from hw_adapter.execution.process import connect

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            connect(adapter_address(settings), timeout=1.0).close()
        except AdapterUnavailableError:
            return
        time.sleep(0.1)
    raise AssertionError("the adapter did not exit")


def test_execution_survives_restart_and_unfinished_is_aborted(tmp_path: Path) -> None:
    url = sqlite_url(tmp_path / "store.sqlite3")
    settings = exec_settings(url)
    with running_client(settings) as (app, client):
        plan_id = store_plan(app.state.services.store, short_plan())
        eid = execute(client, plan_id).json()["id"]
        done = wait_execution(client, eid)
        assert done["state"] == "completed"
    adapter_gone(settings)
    # An execution whose adapter died: its marker was written, its end never.
    engine = make_engine(url)
    ExecutionStore(engine).begin("crashed-execution", plan_id, {"duration": 1.0})
    engine.dispose()

    with running_client(settings) as (_app, client):
        again = client.get(f"/v1/executions/{eid}", headers=auth()).json()
        assert again["state"] == "completed" and again["reason"] == "completed"
        assert again["max_tracking_error"] == pytest.approx(done["max_tracking_error"])
        assert again["progress"] == 1.0
        series = client.get(f"/v1/executions/{eid}/tracking", headers=auth()).json()
        assert len(series["t"]) >= 10
        crashed = client.get("/v1/executions/crashed-execution", headers=auth()).json()
        assert crashed["state"] == "aborted", crashed
        assert crashed["reason"] == "adapter_crash"
        assert "homing" in crashed["detail"]


def _live_env(tmp_path: Path, **extra: str) -> dict[str, str]:
    return {
        "PLANAR_PLANNING_PROCESSES": "1",
        "PLANAR_CONTROLLER_WATCHDOG_S": "0.035",
        # the simulator's clock on this machine is not a drive's (WALL_CLOCK_FEEDBACK_TIMEOUT_S)
        "PLANAR_FEEDBACK_TIMEOUT_S": str(WALL_CLOCK_FEEDBACK_TIMEOUT_S),
        "PLANAR_ADAPTER_SOCKET": str(tmp_path / "adapter.sock"),
        **extra,
    }


def _stored_long_plan(url: str) -> str:
    engine = make_engine(url)
    run_migrations(engine)
    plan_id = store_plan(PlanStore(engine), long_plan())
    engine.dispose()
    return plan_id


def _moving(http, plan_id: str) -> tuple[str, int]:
    """Start the plan and wait until a tenth of it is done; its id and the adapter's pid."""
    r = execute(http, plan_id)
    assert r.status_code == 202, r.text
    eid = r.json()["id"]
    wait_progress(http, eid, 0.1)
    return eid, http.get("/v1/controller", headers=auth()).json()["adapter"]["pid"]


def _shut_adapter(address: Path) -> None:
    from hw_adapter.execution.process import connect

    try:
        with connect(str(address)) as adapter:
            adapter.shutdown()
    except AdapterUnavailableError:
        pass


@pytest.mark.slow
def test_a_motion_and_the_latch_survive_a_restart_of_the_web_server(tmp_path: Path) -> None:
    """SIGKILL of the web server mid-move: the adapter goes on; the next server finds it."""
    import httpx

    url = sqlite_url(tmp_path / "store.sqlite3")
    plan_id = _stored_long_plan(url)
    env = _live_env(tmp_path, PLANAR_ADAPTER_LINGER_S="60")
    try:
        with live_server(url, tmp_path / "server.log", **env) as server:
            with httpx.Client(base_url=server.url, timeout=10.0) as http:
                eid, adapter_pid = _moving(http, plan_id)
            server.kill()
            server.start()
            with httpx.Client(base_url=server.url, timeout=10.0) as http:
                controller = http.get("/v1/controller", headers=auth()).json()
                assert controller["adapter"]["pid"] == adapter_pid  # the same adapter
                ended = wait_execution(http, eid, token=ADMIN)
                assert ended["state"] == "completed", ended  # the motion went on
                assert ended["progress"] == 1.0
                latch = http.post("/v1/controller/estop", json={"reason": "kept"}, headers=auth())
                assert latch.status_code == 200, latch.text
            server.kill()
            server.start()
            with httpx.Client(base_url=server.url, timeout=10.0) as http:
                controller = http.get("/v1/controller", headers=auth()).json()
                assert controller["estop_latched"] and controller["estop_reason"] == "kept"
                refused = execute(http, plan_id)
                assert refused.status_code == 422 and "estop" in refused.text
    finally:
        _shut_adapter(tmp_path / "adapter.sock")


def test_a_pending_execution_has_no_tracking_error_yet() -> None:
    """Nothing measured while pending: null, not the loop's initial 0.0 (which read as
    perfect tracking)."""
    from api.routes.executions import resource
    from hw_adapter import ExecutionState, ExecutionStatus
    from hw_adapter.streamer import PeriodStats

    def live(state: ExecutionState, error: float) -> ExecutionStatus:
        return ExecutionStatus(
            "e1", None, state, None, "", 0.0, 0.0, 2.0, error, error,
            PeriodStats(0, 0, 0.0, 0.0, 0.0, 0.0), 0, [],
        )  # fmt: skip

    pending = resource(_row(False), live(ExecutionState.PENDING, 0.0))
    assert pending.tracking_error is None and pending.max_tracking_error is None
    running = resource(_row(False), live(ExecutionState.RUNNING, 1e-4))
    assert running.tracking_error == 1e-4 and running.max_tracking_error == 1e-4


def test_the_approach_interval_ends_when_plan_time_0_is_due() -> None:
    """The series are decimated: the first plan sample kept (plan t = 4 ms here) comes
    after plan time 0; the approach ended at plan time 0 (it overlapped the plan by the
    gap, 2-9 ms in the walkthrough)."""
    from api.routes.executions import _phases
    from api.store.executions import SetpointSeries

    nan = float("nan")
    t = np.array([0.0, 0.01, 0.02, 0.03, 0.04])
    plan_t = np.array([nan, nan, nan, 0.004, 0.014])
    start, approach = _phases(SetpointSeries(t, plan_t, np.zeros((5, 3, 2))))
    assert start == pytest.approx(0.026)
    assert approach is not None and approach.start == 0.0 and approach.end == pytest.approx(0.026)
    # An approach cut short (no plan set-point): it ends with its last set-point.
    start, approach = _phases(SetpointSeries(t[:3], plan_t[:3], np.zeros((3, 3, 2))))
    assert start is None and approach is not None and approach.end == 0.02
    start, approach = _phases(SetpointSeries(t[3:], plan_t[3:], np.zeros((2, 3, 2))))
    assert approach is None and start == pytest.approx(0.026)


class _SilentAdapter:
    """An execution service whose adapter stopped answering 3.2 s ago."""

    def live(self, execution_id: str) -> None:
        return None

    def silence(self) -> float:
        return 3.2


def _row(finished: bool):
    from datetime import UTC, datetime

    from api.store.executions import ExecutionRow

    now = datetime.now(UTC)
    state = "completed" if finished else "running"
    return ExecutionRow(
        "e1", None, state, "completed" if finished else None, "at the last set-point" if
        finished else "", now, now, now if finished else None, 2.0, 0.5, None, 10, 10, {}, None,
    )  # fmt: skip


@pytest.mark.parametrize("finished", [False, True], ids=["unfinished", "finished"])
def test_an_execution_whose_adapter_stopped_answering_says_its_state_is_unknown(finished):
    """While the adapter is silent the store's row is the last record: the detail says so
    (before, "running" with frozen progress and nothing else for ~5 s after a kill -9).
    A finished execution's record is final: nothing added."""
    from api.routes.executions import _get

    class _Store:
        def get(self, execution_id: str):
            return _row(finished)

    out = _get(_Store(), _SilentAdapter(), "e1")  # type: ignore[arg-type]
    if finished:
        assert out.state == "completed" and out.detail == "at the last set-point"
    else:
        assert out.state == "running" and out.progress == 0.25
        assert out.detail.startswith("unknown since the adapter stopped answering 3.2 s ago")
        assert "adapter_crash" in out.detail


@pytest.mark.slow
def test_a_killed_adapter_is_replaced_and_its_execution_aborted(tmp_path: Path) -> None:
    """SIGKILL of the adapter mid-move: the controllers stop themselves; the service
    starts a new adapter, which records the execution aborted (adapter_crash)."""
    import httpx

    url = sqlite_url(tmp_path / "store.sqlite3")
    plan_id = _stored_long_plan(url)
    with live_server(url, tmp_path / "server.log", **_live_env(tmp_path)) as server:
        with httpx.Client(base_url=server.url, timeout=10.0) as http:
            eid, old = _moving(http, plan_id)
            os.kill(old, signal.SIGKILL)
            end = time.monotonic() + 60
            while time.monotonic() < end:
                c = http.get("/v1/controller", headers=auth())
                if c.status_code == 200 and c.json()["adapter"]["pid"] != old:
                    break
                time.sleep(0.2)
            assert c.status_code == 200, c.text
            body = http.get(f"/v1/executions/{eid}", headers=auth()).json()
            assert body["state"] == "aborted", body
            assert body["reason"] == "adapter_crash"
            assert 0 < body["progress"] < 1.0  # what the store had before the kill
            again = execute(http, plan_id)  # the new simulator starts homed
            assert again.status_code == 202, again.text
            # The new adapter runs it. Its completion is on this machine's wall
            # clock: a host stall stopped by the adapter is that, not a failure of
            # the recovery (seen 1 run in 8 while other work loaded the machine).
            done = wait_execution(http, again.json()["id"], token=ADMIN)
            ran = done["state"] == "completed" or (
                done["state"] == "aborted" and done["reason"] in HOST_TIMING_REASONS
            )
            assert ran, (done, server.log.read_text()[-4000:])


def test_decimation_keeps_each_buckets_peak() -> None:
    from api.store.executions import _decimate

    t = np.arange(0.0, 0.05, 0.001)
    err = np.zeros_like(t)
    err[[3, 17, 24, 48]] = [1.0, 2.0, 3.0, np.nan]
    assert list(_decimate(t, 0.01, err)) == [3, 17, 24, 30, 40]
    assert list(_decimate(t, 0.01)) == [0, 10, 20, 30, 40]


def test_a_busy_refusal_whose_execution_ended_says_where_to_look() -> None:
    # The execution ended between the refusal and the answer: no id to name, and no
    # placeholder left in the text (it used to keep a literal "{running}").
    (refusal,), steps = with_next_steps([{"check": "busy", "detail": "running"}], None)
    assert "GET /v1/controller" in refusal["next"] and "{" not in refusal["next"]
    assert steps == [refusal["next"]]
    (named,), _ = with_next_steps([{"check": "busy", "detail": "running"}], "e-1")
    assert "GET /v1/executions/e-1 " in named["next"] and "/v1/executions/e-1/stop" in named["next"]
