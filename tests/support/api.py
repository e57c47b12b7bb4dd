"""Helpers of the API tests: a fast fake planner, settings, clients, plan polling.

The fake planner runs in the real worker processes (it is named by import
path like the real one) and makes a genuine :class:`~planner.plan.plan.Plan`: a
straight line with a quintic time law, every motor quantity from the robot
model. Its behaviour is steered by the request's ``name``:

- ``"sleep:<s>"``: sleeps ``s`` seconds first (time budget, cancellation);
- ``"infeasible"``: raises :class:`~planner.errors.InfeasiblePlanError`;
- ``"crash"``: the worker process exits at once;
- ``"bug"``: raises a ``RuntimeError``.
"""

from __future__ import annotations

import os
import time
import uuid
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from fastapi import FastAPI

with warnings.catch_warnings():  # starlette's notice about httpx2
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from api.main import create_app
from api.planning.jobs import poses_of
from api.settings import Scope, Settings, TokenConfig
from hw_adapter.execution.process import default_address
from planner.errors import Infeasibility, InfeasiblePlanError
from planner.model.limits import Limits
from planner.plan.build import plan_from_states
from planner.plan.plan import Certificate, LimitRatio, Plan
from planner.robot import Robot
from tests.support.poses import straight_quintic

ADMIN = "admin-token-0123456789abcdef"
READER = "reader-token-0123456789abcdef"
PLANNER = "planner-token-0123456789abcdef"
FAKE_PLANNER = "tests.support.api:fake_plan"
POSTGRES_ENV = "PLANAR_TEST_POSTGRES_URL"

HOME = {"position": [0.0, 0.0, 0.13]}
GOAL = {"position": [0.03, 0.01, 0.13], "rpy_deg": [0.0, 0.0, 10.0]}


def auth(token: str = ADMIN) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def fake_plan(request: dict[str, Any]) -> Plan:
    name = request.get("name") or ""
    if name.startswith("sleep:"):
        time.sleep(float(name.split(":", 1)[1]))
    elif name == "infeasible":
        raise InfeasiblePlanError(Infeasibility("force", 0.01, None, "motor 1 x", 20.5, 13.0, 20.6))
    elif name == "crash":
        os._exit(3)
    elif name == "bug":
        raise RuntimeError("planner bug")
    robot = Robot.paper(request["robot_variant"])
    limits = Limits.from_dict(request["limits"])
    poses = poses_of(request)
    t, pose, twist, accel = straight_quintic(poses[0], poses[-1], 0.2, 41)
    plan = plan_from_states(robot, limits, request["method"], t, pose, twist, accel)
    force = float(np.abs(plan.motor_force).max())
    cert = Certificate(
        rate_hz=1000.0,
        ratios=(LimitRatio("force", force / limits.force, 0.1, "motor 0 x"),),
        min_work_volume_margin=0.05,
        min_joint_margin=0.5,
        min_direct_singularity=0.3,
        min_inverse_singularity=0.8,
        binding="force (fake planner)",
    )
    return plan.with_certificate(cert)


def settings_for(database_url: str, **overrides: Any) -> Settings:
    values: dict[str, Any] = {
        "database_url": database_url,
        "tokens": [
            TokenConfig(name="admin", token=ADMIN, scopes=list(Scope)),
            TokenConfig(name="reader", token=READER, scopes=[Scope.READ]),
            TokenConfig(name="planner", token=PLANNER, scopes=[Scope.READ, Scope.PLAN]),
        ],
        "planner": FAKE_PLANNER,
        "planning_processes": 2,
        "queue_size": 4,
        # Generous: a loaded CI machine with cold numba caches is slow; the
        # budget itself is tested with an explicit time_budget_s.
        "plan_time_budget_s": 120.0,
        "lease_s": 2.0,
        # The adapter process of a test app exits as soon as its app closes
        # and nothing moves (no adapters left running between tests).
        "adapter_linger_s": 0.0,
    }
    values.update(overrides)
    return Settings(**values)


