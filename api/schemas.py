"""Request and response bodies of the JSON API (SI units throughout).

Every float is finite: NaN and infinity (which Python's JSON parser accepts)
are refused with 422 by ``allow_inf_nan=False``.
"""

from __future__ import annotations

import difflib
import math
from datetime import datetime
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ModelWrapValidatorHandler,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import ErrorDetails, InitErrorDetails, PydanticCustomError

from api.planning.states import PlanStatus
from planner.model.limits import Limits
from planner.model.payload import Payload
from planner.model.pose import UNIT_QUATERNION_TOLERANCE, Pose
from planner.planning.dispatch import Method

__all__ = [
    "MAX_WAYPOINTS",
    "PLAN_ID_MAX_LENGTH",
    "AdapterModel",
    "CertificateModel",
    "ControllerResource",
    "EStopRequest",
    "EStopResult",
    "EndGapModel",
    "ExecutionCreate",
    "ExecutionLinks",
    "ExecutionList",
    "ExecutionResource",
    "ForwardRequest",
    "ForwardResponse",
    "Health",
    "IntervalModel",
    "InverseRequest",
    "InverseResponse",
    "InverseSolutionModel",
    "LimitRatioModel",
    "LimitsModel",
    "PayloadModel",
    "PlanCreate",
    "PlanList",
    "PlanRequest",
    "PlanResource",
    "PoseModel",
    "PoseOut",
    "Problem",
    "RejectionModel",
    "RobotInfo",
    "SetpointsModel",
    "TimingModel",
    "TrackingResponse",
    "Trajectory",
    "ValidateRequest",
    "ValidateResponse",
    "ValidateStoredRequest",
    "ViolationModel",
]

MAX_WAYPOINTS = 10_000
"""Most poses in one request (waypoints of a plan, poses of an IK batch)."""
PLAN_ID_MAX_LENGTH = 64
"""Longest plan id accepted in a path (the service's ids are 36-character UUIDs)."""


class ApiModel(BaseModel):
    """Base of the request bodies: unknown members, non-finite numbers and loose types are refused.

    ``strict``: a number is a JSON number (``true`` and ``"13"`` are not),
    a boolean is ``true`` or ``false``.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    @model_validator(mode="wrap")
    @classmethod
    def _suggest_members(cls, data: Any, handler: ModelWrapValidatorHandler[Any]) -> Any:
        """An unknown member's error names the closest known one (``rpy`` -> ``rpy_deg``)."""
        try:
            return handler(data)
        except ValidationError as exc:
            errors = exc.errors()
            if not any(_unknown_here(e) for e in errors):
                raise
            names = list(cls.model_fields)
            details = [
                InitErrorDetails(
                    type=PydanticCustomError(
                        e["type"],
                        _unknown_member(e["loc"][0], names) if _unknown_here(e) else e["msg"],
                    ),
                    loc=e["loc"],
                    input=e["input"],
                )
                for e in errors
            ]
            raise ValidationError.from_exception_data(cls.__name__, details) from None


def _unknown_here(error: ErrorDetails) -> bool:
    return error["type"] == "extra_forbidden" and len(error["loc"]) == 1


def _unknown_member(name: object, known: list[str]) -> str:
    close = difflib.get_close_matches(str(name), known, n=1, cutoff=0.6)
    if close:
        return f"unknown member {str(name)!r}; did you mean {close[0]!r}?"
    return f"unknown member {str(name)!r}; the members are {', '.join(known)}"


Coordinate = Annotated[float, Field(ge=-100.0, le=100.0)]
Position = Annotated[
    list[Annotated[float, Field(ge=-1e6, le=1e6)]], Field(min_length=3, max_length=3)
]
Angle = Annotated[float, Field(ge=-360.0, le=360.0)]
"""A person's angle, degrees: beyond a full turn it was not meant (the planner's
``Pose.from_rpy`` refuses more than 2 pi rad, as radians typed for degrees)."""


