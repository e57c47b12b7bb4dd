"""What a done plan is: the plan's own method and why the optimal planner fell back.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-17

``plans.method`` is the method asked for. Method ``"optimal"`` may return the
path plan (``Plan.method`` ``"path (optimal failed)"``, the reason in
``Plan.stats["optimal_failure"]``); these columns record both once a plan is
done (shown by ``GET /v1/plans/{id}`` as ``plan_method`` and
``optimal_failure``). The plans done before them keep both null: only their
blobs know, and a migration does not decode plans.
"""

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Add ``plans.plan_method`` and ``plans.optimal_failure`` (null until done)."""
    op.add_column("plans", sa.Column("plan_method", sa.String(64), nullable=True))
    op.add_column("plans", sa.Column("optimal_failure", sa.Text, nullable=True))


def downgrade() -> None:
    """Drop both (the plans' blobs keep them)."""
    with op.batch_alter_table("plans") as batch:
        batch.drop_column("optimal_failure")
        batch.drop_column("plan_method")
