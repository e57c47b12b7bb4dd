"""The plan repository: one transaction per state change.

Every method runs in its own transaction, so a reader sees a plan either
before or after a change, never halfway; a state change is a conditional
``UPDATE ... WHERE status IN (...)`` so that two parties (a worker finishing,
a client deleting, another instance taking over) cannot both win.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import Engine, delete, func, insert, select, text, update
from sqlalchemy.exc import IntegrityError

from api.planning.states import TRANSITIONS, PlanStatus
from api.store.tables import plans

__all__ = ["DuplicateIdempotencyKeyError", "PlanRow", "PlanStore", "utcnow"]


def utcnow() -> datetime:
    """Now as naive UTC (how the store keeps times)."""
    return datetime.now(UTC).replace(tzinfo=None)


def _from(new: PlanStatus) -> list[str]:
    return [old.value for old, targets in TRANSITIONS.items() if new in targets]


class DuplicateIdempotencyKeyError(Exception):
    """A plan with this idempotency key exists already.

    Attributes
    ----------
    existing : PlanRow
    """

    def __init__(self, existing: PlanRow) -> None:
        super().__init__(f"idempotency key already used by plan {existing.id}")
        self.existing = existing


@dataclass(frozen=True)
class PlanRow:
    """A plan as stored, without its binary trajectory."""

    id: str
    name: str | None
    method: str
    status: PlanStatus
    created_at: datetime
    updated_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    request: dict[str, Any]
    """The request as stored; empty unless read for a takeover (:meth:`PlanStore.claim_orphans`)."""
    waypoint_count: int
    limits: dict[str, Any]
    payload: dict[str, Any] | None
    """The payload the plan was asked for (``Payload.to_dict()`` form); None for none."""
    idempotency_key: str | None
    request_hash: str
    owner: str | None
    duration: float | None
    samples: int | None
    planning_time: float | None
    certificate: dict[str, Any] | None
    error: dict[str, Any] | None
    plan_method: str | None = None
    """The done plan's own ``Plan.method`` (``"path (optimal failed)"`` after a fallback)."""
    optimal_failure: str | None = None
    """Why the optimal planner fell back to the path plan (``Plan.stats``); None otherwise."""


_SUMMARY = [c for c in plans.c if c.name not in ("plan", "lease_until", "request")]


def _row(r: Any) -> PlanRow:
    m = r._mapping
    return PlanRow(
        id=m["id"],
        name=m["name"],
        method=m["method"],
        status=PlanStatus(m["status"]),
        created_at=m["created_at"],
        updated_at=m["updated_at"],
        started_at=m["started_at"],
        finished_at=m["finished_at"],
        request=json.loads(m["request"]) if "request" in m else {},
        waypoint_count=m["waypoint_count"],
        limits=json.loads(m["limits"]),
        payload=None if m["payload"] is None else json.loads(m["payload"]),
        idempotency_key=m["idempotency_key"],
        request_hash=m["request_hash"],
        owner=m["owner"],
        duration=m["duration"],
        samples=m["samples"],
        planning_time=m["planning_time"],
        certificate=None if m["certificate"] is None else json.loads(m["certificate"]),
        error=None if m["error"] is None else json.loads(m["error"]),
        plan_method=m["plan_method"],
        optimal_failure=m["optimal_failure"],
    )


