"""``from planner import ...`` offers the names it always did and the batch types, importable."""

from __future__ import annotations

import importlib

import planner

PUBLIC = {
    "Certificate", "Constraint", "DegenerateMotorsError", "ForwardKinematicsError",
    "Infeasibility", "InfeasiblePlanError", "InverseKinematicsSolution", "JointOrder",
    "LimitRatio", "Limits", "LimitsError", "ParameterError", "PathOutsideWorkVolumeError",
    "Plan", "PlanFormatError", "PlanOutcome", "PlanPool", "PlanRejectedError", "PlanRequest",
    "PlanSample", "PlanarRobotError",
    "PlanningError", "Pose", "PoseError", "PoseFailure", "Rejection", "Robot", "RobotParams",
    "SingularityMeasures", "UnreachablePoseError", "Violation", "plan_many", "plan_path",
    "plan_time_optimal", "validate",
    "Payload", "PayloadError",  # issue 16
    "PlanTooLongError",  # a plan lasts at most MAX_PLAN_DURATION_S
}  # fmt: skip


def test_the_public_names_are_those_of_before() -> None:
    assert set(planner.__all__) == PUBLIC
    for name in PUBLIC:
        assert getattr(planner, name) is not None, name


def test_the_public_names_come_from_their_role_modules() -> None:
    where = {
        "Robot": "planner.robot",
        "Pose": "planner.model.pose",
        "Limits": "planner.model.limits",
        "Payload": "planner.model.payload",
        "Plan": "planner.plan.plan",
        "validate": "planner.plan.validate",
        "plan_path": "planner.planning.toppra.planner",
        "plan_time_optimal": "planner.planning.optimal.planner",
        "plan_many": "planner.planning.batch",
        "PlanRequest": "planner.planning.batch",
        "PlanOutcome": "planner.planning.batch",
        "PlanPool": "planner.planning.workers",
    }
    for name, module in where.items():
        assert getattr(planner, name) is getattr(importlib.import_module(module), name)