class PoseModel(ApiModel):
    """A platform pose: K* in the table frame N and the orientation of K.

    Give the orientation as a scalar-last unit quaternion ``[x, y, z, w]``
    (its norm within 1e-6 of 1) or as roll, pitch, yaw in degrees about N's
    x, y, z (``R = Rz(yaw) Ry(pitch) Rx(roll)``); with neither, the platform
    is level.
    """

    position: Position = Field(
        description="Position of K* in N, m (not mm: the robot reaches some 0.2 m high).",
        examples=[[0.0, 0.0, 0.13]],
    )
    quaternion: Annotated[list[float], Field(min_length=4, max_length=4)] | None = Field(
        None, description="Scalar-last unit quaternion [x, y, z, w]; |q| within 1e-6 of 1."
    )
    rpy_deg: Annotated[list[Angle], Field(min_length=3, max_length=3)] | None = Field(
        None, description="Roll, pitch, yaw about N's x, y, z, degrees."
    )

    @field_validator("quaternion")
    @classmethod
    def _unit(cls, q: list[float] | None) -> list[float] | None:
        if q is None:
            return q
        norm = math.hypot(*q)  # no overflow for large components
        if not abs(norm - 1.0) <= UNIT_QUATERNION_TOLERANCE:
            raise PydanticCustomError(
                "quaternion_not_unit",
                "quaternion is not unit length (|q| = {norm}); give [x, y, z, w] with "
                "|q| = 1, or the angles in degrees as rpy_deg",
                {"norm": float(f"{norm:.7g}")},
            )
        return q

    @model_validator(mode="after")
    def _one_orientation(self) -> PoseModel:
        if self.quaternion is not None and self.rpy_deg is not None:
            raise ValueError("give either quaternion or rpy_deg, not both")
        return self

    def to_pose(self) -> Pose:
        """The planner's :class:`~planner.model.pose.Pose`."""
        if self.quaternion is not None:
            return Pose.from_quaternion(self.position, self.quaternion)
        rpy = [0.0, 0.0, 0.0] if self.rpy_deg is None else self.rpy_deg
        return Pose.from_rpy(self.position, np.radians(rpy))


class PoseOut(BaseModel):
    """A pose in both orientation forms."""

    position: list[float] = Field(description="K* in N, m.")
    quaternion: list[float] = Field(description="Scalar-last unit quaternion [x, y, z, w].")
    rpy_deg: list[float] = Field(description="Roll, pitch, yaw about N's x, y, z, degrees.")

    @classmethod
    def of(cls, pose: Pose) -> PoseOut:
        """From a single :class:`~planner.model.pose.Pose`."""
        return cls(
            position=pose.position.tolist(),
            quaternion=pose.quaternion.tolist(),
            rpy_deg=np.degrees(pose.rpy).tolist(),
        )


PositiveLimit = Annotated[float, Field(gt=0.0, le=1e6)]


class LimitsModel(ApiModel):
    """Limits per motor axis and of the platform; omitted members take the defaults."""

    force: PositiveLimit = Field(13.0, description="Largest force per motor axis, N.")
    velocity: PositiveLimit = Field(1.0, description="Largest speed per motor axis, m/s.")
    acceleration: PositiveLimit | None = Field(
        None, description="Largest acceleration per motor axis, m/s^2; none when null."
    )
    jerk: PositiveLimit | None = Field(
        None,
        description='Largest jerk per motor axis, m/s^3: held by method "optimal" (a '
        'jerk-limited solve, tens of seconds: give time_budget_s), refused by method "path".',
    )
    platform_speed: PositiveLimit | None = Field(None, description="Largest speed of K*, m/s.")
    platform_angular_speed: PositiveLimit | None = Field(
        None, description="Largest angular speed of the platform, rad/s."
    )
    table_margin: float = Field(
        0.0, ge=0.0, le=1.0, description="Extra distance of the motors from the table edge, m."
    )
    singularity_margin: float = Field(
        0.02, ge=0.0, lt=1.0, description="Smallest direct-singularity measure (1) and angle (rad)."
    )

    def to_limits(self) -> Limits:
        """The planner's :class:`~planner.model.limits.Limits` (raises ``LimitsError``)."""
        return Limits(**self.model_dump())

    @classmethod
    def of(cls, limits: Limits) -> LimitsModel:
        """From planner limits."""
        return cls(**limits.to_dict())


