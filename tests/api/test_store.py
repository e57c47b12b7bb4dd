"""The plan store on SQLite and PostgreSQL: migrations, transitions, leases, durability settings.

PostgreSQL tests use ``PLANAR_TEST_POSTGRES_URL``; they skip without it,
except in CI (``CI=true``) where a missing PostgreSQL is a failure.
"""

from __future__ import annotations

import json
import time

import pytest
from sqlalchemy import inspect

from api.planning.states import PlanStatus
from api.store import DuplicateIdempotencyKeyError, PlanStore, make_engine, run_migrations
from tests.support.api import (
    GOAL,
    HOME,
    auth,
    postgres_url,
    reset_postgres,
    running_client,
    settings_for,
    sqlite_url,
    wait_plan,
)


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request, tmp_path):
    if request.param == "sqlite":
        return sqlite_url(tmp_path / "store.sqlite3")
    url = postgres_url()
    reset_postgres(url)
    return url


@pytest.fixture
def store(database_url):
    engine = make_engine(database_url)
    run_migrations(engine)
    yield PlanStore(engine)
    engine.dispose()


def _create(store, plan_id="p1", key=None, owner="me", lease_s=30.0, digest="h"):
    return store.create(
        plan_id=plan_id,
        name="n",
        method="path",
        request={"waypoints": [HOME, GOAL]},
        waypoint_count=2,
        limits={"force": 13.0},
        idempotency_key=key,
        request_hash=digest,
        owner=owner,
        lease_s=lease_s,
    )


def test_migrations_create_the_schema_and_are_idempotent(database_url):
    engine = make_engine(database_url)
    run_migrations(engine)
    run_migrations(engine)
    insp = inspect(engine)
    assert "plans" in insp.get_table_names()
    columns = {c["name"] for c in insp.get_columns("plans")}
    assert {"id", "status", "plan", "certificate", "error", "idempotency_key"} <= columns
    engine.dispose()


def test_migration_0003_gives_the_plans_stored_before_it_their_payload(database_url):
    from alembic import command
    from alembic.config import Config
    from sqlalchemy import text

    from api.store.engine import MIGRATIONS
    from api.store.plans import utcnow

    engine = make_engine(database_url)
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    with engine.connect() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, "0002")  # the schema before payloads had a column
        conn.commit()
    part = {"mass_kg": 0.2, "com_m": [0.0, 0.0, 0.02], "inertia_kg_m2": [[0.0] * 3] * 3}
    insert_0002 = text(
        "INSERT INTO plans (id, method, status, created_at, updated_at, request, "
        "waypoint_count, limits, request_hash) VALUES (:id, 'path', 'queued', :now, :now, "
        ":request, 2, '{}', 'h')"
    )
    with engine.begin() as conn:
        for plan_id, request in (("loaded", {"waypoints": [], "payload": part}), ("empty", {})):
            values = {"id": plan_id, "now": utcnow(), "request": json.dumps(request)}
            conn.execute(insert_0002, values)
    run_migrations(engine)
    store = PlanStore(engine)
    assert store.get("loaded").payload == part
    assert store.get("empty").payload is None
    engine.dispose()


def test_transitions_follow_the_table(store):
    row = _create(store)
    assert row.status is PlanStatus.QUEUED
    assert not store.mark_done(
        "p1", blob=b"x", duration=1, samples=2, certificate=None, planning_time=0
    )
    assert store.mark_running("p1")
    assert not store.mark_running("p1")
    assert store.get("p1").plan_method is None  # what the plan is: known once done
    assert store.mark_done(
        "p1",
        blob=b"plan",
        duration=1.5,
        samples=3,
        certificate={"a": 1},
        planning_time=0.1,
        plan_method="path (optimal failed)",
        optimal_failure="optimal duration 2 s is not below the path plan's 1.5 s",
    )
    assert not store.mark_failed("p1", error={"title": "x"}, planning_time=None)
    done = store.get("p1")
    assert done.status is PlanStatus.DONE and done.duration == 1.5 and done.certificate == {"a": 1}
    assert done.plan_method == "path (optimal failed)"
    assert done.optimal_failure == "optimal duration 2 s is not below the path plan's 1.5 s"
    assert store.list()[0][0].plan_method == "path (optimal failed)"  # the summary reads too
    assert store.get_blob("p1") == b"plan"
    assert store.delete("p1") is not None
    assert store.get("p1") is None and store.delete("p1") is None
    assert not store.mark_running("p1")


