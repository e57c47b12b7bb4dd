"""Schemathesis against the running server, from the committed openapi.yaml: the whole API.

Every operation of the schema, with schema-valid and schema-violating data:
no 5xx, responses conform to the schema, negative data is refused with 4xx.
Bounded and deterministic: a fixed number of examples per operation, no
shrinking, derandomized generation.

Random ids would only ever find nothing (404), so the hooks below send, for
part of the cases, the ids of things that exist: a done plan, a failed plan,
an execution (on the mock controller), and for deletes plans made to be
deleted. Which cases get them is decided by a CRC of the generated value,
so the run is the same every time.

Schema-valid requests may still be refused with 422 for reasons no schema can
express (a pose outside the work volume, coincident motors), so the check
that every schema-valid request is accepted is left out.
"""

from __future__ import annotations

import time
import zlib
from pathlib import Path
from typing import Any

import httpx
import pytest

schemathesis = pytest.importorskip("schemathesis")

from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.specs.openapi.checks import (  # noqa: E402
    negative_data_rejection,
    positive_data_acceptance,
)

from tests.support.api import ADMIN, GOAL, HOME, live_server, sqlite_url  # noqa: E402
from tests.support.processes import WALL_CLOCK_FEEDBACK_TIMEOUT_S  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = 15
DELETABLE = 2 * EXAMPLES
"""Done plans made for the deletes to find."""

schema = schemathesis.openapi.from_path(ROOT / "openapi.yaml")
schema.config.generation.update(
    modes=[schemathesis.GenerationMode.POSITIVE, schemathesis.GenerationMode.NEGATIVE],
    max_examples=EXAMPLES,
    no_shrink=True,
    deterministic=True,
)

KNOWN: dict[str, Any] = {}
"""Ids that exist on the server (filled by the ``server`` fixture)."""


def _pick(value: object, choices: list[str]) -> str | None:
    """One of ``choices`` for two cases out of three (by the value's CRC), else None."""
    k = zlib.crc32(repr(value).encode()) % (len(choices) + len(choices) // 2 + 1)
    if k >= len(choices):
        return None
    KNOWN["used"] += 1
    return choices[k]


def _fits_id(value: object) -> bool:
    """Whether ``value`` is a schema-valid id (a string of at most 64 characters).

    Only those are replaced by existing ids: replacing a schema-violating one
    would turn a negative case into a valid request the server rightly accepts.
    """
    return isinstance(value, str) and len(value) <= 64


@schemathesis.hook
def map_path_parameters(ctx, path_parameters):
    if not path_parameters or not KNOWN:
        return path_parameters
    operation = ctx.operation
    if not all(_fits_id(path_parameters.get(k, "")) for k in ("plan_id", "execution_id")):
        return path_parameters
    if "plan_id" in path_parameters:
        if operation.method.upper() == "DELETE":
            if KNOWN["deletable"] and zlib.crc32(repr(path_parameters).encode()) % 2:
                path_parameters["plan_id"] = KNOWN["deletable"].pop()
        elif (known := _pick(path_parameters, [KNOWN["done"], KNOWN["failed"]])) is not None:
            path_parameters["plan_id"] = known
    if "execution_id" in path_parameters:
        if (known := _pick(path_parameters, [KNOWN["execution"]])) is not None:
            path_parameters["execution_id"] = known
    return path_parameters


@schemathesis.hook
def map_body(ctx, body):
    if KNOWN and isinstance(body, dict) and "plan_id" in body and isinstance(body["plan_id"], str):
        if (known := _pick(body, [KNOWN["done"]])) is not None:
            body["plan_id"] = known
    return body


@schemathesis.hook
def map_query(ctx, query):
    if KNOWN and isinstance(query, dict) and "plan_id" in query:
        if (known := _pick(query, [KNOWN["done"]])) is not None:
            query["plan_id"] = known
    return query


def _wait(client: httpx.Client, path: str, key: str, final: set[str]) -> dict:
    end = time.monotonic() + 60
    while time.monotonic() < end:
        body = client.get(path).json()
        if body[key] in final:
            return body
        time.sleep(0.05)
    raise AssertionError(f"{path} not finished")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("schemathesis")
    with live_server(
        sqlite_url(tmp / "plans.sqlite3"),
        tmp / "server.log",
        PLANAR_CONTROLLER_WATCHDOG_S="0.035",  # a shared machine
        PLANAR_FEEDBACK_TIMEOUT_S=str(WALL_CLOCK_FEEDBACK_TIMEOUT_S),  # not a drive's clock
    ) as s:
        headers = {"Authorization": f"Bearer {ADMIN}"}
        with httpx.Client(base_url=s.url, headers=headers, timeout=30) as c:
            plan = {"waypoints": [HOME, GOAL]}
            done = c.post("/v1/plans", json={**plan, "name": "done"}).json()["id"]
            failed = c.post("/v1/plans", json={**plan, "name": "infeasible"}).json()["id"]
            deletable = [c.post("/v1/plans", json=plan).json()["id"] for _ in range(DELETABLE)]
            for plan_id in (done, failed, *deletable):
                _wait(c, f"/v1/plans/{plan_id}", "status", {"done", "failed"})
            r = c.post("/v1/executions", json={"plan_id": done, "approach": True})
            assert r.status_code == 202, r.text
            execution = r.json()["id"]
            _wait(c, f"/v1/executions/{execution}", "state", {"completed", "stopped", "aborted"})
        KNOWN.update(done=done, failed=failed, deletable=deletable, execution=execution, used=0)
        try:
            yield s
            # the known ids were sent (the hooks did their job), and deletes found plans
            assert KNOWN["used"] > 20 and len(KNOWN["deletable"]) < DELETABLE, KNOWN
        finally:
            KNOWN.clear()
        log = (tmp / "server.log").read_text()
        assert "Traceback" not in log, log[-5000:]


ESTOP = "/v1/controller/estop"


@pytest.mark.slow
@schema.parametrize()
@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,
)
def test_api_conforms(case, server):
    excluded = [positive_data_acceptance]
    if case.operation.path == ESTOP:
        # The e-stop latches whatever its body (issue 12; its schema documents the
        # reason it reads): a body that breaks the schema must be accepted, not refused.
        excluded.append(negative_data_rejection)
    case.call_and_validate(
        base_url=server.url,
        headers={"Authorization": f"Bearer {ADMIN}"},
        timeout=30,
        excluded_checks=excluded,
    )


@pytest.mark.slow
def test_every_operation_is_covered():
    """The run above is over every operation the app serves (openapi.yaml is the app's)."""
    from api.main import openapi_document

    served = {
        (method.upper(), path)
        for path, operations in openapi_document()["paths"].items()
        for method in operations
    }
    operations = [result.ok() for result in schema.get_all_operations()]
    tested = {(op.method.upper(), op.path) for op in operations}
    assert served == tested