InertiaEntry = Annotated[float, Field(ge=-1e3, le=1e3)]
InertiaRow = Annotated[list[InertiaEntry], Field(min_length=3, max_length=3)]
CentreOfMass = Annotated[
    list[Annotated[float, Field(ge=-1e6, le=1e6)]], Field(min_length=3, max_length=3)
]  # wide: the payload's own bound (1 m from K*) answers with the not-metres hint


TwistEntry = Annotated[float, Field(ge=-100.0, le=100.0)]
Twist = Annotated[list[TwistEntry], Field(min_length=6, max_length=6)]


class PayloadModel(ApiModel):
    """What the platform carries: a rigid body fixed to the platform frame K.

    The inertia must be symmetric and positive semi-definite, with principal
    moments meeting the triangle inequality (each at most the sum of the other
    two); a 422 names the member and the rule it breaks.
    """

    mass_kg: float = Field(gt=0.0, le=1e3, description="Mass, kg.", examples=[0.2])
    com_m: CentreOfMass = Field(
        description="Centre of mass in the platform frame K, from K*, m; at most 1 m from K* "
        "(not mm: a part's is centimetres from K*).",
        examples=[[0.0, 0.0, 0.03]],
    )
    inertia_kg_m2: Annotated[list[InertiaRow], Field(min_length=3, max_length=3)] | None = Field(
        None,
        description="Inertia about the payload's own centre of mass, in K, kg m^2 "
        "(rows); a point mass when omitted.",
    )

    def to_payload(self) -> Payload:
        """The planner's :class:`~planner.model.payload.Payload` (raises ``PayloadError``)."""
        return Payload.from_dict(self.model_dump(exclude_none=True))


class PlanCreate(ApiModel):
    """A request for a plan through poses, from the first (start) to the last (goal)."""

    method: Method = Field(
        "path",
        description='"path": time-optimal along the path through the waypoints (toppra); '
        '"optimal": time-optimal between start and goal through the intermediate '
        "waypoints as via points (CasADi/IPOPT).",
    )
    waypoints: list[PoseModel] = Field(
        min_length=2, max_length=MAX_WAYPOINTS, description="Start, intermediate poses, goal."
    )
    limits: LimitsModel | None = Field(None, description="Limits; the defaults when omitted.")
    payload: PayloadModel | None = Field(
        None, description="What the platform carries; nothing when omitted."
    )
    start_speed: float | None = Field(
        None,
        ge=0.0,
        le=100.0,
        description='Method "path": path speed ds/dt at the start, m/s of the path parameter '
        "(metres plus the platform radius times radians along a straight path: the platform's "
        "speed for a translation); at rest when omitted. Too fast a speed fails the plan with "
        "the largest feasible one.",
    )
    end_speed: float | None = Field(
        None,
        ge=0.0,
        le=100.0,
        description='Method "path": path speed at the goal, m/s; at rest when omitted.',
    )
    start_twist: Twist | None = Field(
        None,
        description='Method "optimal": the platform\'s twist at the start, [vx, vy, vz, wx, wy, '
        "wz]: the velocity of K* (m/s) and the angular velocity of K (rad/s), both in N; at "
        "rest when omitted. A twist over a limit at that pose fails the plan naming the limit "
        "and the motor axis.",
        examples=[[0.3, 0.0, 0.0, 0.0, 0.0, 0.5]],
    )
    end_twist: Twist | None = Field(
        None, description='Method "optimal": the twist at the goal, as start_twist; at rest.'
    )
    name: str | None = Field(None, max_length=200, description="A label to find the plan by.")
    time_budget_s: float | None = Field(
        None,
        gt=0.0,
        le=3600.0,
        description="Longest planning may take, s; the server's cap when omitted. Above "
        "the cap (PLANAR_PLAN_TIME_BUDGET_S) the request is a 422 naming it.",
    )


