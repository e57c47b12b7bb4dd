"""planar-robot: planning for the planarly actuated parallel robot.

Kinematics, dynamics and time-optimal planning for the robot of Ben-Horin,
Shoham and Djerassi.

The public API is importable from here::

    from planner import Robot, Pose, Limits, plan_path, validate
"""

import logging

from planner.errors import (
    Constraint,
    DegenerateMotorsError,
    ForwardKinematicsError,
    Infeasibility,
    InfeasiblePlanError,
    ParameterError,
    PathOutsideWorkVolumeError,
    PlanarRobotError,
    PlanningError,
    PlanRejectedError,
    PlanTooLongError,
    PoseError,
    PoseFailure,
    Rejection,
    UnreachablePoseError,
    Violation,
)
from planner.kinematics.inverse import InverseKinematicsSolution
from planner.kinematics.jacobian import SingularityMeasures
from planner.model.limits import Limits, LimitsError
from planner.model.params import JointOrder, RobotParams
from planner.model.payload import Payload, PayloadError
from planner.model.pose import Pose
from planner.plan.plan import Certificate, LimitRatio, Plan, PlanFormatError, PlanSample
from planner.plan.validate import validate
from planner.planning.toppra.planner import plan_path
from planner.robot import Robot

logging.getLogger(__name__).addHandler(logging.NullHandler())

_LAZY = {
    # CasADi and the process pool load only when asked for.
    "plan_time_optimal": ("planner.planning.optimal.planner", "plan_time_optimal"),
    "plan_many": ("planner.planning.batch", "plan_many"),
    "PlanRequest": ("planner.planning.batch", "PlanRequest"),
    "PlanOutcome": ("planner.planning.batch", "PlanOutcome"),
    "PlanPool": ("planner.planning.workers", "PlanPool"),
}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'planner' has no attribute {name!r}")


__all__ = [
    "Certificate",
    "Constraint",
    "DegenerateMotorsError",
    "ForwardKinematicsError",
    "Infeasibility",
    "InfeasiblePlanError",
    "InverseKinematicsSolution",
    "JointOrder",
    "LimitRatio",
    "Limits",
    "LimitsError",
    "ParameterError",
    "PathOutsideWorkVolumeError",
    "Payload",
    "PayloadError",
    "Plan",
    "PlanFormatError",
    "PlanOutcome",
    "PlanPool",
    "PlanRejectedError",
    "PlanRequest",
    "PlanSample",
    "PlanTooLongError",
    "PlanarRobotError",
    "PlanningError",
    "Pose",
    "PoseError",
    "PoseFailure",
    "Rejection",
    "Robot",
    "RobotParams",
    "SingularityMeasures",
    "UnreachablePoseError",
    "Violation",
    "plan_many",
    "plan_path",
    "plan_time_optimal",
    "validate",
]