def postgres_url() -> str | None:
    """The test PostgreSQL URL, or skip (fail in CI, where it must exist)."""
    url = os.environ.get(POSTGRES_ENV)
    if url:
        return url
    message = f"{POSTGRES_ENV} is not set: no PostgreSQL to test against (.ci/run starts one)"
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        pytest.fail(message)
    pytest.skip(message)


def reset_postgres(url: str) -> None:
    """Drop the tables of a test PostgreSQL database (so migrations start from scratch)."""
    from sqlalchemy import create_engine, text

    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("DROP TABLE IF EXISTS execution_samples"))
        conn.execute(text("DROP TABLE IF EXISTS executions"))
        conn.execute(text("DROP TABLE IF EXISTS plans"))
        conn.execute(text("DROP TABLE IF EXISTS alembic_version"))
    engine.dispose()


@contextmanager
def running_client(settings: Settings) -> Iterator[tuple[FastAPI, TestClient]]:
    app = create_app(settings)
    with TestClient(app, raise_server_exceptions=False) as client:
        assert app.state.services.planning.pool.wait_ready(120)
        yield app, client


def wait_plan(
    client: TestClient | httpx.Client, plan_id: str, timeout: float = 120.0
) -> dict[str, Any]:
    end = time.monotonic() + timeout
    while True:
        r = client.get(f"/v1/plans/{plan_id}", headers=auth())
        assert r.status_code == 200, r.text
        body = r.json()
        if body["status"] in ("done", "failed") or time.monotonic() > end:
            return body
        time.sleep(0.02)


def sqlite_url(path: Path) -> str:
    return f"sqlite:///{path}"


ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_ready(url: str, process: Any, log: Path, timeout: float) -> None:
    """Until ``url``'s ``/readyz`` answers 200; RuntimeError (with the log's end) when
    ``process`` exits first or ``timeout`` (s, a liveness bound) passes."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if process.poll() is not None:
            raise RuntimeError(f"server exited: {log.read_text()[-3000:]}")
        try:
            if httpx.get(f"{url}/readyz", timeout=2.0).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"server not ready: {log.read_text()[-3000:]}")


class LiveServer:
    """``uvicorn --factory api.main:create_app`` in its own process group, on loopback."""

    def __init__(self, database_url: str, log: Path, **env: str) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = log
        self.env = {
            **os.environ,
            "PYTHONPATH": str(ROOT),
            "PLANAR_DATABASE_URL": database_url,
            "PLANAR_API_TOKEN": ADMIN,
            "PLANAR_PLANNER": FAKE_PLANNER,
            "PLANAR_PLANNING_PROCESSES": "2",
            "PLANAR_QUEUE_SIZE": "64",
            "PLANAR_LEASE_S": "1.0",
            "PLANAR_ADAPTER_LINGER_S": "0",
            # An adapter of its own (a short path: a Unix socket's is at most 107 bytes).
            "PLANAR_ADAPTER_SOCKET": default_address(f"live-server {uuid.uuid4()}"),
            **env,
        }
        self.adapter_socket = self.env["PLANAR_ADAPTER_SOCKET"]
        self.process: Any = None

    def start(self, timeout: float = 120.0) -> None:
        import subprocess
        import sys

        out = self.log.open("ab")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "uvicorn", "--factory", "api.main:create_app",
             "--host", "127.0.0.1", "--port", str(self.port), "--log-level", "warning"],
            cwd=ROOT, env=self.env, stdout=out, stderr=out, start_new_session=True,
        )  # fmt: skip
        wait_ready(self.url, self.process, self.log, timeout)

    def kill(self) -> None:
        """SIGKILL the server and its planning workers (the whole process group)."""
        import signal

        if self.process is None:
            return
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.process.wait(10)
        self.process = None

    def stop(self) -> None:
        """Stop the server, then its adapter process (which a kill of the server leaves)."""
        import signal

        from hw_adapter.execution.process import stop_adapter

        if self.process is not None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(15)
            except Exception:
                pass
            self.kill()
        stop_adapter(self.adapter_socket)


@contextmanager
def live_server(database_url: str, log: Path, **env: str) -> Iterator[LiveServer]:
    server = LiveServer(database_url, log, **env)
    server.start()
    try:
        yield server
    finally:
        server.stop()