class LimitRatioModel(BaseModel):
    """The largest use of one limit over a plan."""

    name: str = Field(description='"force", "velocity", "acceleration", "jerk", ...')
    ratio: float | None = Field(
        description="Largest |value| / limit the motion reaches, in continuous time (1 is at "
        "the limit)."
    )
    time: float | None = Field(description="When, s.")
    axis: str = Field(description='"motor 1 y" or "platform".')
    tolerance: float | None = Field(
        None,
        description="How far above 1 the ratio may go before the plan is rejected (0.001 is "
        "0.1 %); null in certificates of older plans.",
    )
    bound: float | None = Field(
        None,
        description="Upper bound of the ratio between the instants checked; the plan is "
        "rejected when it exceeds 1 + tolerance. Null in certificates of older plans.",
    )


class EndGapModel(BaseModel):
    """How far one end of a plan's motion is from the requested state there."""

    end: str = Field(description='"start" (t = 0) or "goal" (t = duration).')
    position: float | None = Field(
        description="Distance of K* from the requested position, m; null: no pose requested."
    )
    rotation: float | None = Field(
        description="Angle between the motion's and the requested orientation, rad; null: no "
        "pose requested."
    )
    velocity: float = Field(description="|v - v requested| (rest unless asked), m/s.")
    angular_velocity: float = Field(description="|omega - omega requested|, rad/s.")


class CertificateModel(BaseModel):
    """What the independent check of a plan found."""

    rate_hz: float = Field(
        description="Rate of the check's uniform first pass, Hz (both sides of every knot and "
        "the inside of every segment are checked whatever it is)."
    )
    ratios: list[LimitRatioModel]
    min_work_volume_margin: float | None = Field(description="Smallest length margin, m.")
    min_joint_margin: float | None = Field(description="Smallest joint-angle margin, rad.")
    min_direct_singularity: float | None = Field(description="Smallest direct measure (1).")
    min_inverse_singularity: float | None = Field(description="Smallest inverse angle, rad.")
    binding: str = Field(description="The constraint closest to its limit, and where.")
    motion: str = Field(
        "", description="What was checked: the planner's law, or Hermite interpolation."
    )
    exact: bool | None = Field(
        None, description="Whether that is the planner's own law (false: interpolated samples)."
    )
    points: int = Field(0, description="Instants evaluated.")
    ends: list[EndGapModel] = Field(
        [],
        description="The motion's ends against the requested ones, where the check was given "
        "them (a planner gives its request's; empty otherwise and for older plans).",
    )


class Problem(BaseModel):
    """RFC 9457 problem details; extension members depend on ``type``."""

    model_config = ConfigDict(extra="allow")

    type: str = Field("about:blank", description="URI of the kind of problem.")
    title: str = Field(description="Short summary of the kind of problem.")
    status: int | None = Field(None, description="HTTP status code.")
    detail: str | None = Field(None, description="What went wrong this time.")
    instance: str | None = Field(None, description="The request path it happened at.")


class Links(BaseModel):
    """Related resources."""

    self: str
    trajectory: str
    request: str


class PlanRequest(BaseModel):
    """The request a plan was made from, as stored (a body for ``POST /v1/plans``)."""

    method: str = Field(description='"path" or "optimal".')
    waypoints: list[dict[str, list[float]]] = Field(
        description="The waypoints as received: position (m), and quaternion or rpy_deg."
    )
    limits: dict[str, float | None] = Field(
        description="The limits planned with (the defaults filled in), SI units."
    )
    payload: PayloadModel | None = Field(
        None, description="What the platform carries (its JSON form); null for nothing."
    )
    start_speed: float | None = Field(
        None, description="Path speed at the start, m/s; null: at rest."
    )
    end_speed: float | None = Field(None, description="Path speed at the goal, m/s; null: at rest.")
    start_twist: list[float] | None = Field(
        None, description="Twist at the start (v m/s, omega rad/s, in N); null: at rest."
    )
    end_twist: list[float] | None = Field(
        None, description="Twist at the goal (v m/s, omega rad/s, in N); null: at rest."
    )
    name: str | None
    time_budget_s: float | None = Field(description="The time budget asked for, s.")


