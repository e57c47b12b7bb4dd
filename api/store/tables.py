"""Table definitions (the Alembic migrations in ``api/migrations`` create them)."""

from __future__ import annotations

from sqlalchemy import (
    Column,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Table,
    Text,
)

__all__ = ["execution_samples", "executions", "metadata", "plans"]

metadata = MetaData()

plans = Table(
    "plans",
    metadata,
    Column("id", String(36), primary_key=True),
    Column("name", String(200), nullable=True),
    Column("method", String(16), nullable=False),
    Column("status", String(16), nullable=False),
    # Times are naive UTC.
    Column("created_at", DateTime, nullable=False),
    Column("updated_at", DateTime, nullable=False),
    Column("started_at", DateTime, nullable=True),
    Column("finished_at", DateTime, nullable=True),
    # The request as received (JSON), enough to run it again after a crash.
    Column("request", Text, nullable=False),
    Column("waypoint_count", Integer, nullable=False),
    Column("limits", Text, nullable=False),
    # The payload it was asked for (JSON, Payload.to_dict()), null for none (migration 0003).
    Column("payload", Text, nullable=True),
    Column("idempotency_key", String(200), nullable=True, unique=True),
    Column("request_hash", String(64), nullable=False),
    # Which service instance works on it, and until when that claim holds.
    Column("owner", String(64), nullable=True),
    Column("lease_until", DateTime, nullable=True),
    # Summary, once finished.
    Column("duration", Float, nullable=True),
    Column("samples", Integer, nullable=True),
    Column("planning_time", Float, nullable=True),
    Column("certificate", Text, nullable=True),
    # What the done plan is: Plan.method ("path (optimal failed)" when the optimal
    # planner fell back) and Plan.stats["optimal_failure"] (migration 0004).
    Column("plan_method", String(64), nullable=True),
    Column("optimal_failure", Text, nullable=True),
    Column("error", Text, nullable=True),
    # The plan in its compact binary form (Plan.to_bytes), once done.
    Column("plan", LargeBinary, nullable=True),
    Index("ix_plans_status_created", "status", "created_at"),
    Index("ix_plans_created", "created_at"),
    Index("ix_plans_name", "name"),
)

executions = Table(
    "executions",
    metadata,
    Column("id", String(36), primary_key=True),
    # The plan it ran (no foreign key: deleting a plan keeps its executions' record).
    Column("plan_id", String(36), nullable=True),
    # pending, approaching, running, stopping, completed, stopped, aborted.
    Column("state", String(16), nullable=False),
    # Set by finish(); a row with finished_at NULL is the "in progress" marker.
    Column("reason", String(32), nullable=True),
    Column("detail", Text, nullable=False, default=""),
    Column("created_at", DateTime, nullable=False),
    Column("updated_at", DateTime, nullable=False),
    Column("finished_at", DateTime, nullable=True),
    Column("duration", Float, nullable=True),
    Column("plan_time", Float, nullable=True),
    Column("max_tracking_error", Float, nullable=True),
    Column("setpoints", Integer, nullable=False, default=0),
    Column("feedback", Integer, nullable=False, default=0),
    Column("info", Text, nullable=False),
    Column("summary", Text, nullable=True),
    Index("ix_executions_plan_created", "plan_id", "created_at"),
    Index("ix_executions_unfinished", "finished_at"),
)

execution_samples = Table(
    "execution_samples",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column(
        "execution_id", String(36), ForeignKey("executions.id", ondelete="CASCADE"), nullable=False
    ),
    # "feedback" (float32 rows t, tracking error, 6 motor coordinates; decimated),
    # "setpoints" (float32 rows t, plan t, 6 motor coordinates; decimated),
    # "event" (JSON: t, kind, detail, data).
    Column("kind", String(16), nullable=False),
    Column("t0", Float, nullable=False),
    Column("count", Integer, nullable=False),
    Column("data", LargeBinary, nullable=False),
    Index("ix_execution_samples_execution", "execution_id", "kind", "id"),
)
