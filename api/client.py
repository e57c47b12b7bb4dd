"""A small typed client of the planning API for cell software (httpx).

::

    from api.client import PlanningClient

    with PlanningClient("http://127.0.0.1:8000", token) as api:
        plan = api.create_plan([{"position": [0, 0, 0.13]},
                                {"position": [0.05, 0, 0.13], "rpy_deg": [0, 0, 10]}])
        plan = api.wait_for_plan(plan.id)          # raises PlanFailedError if it failed
        samples = api.trajectory(plan.id, rate_hz=1000)   # structured array: samples["t"], ...
        run = api.wait_for_execution(api.execute(plan.id, approach=True).id)
        print(run.state, run.reason, run.detail)   # completed, or stopped/aborted and why

Responses are the service's own models (:mod:`api.schemas`); errors raise
:class:`ApiError` carrying the RFC 9457 problem.
"""

from __future__ import annotations

import io
import time
import uuid
from collections.abc import Mapping, Sequence
from typing import Any

import httpx
import numpy as np

from api.schemas import (
    ControllerResource,
    EStopResult,
    ExecutionList,
    ExecutionResource,
    ForwardResponse,
    InverseResponse,
    PlanList,
    PlanResource,
    RobotInfo,
    TrackingResponse,
    ValidateResponse,
)

__all__ = ["ApiError", "ExecutionTimeoutError", "PlanFailedError", "PlanningClient"]

EXECUTION_ENDS = frozenset({"completed", "stopped", "aborted"})
"""The states an execution ends in (``ExecutionResource.state``)."""


class ApiError(Exception):
    """The service answered with an error.

    Attributes
    ----------
    status : int
        HTTP status.
    problem : dict
        The problem details (``type``, ``title``, ``detail``, extensions).
    retry_after : float or None
        The ``Retry-After`` header in seconds (a 429 or a 503 carries it), if any.
    """

    def __init__(
        self, status: int, problem: dict[str, Any], retry_after: float | None = None
    ) -> None:
        self.status = status
        self.problem = problem
        self.retry_after = retry_after
        super().__init__(f"{status} {problem.get('title', '')}: {problem.get('detail', '')}")


def _retry_after(response: httpx.Response) -> float | None:
    """The ``Retry-After`` header as seconds (its delay-seconds form), or None."""
    value = response.headers.get("Retry-After")
    try:
        seconds = float(value) if value is not None else None
    except ValueError:  # the HTTP-date form: the service never sends it
        return None
    return seconds if seconds is not None and seconds >= 0 else None


def _vector(value: Sequence[float] | np.ndarray | None) -> list[float] | None:
    """A twist as a JSON list of floats (shape (6,)), or None."""
    return None if value is None else np.asarray(value, dtype=float).ravel().tolist()


class PlanFailedError(Exception):
    """A plan ended in ``failed``; ``plan.error`` holds the planner's explanation."""

    def __init__(self, plan: PlanResource) -> None:
        self.plan = plan
        detail = plan.error.detail if plan.error is not None else "unknown reason"
        super().__init__(f"plan {plan.id} failed: {detail}")


class ExecutionTimeoutError(TimeoutError):
    """An execution had not ended when :meth:`PlanningClient.wait_for_execution` gave up.

    The execution is left as it is (nothing was stopped).

    Attributes
    ----------
    execution : ExecutionResource
        The last answer: ``execution.state`` is the state it was still in.
    timeout : float
        How long it was waited for, s.
    """

    def __init__(self, execution: ExecutionResource, timeout: float) -> None:
        self.execution = execution
        self.timeout = timeout
        super().__init__(
            f"execution {execution.id} still {execution.state} after {timeout} s "
            f"(progress {execution.progress})"
        )


