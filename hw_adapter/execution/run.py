"""One execution: its real-time thread, its state, and the bookkeeping both loops share.

:class:`ExecutionRun` owns what one execution is (state, end reason, progress,
tracking error, timing) and the actions common to the live and buffered loops:
changing state, beginning a stop, handing the stop over to the controllers,
finishing. The loops themselves are :func:`~hw_adapter.execution.live.run_live`
and :func:`~hw_adapter.execution.buffered.run_buffered`.

Requests from other threads (:meth:`request_stop`, :meth:`estop`) only set a
field under a small lock; the loop acts on them at its next cycle. An e-stop
outranks everything: it is acted on even during a stop, and the execution
ends with reason ``estop`` whatever stop was under way.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from hw_adapter.controller import StreamMode
from hw_adapter.driver import RobotDriver
from hw_adapter.errors import CommandRejectedError, HardwareError
from hw_adapter.execution.config import ExecutionConfig
from hw_adapter.execution.heap import CollectorPause
from hw_adapter.execution.recording import Finish, Recording, RecordWriter
from hw_adapter.execution.refusals import SentSetpoint, find_sent, first_refusal, refusal_stop
from hw_adapter.execution.status import ExecutionStatus
from hw_adapter.execution.supervision import (
    FeedbackWatch,
    RestHold,
    StopRequest,
    Tracking,
    moving_motors,
    settled,
    stop_reason_for,
)
from hw_adapter.link import SETPOINT_OPS, SetpointRefusal
from hw_adapter.realtime import set_fifo
from hw_adapter.recorder import ExecutionEvent, ExecutionRecorder
from hw_adapter.safety import Preflight
from hw_adapter.states import TERMINAL, EndReason, ExecutionState, check_transition
from hw_adapter.streamer import Ticker
from planner.model.limits import Limits
from planner.robot import Robot

__all__ = ["ExecutionRun"]

log = logging.getLogger(__name__)

REST_POLL = 0.005
"""How often a hand-over waiting for rest asks the late controllers for feedback, s."""

ESTOP_NAME_WAIT = 2.0
"""Longest wait, once an e-stopped motion is over, for the e-stop's reason that was to
follow it (``estop(..., name_follows=True)``) before the end is recorded without it, s."""


class ExecutionRun:
    """One execution of an approved plan, from its own thread.

    Parameters
    ----------
    execution_id : str
    plan_id : str or None
    approved : Preflight
        The set-point tracks :func:`~hw_adapter.safety.preflight` approved.
    driver : RobotDriver
    robot : Robot
    limits : Limits
        Stops are computed within these.
    config : ExecutionConfig
    recorder : ExecutionRecorder
    loop : callable
        The real-time loop to run the execution with, called with the run:
        :func:`~hw_adapter.execution.live.run_live` or
        :func:`~hw_adapter.execution.buffered.run_buffered`.
    cycle_hook : callable, optional
        Test seam: called with the cycle index at the end of every cycle.
    on_done : callable, optional
        Called with the run once it has ended and its end is recorded.
    on_priority_refused : callable, optional
        Called with the reason when SCHED_FIFO cannot be had.
    """

    def __init__(
        self,
        execution_id: str,
        plan_id: str | None,
        approved: Preflight,
        driver: RobotDriver,
        robot: Robot,
        limits: Limits,
        config: ExecutionConfig,
        recorder: ExecutionRecorder,
        loop: Callable[[ExecutionRun], None],
        cycle_hook: Callable[[int], None] | None = None,
        on_done: Callable[[ExecutionRun], None] | None = None,
        on_priority_refused: Callable[[str], None] | None = None,
    ) -> None:
        self.id = execution_id
        self.plan_id = plan_id
        self.track = approved.track
        self.approach = approved.approach
        self.driver = driver
        self.robot = robot
        self.limits = limits
        self.cfg = config
        self.cycle_hook = cycle_hook
        self._loop = loop
        self.ticker = Ticker(self.track.dt)
        self.state = ExecutionState.PENDING
        self.reason: EndReason | None = None
        self.detail = ""
        self.plan_index = 0
        self.err = 0.0
        self.max_err = 0.0
        self.underruns = 0
        self.min_lookahead: float | None = None  # buffered: see ExecutionStatus
        self.started_at = 0.0
        self.watch = FeedbackWatch(0.0, 0.0)
        self.recording = Recording(config.record_interval)
        prio = config.realtime_priority
        self.writer = RecordWriter(
            recorder, execution_id, None if prio is None else max(1, prio - 1)
        )
        self.done = threading.Event()
        self._lock = threading.Lock()
        self._request: StopRequest | None = None
        self._taken: StopRequest | None = None
        self._estop: StopRequest | None = None
        self._estop_during = ""
        self._estop_named = threading.Event()
        self._estop_named.set()  # no name awaited
        self._collector = CollectorPause(config.pause_gc)
        self._final: ExecutionStatus | None = None
        self._on_done = on_done
        self._on_priority_refused = on_priority_refused
        self.thread = threading.Thread(target=self._main, name=f"exec-{execution_id[:8]}")

    # Requests from other threads ---------------------------------------------

    def request_stop(self, request: StopRequest) -> None:
        """Ask for a stop (the first request wins; an e-stop outranks it)."""
        with self._lock:
            if self._request is None and self._estop is None:
                self._request = request

    def estop(self, reason: str, name_follows: bool = False) -> str | None:
        """Turn whatever happens into an e-stop; the reason of the stop it escalates, if any.

        ``name_follows``: the e-stop's own reason comes after it (:meth:`name_estop`,
        the service reads it from the request once the latch is set); the end is
        recorded with it, waiting for it at most :data:`ESTOP_NAME_WAIT` once the
        motion is over.
        """
        with self._lock:
            if self.state in TERMINAL:
                return None
            if self._estop is not None:  # an e-stop already under way: nothing to escalate
                self._request = None
                return None
            # A stop asked for is one in progress, whether the loop has taken it
            # yet or not: pending, taken (until the loop begins it) or under way.
            stop = self._request or self._taken
            if stop is None and self.state is ExecutionState.STOPPING and self.reason is not None:
                stop = StopRequest(self.reason, self.detail)
            if self._estop is None:
                self._estop_during = ""
                if stop is not None:
                    self._estop_during = f" (during a stop for {stop.reason.value}: {stop.detail})"
                self._estop = StopRequest(EndReason.ESTOP, f"e-stop: {reason}{self._estop_during}")
                if name_follows:
                    self._estop_named.clear()
            self._request = None
            return None if stop is None else stop.reason.value

    def name_estop(self, reason: str | None) -> None:
        """The e-stop's reason, when it arrives after the e-stop itself (None: none came)."""
        try:
            self._name_estop(reason)
        finally:
            self._estop_named.set()

    def _name_estop(self, reason: str | None) -> None:
        with self._lock:
            if self._estop is None or reason is None:
                return
            old = self._estop.detail
            self._estop = StopRequest(EndReason.ESTOP, f"e-stop: {reason}{self._estop_during}")
            if self.reason is EndReason.ESTOP and self.detail.startswith(old):
                self.detail = self._estop.detail + self.detail[len(old) :]  # and any note
        self.event("estop", f"reason: {reason}")

    def take_request(self) -> StopRequest | None:
        """The pending stop request, once."""
        with self._lock:
            r, self._request = self._request, None
            if r is not None:
                self._taken = r  # until begin_stopping: what an e-stop now escalates
            return r

    @property
    def estop_request(self) -> StopRequest | None:
        """The e-stop, once one was pressed during this execution."""
        return self._estop

    # Bookkeeping --------------------------------------------------------------

    def now(self) -> float:
        """Seconds since the execution started."""
        return time.monotonic() - self.started_at

    def event(self, kind: str, detail: str, **data: Any) -> None:
        """Record an event (and log it)."""
        log.info("execution %s: %s %s", self.id[:8], kind, detail)
        self.writer.put(ExecutionEvent(self.now(), kind, detail, data))

    def set_state(self, new: ExecutionState) -> None:
        """Move to ``new`` (checked against the transition table) and record it."""
        check_transition(self.state, new)
        self.state = new
        self.event("state", new.value)

    def watch_from(self, t: float) -> None:
        """Judge feedback from host time ``t`` (s), when the streaming starts.

        Replies to the preparation are no evidence of life, and silence is
        counted from then.
        """
        self.watch = FeedbackWatch(t, t)

    def setpoint(self, t: float, plan_t: float, position: np.ndarray) -> None:
        """Record a set-point executed (due ``t`` s after the execution started)."""
        self.recording.setpoint(t, plan_t, position)

    def tracked(self, tracking: Tracking) -> None:
        """Record a new feedback sample and its tracking error."""
        self.err = tracking.error
        self.max_err = max(self.max_err, tracking.error)
        self.recording.feedback(tracking.at - self.started_at, tracking.positions, tracking.error)

    def flush(self, force: bool = False) -> None:
        """Hand the batched set-points and feedback to the writer when due."""
        for batch in self.recording.take(self.now(), force):
            self.writer.put(batch)

    def status(self) -> ExecutionStatus:
        """A snapshot for the API (made once, when the execution has ended and is recorded)."""
        if self._final is not None:
            return self._final
        n = len(self.track)
        status = ExecutionStatus(
            execution_id=self.id,
            plan_id=self.plan_id,
            state=self.state,
            reason=self.reason,
            detail=self.detail,
            progress=min(1.0, self.plan_index / max(1, n - 1)),
            plan_time=float(self.track.plan_t[min(self.plan_index, n - 1)]),
            duration=float(self.track.plan_t[-1]),
            tracking_error=self.err,
            max_tracking_error=self.max_err,
            timing=self.ticker.stats(),
            underruns=self.underruns,
            min_lookahead=self.min_lookahead,
            link=[s.to_dict() for s in self.driver.stats()],
            recorded=self.done.is_set(),
        )
        if status.recorded and status.finished:
            self._final = status
        return status

    # Stopping and ending -----------------------------------------------------

    def begin_stopping(self, request: StopRequest) -> None:
        """A stop begins: its reason becomes the execution's (an e-stop's always does)."""
        with self._lock:
            if self.reason is None or request.reason is EndReason.ESTOP:
                self.reason, self.detail = request.reason, request.detail
        self.event("stop", request.detail, reason=request.reason.value)
        if self.state in (ExecutionState.APPROACHING, ExecutionState.RUNNING):
            self.set_state(ExecutionState.STOPPING)
        with self._lock:
            self._taken = None  # STOPPING now says it

    def hand_over(self, request: StopRequest, why: str = "", tell: bool = True) -> None:
        """The controllers' own controlled stops end the motion; wait for them, disable, finish.

        For when the host cannot (or must not) stream a stop: a controller not
        answering, refusing, or stopping on its own; a host stall; an e-stop.
        A controller whose own stop is not done within
        ``SafetyConfig.stop_timeout`` is disabled only at rest, like after a
        host stop (:meth:`end_at_rest`): the host waits, polling, until its
        motor is below ``STILL``, at most ``SafetyConfig.rest_timeout`` more.

        Parameters
        ----------
        request : StopRequest
            Why.
        why : str
            Why the host does not stop the motion itself (recorded).
        tell : bool
            Command ``STOP`` (best effort). False when the controllers are
            stopping already (their watchdog, their e-stop).
        """
        if not (self.state is ExecutionState.STOPPING and self.reason is request.reason):
            self.begin_stopping(request)
        if why:
            self.event("stop", f"{why}; the controllers' own stop")
        if tell:
            self.driver.stop()
        late = self.wait_controllers_stopped()
        if not late:
            self.disable()
            self.finish(request.reason, request.detail)
            return
        sc = self.cfg.safety
        hold = RestHold(
            time.monotonic(),
            sc.rest_timeout,
            f"waiting {sc.stop_timeout:.2f} s for their own stops, then",
            late,
        )
        while not self.end_at_rest(request, hold, time.monotonic()):
            time.sleep(REST_POLL)
            for motor in late:  # a link broken meanwhile leaves its motor to the bound
                with contextlib.suppress(HardwareError):
                    self.driver.poll([motor])

    def refusal(self, sent: Iterable[SentSetpoint]) -> StopRequest | None:
        """The first set-point a controller refused since the last look, as a stop (recorded).

        Never waits: what the links kept (:meth:`RobotDriver.take_refusals`).

        Parameters
        ----------
        sent : iterable of SentSetpoint
            The set-points sent lately, to find the refused one by its frame.
        """
        first = first_refusal(self.driver.take_refusals())
        if first is None:
            return None
        motor, refusal = first
        return self._refused(motor, refusal, find_sent(sent, motor, refusal.seq))

    def rejected(self, exc: HardwareError, sending: SentSetpoint) -> StopRequest | None:
        """A set-point refused as it was sent (``exc`` raised by the send), as a stop (recorded).

        None when ``exc`` is not a controller refusing a set-point.
        """
        if not (isinstance(exc, CommandRejectedError) and exc.op in SETPOINT_OPS):
            return None
        motor = self.driver.motor_of(exc.controller)
        if motor is None:
            return None
        return self._refused(motor, SetpointRefusal.of(exc, time.monotonic()), sending)

    def _refused(
        self, motor: int, refusal: SetpointRefusal, setpoint: SentSetpoint | None
    ) -> StopRequest:
        stop = refusal_stop(motor, refusal, setpoint)
        where: dict[str, Any] = {"t": None, "plan_t": None, "part": None}
        if setpoint is not None:
            plan_t = setpoint.plan_t if np.isfinite(setpoint.plan_t) else None
            where = {"t": setpoint.t, "plan_t": plan_t, "part": setpoint.part}
        self.event(
            "refused",
            stop.detail,
            motor=motor,
            controller=refusal.controller,
            op=refusal.op,
            code=refusal.code,
            drive_detail=refusal.detail,
            seq=refusal.seq,
            arrived=refusal.at - self.started_at,
            **where,
        )
        return stop

    def fail(self, exc: HardwareError) -> None:
        """A command to the controllers failed: stop, with the reason the error's type names.

        The detail names the motor whose controller failed when the controller's
        own name does not (a TCP controller is named by its address).
        """
        detail = f"{type(exc).__name__}: {self._motor_named(exc)}{exc}"
        self.event("link", detail)
        self.hand_over(StopRequest(stop_reason_for(exc), detail))

    def _motor_named(self, exc: HardwareError) -> str:
        """``"motor i: "`` for the controller ``exc`` names, unless that name says it."""
        name = getattr(exc, "controller", "")
        for i, c in enumerate(self.driver.controllers):
            if name and name in getattr(c, "aliases", (c.name,)):
                return "" if name.startswith(f"motor{i}") else f"motor {i}: "
        return ""

    def wait_controllers_stopped(self) -> tuple[int, ...]:
        """Wait while a controller is still executing its own stop (bounded); the late ones.

        Returns the motors whose controller answered but had not ended its own
        stop within ``SafetyConfig.stop_timeout`` (recorded, with those that
        could not be asked).
        """
        sc = self.cfg.safety
        found = self.driver.wait_stopped(sc.stop_timeout)
        if found.unreachable:
            self.event("link", f"cannot confirm that motors {list(found.unreachable)} stopped")
        if found.late:
            self.event(
                "link",
                f"motors {list(found.late)} still stopping after {sc.stop_timeout:.2f} s",
            )
        return found.late

    def disable(self) -> None:
        """Disable the three (best effort: never raises)."""
        self.driver.disable(best_effort=True)

    def end_at_rest(self, request: StopRequest, hold: RestHold, now: float) -> bool:
        """End the motion stopped by ``request`` once ``hold`` is over; True when it ended.

        The one rule for a motion that ends other than completed: its drives
        are disabled only once every motor ``hold`` waits for is at rest by the
        latest feedback, or once it waited ``hold.bound`` s
        (``SafetyConfig.rest_timeout``); then an event ``not_at_rest`` names
        the motors still moving and their speeds, and the execution's detail
        says it. The caller keeps the motors held meanwhile (the last
        set-point streamed, or queued last; or the controllers' own stops).

        Parameters
        ----------
        request : StopRequest
            The stop that ends the motion (its reason and detail finish it).
        hold : RestHold
            Since when it waits, how long at most, for which motors.
        now : float
            Now, on the clock of ``hold.since``, s.
        """
        fb = self.driver.feedback()
        held = hold.over(fb, now)
        if held is None:
            return False
        moving = moving_motors(fb, hold.motors)
        if moving != ():
            what = (
                "no feedback"
                if moving is None
                else ", ".join(f"motor {i} at {v * 1e3:.1f} mm/s" for i, v in moving)
            )
            note = f"disabled not at rest after {hold.holding} {held * 1e3:.0f} ms: {what}"
            self.event(
                "not_at_rest",
                note,
                held=held,
                motors=None if moving is None else [i for i, _ in moving],
                speeds=None if moving is None else [v for _, v in moving],
            )
        else:
            note = ""
        self.disable()
        self.finish(request.reason, request.detail, note)
        return True

    def finish_at_last_setpoint(self, sent: Iterable[SentSetpoint]) -> None:
        """The motors settled at the plan's end: disable, and end ``completed``.

        Unless a controller refused a set-point on the way and its refusal
        arrived since the cycle's supervision: then the execution ends with
        that refusal (``setpoint_refused``), not as completed.
        """
        late = self.refusal(sent)
        self.disable()
        if late is not None:
            self.begin_stopping(late)
            self.finish(late.reason, late.detail)
        else:
            self.finish(EndReason.COMPLETED, "at the plan's last set-point")

    def settled(self, target: np.ndarray, tolerance: float) -> bool:
        """Every motor within ``tolerance`` (m) of ``target`` and at rest."""
        return settled(self.driver.feedback(), target, tolerance)

    def finish(self, reason: EndReason, detail: str, note: str = "") -> None:
        """End the execution (once) and record its end.

        The reason is the first stop's, or the e-stop's when one was pressed;
        a different reason found while stopping is appended to the detail, and
        so is ``note`` (how the motion ended, e.g. drives disabled not at rest).
        The execution is aborted if either reason aborts it.
        """
        if self.state in TERMINAL:
            return
        if self._estop is not None:  # as named now (its reason may come after it)
            self._estop_named.wait(ESTOP_NAME_WAIT)  # the motion is over: only the record waits
            reason, detail = EndReason.ESTOP, self._estop.detail
        first_reason = self.reason if self.reason is not None else reason
        if reason is EndReason.ESTOP:
            first_reason = reason
            self.detail = detail
        elif self.reason is None:
            self.detail = detail
        elif reason is not self.reason:
            self.detail = f"{self.detail}; then {reason.value}: {detail}"
        final = first_reason.terminal_state
        if reason.terminal_state is ExecutionState.ABORTED or (
            self.state is ExecutionState.PENDING and final is ExecutionState.STOPPED
        ):
            final = ExecutionState.ABORTED
        self.reason = first_reason
        if note:
            self.detail = f"{self.detail}; {note}" if self.detail else note
        if final is ExecutionState.COMPLETED:
            self.plan_index = len(self.track) - 1  # every set-point was executed
        self.flush(force=True)
        self.set_state(final)
        log.log(
            logging.WARNING if final is ExecutionState.ABORTED else logging.INFO,
            "execution %s %s: %s (%s)",
            self.id[:8],
            final.value,
            self.reason.value,
            self.detail,
        )
        summary = {
            "timing": self.ticker.stats().to_dict(),
            "max_tracking_error": self.max_err,
            "underruns": self.underruns,
            "min_lookahead": self.min_lookahead,
            "link": [s.to_dict() for s in self.driver.stats()],
        }
        self.writer.put(Finish(final, self.reason, self.detail, summary))

    # The thread -------------------------------------------------------------

    def start(self) -> None:
        """Collect and pause the collector (if configured); start the recorder and the loop."""
        self._collector.begin()
        self.started_at = time.monotonic()
        self.watch = FeedbackWatch(self.started_at, self.started_at)
        self.writer.start()
        self.thread.start()

    def prepare(self, mode: StreamMode) -> None:
        """Set the mode and the watchdog of the three, and enable them."""
        sc = self.cfg.safety
        watchdog = sc.watchdog if mode is StreamMode.LIVE else sc.buffered_watchdog
        self.driver.configure(mode, watchdog)
        self.driver.enable()
        self.driver.take_refusals()  # an earlier motion's are not this one's

    def _set_priority(self) -> None:
        refused = set_fifo(self.cfg.realtime_priority)
        if refused is not None and self._on_priority_refused is not None:
            self._on_priority_refused(refused)

    def _main(self) -> None:
        self._set_priority()
        try:
            if self._estop is not None:
                self.finish(EndReason.ESTOP, self._estop.detail)
            else:
                self._loop(self)
        except HardwareError as exc:  # e.g. configure or enable refused
            log.warning("execution %s: %s", self.id[:8], exc)
            self.fail(exc)
        except Exception as exc:
            log.exception("execution %s failed", self.id[:8])
            self.finish(EndReason.INTERNAL_ERROR, f"{type(exc).__name__}: {exc}")
            self.driver.stop()
        finally:
            if self.state not in TERMINAL:
                self.finish(EndReason.INTERNAL_ERROR, "loop ended without a verdict")
            self.flush(force=True)
            self.writer.close(timeout=5.0)
            self._collector.end()  # before the manager may start the next motion
            if self._on_done is not None:
                self._on_done(self)  # the manager lets go of it first ...
            self.done.set()  # ... so that an execution shown recorded is never the running one
