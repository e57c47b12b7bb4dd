"""Queue bounds, the real planner end to end, the client, settings and ``planar-robot serve``."""

from __future__ import annotations

import hashlib
import io
import json
import logging
import re
import signal
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import ClassVar

import httpx
import numpy as np
import pydantic
import pytest

from api.cli import main as cli_main
from api.client import ApiError, PlanFailedError, PlanningClient
from api.encoding.negotiation import choose
from api.planning.states import InvalidTransitionError, PlanStatus, check_transition
from api.schemas import ExecutionResource
from api.settings import Settings, load_settings
from tests.support.api import (
    ADMIN,
    GOAL,
    HOME,
    auth,
    free_port,
    running_client,
    settings_for,
    sqlite_url,
    wait_plan,
)


def test_full_queue_answers_429_with_retry_after(tmp_path):
    settings = settings_for(
        sqlite_url(tmp_path / "q.sqlite3"), planning_processes=1, queue_size=1, retry_after_s=3
    )
    with running_client(settings) as (_, client):
        body = {"waypoints": [HOME, GOAL], "name": "sleep:30"}
        first = client.post("/v1/plans", json=body, headers=auth())
        second = client.post("/v1/plans", json=body, headers=auth())
        assert first.status_code == second.status_code == 202
        full = client.post("/v1/plans", json=body, headers=auth())
        assert full.status_code == 429
        assert full.headers["retry-after"] == "3"
        assert full.json()["type"] == "urn:planar-robot:problem:queue-full"
        # Nothing was stored for the refused request.
        assert client.get("/v1/plans", headers=auth()).json()["total"] == 2
        # Cancelling the waiting plan frees its place.
        assert client.delete(f"/v1/plans/{second.json()['id']}", headers=auth()).status_code == 204
        assert client.post("/v1/plans", json=body, headers=auth()).status_code == 202


def test_real_planner_end_to_end(tmp_path):
    """The toppra path planner in the worker processes, through the HTTP API."""
    settings = settings_for(
        sqlite_url(tmp_path / "real.sqlite3"),
        planner="api.planning.jobs:run_plan",
        planning_processes=1,
        plan_time_budget_s=60,
    )
    with running_client(settings) as (_, client):
        r = client.post("/v1/plans", json={"waypoints": [HOME, GOAL]}, headers=auth())
        assert r.status_code == 202, r.text
        done = wait_plan(client, r.json()["id"], timeout=60)
        assert done["status"] == "done", done
        assert 0 < done["duration"] < 2
        force = next(x for x in done["certificate"]["ratios"] if x["name"] == "force")
        assert force["ratio"] <= 1.01
        traj = client.get(f"/v1/plans/{done['id']}/trajectory?rate_hz=1000", headers=auth())
        motor_force = np.asarray(traj.json()["motor_force"])
        assert np.abs(motor_force).max() <= 13.0 * 1.02
        # Tight limits: the planner's explanation comes back with the failed plan.
        tight = {"waypoints": [HOME, GOAL], "limits": {"force": 0.5}}
        failed = wait_plan(
            client, client.post("/v1/plans", json=tight, headers=auth()).json()["id"]
        )
        assert failed["status"] == "failed", failed
        assert failed["error"]["type"] == "urn:planar-robot:problem:infeasible"
        assert failed["error"]["infeasibility"]["limit"] == 0.5
        # Limits far below what the path needs: refused before anything is sampled
        # (a velocity limit of 1 um/s asked for gigabytes, 370 MB/s, until MemoryError).
        crawl = {"waypoints": [HOME, GOAL], "limits": {"velocity": 1e-6}}
        long = wait_plan(client, client.post("/v1/plans", json=crawl, headers=auth()).json()["id"])
        assert long["status"] == "failed", long
        assert long["error"]["status"] == 422, long["error"]
        assert "longer than a plan may last (120 s)" in long["error"]["detail"], long["error"]