class PlanResource(BaseModel):
    """A plan: its request, status, and once done its summary and certificate."""

    id: str = Field(description="Plan id.")
    name: str | None
    method: str = Field(description='The method asked for: "path" or "optimal".')
    plan_method: str | None = Field(
        None,
        description='What the done plan is (Plan.method): "path", "optimal", or "path (optimal '
        'failed)" when method "optimal" fell back to the path plan; null until done (and for '
        "plans done before it was recorded).",
    )
    optimal_failure: str | None = Field(
        None,
        description="Why the optimal planner fell back to the path plan "
        '(Plan.stats["optimal_failure"]); null without a fallback.',
    )
    status: PlanStatus
    created_at: datetime
    updated_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    waypoints: int = Field(description="Number of waypoints requested.")
    limits: LimitsModel
    payload: PayloadModel | None = Field(
        None,
        description="What the platform carries in this plan (it was planned and is validated "
        "for it; an execution must state the same); null: an empty platform.",
    )
    duration: float | None = Field(description="Duration of the trajectory, s, once done.")
    samples: int | None = Field(description="Stored samples, once done.")
    planning_time: float | None = Field(description="Wall time of the planner, s, once finished.")
    certificate: CertificateModel | None = Field(description="Validation result, once done.")
    error: Problem | None = Field(description="Why the plan failed (the planner's explanation).")
    links: Links


class PlanList(BaseModel):
    """A page of plans, newest first."""

    items: list[PlanResource]
    total: int = Field(description="Plans matching the filters.")
    limit: int
    offset: int


class RobotInfo(BaseModel):
    """The robot the service plans for."""

    variant: str = Field(description="Joint order.")
    params: dict[str, Any] = Field(description="Robot parameters, SI units.")
    home_pose: PoseOut
    default_limits: LimitsModel


class InverseRequest(ApiModel):
    """Poses to place the motors for."""

    poses: list[PoseModel] = Field(min_length=1, max_length=MAX_WAYPOINTS)


class ViolationModel(BaseModel):
    """One violated work-volume constraint of a pose."""

    constraint: str = Field(
        description="height, table, motor_overlap, joint_limit, link_interference, ..."
    )
    links: list[int] = Field(description="The links (or motors) concerned, 0-based.")
    margin: float | None = Field(description="Signed margin, negative: violated by this much.")
    unit: str = Field(description='Unit of the margin: "m", "rad" or "1".')
    description: str


class InverseSolutionModel(BaseModel):
    """The inverse kinematics of one pose (``Robot.solve_inverse``)."""

    reachable: bool = Field(description="Every constraint of the work volume holds.")
    motors: list[list[float | None]] = Field(
        description="Shape (3, 2): motor centres (x, y) in N, m; null for a link whose "
        "height cannot be reached (then the link's other constraints are undefined)."
    )
    elevations: list[float | None] = Field(description="Shape (3,): link elevations, rad.")
    violations: list[ViolationModel] = Field(
        description="Why the pose is unreachable (empty when reachable)."
    )


class InverseResponse(BaseModel):
    """The inverse kinematics of each pose, in request order (one unreachable fails no other)."""

    all_reachable: bool
    unreachable: list[int] = Field(description="Indices of the unreachable poses.")
    poses: list[InverseSolutionModel]


class ForwardRequest(ApiModel):
    """Motor centres."""

    motors: Annotated[
        list[Annotated[list[Coordinate], Field(min_length=2, max_length=2)]],
        Field(min_length=3, max_length=3),
    ] = Field(description="Shape (3, 2): motor centres (x, y) in N, m.")


