"""The :class:`ExecutionManager`: owns the robot driver, runs one execution at a time.

Starting a plan is three steps, so that the expensive one holds no lock and
can run in another process than the real-time loop:

1. :meth:`ExecutionManager.admit`: quick refusals (busy, e-stop, homing,
   faults) and the measured motor positions;
2. :func:`approve`: :func:`~hw_adapter.safety.preflight` (validation, the
   1 kHz resampling, every set-point checked, the approach move), no lock;
3. :meth:`ExecutionManager.launch`: under the lock, every refusal checked
   again, the motors still where step 1 saw them, the tracks checked again,
   the crash marker written, the loop started.

:meth:`ExecutionManager.start` does the three in a row.

Every stop the host commands is a controlled stop: a ruckig stopping profile
within the motor limits, from the last commanded state, streamed like the
plan, then disable (IEC 60204-1 category 1). When the host cannot stream (the
link is gone, the host stalled past the controllers' watchdog, a controller
refuses) the controllers stop themselves the same way; the host waits and
disables. An e-stop latches, goes to the controllers at once (they stop
themselves, and latch), and turns whatever stop is under way into an e-stop.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from types import FrameType, TracebackType
from typing import Any

import numpy as np

from hw_adapter.controller import Controller, ProtocolController, StreamMode
from hw_adapter.driver import RobotDriver, RobotStatus
from hw_adapter.errors import (
    CommandRejectedError,
    EStopLatchedError,
    ExecutionRefusedError,
    HardwareError,
    HomingRefusedError,
    Refusal,
    ResetRefusedError,
    TransportError,
    UnknownExecutionError,
)
from hw_adapter.execution.buffered import run_buffered
from hw_adapter.execution.config import ExecutionConfig
from hw_adapter.execution.heap import freeze_baseline
from hw_adapter.execution.live import run_live
from hw_adapter.execution.run import ExecutionRun
from hw_adapter.execution.status import (
    Admission,
    ControllerSummary,
    EStopOutcome,
    ExecutionStatus,
)
from hw_adapter.execution.supervision import StopRequest
from hw_adapter.protocol import DriveState
from hw_adapter.recorder import ExecutionEvent, ExecutionRecorder
from hw_adapter.safety import Preflight, check_track, preflight
from hw_adapter.states import EndReason, ExecutionState
from planner.model.limits import Limits
from planner.plan.plan import Plan
from planner.robot import Robot

__all__ = ["ExecutionManager", "approve"]

log = logging.getLogger(__name__)

HISTORY = 64
"""Ended executions whose status the manager keeps in memory (the store keeps all)."""


def approve(
    plan: Plan, robot: Robot, limits: Limits, admission: Admission, approach: bool = False
) -> Preflight:
    """Step 2 of a start: the plan's set-point tracks, approved for the admitted state.

    Raises
    ------
    ExecutionRefusedError
    """
    return preflight(
        plan,
        robot,
        limits,
        np.asarray(admission.positions, dtype=float),
        admission.rate_hz,
        admission.safety,
        allow_approach=approach,
    )


class ExecutionManager:
    """Owns the robot driver and runs one execution at a time.

    Parameters
    ----------
    driver : RobotDriver
        Injected (mock, simulator, serial or TCP controllers).
    robot : Robot
    limits : Limits
        The limits every plan is validated against and stops are computed with.
    recorder : ExecutionRecorder
    config : ExecutionConfig, optional

    Attributes
    ----------
    cycle_hook : callable or None
        Test seam: called with the cycle index at the end of every cycle of the
        real-time loop (fault injection stalls the host with it).
    recovered : list of str
        Executions :meth:`open` found unfinished (aborted, homing required).
    """

    def __init__(
        self,
        driver: RobotDriver,
        robot: Robot,
        limits: Limits,
        recorder: ExecutionRecorder,
        config: ExecutionConfig | None = None,
    ) -> None:
        self.driver = driver
        self.robot = robot
        self.limits = limits
        self.recorder = recorder
        self.config = config or ExecutionConfig()
        self.cycle_hook: Callable[[int], None] | None = None
        self._lock = threading.RLock()  # starts, resets, homing
        self._estop_lock = threading.Lock()  # the latch only: never held while waiting
        self._current: ExecutionRun | None = None
        self._history: OrderedDict[str, ExecutionRun] = OrderedDict()
        # The history alone: its readers (the telemetry, every status) never wait for a
        # homing or a reset's reconnect, which hold ``_lock`` for seconds on real drives.
        self._history_lock = threading.Lock()
        # A reconnect closes and connects the driver: no status is asked meanwhile.
        self._reconnecting = False
        self._status_lock = threading.Lock()
        self._estop: str | None = None
        self._estops_latched = 0  # e-stops that set the latch: a reset clears only those it saw
        self._homing = False
        self._drains: dict[int, str] = {}  # holder -> reason: the service is shutting down
        self._priority_refused = False
        self.homing_required = False
        self.recovered: list[str] = []
        self._estops = ThreadPoolExecutor(len(driver.controllers), thread_name_prefix="estop")

    # Lifecycle ----------------------------------------------------------------

    def open(self) -> None:
        """Connect the controllers and mark executions a crash left unfinished as aborted.

        An execution found unfinished is never resumed: it is recorded as
        aborted (reason ``adapter_crash``) and homing becomes required. With
        ``pause_gc`` the process's heap is collected and frozen first, once
        per process (:func:`~hw_adapter.execution.heap.freeze_baseline`).
        """
        for eid in self.recorder.unfinished():
            self.recorder.record_event(
                eid, ExecutionEvent(0.0, "recovery", "found unfinished after an adapter restart")
            )
            self.recorder.finish(
                eid,
                ExecutionState.ABORTED,
                EndReason.ADAPTER_CRASH,
                "the adapter stopped during the execution; the position was unknown after it, "
                "so homing came before any other motion",
                {},
            )
            self.recovered.append(eid)
            self.homing_required = True
            log.warning("execution %s was interrupted by an adapter crash: aborted", eid)
        if self.config.pause_gc:
            freeze_baseline()  # the one full collection, before any bus or heartbeat runs
        self.driver.connect()

    def close(self) -> None:
        """Stop any execution (controlled) and disconnect."""
        self.shutdown(EndReason.SHUTDOWN)
        self.driver.close()
        self._estops.shutdown(wait=False)

    def __enter__(self) -> ExecutionManager:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def shutdown(self, reason: EndReason = EndReason.SHUTDOWN) -> None:
        """Stop the running execution under control and wait for it (bounded)."""
        run = self._current
        if run is not None:
            run.request_stop(StopRequest(reason, "the adapter is shutting down"))
            run.done.wait(self.config.stop_join_timeout)

    def install_signal_handlers(self) -> None:
        """On SIGTERM: stop the motion under control, disconnect, then exit (main thread only)."""

        def handler(signum: int, frame: FrameType | None) -> None:
            log.warning("signal %d: stopping the motion before exit", signum)
            self.close()
            raise SystemExit(128 + signum)

        signal.signal(signal.SIGTERM, handler)

    # Starting -----------------------------------------------------------------

    def _refusals(self) -> list[Refusal]:
        out: list[Refusal] = []
        run = self._current
        if run is not None:
            out.append(Refusal("busy", f"execution {run.id} is running"))
        if self._estop is not None:
            out.append(Refusal("estop", f"e-stop latched ({self._estop}); reset first"))
        draining = self.draining
        if draining is not None:
            out.append(Refusal("shutdown", f"the service is shutting down ({draining})"))
        if self._homing:
            out.append(Refusal("homing", "homing is under way"))
        elif self.homing_required:
            out.append(Refusal("homing", "position unknown after a crash; home first"))
        return out

    def _admissible(self) -> np.ndarray:
        """Refuse unless a plan may start now; the measured motor centres (3, 2), m."""
        refusals = self._refusals()
        if refusals:
            raise ExecutionRefusedError(tuple(refusals))
        try:
            st = self.driver.status()
        except HardwareError as exc:
            raise ExecutionRefusedError((Refusal("controller", str(exc)),)) from None
        if not st.homed:
            refusals.append(Refusal("homing", "controllers not homed"))
        if st.faults():
            latched = "; ".join(
                f"motor {i}: {', '.join(sorted(names))}" for i, names in st.faults().items()
            )
            refusals.append(Refusal("controller", f"faults latched ({latched}); reset first"))
        if refusals:
            raise ExecutionRefusedError(tuple(refusals))
        return st.positions

    def admit(self) -> Admission:
        """Step 1 of a start: refuse now if a plan cannot start; what to check it against.

        Raises
        ------
        ExecutionRefusedError
            Busy, e-stop latched, homing required or under way, faults.
        """
        positions = self._admissible()
        return Admission(positions.tolist(), self.config.rate_hz, self.config.safety)

    def launch(
        self, approved: Preflight, plan_id: str | None = None, info: dict[str, Any] | None = None
    ) -> ExecutionStatus:
        """Step 3 of a start: check again under the lock and start streaming.

        Parameters
        ----------
        approved : Preflight
            From :func:`approve` (possibly in another process).
        plan_id : str, optional
            The store's id of the plan, recorded with the execution.
        info : dict, optional
            Recorded with the execution (``duration`` of the plan, s, ...).

        Raises
        ------
        ExecutionRefusedError
            Nothing was sent; ``refusals`` say why.
        """
        with self._lock:
            measured = self._admissible()
            sc = self.config.safety
            tracks = [("plan", approved.track)]
            if approved.approach is not None:
                tracks.insert(0, ("approach", approved.approach))
            refusals = []
            if abs(approved.track.dt * self.config.rate_hz - 1.0) > 1e-9:
                refusals.append(
                    Refusal(
                        "rate",
                        f"set-points every {approved.track.dt * 1e3:.3f} ms; the stream "
                        f"runs at {self.config.rate_hz:g} Hz",
                    )
                )
            for what, tr in tracks:
                refusals += check_track(tr, self.robot, self.limits, sc.limit_tolerance, what)
            dist = np.linalg.norm(measured - tracks[0][1].positions[0], axis=1)
            if dist.max() > sc.start_tolerance:
                worst = int(np.argmax(dist))
                refusals.append(
                    Refusal(
                        "start_tolerance",
                        f"motor {worst} is {dist[worst] * 1e3:.2f} mm from where the motion "
                        f"starts (it moved since the plan was checked)",
                        0.0,
                        f"motor {worst}",
                        float(dist[worst]),
                        sc.start_tolerance,
                    )
                )
            if refusals:
                raise ExecutionRefusedError(tuple(refusals))
            eid = str(uuid.uuid4())  # the same form as plan ids
            self.recorder.begin(
                eid,
                plan_id,
                {
                    **(info or {}),
                    "rate_hz": self.config.rate_hz,
                    "mode": self.config.mode.value,
                    "approach": approved.approach is not None,
                    "approach_duration": (
                        None if approved.approach is None else approved.approach.duration
                    ),
                    "started_at": time.time(),
                },
            )
            run = ExecutionRun(
                eid,
                plan_id,
                approved,
                self.driver,
                self.robot,
                self.limits,
                self.config,
                self.recorder,
                run_live if self.config.mode is StreamMode.LIVE else run_buffered,
                cycle_hook=self.cycle_hook,
                on_done=self._finished,
                on_priority_refused=self._priority_warning,
            )
            self._current = run
            with self._history_lock:
                self._history[eid] = run
                while len(self._history) > HISTORY:
                    self._history.popitem(last=False)
            if self._estop is not None:  # pressed between the checks and now
                run.estop(self._estop)
            draining = self.draining
            if draining is not None:  # drained between the checks and now
                run.request_stop(_drain_stop(draining))
            run.start()
            return run.status()

    def start(self, plan: Plan, plan_id: str | None = None, approach: bool = False) -> str:
        """Check a plan and start streaming it (admit, approve, launch); the execution id.

        Parameters
        ----------
        plan : Plan
        plan_id : str, optional
            The store's id of the plan, recorded with the execution.
        approach : bool
            Allow an approach when the motors are beyond the start tolerance of
            the first set-point (refused otherwise): a certified plan from where
            they are to the plan's start (:mod:`hw_adapter.approach`).

        Raises
        ------
        ExecutionRefusedError
            Nothing was sent; ``refusals`` say why.
        """
        approved = approve(plan, self.robot, self.limits, self.admit(), approach)
        return self.launch(approved, plan_id, {"duration": plan.duration}).execution_id

    def _finished(self, run: ExecutionRun) -> None:
        with self._lock:
            if self._current is run:
                self._current = None
        if run.reason is EndReason.ESTOP:
            self._estop_controllers()  # again: one may have missed it while moving

    def _priority_warning(self, why: str) -> None:
        if not self._priority_refused:
            self._priority_refused = True
            log.warning(
                "no real-time priority for the execution loop (%s): default scheduling", why
            )

    # Following ----------------------------------------------------------------

    @property
    def estop_reason(self) -> str | None:
        """The e-stop latch's reason, or None when it is released."""
        return self._estop

    @property
    def homing(self) -> bool:
        """Homing is under way."""
        return self._homing

    @property
    def running(self) -> str | None:
        """Id of the execution in progress, or None."""
        run = self._current
        return None if run is None else run.id

    def _run(self, execution_id: str | None) -> ExecutionRun:
        with self._history_lock:
            if execution_id is None:
                run = self._current
                if run is None and self._history:
                    run = next(reversed(self._history.values()))
            else:
                run = self._history.get(execution_id)
        if run is None:
            raise UnknownExecutionError(execution_id)
        return run

    def status(self, execution_id: str | None = None) -> ExecutionStatus:
        """The status of an execution (the current or the last one by default).

        Raises
        ------
        UnknownExecutionError
        """
        return self._run(execution_id).status()

    def recent(self, limit: int = HISTORY) -> list[ExecutionStatus]:
        """Statuses of the latest ``limit`` executions kept in memory, oldest first."""
        with self._history_lock:
            runs = list(self._history.values())[-limit:]
        return [r.status() for r in runs]

    def wait(self, execution_id: str, timeout: float) -> ExecutionStatus:
        """Wait up to ``timeout`` s for an execution to end and be recorded; its status then.

        Raises
        ------
        UnknownExecutionError
        """
        run = self._run(execution_id)
        run.done.wait(timeout)
        return run.status()

    # Stopping -----------------------------------------------------------------

    def stop(self, execution_id: str | None = None) -> None:
        """Ask for a controlled stop of the running execution (returns at once).

        Stopping an execution that has ended does nothing.

        Raises
        ------
        UnknownExecutionError
            ``execution_id`` is not an execution of this manager.
        """
        run = self._current
        if execution_id is not None and (run is None or run.id != execution_id):
            self._run(execution_id)  # raises when unknown
            return
        if run is not None:
            run.request_stop(StopRequest(EndReason.STOP_REQUESTED, "stop requested"))

    def estop(self, reason: str = "operator", name_follows: bool = False) -> EStopOutcome:
        """E-stop: latch, send ESTOP to every controller at once, end any execution as e-stopped.

        Never refused and never waits for another command: the latch is set
        first, under a lock no other command holds while it waits. The
        controllers stop themselves (controlled) and latch their ESTOP fault;
        a stop already under way becomes an e-stop. ``name_follows``: the
        caller sends :meth:`name_estop` next (the service, once it read the
        request's reason); the execution this e-stop ends is recorded with
        that name (:meth:`ExecutionRun.estop
        <hw_adapter.execution.run.ExecutionRun.estop>`).
        """
        with self._estop_lock:
            already = self._estop is not None
            if not already:
                self._estop = reason
                self._estops_latched += 1
            latched = self._estop or reason
        run = self._current
        escalated = run.estop(reason, name_follows and not already) if run is not None else None
        if run is not None and run.estop_request is None:
            run = None  # it had ended (not yet cleared): this e-stop stopped no execution
        controllers = self._estop_controllers()
        log.warning(
            "e-stop (%s): execution %s, escalated %s, controllers %s",
            reason,
            None if run is None else run.id[:8],
            escalated,
            ", ".join(controllers),
        )
        return EStopOutcome(
            latched, already, None if run is None else run.id, escalated, controllers
        )

    def drain(self, holder: int, reason: str) -> str | None:
        """The service is shutting down: stop the running execution under control, refuse new ones.

        Returns at once (the stop goes on in the real-time loop). New
        executions, and homing, are refused (check ``"shutdown"``) until
        :meth:`release_drain` of every holder: the adapter's channel holds a
        drain for as long as the connection that asked for it stays open.

        Parameters
        ----------
        holder : int
            Who holds it (a connection of the channel).
        reason : str
            Why, for the refusals and the execution's record (``"SIGTERM"``).

        Returns
        -------
        str or None
            The execution it stopped, or None when none was running.
        """
        self._drains[holder] = reason  # first: a launch under way now sees it and stops
        run = self._current
        if run is None or run.done.is_set():
            return None
        run.request_stop(_drain_stop(reason))
        log.warning("drain (%s): stopping execution %s under control", reason, run.id[:8])
        return run.id

    def release_drain(self, holder: int) -> None:
        """End ``holder``'s drain (nothing when it holds none)."""
        if self._drains.pop(holder, None) is not None and not self._drains:
            log.info("drain released: executions are accepted again")

    @property
    def draining(self) -> str | None:
        """The reason of a drain held (the service is shutting down), or None."""
        reasons = tuple(self._drains.values())  # one C-level copy: safe beside a release
        return reasons[0] if reasons else None

    def name_estop(self, reason: str | None) -> str:
        """Give the latched e-stop its reason, when it arrives after the e-stop; the latch's reason.

        The service latches first and reads the request's body after; this
        records the reason the body gave (None: it gave none, and the
        execution's end is recorded without waiting any longer).
        """
        with self._estop_lock:
            if self._estop is not None and reason is not None:
                self._estop = reason
            latched = self._estop
        run = self._current
        if run is not None:
            run.name_estop(reason if latched is not None else None)
        return latched or ""

    def _estop_controllers(self) -> tuple[str, ...]:
        """ESTOP to the three at once (one slow controller delays no other); per motor."""

        def one(c: Controller) -> str:
            try:
                c.estop()
            except HardwareError as exc:
                return f"{type(exc).__name__}: {exc}"
            return "latched"

        return tuple(self._estops.map(one, self.driver.controllers))

    def reset(self) -> None:
        """Release the e-stop latch and clear controller faults; reconnect lost links first.

        When a controller's link was lost (a pulled cable, a drive that
        rebooted, a simulator that ended) or the last reconnect failed, the
        three are closed and connected again first, as at the adapter's start
        (no drive is enabled by it). Their position is unknown then: homing is
        required before the next execution.

        Raises
        ------
        ResetRefusedError
            A motion is still stopping, a fault cause persists, or an e-stop
            latched during the reset; the latch is not released.
        HardwareError
            A controller could not be asked, or not reconnected (the latch stays).
        """
        with self._lock:
            run = self._current
            if run is not None:
                raise ResetRefusedError((f"execution {run.id} still {run.state.value}",))
            with self._estop_lock:
                seen = self._estops_latched
            self._reconnect_lost_links()
            st = self.driver.status()
            active = st.active_faults()
            if active:
                raise ResetRefusedError(
                    tuple(f"motor {i}: {','.join(sorted(f))}" for i, f in active.items())
                )
            refused = self.driver.reset()
            if refused:
                raise ResetRefusedError(tuple(f"motor {i}: {r}" for i, r in refused.items()))
            with self._estop_lock:
                if self._estops_latched != seen:  # pressed meanwhile: it is not this reset's
                    raise ResetRefusedError(("an e-stop latched during the reset",))
                self._estop = None

    def _reconnect_lost_links(self) -> None:
        """Close and connect the three again when a link is lost or they are not connected.

        Raises
        ------
        HardwareError
            Connecting failed (they stay closed; the next reset tries again).
        """
        if self.driver.connected:
            lost = []
            for i, c in enumerate(self.driver.controllers):
                try:
                    c.check()
                except HardwareError as exc:
                    lost.append(f"motor {i}: {type(exc).__name__}: {exc}")
            if not lost:
                return
            why = "; ".join(lost)
        else:
            why = "not connected (the last reconnect failed)"
        self.homing_required = True  # a drive that rebooted, or moved unseen: position unknown
        log.warning("reset: %s: reconnecting the controllers (homing required)", why)
        self._reconnecting = True  # first: a status asked from now on does not wait for us
        try:
            with self._status_lock:  # one already asked ends first
                self.driver.close()
                self.driver.connect()
        finally:
            self._reconnecting = False
        log.info("reset: the controllers are connected again")

    def _status_unless_reconnecting(self) -> RobotStatus | None:
        """The driver's status, or None while a reset reconnects it (never waiting for that)."""
        while not self._reconnecting:
            if self._status_lock.acquire(timeout=0.05):  # held long only by a reconnect
                try:
                    return self.driver.status()
                finally:
                    self._status_lock.release()
        return None

    def home(self) -> None:
        """Home the three controllers, after checking every one of them; clears homing_required.

        Raises
        ------
        EStopLatchedError
        ExecutionRefusedError
            An execution is running.
        HomingRefusedError
            A controller has faults or is not idle: nothing moved.
        HardwareError
            A controller failed while homing.
        """
        with self._lock:
            if self._estop is not None:
                raise EStopLatchedError(self._estop)
            if self._current is not None:
                raise ExecutionRefusedError((Refusal("busy", "an execution is running"),))
            draining = self.draining
            if draining is not None:
                raise ExecutionRefusedError(
                    (Refusal("shutdown", f"the service is shutting down ({draining})"),)
                )
            st = self.driver.status()
            problems = []
            for i, report in enumerate(st.reports):
                faults = report.feedback.faults.names() | report.active_faults.names()
                state = report.feedback.state
                if faults:
                    problems.append(f"motor {i}: faults {','.join(sorted(faults))}; reset first")
                elif state not in (DriveState.DISABLED, DriveState.ENABLED):
                    problems.append(f"motor {i}: {state.value}, not idle")
            if problems:
                raise HomingRefusedError(tuple(problems))
            self._homing = True
            try:
                self.driver.home()
                self.driver.disable()
            finally:
                self._homing = False
            self.homing_required = False

    def simulate(self, motor: int, *args: str) -> tuple[str, ...]:
        """Relay a simulator-only ``SIM`` command (fault injection) to controller ``motor``.

        Raises
        ------
        CommandRejectedError
            The controller is not a simulator (or refuses the command).
        """
        c = self.driver.controllers[motor]
        if not isinstance(c, ProtocolController):
            raise CommandRejectedError(c.name, "SIM", "OP", "not a line-protocol controller")
        return ProtocolController.sim(c, *args)  # a real controller answers ERR

    def controller_status(self) -> ControllerSummary:
        """What ``GET /v1/controller`` shows."""
        running = self.running
        estop = self._estop
        try:
            st = self._status_unless_reconnecting()
            if st is None:
                raise TransportError("controllers", "reconnecting (a reset)")
        except HardwareError as exc:
            return ControllerSummary(
                False, False, self.homing_required, estop is not None, estop or "",
                (), {}, {}, [], running, self._homing, f"{type(exc).__name__}: {exc}",
            )  # fmt: skip
        return ControllerSummary(
            connected=True,
            homed=st.homed,
            homing_required=self.homing_required or not st.homed,
            estop_latched=estop is not None,
            estop_reason=estop or "",
            states=tuple(s.value for s in st.states),
            faults={i: sorted(f) for i, f in st.faults().items()},
            active_faults={i: sorted(f) for i, f in st.active_faults().items()},
            positions=st.positions.tolist(),
            running=running,
            homing=self._homing,
        )


def _drain_stop(reason: str) -> StopRequest:
    """The controlled stop a drain asks for."""
    return StopRequest(EndReason.SHUTDOWN, f"the service is shutting down ({reason})")
