"""The planning service: the plan store and the worker pool, kept consistent.

Creating a plan reserves a place in the queue, commits the plan as queued,
and only then hands it to the pool, so a plan acknowledged to a client is on
disk and a full queue refuses before anything is written. Each state change
that follows is one transaction (:class:`~api.store.PlanStore`).

Each instance claims its queued and running plans with a lease it renews;
plans whose lease ran out (their instance died, ``kill -9`` included) are
taken over and planned again by whichever instance notices first, this one
after a restart included.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import socket
import threading
import uuid
from typing import Any

from sqlalchemy.exc import OperationalError

from api.errors import plan_problem
from api.middleware.metrics import Metrics
from api.planning.jobs import job_request
from api.planning.workers import JobOutcome, PlanningPool, QueueFullError
from api.schemas import PlanCreate
from api.settings import Settings
from api.store import DuplicateIdempotencyKeyError, PlanRow, PlanStore, StoreUnavailableError

__all__ = ["IdempotencyConflictError", "PlanningService", "QueueFullError"]

logger = logging.getLogger(__name__)


class IdempotencyConflictError(Exception):
    """An idempotency key was sent again with a different request body."""

    def __init__(self, existing: PlanRow) -> None:
        super().__init__(f"idempotency key already used by plan {existing.id} for another request")
        self.existing = existing


def request_hash(body: PlanCreate) -> str:
    """SHA-256 of the request's canonical JSON (tells retries from other requests).

    A request without a payload, boundary speeds or twists hashes as it did before they
    existed.
    """
    data = body.model_dump(mode="json")
    for member in ("payload", "start_speed", "end_speed", "start_twist", "end_twist"):
        if data.get(member) is None:
            data.pop(member, None)
    canonical = json.dumps(data, sort_keys=True, allow_nan=False)
    return hashlib.sha256(canonical.encode()).hexdigest()


class PlanningService:
    """Plans: created, run in the pool, stored, cancelled.

    Parameters
    ----------
    settings : Settings
    store : PlanStore
    metrics : Metrics
    """

    def __init__(self, settings: Settings, store: PlanStore, metrics: Metrics) -> None:
        self.settings = settings
        self.store = store
        self.metrics = metrics
        self.owner = f"{socket.gethostname()[:30]}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self.pool = PlanningPool(
            settings.planner,
            settings.planning_processes,
            settings.queue_size,
            hooks=self,
            start_method=settings.start_method,
        )
        metrics.watch_pool(self.pool.counts, lambda: self.pool.ready_workers)
        self._stop = threading.Event()
        self._maintenance = threading.Thread(
            target=self._maintain, name="planning-leases", daemon=True
        )

    # lifecycle ---------------------------------------------------------------

    def start(self) -> None:
        """Start the workers and the lease keeper (which also recovers orphaned plans)."""
        self.pool.start()
        self._maintenance.start()

    def stop(self) -> None:
        """Stop the workers; this instance's unfinished plans are left for a takeover."""
        self._stop.set()
        if self._maintenance.is_alive():
            self._maintenance.join(5)
        self.pool.stop()

    def _maintain(self) -> None:
        period = max(0.05, self.settings.lease_s / 3)
        while True:
            try:
                self.store.renew_leases(self.owner, self.pool.outstanding(), self.settings.lease_s)
                self._recover()
            except (StoreUnavailableError, OperationalError) as exc:
                logger.warning("lease upkeep failed, the store is unavailable: %s", exc)
            except Exception:
                logger.exception("lease upkeep failed; retrying")
            if self._stop.wait(period):
                return

    def _recover(self) -> None:
        free = self.pool.free()
        if free <= 0 or self.pool.ready_workers == 0:
            return
        for row in self.store.claim_orphans(self.owner, self.settings.lease_s, free):
            logger.warning("taking over plan %s (its instance stopped)", row.id)
            try:
                with self.pool.reserve() as place:
                    place.submit(row.id, row.request, self._budget(row.request))
            except QueueFullError:
                return  # the lease runs out again and the plan is retried

    def _budget(self, request: dict[str, Any]) -> float:
        asked = request.get("time_budget_s")
        cap = self.settings.plan_time_budget_s
        return cap if asked is None else min(float(asked), cap)

    # requests ----------------------------------------------------------------

    def create(self, body: PlanCreate, idempotency_key: str | None) -> tuple[PlanRow, bool]:
        """Queue a plan; the plan, and whether it is new (False: a retry of ``idempotency_key``).

        Raises
        ------
        QueueFullError
            No place in the queue; nothing was stored.
        IdempotencyConflictError
            The key was used for another request.
        """
        digest = request_hash(body)
        if idempotency_key is not None:
            existing = self.store.find_by_key(idempotency_key)
            if existing is not None:
                return self._retry(existing, digest), False
        request = job_request(body, self.settings.robot_variant)
        request["name"] = body.name
        request["time_budget_s"] = body.time_budget_s
        plan_id = str(uuid.uuid4())
        try:
            place = self.pool.reserve()
        except QueueFullError:
            self.metrics.plans.labels("rejected").inc()
            raise
        with place:
            try:
                row = self.store.create(
                    plan_id=plan_id,
                    name=body.name,
                    method=body.method,
                    request=request,
                    waypoint_count=len(body.waypoints),
                    limits=request["limits"],
                    idempotency_key=idempotency_key,
                    request_hash=digest,
                    owner=self.owner,
                    lease_s=self.settings.lease_s,
                )
            except DuplicateIdempotencyKeyError as exc:  # a concurrent retry won
                return self._retry(exc.existing, digest), False
            place.submit(plan_id, request, self._budget(request))
        self.metrics.plans.labels("created").inc()
        return row, True

    @staticmethod
    def _retry(existing: PlanRow, digest: str) -> PlanRow:
        if existing.request_hash != digest:
            raise IdempotencyConflictError(existing)
        return existing

    def delete(self, plan_id: str) -> PlanRow | None:
        """Remove a plan, stopping its work; the plan as it was, or None."""
        row = self.store.delete(plan_id)
        if row is not None and self.pool.cancel(plan_id):
            self.metrics.plans.labels("cancelled").inc()
        return row

    # PoolHooks ---------------------------------------------------------------

    def started(self, plan_id: str) -> bool:
        """A worker takes the plan."""
        return self.store.mark_running(plan_id)

    def finished(self, plan_id: str, outcome: JobOutcome) -> None:
        """Store what the worker made of the plan."""
        if outcome.planning_time is not None:
            self.metrics.planning_time.observe(outcome.planning_time)
        if outcome.ok:
            assert outcome.blob is not None
            stored = self.store.mark_done(
                plan_id,
                blob=outcome.blob,
                duration=outcome.summary["duration"],
                samples=outcome.summary["samples"],
                certificate=outcome.summary.get("certificate"),
                planning_time=outcome.planning_time or 0.0,
                plan_method=outcome.summary.get("plan_method"),
                optimal_failure=outcome.summary.get("optimal_failure"),
            )
            self.metrics.plans.labels("done").inc()
        else:
            assert outcome.error is not None
            stored = self.store.mark_failed(
                plan_id,
                error=plan_problem(outcome.error, plan_id),
                planning_time=outcome.planning_time,
            )
            self.metrics.plans.labels("failed").inc()
            logger.info("plan %s failed: %s", plan_id, outcome.error.get("detail"))
        if not stored:
            logger.info("plan %s was deleted while it was planned", plan_id)

    def wanted(self, plan_id: str) -> bool:
        """Whether the plan still exists."""
        return self.store.exists(plan_id)