class OutOfReachModel(BaseModel):
    """Two motors too far apart for their links to meet the platform."""

    links: list[int] = Field(description="The two links (and motors), 0 to 2.")
    distance_m: float = Field(description="Distance between the two motor centres, m.")
    reach_m: float = Field(
        description="Most it can be: two link lengths plus the platform's joint spacing, m."
    )
    excess_m: float = Field(description="distance_m - reach_m, m (positive).")


class ForwardResponse(BaseModel):
    """Every real assembly mode, platform above the table first; why there is none."""

    poses: list[PoseOut]
    reason: str | None = Field(
        None,
        description="Why the links cannot close when poses is empty (null otherwise): the "
        "motor pairs farther apart than the links reach, with how much, and motors off the "
        "table.",
    )
    out_of_reach: list[OutOfReachModel] = Field(
        default_factory=list,
        description="Motor pairs farther apart than any assembly allows (each one alone "
        "rules out every pose), farthest over first; empty when poses is not empty.",
    )


class ValidateStoredRequest(ApiModel):
    """Options of the re-check of a stored plan (all optional)."""

    limits: LimitsModel | None = Field(None, description="Limits; the plan's own when omitted.")
    rate_hz: float = Field(
        1000.0, gt=0.0, le=20_000.0, description="Rate of the check's uniform first pass, Hz."
    )
    start: PoseModel | None = Field(
        None,
        description="The requested start: the motion must begin at this pose (within 1e-5 m "
        "and 1e-5 rad) and at start_twist, at rest when that is omitted. Not compared when "
        "omitted.",
    )
    goal: PoseModel | None = Field(
        None, description="The requested goal, as start (at end_twist, at rest when omitted)."
    )
    start_twist: Twist | None = Field(
        None,
        description="The requested twist at the start, [vx, vy, vz, wx, wy, wz] in N (m/s, "
        "rad/s), within 1e-5; with start omitted, the twist alone is compared.",
    )
    end_twist: Twist | None = Field(None, description="The requested twist at the goal.")
    payload: PayloadModel | None = Field(
        None,
        description="What the platform carries: the plan is judged against the service's robot "
        "carrying it. When omitted, the payload the plan was made for (its params.payload; "
        "an empty platform when it has none). A plan made for another payload is invalid, its "
        'rejection (check "robot") naming both.',
    )


class ValidateRequest(ValidateStoredRequest):
    """A plan (the versioned JSON form of ``Plan.to_dict``) to check independently."""

    plan: dict[str, Any] = Field(description='The plan, {"format": "planar-robot/plan", ...}.')


class RejectionModel(BaseModel):
    """One reason a plan fails validation."""

    check: str
    time: float | None
    sample: int | None
    detail: str


class ValidateResponse(BaseModel):
    """The validation result."""

    valid: bool
    certificate: CertificateModel | None
    rejections: list[RejectionModel]


class Trajectory(BaseModel):
    """Trajectory samples, column-oriented (``api.encoding.trajectory`` names the CSV columns)."""

    times: list[float] = Field(description="Shape (T,), s.")
    positions: list[list[float]] = Field(description="Shape (T, 3): K* in N, m.")
    quaternions: list[list[float]] = Field(description="Shape (T, 4): [x, y, z, w].")
    twists: list[list[float]] = Field(description="Shape (T, 6): (v, omega), m/s and rad/s.")
    accels: list[list[float]] = Field(description="Shape (T, 6): m/s^2 and rad/s^2.")
    motors: list[list[list[float]]] = Field(description="Shape (T, 3, 2): motor centres, m.")
    motor_velocity: list[list[list[float]]] = Field(description="Shape (T, 3, 2), m/s.")
    motor_acceleration: list[list[list[float]]] = Field(description="Shape (T, 3, 2), m/s^2.")
    motor_force: list[list[list[float]]] = Field(description="Shape (T, 3, 2), N.")


class Health(BaseModel):
    """Liveness or readiness."""

    status: Literal["ok"]
    checks: dict[str, str] = Field(default_factory=dict)


# Executions and the controller (the hardware adapter) -----------------------------