def test_client_against_the_app(tmp_path):
    with running_client(settings_for(sqlite_url(tmp_path / "c.sqlite3"))) as (_, tc):
        api = PlanningClient("http://testserver", ADMIN, transport=tc._transport)
        assert api.robot().variant == "revolute_at_motor"
        ik = api.inverse_kinematics([HOME, {"position": [0.0, 0.0, 0.9]}])
        assert ik.unreachable == [1] and ik.poses[0].reachable
        motors = np.asarray(ik.poses[0].motors, dtype=float)
        fk = api.forward_kinematics(motors)
        assert fk.poses[0].position[2] == pytest.approx(0.13) and fk.reason is None
        # Motors the links cannot join: no pose, and the client keeps why (it dropped it).
        apart = motors.copy()
        apart[0] += [0.3, 0.0]
        none = api.forward_kinematics(apart)
        assert none.poses == [] and none.reason and none.out_of_reach
        far = none.out_of_reach[0]
        i, j = far.links
        assert 0 in far.links and far.excess_m > 0
        assert far.distance_m == pytest.approx(float(np.linalg.norm(apart[i] - apart[j])))
        plan = api.wait_for_plan(api.create_plan([HOME, GOAL], name="client").id)
        assert plan.duration == pytest.approx(0.2)
        samples = api.trajectory(plan.id, rate_hz=100)
        assert samples["t"][-1] == pytest.approx(0.2) and "m0x_f" in samples.dtype.names
        assert api.list_plans(name="client").total == 1
        with pytest.raises(PlanFailedError) as info:
            api.wait_for_plan(api.create_plan([HOME, GOAL], name="infeasible").id)
        assert info.value.plan.error.infeasibility["constraint"] == "force"
        # A plan made with a payload validates for it; stated otherwise, it does not.
        from planner import Payload, Pose, Robot
        from planner.planning.toppra.planner import plan_path

        part = {"mass_kg": 0.2, "com_m": [0.0, 0.0, 0.02]}
        ends = [Pose(np.array(p), np.eye(3)) for p in ([-0.05, 0, 0.13], [0.04, 0.02, 0.13])]
        doc = plan_path(Robot.paper().with_payload(Payload.from_dict(part)), ends).to_dict()
        assert api.validate(doc).valid
        other = api.validate(doc, payload={**part, "mass_kg": 0.3})
        assert not other.valid and other.rejections[0].check == "robot"
        with pytest.raises(ApiError) as err:
            api.get_plan("missing")
        assert err.value.status == 404 and err.value.problem["type"].endswith("not-found")
        api.delete_plan(plan.id)


def test_client_sends_every_plan_validate_and_trajectory_option(tmp_path):
    """create_plan, validate and trajectory take every member the HTTP API takes.

    What was sent is read back from the service (the stored request, the
    validator's verdict, the rows), not from the client.
    """
    from planner import Pose, Robot
    from planner.planning.toppra.planner import plan_path

    settings = settings_for(sqlite_url(tmp_path / "o.sqlite3"), plan_time_budget_s=50.0)
    with running_client(settings) as (_, tc):
        api = PlanningClient("http://testserver", ADMIN, transport=tc._transport)
        part = {"mass_kg": 0.2, "com_m": [0.0, 0.0, 0.02]}
        path = api.create_plan(
            [HOME, GOAL], limits={"force": 13.0, "velocity": 1.0}, payload=part,
            start_speed=0.05, end_speed=0.02, name="all-path", time_budget_s=40.0,
        )  # fmt: skip
        sent = tc.get(f"/v1/plans/{path.id}/request", headers=auth()).json()
        assert (sent["start_speed"], sent["end_speed"]) == (0.05, 0.02)
        assert sent["time_budget_s"] == 40.0 and sent["name"] == "all-path"
        assert sent["payload"]["mass_kg"] == 0.2 and sent["payload"]["com_m"] == [0, 0, 0.02]
        twist = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.1])
        optimal = api.create_plan(
            [HOME, GOAL], method="optimal", start_twist=twist, end_twist=[0.0] * 6
        )
        sent = tc.get(f"/v1/plans/{optimal.id}/request", headers=auth()).json()
        assert sent["method"] == "optimal"
        assert sent["start_twist"] == twist.tolist() and sent["end_twist"] == [0.0] * 6
        # The service's own refusals reach the caller: a budget over its cap (50 s).
        with pytest.raises(ApiError) as err:
            api.create_plan([HOME, GOAL], time_budget_s=60.0)
        assert err.value.status == 422
        assert err.value.problem["errors"][0]["pointer"] == "/time_budget_s"
        with pytest.raises(ApiError) as err:  # twists are for method "optimal"
            api.create_plan([HOME, GOAL], start_twist=twist)
        assert err.value.problem["errors"][0]["pointer"] == "/start_twist"

        # validate: the requested ends are compared.
        robot = Robot.paper()
        ends = [Pose(np.array(p), np.eye(3)) for p in ([-0.05, 0, 0.13], [0.04, 0.02, 0.13])]
        doc = plan_path(robot, ends).to_dict()
        start, goal = {"position": [-0.05, 0, 0.13]}, {"position": [0.04, 0.02, 0.13]}
        assert api.validate(doc, start=start, goal=goal, end_twist=[0.0] * 6).valid
        away = api.validate(doc, start=start, goal={"position": [0.04, 0.03, 0.13]})
        assert not away.valid and [r.check for r in away.rejections] == ["goal"]
        moving = api.validate(doc, start_twist=twist)
        assert not moving.valid and [r.check for r in moving.rejections] == ["start"]

        # trajectory: knots adds both sides of each knot (two rows at one time).
        done = api.wait_for_plan(path.id)
        plain = api.trajectory(done.id, rate_hz=100)
        both = api.trajectory(done.id, rate_hz=100, knots=True)
        assert len(np.unique(plain["t"])) == len(plain)
        assert len(both) > len(plain) and len(np.unique(both["t"])) < len(both)
        assert set(plain["t"]) <= set(both["t"])
        with pytest.raises(ApiError) as err:
            api.trajectory(done.id, knots=True)
        assert err.value.status == 422


