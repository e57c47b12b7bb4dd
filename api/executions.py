"""Executions: stored plans streamed to the configured controllers, by the adapter process.

:class:`ExecutionService` is this web worker's handle on the adapter process
(:mod:`api.adapter`): the one process that owns the controllers and runs the
real-time loop, shared by every worker. At start it connects to the adapter
of this configuration, starting it first when none runs
(:func:`~hw_adapter.execution.process.connect_or_spawn`); at shutdown it only
disconnects: a motion goes on through a restart of the web workers, and the
adapter keeps the executions, the e-stop latch and homing as they were.

If the adapter process dies, its controllers stop themselves (their
watchdogs) and this service starts a new one within a few seconds: it finds
the execution that was moving unfinished, records it ``aborted``
(``adapter_crash``) and requires homing before the next motion.

What a request reads (the controllers' state, an execution's progress)
comes from the adapter's newest telemetry snapshot, kept in this process:
HTTP traffic never reaches the real-time process. What a request commands
goes through the adapter's bounded channel; the expensive step of a start
(validating and resampling the plan) runs here, in the request's thread.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from api.adapter import AdapterConfig, adapter_command
from api.settings import Settings
from api.store import ExecutionStore, PlanStore
from hw_adapter import AdapterUnavailableError, EStopOutcome, ExecutionStatus
from hw_adapter.execution.channel import AdapterInfo
from hw_adapter.execution.client import AdapterClient
from hw_adapter.execution.process import ADAPTER_START_S, connect_or_spawn
from hw_adapter.execution.status import ControllerSummary
from hw_adapter.states import ExecutionState
from planner.model.limits import Limits
from planner.model.payload import Payload, describe_payload, payload_differences
from planner.plan.plan import Plan
from planner.robot import Robot

__all__ = ["ExecutionService", "PayloadMismatchError", "PlanNotExecutableError"]

logger = logging.getLogger(__name__)

_BEFORE_A_STOP = frozenset(
    {ExecutionState.PENDING, ExecutionState.APPROACHING, ExecutionState.RUNNING}
)
"""The states of an execution whose loop has not taken a stop yet."""
RECORD_WAIT_S = 2.0
"""Longest wait for the adapter to record the end of an execution that has just ended."""

WATCH_PERIOD_S = 1.0
"""How often the service checks that its adapter answers (and starts one when none does), s."""


class PlanNotExecutableError(LookupError):
    """The plan does not exist or has no trajectory (not ``done``).

    Attributes
    ----------
    plan_id : str
    status : str or None
        The plan's status when it exists but is not done (``queued``,
        ``running``, ``failed``); None when there is no such plan.
    error : dict or None
        A failed plan's problem (why it failed).
    """

    def __init__(
        self, plan_id: str, status: str | None = None, error: dict[str, Any] | None = None
    ) -> None:
        self.plan_id = plan_id
        self.status = status
        self.error = error
        super().__init__(plan_id if status is None else f"{plan_id} ({status})")


class PayloadMismatchError(ValueError):
    """The plan was made for another payload than the execution expects; nothing moved.

    Attributes
    ----------
    plan_id : str
    planned, expected : Payload or None
        The plan's payload (its provenance) and the execution's (None: nothing).
    expected_from : str
        ``"request"`` (the execution request named it) or ``"cell"`` (the
        service's configured payload, ``GET /v1/robot``'s ``params.payload``).
    differences : tuple of str
        Each differing field with both values (:func:`payload_differences`).
    """

    def __init__(
        self, plan_id: str, planned: Payload | None, expected: Payload | None, expected_from: str
    ) -> None:
        self.plan_id = plan_id
        self.planned = planned
        self.expected = expected
        self.expected_from = expected_from
        self.differences = payload_differences(planned, expected)
        source = "as requested" if expected_from == "request" else "the cell's configured payload"
        super().__init__(
            f"plan {plan_id!r} was made for payload {describe_payload(planned)}; the execution "
            f"expects {describe_payload(expected)} ({source}): " + "; ".join(self.differences)
        )


class ExecutionService:
    """The controller and the executions, as one web worker sees them.

    Parameters
    ----------
    settings : Settings
    robot : Robot
    plans : PlanStore
    store : ExecutionStore
        Where the adapter records (this worker reads it).
    client : AdapterClient, optional
        Connected already (tests); by default :meth:`open` connects to (or
        starts) the adapter of ``settings``.

    Every plan is checked against the robot's default limits (those of
    ``GET /v1/robot``) before any motion.
    """

    def __init__(
        self,
        settings: Settings,
        robot: Robot,
        plans: PlanStore,
        store: ExecutionStore,
        client: AdapterClient | None = None,
    ) -> None:
        self.settings = settings
        self.robot = robot
        self.plans = plans
        self.store = store
        self.limits = Limits()
        self._client = client
        self._respawn = client is None
        self._estops = ThreadPoolExecutor(2, thread_name_prefix="estop")
        self._closed = threading.Event()
        self._watch: threading.Thread | None = None

    @property
    def client(self) -> AdapterClient:
        """The connection to the adapter (after :meth:`open`)."""
        if self._client is None:
            raise RuntimeError("ExecutionService.open() first")
        return self._client

    def open(self) -> None:
        """Connect to the adapter of these settings, starting it when none runs.

        Raises
        ------
        RuntimeError
            It cannot be started or reached (the message names the setting; the
            adapter's own log says what failed).
        """
        if self._client is None:
            try:
                self._client = self._connect()
            except Exception as exc:
                raise RuntimeError(
                    f"cannot start the adapter for the controllers of PLANAR_CONTROLLER="
                    f"{self.settings.controller!r}: {exc}"
                ) from exc
        recovered = self.client.telemetry().recovered
        if recovered:
            logger.warning(
                "executions interrupted by an adapter crash, marked aborted: %s",
                ", ".join(recovered),
            )
        if self._respawn:
            self._watch = threading.Thread(target=self._keep, name="adapter-watch", daemon=True)
            self._watch.start()

    def _connect(self) -> AdapterClient:
        config = AdapterConfig.from_settings(self.settings)
        client, started = connect_or_spawn(
            config.address,
            adapter_command(),
            config.model_dump_json().encode(),
            timeout=ADAPTER_START_S,
        )
        logger.info("adapter %s at %s", "started" if started else "found", config.address)
        return client

    def _keep(self) -> None:
        """Start a new adapter when this one stops answering (it died)."""
        while not self._closed.wait(WATCH_PERIOD_S):
            try:
                self.client.telemetry()
                continue
            except AdapterUnavailableError as exc:
                logger.warning("the adapter does not answer (%s): connecting again", exc)
            try:
                fresh = self._connect()
            except Exception as exc:
                logger.error("cannot reach or start the adapter: %s", exc)
                continue
            old, self._client = self._client, fresh
            if old is not None:
                old.close()

    def close(self) -> None:
        """Disconnect from the adapter (which, and any motion, goes on)."""
        self._closed.set()
        if self._watch is not None:
            self._watch.join(ADAPTER_START_S)
        if self._client is not None:
            self._client.close()
        self._estops.shutdown(wait=False)

    # Reads (the adapter's newest telemetry) ----------------------------------

    def controller(self) -> tuple[ControllerSummary, AdapterInfo]:
        """The controllers' state and the adapter's.

        Raises
        ------
        hw_adapter.AdapterUnavailableError
            No telemetry for a second: the adapter does not answer.
        """
        snap = self.client.telemetry()
        return snap.controller, snap.info

    @property
    def running(self) -> str | None:
        """The execution running, if any."""
        return self.client.running

    def live(self, execution_id: str) -> ExecutionStatus | None:
        """The adapter's status of an execution, or None when it has none.

        An execution that has just ended is waited for (briefly) until its
        end is recorded, so that the status and the store agree.
        """
        status = self.client.execution(execution_id)
        if status is not None and status.finished and not status.recorded:
            status = self.client.wait_recorded(execution_id, RECORD_WAIT_S)
        return status

    def silence(self) -> float | None:
        """How long the adapter has not answered, s (None while it answers)."""
        return self.client.silence()

    def wait_stop_taken(self, execution_id: str, timeout: float) -> None:
        """Wait up to ``timeout`` s until the execution's loop took a stop asked of it.

        Taken: it no longer is pending, approaching or running (it is
        stopping, or has ended), as the adapter's telemetry shows it.
        """
        self.client.wait_execution(execution_id, lambda s: s.state not in _BEFORE_A_STOP, timeout)

    # Commands (through the adapter's channel) ---------------------------------

    def start(
        self,
        plan_id: str,
        approach: bool = False,
        payload: Payload | None = None,
        payload_from: str = "cell",
    ) -> str:
        """Start the stored plan; the execution id.

        Parameters
        ----------
        plan_id : str
        approach : bool
            Move to the plan's first set-point first.
        payload : Payload or None
            What the platform carries now (None: nothing). The plan must have
            been made for exactly it; the set-points are then validated for
            the robot carrying it.
        payload_from : {"cell", "request"}
            Where ``payload`` comes from: the service robot's configured
            payload (:attr:`robot`), or the execution request. Recorded with
            the execution (``info["payload"]``, ``info["payload_from"]``).

        Raises
        ------
        PlanNotExecutableError
            No such plan, or it is not done.
        PayloadMismatchError
            The plan was made for another payload (before the controllers are
            asked anything).
        hw_adapter.ExecutionRefusedError
            Refused before any motion (``refusals`` say why).
        hw_adapter.HardwareError
            The adapter could not be asked.
        """
        row = self.plans.get(plan_id)
        if row is None:
            raise PlanNotExecutableError(plan_id)
        blob = self.plans.get_blob(plan_id)  # a plan has one once done
        if blob is None:
            raise PlanNotExecutableError(plan_id, row.status.value, row.error)
        plan = Plan.from_bytes(blob)
        if plan.params.payload != payload:
            raise PayloadMismatchError(plan_id, plan.params.payload, payload, payload_from)
        robot = self.robot.with_payload(payload)
        info = {
            "payload": None if payload is None else payload.to_dict(),
            "payload_from": payload_from,
        }
        status = self.client.start(plan, robot, self.limits, plan_id, approach, info)
        return status.execution_id

    def stop(self, execution_id: str) -> None:
        """Controlled stop (see :meth:`hw_adapter.ExecutionManager.stop`)."""
        self.client.stop(execution_id)

    async def estop(self, reason: str, name_follows: bool = False) -> EStopOutcome:
        """E-stop, on threads of its own: never queued behind other requests' threads."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._estops, self.client.estop, reason, name_follows)

    async def name_estop(self, reason: str | None) -> str:
        """Give the e-stop just latched its reason (None: none came); the latch's reason then."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._estops, self.client.name_estop, reason)

    def reset(self) -> None:
        """See :meth:`hw_adapter.ExecutionManager.reset`."""
        self.client.reset()

    def home(self) -> None:
        """See :meth:`hw_adapter.ExecutionManager.home`."""
        self.client.home()