class PlanningClient:
    """Client of one planning service.

    Parameters
    ----------
    base_url : str
        ``http://127.0.0.1:8000``.
    token : str
        API token (scopes ``read``, and ``plan`` to create plans).
    timeout : float
        Per-request timeout, s (not the e-stop's: :attr:`ESTOP_TIMEOUT_S`).
    transport : httpx.BaseTransport, optional
        For tests (e.g. ``httpx.ASGITransport`` is async-only; use a mounted
        TestClient's transport or a real server).
    """

    ESTOP_TIMEOUT_S = 4.0
    """The e-stop's own timeout, s: longer than the service's wait for the adapter
    (``AdapterClient.estop_timeout``, 3 s, after which it answers 503), short
    enough that a caller learns soon that an e-stop was not confirmed."""

    def __init__(
        self,
        base_url: str,
        token: str,
        *,
        timeout: float = 30.0,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self._http = httpx.Client(
            base_url=base_url,
            headers={"Authorization": f"Bearer {token}"},
            timeout=timeout,
            transport=transport,
        )

    def close(self) -> None:
        """Close the connections."""
        self._http.close()

    def __enter__(self) -> PlanningClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _request(self, method: str, url: str, **kw: Any) -> httpx.Response:
        r = self._http.request(method, url, **kw)
        if r.status_code >= 400:
            try:
                problem = r.json()
            except ValueError:
                problem = {"title": r.reason_phrase, "detail": r.text[:500]}
            raise ApiError(r.status_code, problem, _retry_after(r))
        return r

    # robot and kinematics ------------------------------------------------------

    def robot(self) -> RobotInfo:
        """Robot parameters and default limits."""
        return RobotInfo.model_validate(self._request("GET", "/v1/robot").json())

    def inverse_kinematics(self, poses: Sequence[dict[str, Any]]) -> InverseResponse:
        """The inverse kinematics of each pose (``{"position": ..., "quaternion"|"rpy_deg": ...}``).

        Every pose is answered: ``poses[k].reachable``, its motor centres
        (3, 2) in N, m, link elevations, and the violated constraints of an
        unreachable one; ``all_reachable`` and ``unreachable`` sum them up.
        """
        r = self._request("POST", "/v1/kinematics/inverse", json={"poses": list(poses)})
        return InverseResponse.model_validate(r.json())

    def forward_kinematics(self, motors: np.ndarray | Sequence[Sequence[float]]) -> ForwardResponse:
        """Every assembly mode for motor centres, shape (3, 2), m, and why there is none.

        ``poses`` lists the real assembly modes, the platform above the table
        first; when it is empty, ``reason`` says why the links cannot close and
        ``out_of_reach`` names the motor pairs too far apart, by how much.
        """
        body = {"motors": np.asarray(motors, dtype=float).tolist()}
        r = self._request("POST", "/v1/kinematics/forward", json=body)
        return ForwardResponse.model_validate(r.json())

    # plans ---------------------------------------------------------------------

    def create_plan(
        self,
        waypoints: Sequence[Mapping[str, Any]],
        *,
        method: str = "path",
        limits: Mapping[str, Any] | None = None,
        payload: Mapping[str, Any] | None = None,
        start_speed: float | None = None,
        end_speed: float | None = None,
        start_twist: Sequence[float] | np.ndarray | None = None,
        end_twist: Sequence[float] | np.ndarray | None = None,
        name: str | None = None,
        time_budget_s: float | None = None,
        idempotency_key: str | None = None,
        retry_for_s: float = 30.0,
    ) -> PlanResource:
        """Queue a plan; a full queue (429) is retried after ``Retry-After`` for ``retry_for_s``.

        The same idempotency key is sent with every retry (a random one when
        none is given), so a retry never makes a second plan. Planning moves
        nothing, so it is safe to retry. The members are those of
        ``POST /v1/plans`` (:class:`api.schemas.PlanCreate`); each one left
        None is not sent (the service's default).

        Parameters
        ----------
        waypoints : sequence of dict
            Start, any intermediate poses, goal: ``{"position": [x, y, z]}`` (m)
            with ``"quaternion"`` ``[x, y, z, w]`` or ``"rpy_deg"``.
        method : str
            ``"path"`` (along the path through the waypoints) or ``"optimal"``.
        limits : dict, optional
            ``planner.Limits`` members, SI (``force`` N, ``velocity`` m/s, ...).
        payload : dict, optional
            What the platform carries, ``Payload.to_dict()`` form
            (``mass_kg``, ``com_m``, ``inertia_kg_m2``).
        start_speed, end_speed : float, optional
            Method ``"path"``: path speed ``ds/dt`` at the start and at the
            goal, m/s of the path parameter; at rest when omitted.
        start_twist, end_twist : array_like, shape (6,), optional
            Method ``"optimal"``: the platform's twist ``(v, omega)`` in N at the
            start and at the goal, m/s and rad/s; at rest when omitted.
        name : str, optional
            A label to find the plan by.
        time_budget_s : float, optional
            Longest planning may take, s; at most the server's cap
            (``PLANAR_PLAN_TIME_BUDGET_S``: above it, an :class:`ApiError` 422).
        idempotency_key : str, optional
        retry_for_s : float
            How long a full queue or a lost connection is retried, s.

        Raises
        ------
        ApiError
            422 for a request the service refuses (its ``errors`` point at the
            member), 409 ``idempotency-conflict``, 429 after ``retry_for_s``.
        """
        body: dict[str, Any] = {"method": method, "waypoints": [dict(w) for w in waypoints]}
        options: dict[str, Any] = {
            "limits": None if limits is None else dict(limits),
            "payload": None if payload is None else dict(payload),
            "start_speed": start_speed,
            "end_speed": end_speed,
            "start_twist": _vector(start_twist),
            "end_twist": _vector(end_twist),
            "name": name,
            "time_budget_s": time_budget_s,
        }
        body.update({k: v for k, v in options.items() if v is not None})
        key = idempotency_key or str(uuid.uuid4())
        end = time.monotonic() + retry_for_s
        while True:
            try:
                r = self._request("POST", "/v1/plans", json=body, headers={"Idempotency-Key": key})
                return PlanResource.model_validate(r.json())
            except ApiError as exc:
                if exc.status != 429 or time.monotonic() > end:
                    raise
                time.sleep(exc.retry_after if exc.retry_after is not None else 0.5)
            except httpx.TransportError:
                if time.monotonic() > end:
                    raise
                time.sleep(0.5)

    def get_plan(self, plan_id: str) -> PlanResource:
        """A plan's status and summary."""
        return PlanResource.model_validate(self._request("GET", f"/v1/plans/{plan_id}").json())

    def list_plans(self, **filters: Any) -> PlanList:
        """A page of plans (``status``, ``method``, ``name``, ``limit``, ``offset``)."""
        params = {k: v for k, v in filters.items() if v is not None}
        return PlanList.model_validate(self._request("GET", "/v1/plans", params=params).json())

    def wait_for_plan(
        self, plan_id: str, *, timeout: float = 60.0, poll_s: float = 0.02
    ) -> PlanResource:
        """Poll until the plan is done; raises :class:`PlanFailedError` or ``TimeoutError``."""
        end = time.monotonic() + timeout
        while True:
            plan = self.get_plan(plan_id)
            if plan.status.value == "done":
                return plan
            if plan.status.value == "failed":
                raise PlanFailedError(plan)
            if time.monotonic() > end:
                raise TimeoutError(f"plan {plan_id} still {plan.status.value} after {timeout} s")
            time.sleep(poll_s)

    def trajectory(
        self, plan_id: str, rate_hz: float | None = None, *, knots: bool = False
    ) -> np.ndarray:
        """A done plan's samples as a structured array (fields ``t``, ``x``, ..., ``m2y_f``).

        Parameters
        ----------
        plan_id : str
        rate_hz : float, optional
            Resample uniformly at this rate, Hz; the stored samples when omitted.
        knots : bool
            With ``rate_hz``: add both sides of every knot of the motion (two
            rows at a knot's time: its left and right limits). Without
            ``rate_hz`` the service refuses it (422: the stored samples hold
            every knot already).

        Returns
        -------
        ndarray, shape (T,)
            Structured, one float64 field per column (see :mod:`api.encoding.trajectory`).
        """
        params: dict[str, Any] = {} if rate_hz is None else {"rate_hz": rate_hz}
        if knots:
            params["knots"] = "true"
        r = self._request(
            "GET",
            f"/v1/plans/{plan_id}/trajectory",
            params=params,
            headers={"Accept": "application/x-npy"},
        )
        return np.load(io.BytesIO(r.content), allow_pickle=False)

    def delete_plan(self, plan_id: str) -> None:
        """Remove a plan (cancelling it if queued or running)."""
        self._request("DELETE", f"/v1/plans/{plan_id}")

    def validate(
        self,
        plan: Mapping[str, Any],
        *,
        limits: Mapping[str, Any] | None = None,
        rate_hz: float = 1000.0,
        payload: Mapping[str, Any] | None = None,
        start: Mapping[str, Any] | None = None,
        goal: Mapping[str, Any] | None = None,
        start_twist: Sequence[float] | np.ndarray | None = None,
        end_twist: Sequence[float] | np.ndarray | None = None,
    ) -> ValidateResponse:
        """Check a plan document (``Plan.to_dict()``) independently (``POST /v1/plans/validate``).

        Parameters
        ----------
        plan : dict
            The plan, ``{"format": "planar-robot/plan", ...}``.
        limits : dict, optional
            The limits to check against; the plan's own when omitted.
        rate_hz : float
            Rate of the check's uniform first pass, Hz.
        payload : dict, optional
            What the platform carries (``Payload.to_dict()`` form); the one the
            plan was made for when omitted.
        start, goal : dict, optional
            The requested first and last pose (as a waypoint): the motion must
            begin and end there (within 1e-5 m and 1e-5 rad), at rest unless
            the twist is given. Not compared when omitted.
        start_twist, end_twist : array_like, shape (6,), optional
            The requested twist ``(v, omega)`` in N at that end, m/s and rad/s.

        Returns
        -------
        ValidateResponse
            ``valid``, the ``certificate``, and the ``rejections`` (an end away
            from the request is check ``"start"`` or ``"goal"``).
        """
        body: dict[str, Any] = {"plan": dict(plan), "rate_hz": rate_hz}
        options: dict[str, Any] = {
            "limits": None if limits is None else dict(limits),
            "payload": None if payload is None else dict(payload),
            "start": None if start is None else dict(start),
            "goal": None if goal is None else dict(goal),
            "start_twist": _vector(start_twist),
            "end_twist": _vector(end_twist),
        }
        body.update({k: v for k, v in options.items() if v is not None})
        r = self._request("POST", "/v1/plans/validate", json=body)
        return ValidateResponse.model_validate(r.json())

    # executions ----------------------------------------------------------------

    def execute(
        self, plan_id: str, *, approach: bool = False, payload: dict[str, Any] | None = None
    ) -> ExecutionResource:
        """Run a done plan on the controller; the execution as it started (202).

        Sent once, never retried (it moves the robot). Follow it with
        :meth:`wait_for_execution` or :meth:`get_execution`.

        Parameters
        ----------
        plan_id : str
            A plan whose status is ``done``.
        approach : bool
            Move to the plan's first set-point first (a certified approach plan)
            when the motors are beyond the start tolerance; refused otherwise.
        payload : dict, optional
            What the platform carries (``Payload.to_dict()`` form); the cell's
            configured payload when omitted. The plan must have been made for it.

        Raises
        ------
        ApiError
            404 unknown plan; 409 ``plan-not-done`` (``status_of_plan``),
            ``execution-running`` (``running``) or ``payload-mismatch``; 422
            ``execution-refused`` whose ``refusals`` say why (``check``:
            ``estop`` while the e-stop is latched, ``homing``,
            ``start_tolerance``, ...; ``next_steps`` the call that clears each).
        """
        body: dict[str, Any] = {"plan_id": plan_id, "approach": approach}
        if payload is not None:
            body["payload"] = payload
        r = self._request("POST", "/v1/executions", json=body)
        return ExecutionResource.model_validate(r.json())

    def get_execution(self, execution_id: str) -> ExecutionResource:
        """An execution's state, progress and tracking error (404: unknown id)."""
        r = self._request("GET", f"/v1/executions/{execution_id}")
        return ExecutionResource.model_validate(r.json())

    def list_executions(
        self, *, plan_id: str | None = None, limit: int | None = None, offset: int | None = None
    ) -> ExecutionList:
        """A page of executions (of one plan), newest first."""
        filters = {"plan_id": plan_id, "limit": limit, "offset": offset}
        params = {k: v for k, v in filters.items() if v is not None}
        r = self._request("GET", "/v1/executions", params=params)
        return ExecutionList.model_validate(r.json())

    def wait_for_execution(
        self, execution_id: str, *, timeout: float = 60.0, poll_s: float = 0.05
    ) -> ExecutionResource:
        """Poll until the execution has ended: ``completed``, ``stopped`` or ``aborted``.

        Every end is returned, not raised: check ``state`` (and ``reason``,
        ``detail``). Raises :class:`ExecutionTimeoutError` (a ``TimeoutError``
        carrying the last answer) when it has not ended within ``timeout``, s;
        the execution goes on.
        """
        end = time.monotonic() + timeout
        while True:
            execution = self.get_execution(execution_id)
            if execution.state in EXECUTION_ENDS:
                return execution
            if time.monotonic() >= end:
                raise ExecutionTimeoutError(execution, timeout)
            time.sleep(poll_s)

    def tracking(self, execution_id: str) -> TrackingResponse:
        """Set-points sent and motor positions measured against time (decimated, as stored)."""
        r = self._request("GET", f"/v1/executions/{execution_id}/tracking")
        return TrackingResponse.model_validate(r.json())

    def stop_execution(self, execution_id: str) -> ExecutionResource:
        """Ask for a controlled stop; the execution at once (``stopping``, then ``stopped``).

        Raises
        ------
        ApiError
            404 unknown id; 409 ``execution-not-running`` when it has ended
            (``state``, ``reason``).
        """
        r = self._request("POST", f"/v1/executions/{execution_id}/stop")
        return ExecutionResource.model_validate(r.json())

    # the controller ------------------------------------------------------------

    def controller(self) -> ControllerResource:
        """The controllers (connection, homing, e-stop latch, faults, positions), the adapter.

        Raises
        ------
        ApiError
            503 ``adapter-unavailable`` when the adapter process does not answer.
        """
        return ControllerResource.model_validate(self._request("GET", "/v1/controller").json())

    def estop(self, reason: str | None = None, *, timeout: float | None = None) -> EStopResult:
        """E-stop: latch, and abort any motion; what it did (``EStopResult``).

        A safety call: sent at once and exactly once, never retried, never
        delayed by the client, and bounded by a timeout of its own,
        ``timeout`` (s; :attr:`ESTOP_TIMEOUT_S` when omitted), not the
        client's. The service latches before it reads ``reason``, so the
        reason never makes it refuse. Executions are then refused until
        :meth:`reset`.

        Raises
        ------
        ApiError
            503 ``adapter-unavailable``: the e-stop was **not** delivered (the
            controllers' watchdogs stop a motion whose adapter is gone).
        httpx.TransportError
            No answer (``httpx.TimeoutException`` after ``timeout``): whether it
            latched is unknown; use the cell's hardware e-stop.
        """
        limit = self.ESTOP_TIMEOUT_S if timeout is None else timeout
        body = None if reason is None else {"reason": reason}
        r = self._request("POST", "/v1/controller/estop", json=body, timeout=limit)
        return EStopResult.model_validate(r.json())

    def reset(self) -> ControllerResource:
        """Release the e-stop latch and clear the controllers' faults; the controller.

        Raises
        ------
        ApiError
            409 ``reset-refused`` (``persisting`` names each cause) while a
            cause persists or a motion is still stopping; nothing is cleared.
            503 when a controller does not answer, or ``adapter-busy`` with
            ``retry_after`` (not retried here).
        """
        return ControllerResource.model_validate(
            self._request("POST", "/v1/controller/reset").json()
        )

    def home(self) -> ControllerResource:
        """Home the three controllers (they move); the controller. Never retried.

        Waits for the homing to end: on real controllers pass the client a
        ``timeout`` longer than the homing (the service waits up to 60 s).

        Raises
        ------
        ApiError
            409 ``estop-latched``, ``execution-running`` or ``homing-refused``
            (``problems``, one per motor; nothing moved); 503 when a controller
            does not answer.
        """
        return ControllerResource.model_validate(
            self._request("POST", "/v1/controller/home").json()
        )
