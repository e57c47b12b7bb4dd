"""planar-robot: planning for the planarly actuated parallel robot.

Kinematics, dynamics and time-optimal planning for the robot of Ben-Horin,
Shoham and Djerassi.

The public API is importable from here::

    from planner import Robot, Pose
"""

import logging

from planner.errors import (
    Constraint,
    DegenerateMotorsError,
    ForwardKinematicsError,
    ParameterError,
    PlanarRobotError,
    PoseError,
    PoseFailure,
    UnreachablePoseError,
    Violation,
)
from planner.kinematics.inverse import InverseKinematicsSolution
from planner.kinematics.jacobian import SingularityMeasures
from planner.params import JointOrder, RobotParams
from planner.pose import Pose
from planner.robot import Robot

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
    "Constraint",
    "DegenerateMotorsError",
    "ForwardKinematicsError",
    "InverseKinematicsSolution",
    "JointOrder",
    "ParameterError",
    "PlanarRobotError",
    "Pose",
    "PoseError",
    "PoseFailure",
    "Robot",
    "RobotParams",
    "SingularityMeasures",
    "UnreachablePoseError",
    "Violation",
]