ExecutionStateName = Literal[
    "pending", "approaching", "running", "stopping", "completed", "stopped", "aborted"
]


class ExecutionCreate(ApiModel):
    """Run a stored plan on the controller."""

    plan_id: str = Field(max_length=64, description="A plan whose status is done.")
    approach: bool = Field(
        False,
        description="Move to the plan's first set-point first (an approach: a certified plan "
        "from where the motors are to the plan's start) when the motors are beyond the start "
        "tolerance; refused otherwise.",
    )
    payload: PayloadModel | None = Field(
        None,
        description="What the platform carries for this execution. When omitted, the cell's "
        "configured payload (GET /v1/robot: params.payload; an empty platform when absent "
        "there). A plan made for another payload is refused with a 409 payload-mismatch "
        "naming both and every differing field; nothing moves.",
    )


class TimingModel(BaseModel):
    """Timing of the real-time loop: lateness of wake-ups behind their deadlines."""

    cycles: int
    missed: int = Field(description="Cycles skipped (set-points never sent).")
    p50: float = Field(description="s.")
    p99: float = Field(description="s.")
    max: float = Field(description="s.")
    longest_gap: float = Field(description="Longest time between two executed cycles, s.")


class ExecutionLinks(BaseModel):
    """Related resources."""

    self: str
    tracking: str
    stop: str
    plan: str | None


class ExecutionResource(BaseModel):
    """One execution of a plan on the controller."""

    id: str = Field(description="Execution id.")
    plan_id: str | None
    state: ExecutionStateName
    reason: str | None = Field(
        description="Why it ended or is stopping: completed, stop_requested, shutdown, estop, "
        "following_error, feedback_lost, feedback_stale, host_stall, link_lost, controller_fault, "
        "setpoint_refused, end_tolerance, adapter_crash, internal_error. setpoint_refused: a "
        "controller refused a set-point (detail: controller, command LSP/SP, the drive's code and "
        "text, plan time); the motion was stopped under control. Fix what the code names (a "
        "plan or limits the drive cannot follow, its mode, its units) before running it again."
    )
    detail: str
    created_at: datetime
    finished_at: datetime | None
    approach: bool = Field(description="Whether an approach move ran first.")
    payload: PayloadModel | None = Field(
        None, description="What the platform carried (the plan was made for it); null: nothing."
    )
    payload_from: Literal["request", "cell"] | None = Field(
        None,
        description='"request": the execution request named the payload; "cell": the '
        "cell's configured payload; null for executions recorded before payloads.",
    )
    progress: float | None = Field(
        description="Fraction of the plan executed (the controllers' trajectory time over the "
        "duration), [0, 1]."
    )
    plan_time: float | None = Field(description="Plan time reached, s.")
    duration: float | None = Field(description="Duration of the plan, s.")
    tracking_error: float | None = Field(
        description="Latest largest distance of a measured motor centre from its set-point, m "
        "(only while this server process runs the execution or ran it; null while pending: "
        "nothing measured yet)."
    )
    max_tracking_error: float | None = Field(
        description="Largest tracking error so far, m (null while pending)."
    )
    underruns: int | None = Field(description="Buffered-mode underruns the controllers reported.")
    min_lookahead: float | None = Field(
        None,
        description="Buffered mode: the least time of queued set-points left ahead of "
        "trajectory time during the execution, by the host's clock, s (lookahead_s at best; "
        "near 0 the queues nearly ran dry: the host fell behind, as before a host_stall). "
        "Measured until the motion's end is queued; null in live mode, before the queues "
        "started, when the whole motion was queued before it started (shorter than "
        "lookahead_s: no queue could run dry), and for executions recorded before this field.",
    )
    timing: TimingModel | None
    links: ExecutionLinks


class ExecutionList(BaseModel):
    """A page of executions, newest first."""

    items: list[ExecutionResource]
    total: int
    limit: int
    offset: int