class PlanStore:
    """Plans in a SQL database.

    Parameters
    ----------
    engine : sqlalchemy.Engine
        From :func:`api.store.make_engine`, schema already migrated.
    """

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self._writer = engine.execution_options(sqlite_begin="IMMEDIATE")

    # Reads -----------------------------------------------------------------

    def get(self, plan_id: str) -> PlanRow | None:
        """The plan's row, or None."""
        with self.engine.begin() as conn:
            r = conn.execute(select(*_SUMMARY).where(plans.c.id == plan_id)).first()
        return None if r is None else _row(r)

    def get_blob(self, plan_id: str) -> bytes | None:
        """The binary plan (``Plan.to_bytes``) of a done plan, or None."""
        with self.engine.begin() as conn:
            return conn.execute(select(plans.c.plan).where(plans.c.id == plan_id)).scalar()

    def get_request(self, plan_id: str) -> dict[str, Any] | None:
        """The plan's request as stored (``api.planning.jobs.job_request``), or None."""
        with self.engine.begin() as conn:
            text_ = conn.execute(select(plans.c.request).where(plans.c.id == plan_id)).scalar()
        return None if text_ is None else json.loads(text_)

    def find_by_key(self, key: str) -> PlanRow | None:
        """The plan created with an idempotency key, or None."""
        with self.engine.begin() as conn:
            r = conn.execute(select(*_SUMMARY).where(plans.c.idempotency_key == key)).first()
        return None if r is None else _row(r)

    def exists(self, plan_id: str) -> bool:
        """Whether the plan is still there (not deleted)."""
        with self.engine.begin() as conn:
            return conn.execute(select(plans.c.id).where(plans.c.id == plan_id)).first() is not None

    def list(
        self,
        *,
        status: PlanStatus | None = None,
        method: str | None = None,
        name: str | None = None,
        limit: int = 50,
        offset: int = 0,
    ) -> tuple[list[PlanRow], int]:
        """A page of plans, newest first, and the number matching the filters."""
        where = []
        if status is not None:
            where.append(plans.c.status == status.value)
        if method is not None:
            where.append(plans.c.method == method)
        if name is not None:
            where.append(plans.c.name == name)
        query = (
            select(*_SUMMARY)
            .where(*where)
            .order_by(plans.c.created_at.desc(), plans.c.id.desc())
            .limit(limit)
            .offset(offset)
        )
        with self.engine.begin() as conn:
            rows = [_row(r) for r in conn.execute(query)]
            total = conn.execute(select(func.count()).select_from(plans).where(*where)).scalar()
        return rows, int(total or 0)

    def integrity_ok(self) -> bool:
        """The database's own consistency check (SQLite ``PRAGMA integrity_check``)."""
        with self.engine.begin() as conn:
            if self.engine.dialect.name != "sqlite":
                conn.execute(text("SELECT 1"))
                return True
            return conn.exec_driver_sql("PRAGMA integrity_check").scalar() == "ok"

    def ping(self) -> None:
        """Raise unless the database answers."""
        with self.engine.begin() as conn:
            conn.execute(text("SELECT 1"))

    # Writes ----------------------------------------------------------------

    def create(
        self,
        *,
        plan_id: str,
        name: str | None,
        method: str,
        request: dict[str, Any],
        waypoint_count: int,
        limits: dict[str, Any],
        idempotency_key: str | None,
        request_hash: str,
        owner: str,
        lease_s: float,
    ) -> PlanRow:
        """Insert a queued plan (committed when this returns).

        ``request["payload"]``, when there is one, is also the ``payload``
        column (the summaries read it without the request).

        Raises
        ------
        DuplicateIdempotencyKeyError
            A plan with ``idempotency_key`` exists; it is attached.
        """
        now = utcnow()
        values = {
            "id": plan_id,
            "name": name,
            "method": method,
            "status": PlanStatus.QUEUED.value,
            "created_at": now,
            "updated_at": now,
            "request": json.dumps(request, allow_nan=False),
            "waypoint_count": waypoint_count,
            "limits": json.dumps(limits, allow_nan=False),
            "payload": (
                None
                if request.get("payload") is None
                else json.dumps(request["payload"], allow_nan=False)
            ),
            "idempotency_key": idempotency_key,
            "request_hash": request_hash,
            "owner": owner,
            "lease_until": now + timedelta(seconds=lease_s),
        }
        try:
            with self._writer.begin() as conn:
                conn.execute(insert(plans).values(**values))
        except IntegrityError:
            existing = self.find_by_key(idempotency_key) if idempotency_key else None
            if existing is None:
                raise
            raise DuplicateIdempotencyKeyError(existing) from None
        row = self.get(plan_id)
        assert row is not None
        return row

    def _transition(self, plan_id: str, new: PlanStatus, **values: Any) -> bool:
        values = {"status": new.value, "updated_at": utcnow(), **values}
        query = (
            update(plans)
            .where(plans.c.id == plan_id, plans.c.status.in_(_from(new)))
            .values(**values)
        )
        with self._writer.begin() as conn:
            return conn.execute(query).rowcount == 1

    def mark_running(self, plan_id: str) -> bool:
        """Move queued -> running; False when the plan is gone or not queued."""
        return self._transition(plan_id, PlanStatus.RUNNING, started_at=utcnow())

    def mark_done(
        self,
        plan_id: str,
        *,
        blob: bytes,
        duration: float,
        samples: int,
        certificate: dict[str, Any] | None,
        planning_time: float,
        plan_method: str | None = None,
        optimal_failure: str | None = None,
    ) -> bool:
        """Move running -> done with the plan and its summary; False when gone.

        ``plan_method`` and ``optimal_failure`` are the plan's own ``Plan.method``
        and ``Plan.stats["optimal_failure"]`` (what the plan is, not what was asked).
        """
        return self._transition(
            plan_id,
            PlanStatus.DONE,
            finished_at=utcnow(),
            plan=blob,
            duration=duration,
            samples=samples,
            certificate=None if certificate is None else json.dumps(certificate, allow_nan=False),
            planning_time=planning_time,
            plan_method=plan_method,
            optimal_failure=optimal_failure,
            owner=None,
            lease_until=None,
        )

    def mark_failed(
        self, plan_id: str, *, error: dict[str, Any], planning_time: float | None
    ) -> bool:
        """Move queued or running -> failed with the reason; False when gone."""
        return self._transition(
            plan_id,
            PlanStatus.FAILED,
            finished_at=utcnow(),
            error=json.dumps(error, allow_nan=False),
            planning_time=planning_time,
            owner=None,
            lease_until=None,
        )

    def delete(self, plan_id: str) -> PlanRow | None:
        """Remove a plan in any state; the row as it was, or None."""
        row = self.get(plan_id)
        if row is None:
            return None
        with self._writer.begin() as conn:
            gone = conn.execute(delete(plans).where(plans.c.id == plan_id)).rowcount
        return row if gone else None

    # Leases (several instances, crashes) -------------------------------------

    def renew_leases(self, owner: str, plan_ids: Sequence[str], lease_s: float) -> int:
        """Extend this instance's claim on its queued and running plans."""
        if not plan_ids:
            return 0
        query = (
            update(plans)
            .where(
                plans.c.owner == owner,
                plans.c.id.in_(list(plan_ids)),
                plans.c.status.in_([PlanStatus.QUEUED.value, PlanStatus.RUNNING.value]),
            )
            .values(lease_until=utcnow() + timedelta(seconds=lease_s))
        )
        with self._writer.begin() as conn:
            return conn.execute(query).rowcount

    def claim_orphans(self, owner: str, lease_s: float, limit: int) -> list[PlanRow]:
        """Take over queued or running plans whose instance stopped renewing its lease.

        Each is set back to queued (a running plan's work died with its instance)
        and claimed for ``owner``; returns the claimed plans, oldest first.
        """
        if limit <= 0:
            return []
        now = utcnow()
        pending = [PlanStatus.QUEUED.value, PlanStatus.RUNNING.value]
        with self.engine.begin() as conn:
            ids = conn.execute(
                select(plans.c.id)
                .where(plans.c.status.in_(pending), plans.c.lease_until < now)
                .order_by(plans.c.created_at)
                .limit(limit)
            ).scalars()
            ids = list(ids)
        claimed: list[PlanRow] = []
        for plan_id in ids:
            query = (
                update(plans)
                .where(
                    plans.c.id == plan_id,
                    plans.c.status.in_(pending),
                    plans.c.lease_until < now,
                )
                .values(
                    status=PlanStatus.QUEUED.value,
                    owner=owner,
                    lease_until=now + timedelta(seconds=lease_s),
                    started_at=None,
                    updated_at=now,
                )
            )
            with self._writer.begin() as conn:
                won = conn.execute(query).rowcount == 1
            if not won:
                continue
            with self.engine.begin() as conn:
                r = conn.execute(select(*_SUMMARY, plans.c.request).where(plans.c.id == plan_id))
                r = r.first()
            if r is not None:
                claimed.append(_row(r))
        return claimed