def test_settings_file_and_environment(tmp_path, monkeypatch):
    toml = tmp_path / "s.toml"
    toml.write_text('database_url = "sqlite:///from-file.db"\nqueue_size = 3\n')
    monkeypatch.setenv("PLANAR_QUEUE_SIZE", "7")
    s = load_settings(toml)
    assert s.database_url == "sqlite:///from-file.db" and s.queue_size == 7
    js = tmp_path / "s.json"
    js.write_text(json.dumps({"planning_processes": 3}))
    assert load_settings(js).planning_processes == 3
    with pytest.raises(FileNotFoundError):
        load_settings(tmp_path / "missing.toml")


def test_state_table():
    check_transition(PlanStatus.QUEUED, PlanStatus.RUNNING)
    with pytest.raises(InvalidTransitionError):
        check_transition(PlanStatus.DONE, PlanStatus.RUNNING)


@pytest.mark.parametrize(
    ("accept", "expected"),
    [
        (None, "application/json"),
        ("*/*", "application/json"),
        ("text/csv", "text/csv"),
        ("text/*", "text/csv"),
        ("application/x-npy;q=0.5, text/csv;q=0.9", "text/csv"),
        ("application/octet-stream", "application/octet-stream"),
        ("image/png", None),
        ("text/csv;q=0", None),
    ],
)
def test_accept_negotiation(accept, expected):
    offered = ["application/json", "text/csv", "application/x-npy", "application/octet-stream"]
    assert choose(accept, offered) == expected


@pytest.mark.parametrize(
    "argv",
    [
        ["serve", "--port", "0"],
        ["serve", "--workers", "0"],
        ["serve", "--settings", "/nonexistent.toml"],
    ],
)
def test_serve_refuses_bad_options(argv, capsys):
    assert cli_main(argv) == 2
    assert "error" in capsys.readouterr().err


def test_serve_refuses_to_start_without_the_controllers(monkeypatch, capsys, tmp_path):
    """Controllers that cannot be reached: the adapter cannot start, nor can the server;
    its one line names each controller and why."""
    addresses = "tcp://127.0.0.1:1,tcp://127.0.0.1:2,tcp://127.0.0.1:3"
    monkeypatch.setenv("PLANAR_CONTROLLER", addresses)
    monkeypatch.setenv("PLANAR_API_TOKEN", "x" * 20)
    monkeypatch.setenv("PLANAR_DATABASE_URL", f"sqlite:///{tmp_path / 'store.sqlite3'}")
    monkeypatch.setenv("PLANAR_ADAPTER_SOCKET", str(tmp_path / "adapter.sock"))
    assert cli_main(["serve", "--workers", "2", "--port", str(free_port())]) == 2
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]  # the one line: what failed and why
    assert "cannot start the adapter" in last and "PLANAR_CONTROLLER" in last, err
    assert "the adapter exited with status 1: TransportError: 3 of 3 controllers" in last, err
    for motor in range(3):  # every controller tried, each named with its own cause
        cause = f"motor {motor} (tcp://127.0.0.1:{motor + 1}): cannot connect: [Errno 111] "
        assert cause + "Connection refused" in last, err


