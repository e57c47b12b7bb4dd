"""Inverse and forward kinematics."""

from __future__ import annotations

import math

import numpy as np
from fastapi import APIRouter

from api.deps import ReachDep, ReadAccess, RobotDep
from api.errors import ProblemError, violation_dict
from api.poses import to_poses
from api.routes import AUTH, problems
from api.schemas import (
    ForwardRequest,
    ForwardResponse,
    InverseRequest,
    InverseResponse,
    InverseSolutionModel,
    OutOfReachModel,
    PoseOut,
    ViolationModel,
)
from planner.errors import DegenerateMotorsError
from planner.model.jsonable import jsonable
from planner.model.params import RobotParams

__all__ = ["router"]

router = APIRouter(prefix="/v1/kinematics", tags=["kinematics"])


@router.post(
    "/inverse",
    operation_id="inverse_kinematics",
    summary="Motor centres for platform poses, pose by pose.",
    responses=problems(*AUTH, 413),
)
def inverse(
    body: InverseRequest, _: ReadAccess, robot: RobotDep, reach: ReachDep
) -> InverseResponse:
    """Motor centres on the table for each pose (closed form, eqs. 1-6 of the paper).

    Each pose is answered on its own, as ``Robot.solve_inverse`` does: whether
    it is reachable, its motor centres and link elevations, and for an
    unreachable pose the violated constraints with the links and margins. A
    request that is malformed (or a position that cannot be in metres) is a 422.
    """
    batch = to_poses(body.poses, "/poses", reach)
    solution = robot.solve_inverse(batch)
    failures = {f.index: f for f in solution.failures()}
    reachable = np.atleast_1d(solution.reachable)
    answers = [
        InverseSolutionModel(
            reachable=bool(reachable[k]),
            motors=jsonable(solution.motors[k]),
            elevations=jsonable(solution.elevations[k]),
            violations=[
                ViolationModel(**violation_dict(v))
                for v in (failures[k].violations if k in failures else ())
            ],
        )
        for k in range(len(batch))
    ]
    return InverseResponse(
        all_reachable=bool(solution.all_reachable), unreachable=sorted(failures), poses=answers
    )


@router.post(
    "/forward",
    operation_id="forward_kinematics",
    summary="Platform poses for motor centres.",
    responses=problems(*AUTH, 413),
)
def forward(body: ForwardRequest, _: ReadAccess, robot: RobotDep) -> ForwardResponse:
    """Every real assembly mode for the motor centres, the platform above the table first.

    An empty list means the links cannot close for these motors; ``reason``
    then says why (and ``out_of_reach`` lists the motor pairs too far apart).
    """
    try:
        poses = robot.forward_kinematics(body.motors)
    except DegenerateMotorsError as exc:
        raise ProblemError(
            422,
            "invalid-geometry",
            str(exc),
            errors=[{"pointer": "/motors", "detail": str(exc)}],
        ) from None
    if poses:
        return ForwardResponse(poses=[PoseOut.of(p) for p in poses])
    motors = np.asarray(body.motors, dtype=float)
    far = out_of_reach(robot.params, motors)
    return ForwardResponse(
        poses=[], reason=no_assembly_reason(robot.params, motors, far), out_of_reach=far
    )


def out_of_reach(params: RobotParams, motors: np.ndarray) -> list[OutOfReachModel]:
    """Motor pairs farther apart than their links can reach the platform from.

    Each platform joint is within one link length of its motor (a link is a
    rod of ``link_length`` from its motor's joint to its platform joint), and
    two platform joints are ``sqrt(3) * platform_radius`` apart (on a circle,
    120 deg apart), so by the triangle inequality two motor centres of an
    assembly are at most ``2 * link_length + sqrt(3) * platform_radius``
    apart (0.504 m for the paper's robot). A necessary condition only:
    motors within it may still not close.

    Parameters
    ----------
    params : RobotParams
    motors : ndarray, shape (3, 2)
        Motor centres in N, m.
    """
    reach = 2.0 * params.link_length + math.sqrt(3.0) * params.platform_radius
    out = []
    for i, j in ((0, 1), (0, 2), (1, 2)):
        distance = float(np.linalg.norm(motors[i] - motors[j]))
        if distance > reach:
            out.append(OutOfReachModel(links=[i, j], distance_m=distance, reach_m=reach,
                                       excess_m=distance - reach))  # fmt: skip
    return sorted(out, key=lambda o: -o.excess_m)


def no_assembly_reason(params: RobotParams, motors: np.ndarray, far: list[OutOfReachModel]) -> str:
    """Why no assembly exists for ``motors`` (shape (3, 2), m), in a sentence."""
    half = np.asarray(params.table_size) / 2.0
    off = [
        f"motor {i} at ({motors[i, 0]:g}, {motors[i, 1]:g}) m is off the "
        f"{params.table_size[0]:g} x {params.table_size[1]:g} m table"
        for i in range(3)
        if np.any(np.abs(motors[i]) > half)
    ]
    parts = [
        f"motors {o.links[0]} and {o.links[1]} are {o.distance_m:.4g} m apart, "
        f"{o.excess_m:.4g} m more than links {o.links[0]} and {o.links[1]} reach "
        f"({o.reach_m:.4g} m: two links of {params.link_length:g} m and the platform's "
        "joint spacing)"
        for o in far
    ]
    if not parts:
        parts = [
            "each pair of motors is within the links' reach, but no platform pose puts "
            "every link's joint on its motor (no real root of the assembly equations)"
        ]
    return "the links cannot close: " + "; ".join(parts + off)
