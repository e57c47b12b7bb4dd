"""Table definitions (the Alembic migrations in ``api/migrations`` create them)."""

from __future__ import annotations

from sqlalchemy import (
    Column,
    DateTime,
    Float,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Table,
    Text,
)

__all__ = ["metadata", "plans"]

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
    Column("error", Text, nullable=True),
    # The plan in its compact binary form (Plan.to_bytes), once done.
    Column("plan", LargeBinary, nullable=True),
    Index("ix_plans_status_created", "status", "created_at"),
    Index("ix_plans_created", "created_at"),
    Index("ix_plans_name", "name"),
)