@pytest.mark.parametrize(
    ("variable", "value", "expected"),
    [
        ("PLANAR_CONTROLLER", "bogus://x", "the controller is 'mock', 'sim'"),
        ("PLANAR_PLAN_TIME_BUDGET_S", "abc", "should be a valid number"),
        ("PLANAR_CONTROLLER_WATCHDOG_S", "-1", "should be greater than 0"),
    ],
)
def test_serve_names_a_bad_setting_in_one_line(
    variable, value, expected, monkeypatch, capsys, tmp_path
):
    """A refused PLANAR_* value: exit status 2, one line with the variable, the value and
    what is expected (no traceback), before anything is started."""
    _serve_env(monkeypatch, tmp_path)
    monkeypatch.setenv(variable, value)
    code = cli_main(["serve", "--port", str(free_port())])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    setting = variable.removeprefix("PLANAR_").lower()
    assert f"{variable} (setting {setting})={value!r}" in err, err
    assert expected in err, err
    assert not (tmp_path / "store.sqlite3").exists()


@pytest.mark.parametrize(
    ("variable", "value"),
    [
        ("PLANAR_API_TOKEN", "short-secret"),
        ("PLANAR_TOKENS", '[{"name": "cell", "token": "cell-token-456", "scopes": ["read"]}]'),
        ("PLANAR_TOKENS", '[{"name": "cell", "token": "cell-token-456789", "scopes": ["fly"]}]'),
    ],
)
def test_a_refused_token_setting_is_named_but_never_echoed(
    variable, value, monkeypatch, capsys, tmp_path
):
    """A token that is too short (or a token list refused for another member) is named
    with its variable and what is expected, without the token itself on stderr."""
    _serve_env(monkeypatch, tmp_path)
    monkeypatch.delenv("PLANAR_API_TOKEN", raising=False)
    monkeypatch.setenv(variable, value)
    code = cli_main(["serve", "--port", str(free_port())])
    err = capsys.readouterr().err
    assert code == 2, err
    assert variable in err and "<not shown: it holds a token>" in err, err
    secret = "short-secret" if variable == "PLANAR_API_TOKEN" else "cell-token-456"
    assert secret not in err, err


def _serve_env(monkeypatch, tmp_path: Path) -> None:
    """An environment for ``serve`` whose side effects, if any, stay in ``tmp_path``."""
    monkeypatch.setenv("PLANAR_API_TOKEN", "x" * 20)
    monkeypatch.setenv("PLANAR_DATABASE_URL", f"sqlite:///{tmp_path / 'store.sqlite3'}")
    monkeypatch.setenv("PLANAR_ADAPTER_SOCKET", str(tmp_path / "adapter.sock"))