def test_idempotency_key_is_unique(store):
    _create(store, "a", key="k")
    with pytest.raises(DuplicateIdempotencyKeyError) as info:
        _create(store, "b", key="k")
    assert info.value.existing.id == "a"
    assert store.find_by_key("k").id == "a"


def test_list_paging_and_filters(store):
    for i in range(5):
        _create(store, f"p{i}")
    store.mark_running("p1")
    store.mark_failed("p1", error={"title": "t"}, planning_time=0.0)
    rows, total = store.list(limit=2)
    assert total == 5 and [r.id for r in rows] == ["p4", "p3"]
    rows, total = store.list(status=PlanStatus.FAILED)
    assert total == 1 and rows[0].error == {"title": "t"}
    assert store.list(name="nobody")[1] == 0


def test_orphans_are_claimed_once_their_lease_runs_out(store):
    _create(store, "mine", owner="alive", lease_s=60)
    _create(store, "orphan", owner="dead", lease_s=0.2)
    store.mark_running("orphan")
    assert store.claim_orphans("new", lease_s=60, limit=10) == []
    time.sleep(0.3)
    claimed = store.claim_orphans("new", lease_s=60, limit=10)
    assert [r.id for r in claimed] == ["orphan"]
    assert claimed[0].status is PlanStatus.QUEUED and claimed[0].owner == "new"
    assert store.claim_orphans("other", lease_s=60, limit=10) == []
    assert store.renew_leases("new", ["orphan"], 60) == 1


def test_sqlite_durability_settings(tmp_path):
    engine = make_engine(sqlite_url(tmp_path / "d.sqlite3"))
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
        assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() >= 1000
    run_migrations(engine)
    assert PlanStore(engine).integrity_ok()
    engine.dispose()


def test_service_on_postgresql():
    url = postgres_url()
    reset_postgres(url)
    with running_client(settings_for(url)) as (_, client):
        r = client.post("/v1/plans", json={"waypoints": [HOME, GOAL]}, headers=auth())
        assert r.status_code == 202
        done = wait_plan(client, r.json()["id"])
        assert done["status"] == "done"
        traj = client.get(f"/v1/plans/{done['id']}/trajectory", headers=auth())
        assert len(traj.json()["times"]) == 41
        assert client.get("/readyz").status_code == 200


def test_execution_store_records_and_recovers(database_url):
    import numpy as np

    from api.store import ExecutionStore
    from hw_adapter import ExecutionEvent, FeedbackBatch, SetpointBatch
    from hw_adapter.states import EndReason, ExecutionState

    engine = make_engine(database_url)
    run_migrations(engine)
    assert {"executions", "execution_samples"} <= set(inspect(engine).get_table_names())
    rec = ExecutionStore(engine, sample_rate_hz=100.0)
    rec.begin("e1", "p1", {"duration": 0.1, "approach": False})
    assert rec.unfinished() == ["e1"]
    rec.record_event("e1", ExecutionEvent(0.0, "state", "running"))
    t = np.arange(50) * 0.001
    rec.record_setpoints("e1", SetpointBatch(t, t, np.zeros((50, 3, 2))))
    err = np.full(50, 1e-4)
    err[7] = 5e-4
    rec.record_feedback("e1", FeedbackBatch(t, np.zeros((50, 3, 2)), err))
    rec.record_feedback("e1", FeedbackBatch(t + 0.05, np.ones((50, 3, 2)), err / 2))
    row = rec.get("e1")
    assert row.state == "running" and row.finished_at is None
    assert row.setpoints == 50 and row.feedback == 100
    assert row.plan_time == pytest.approx(0.049)
    assert row.max_tracking_error == pytest.approx(5e-4)
    series = rec.tracking("e1")
    assert len(series.t) == 10 and series.tracking_error.max() == pytest.approx(5e-4)
    assert series.positions.shape == (10, 3, 2) and series.positions[-1, 0, 0] == 1.0
    rec.finish("e1", ExecutionState.STOPPED, EndReason.STOP_REQUESTED, "stop", {"underruns": 0})
    rec.record_event("e1", ExecutionEvent(0.2, "state", "running"))  # late: ignored
    row = rec.get("e1")
    assert (row.state, row.reason, row.detail) == ("stopped", "stop_requested", "stop")
    assert row.finished_at is not None and row.summary == {"underruns": 0}
    assert rec.unfinished() == []
    assert [e["detail"] for e in rec.events("e1")] == ["running", "running"]
    rows, total = rec.list(plan_id="p1")
    assert total == 1 and rows[0].id == "e1"
    assert rec.list(plan_id="other") == ([], 0)
    assert rec.get("nope") is None and len(rec.tracking("nope").t) == 0
    engine.dispose()