class SetpointsModel(BaseModel):
    """Set-points executed (decimated, as stored).

    Buffered, each is recorded once the controllers reached it: what a stop's cut
    dropped, or a controllers' own stop left queued, was never executed and is
    not among them.
    """

    t: list[float] = Field(description="s since the execution started (when each was due).")
    plan_time: list[float | None] = Field(
        description="Plan time of each, s; null for the approach move and for stops."
    )
    positions: list[list[list[float]]] = Field(description="Motor centres (N, 3, 2), m.")


class IntervalModel(BaseModel):
    """A time interval, s since the execution started."""

    start: float
    end: float


class TrackingResponse(BaseModel):
    """What was sent and what was measured (decimated, as stored), against time."""

    execution_id: str
    state: ExecutionStateName
    t: list[float] = Field(description="Feedback times, s since the execution started.")
    tracking_error: list[float] = Field(
        description="Largest distance of a measured motor centre from its set-point at each "
        "feedback time, m."
    )
    measured: list[list[list[float]]] = Field(
        description="Measured motor centres at each feedback time (N, 3, 2), m."
    )
    setpoints: SetpointsModel
    plan_start: float | None = Field(
        description="When plan time 0 was due, s since the execution started (plan time = "
        "t - plan_start); null before the plan started."
    )
    approach: IntervalModel | None = Field(
        description="The approach move to the plan's first set-point, if one ran."
    )
    max_tracking_error: float | None = Field(description="m.")


class EStopRequest(ApiModel):
    """Why the e-stop was pressed (optional: an e-stop latches whatever its body)."""

    reason: str = Field("operator", min_length=1, max_length=200)


class AdapterModel(BaseModel):
    """The adapter process: the real-time loop, in an interpreter of its own."""

    pid: int
    mode: Literal["BUFFERED", "LIVE"]
    rate_hz: float = Field(description="Set-point rate, Hz.")
    lookahead: float = Field(description="Buffered mode: set-points queued this far ahead, s.")
    realtime_priority: int | None = Field(description="SCHED_FIFO priority asked for the loop.")
    started_at: datetime


class ControllerResource(BaseModel):
    """The three motor controllers."""

    controller: str = Field(
        description="The controller setting, a controller URL: mock, three tcp:// or serial:// "
        "line-protocol controllers, or canopen://<interface>/<channel>?nodes=... (CiA 402)."
    )
    connected: bool
    homed: bool
    homing_required: bool = Field(
        description="Position unknown (after a crash or before homing): home before executing."
    )
    estop_latched: bool
    estop_reason: str
    states: list[str] = Field(description="Drive state of each controller.")
    faults: dict[str, list[str]] = Field(description="Latched faults by motor index.")
    active_faults: dict[str, list[str]] = Field(
        description="Faults whose cause persists (a reset is refused while there are any)."
    )
    positions: list[list[float]] = Field(description="Measured motor centres (3, 2), m.")
    running: str | None = Field(description="The execution running, if any.")
    homing: bool = Field(False, description="Homing is under way.")
    error: str = Field(
        "", description="Why the controllers could not be asked, when they could not."
    )
    adapter: AdapterModel | None = Field(
        None, description="The adapter process that runs the real-time loop."
    )


class EStopResult(BaseModel):
    """What an e-stop did (it latched before its body was read)."""

    latched: Literal[True] = Field(
        True, description="The latch is set: executions are refused until a reset."
    )
    reason: str = Field(description="The latch's reason (the first e-stop's, when it was).")
    already_latched: bool = Field(description="The e-stop was latched before this one.")
    execution: str | None = Field(description="The execution it stopped (null: none was running).")
    escalated: str | None = Field(
        description="The reason of the stop it turned into an e-stop (a stop was under way); "
        "null when none was, or when an e-stop already was (a second e-stop escalates nothing)."
    )
    controllers: list[str] = Field(
        description="Per motor: 'latched' when the controller acknowledged its e-stop, "
        "otherwise why not (its own watchdog stops it then)."
    )
    body: str = Field(
        description="What became of the request body: 'none', 'reason read', or 'ignored: why'."
    )
    controller: ControllerResource