def test_serve_on_a_port_in_use_says_so_and_starts_nothing(monkeypatch, capsys, tmp_path):
    """Another server listens on the port: one line naming it, exit status 2, no store
    migrated, no adapter started (not even connected to: it could be the other's)."""
    _serve_env(monkeypatch, tmp_path)
    with socket.socket() as other:
        other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn's
        other.bind(("127.0.0.1", 0))
        other.listen(1)
        port = other.getsockname()[1]
        code = cli_main(["serve", "--port", str(port)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert f"port {port} on 127.0.0.1 is already in use" in err, err
    assert not (tmp_path / "store.sqlite3").exists()
    assert not (tmp_path / "adapter.sock").exists()


@pytest.mark.parametrize(
    ("signum", "said"),
    [(signal.SIGTERM, "SIGTERM"), (signal.SIGINT, "Ctrl-C (SIGINT)")],
    ids=["sigterm", "ctrl-c"],
)
def test_a_stop_signal_while_the_adapter_starts_stops_it_and_exits_cleanly(
    monkeypatch, caplog, tmp_path, signum, said
):
    """SIGTERM or Ctrl-C while ``serve`` waits for its adapter to listen: serve's own
    handler is in place by then (not SIGTERM's default action, which killed serve; nor a
    ``KeyboardInterrupt`` out of serve, which left the adapter starting in its own
    session, where Ctrl-C does not reach it); the adapter serving the address is stopped,
    serve returns, and both handlers are as they were."""
    import api.serve

    _serve_env(monkeypatch, tmp_path)
    stopped: list[str] = []

    def starting(address: str, *args: object, **kwargs: object) -> None:
        handler = signal.getsignal(signum)
        assert callable(handler), f"signal {signum} during the adapter's start: {handler!r}"
        handler(signum, None)  # what the signal does here
        raise AssertionError("the handler returned: the start would go on")

    monkeypatch.setattr(api.serve, "connect_or_spawn", starting)
    monkeypatch.setattr(api.serve, "stop_adapter", lambda address: stopped.append(address))
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    with caplog.at_level(logging.INFO, logger="api.serve"):
        try:
            api.serve.serve(port=free_port())
        except KeyboardInterrupt:  # not left to end the test session
            pytest.fail("Ctrl-C while the adapter started came out of serve")
    assert stopped == [str(tmp_path / "adapter.sock")]
    assert f"{said} while the adapter started" in caplog.text
    assert f"stopped on {said}" in caplog.text
    assert {s: signal.getsignal(s) for s in before} == before  # restored on the way out


class _Readyz(BaseHTTPRequestHandler):
    """Answers 200 to every GET; carries the run header from the ``wrong``-th answer on."""

    answers: ClassVar[list[str]] = []
    wrong = 3

    def do_GET(self) -> None:
        from api.routes.health import SERVE_RUN_HEADER

        self.answers.append(self.path)
        self.send_response(200)
        if len(self.answers) > self.wrong:
            self.send_header(SERVE_RUN_HEADER, "this-run")
        self.send_header("Content-Length", "0")
        self.end_headers()

    def log_message(self, *args: object) -> None:
        pass


def test_the_ready_banner_waits_for_its_own_server():
    """A 200 from another server on the port (no run header, or another run's) is not
    announced; the answer carrying this run's id is."""
    from api.serve import _announce_when_ready

    _Readyz.answers = []
    with ThreadingHTTPServer(("127.0.0.1", 0), _Readyz) as fake:
        threading.Thread(target=fake.serve_forever, daemon=True).start()
        out = io.StringIO()
        base = f"http://127.0.0.1:{fake.server_address[1]}"
        _announce_when_ready(base, "tok", out, "this-run")
        fake.shutdown()
    assert len(_Readyz.answers) == _Readyz.wrong + 1, _Readyz.answers
    assert "planar-robot is ready" in out.getvalue()
    assert f"{base}/ui/#token=tok" in out.getvalue()


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("tcp://127.0.0.1:4001", "three comma-separated addresses"),
        ("tcp://host", "tcp://host:port"),
        ("serial://ttyUSB0,b,c", "serial:///dev/ttyX"),
        ("can://x", "'mock', 'sim'"),
    ],
)
def test_controller_setting_is_checked(value, message):
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match=re.escape(message)):
        Settings(controller=value)


def test_a_requests_payload_reaches_the_planner():
    """The job of a request with a payload plans for the robot carrying it."""
    from api.planning.jobs import job_request, run_plan
    from api.planning.service import request_hash
    from api.schemas import PlanCreate
    from planner import Payload, Robot, validate

    part = {
        "mass_kg": 0.2,
        "com_m": [0.0, 0.0, 0.02],
        "inertia_kg_m2": [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1.5e-4]],
    }
    move = {"waypoints": [{"position": [-0.1, 0.0, 0.12]}, {"position": [0.1, 0.0, 0.12]}]}
    plain = PlanCreate.model_validate(move)
    assert "payload" not in job_request(plain, "revolute_at_motor")  # stored as before payloads
    # The members that came later, absent: the hash of the request before them.
    later = {"payload", "start_speed", "end_speed", "start_twist", "end_twist"}
    canonical = json.dumps(plain.model_dump(mode="json", exclude=later), sort_keys=True)
    assert request_hash(plain) == hashlib.sha256(canonical.encode()).hexdigest()
    loaded = PlanCreate.model_validate({**move, "payload": part})
    assert request_hash(loaded) != request_hash(plain)
    request = job_request(loaded, "revolute_at_motor")
    assert json.loads(json.dumps(request))["payload"] == part
    empty_plan = run_plan(job_request(plain, "revolute_at_motor"))
    plan = run_plan(request)
    assert plan.params.payload == Payload.from_dict(part)
    validate(plan, Robot.paper().with_payload(Payload.from_dict(part)), plan.limits)
    assert plan.duration > 1.02 * empty_plan.duration  # the heavier platform moves slower


def test_the_client_retries_a_full_queue_after_its_retry_after_header(monkeypatch):
    # A 429 carries Retry-After as a header only (not in the problem body).
    answers = iter([429, 429, 202])
    plan = {"id": "0" * 32, "status": "queued", "method": "path", "created_at": "x"}

    def handler(request: httpx.Request) -> httpx.Response:
        status = next(answers)
        if status == 429:
            problem = {"type": "urn:planar-robot:problem:queue-full", "title": "Queue full"}
            return httpx.Response(429, json=problem, headers={"Retry-After": "7"})
        return httpx.Response(202, json=plan)

    slept: list[float] = []
    monkeypatch.setattr("api.client.time.sleep", slept.append)
    client = PlanningClient("http://x", "t", transport=httpx.MockTransport(handler))
    with pytest.raises(pydantic.ValidationError):  # the 202's minimal body is not a plan
        client.create_plan([{"position": [0, 0, 0.13]}, {"position": [0.01, 0, 0.13]}])
    assert slept == [7.0, 7.0]


def _execution(state: str) -> dict[str, object]:
    """A minimal execution answer in ``state`` (the service's own model, as JSON)."""
    eid = "e" * 8
    return ExecutionResource(
        id=eid, plan_id="p", state=state, reason=None, detail="", created_at="2026-01-01T00:00:00Z",
        finished_at=None, approach=False, progress=None, plan_time=None, duration=0.2,
        tracking_error=None, max_tracking_error=None, underruns=None, timing=None,
        links={"self": f"/v1/executions/{eid}", "tracking": "t", "stop": "s", "plan": None},
    ).model_dump(mode="json")  # fmt: skip


def test_the_client_waits_for_an_execution_to_end_polling_at_its_pace(monkeypatch):
    states = iter(["pending", "approaching", "running", "stopping", "stopped"])
    seen: list[str] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(f"{request.method} {request.url.path}")
        return httpx.Response(200, json=_execution(next(states)))

    slept: list[float] = []
    monkeypatch.setattr("api.client.time.sleep", slept.append)
    client = PlanningClient("http://x", "t", transport=httpx.MockTransport(handler))
    ended = client.wait_for_execution("e" * 8, timeout=3600.0, poll_s=0.25)
    assert ended.state == "stopped"  # a stop is an end: returned, not raised
    assert seen == ["GET /v1/executions/eeeeeeee"] * 5 and slept == [0.25] * 4


def test_the_client_sends_an_estop_once_with_its_own_short_timeout(monkeypatch):
    sent: list[httpx.Request] = []

    def handler(request: httpx.Request) -> httpx.Response:
        sent.append(request)
        problem = {"type": "urn:planar-robot:problem:adapter-unavailable", "title": "Adapter"}
        return httpx.Response(503, json=problem, headers={"Retry-After": "1"})

    slept: list[float] = []
    monkeypatch.setattr("api.client.time.sleep", slept.append)
    client = PlanningClient("http://x", "t", timeout=30.0, transport=httpx.MockTransport(handler))
    short = PlanningClient.ESTOP_TIMEOUT_S
    assert short < 30.0
    for kw, limit in (({}, short), ({"timeout": 0.5}, 0.5)):
        with pytest.raises(ApiError) as err:
            client.estop("door", **kw)
        assert err.value.status == 503 and err.value.retry_after == 1.0
        assert sent[-1].extensions["timeout"] == dict.fromkeys(
            ("connect", "read", "write", "pool"), limit
        )
    assert len(sent) == 2 and slept == []  # never retried, never delayed
    assert json.loads(sent[0].content) == {"reason": "door"}
    # Without a reason, no body: the service records "operator".
    with pytest.raises(ApiError):
        client.estop()
    assert sent[-1].content == b""
    # Other requests keep the client's timeout; a motion is not retried either.
    with pytest.raises(ApiError):
        client.execute("p")
    assert sent[-1].extensions["timeout"]["read"] == 30.0 and len(sent) == 4 and slept == []
