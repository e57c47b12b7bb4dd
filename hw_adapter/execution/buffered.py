"""Buffered mode: time-stamped set-points queued ahead, executed on the controllers' clocks.

The host keeps every controller's queue ``lookahead`` ahead of trajectory
time, so a host that stalls for less than that changes nothing in the motion.
An approach move, when asked, is queued before the plan.

A host stop cuts the queues just ahead of where the controllers are and
queues a ruckig stopping profile from the last queued state; once the
controllers executed it, its last set-point holds until every motor is at
rest (or ``SafetyConfig.rest_timeout`` passed: then the motors still moving
are named) before they are disabled. When that
cannot work, the controllers' own controlled stops (``STOP``) end the motion
instead: a controller not answering (the cut needs every answer), a cut
refused, a controller that faults or stops itself during the stop, the stop
not finished in time. A queue that runs dry (an underrun) is a stop the same
way, since what comes next would be a jump. A refused set-point is a host stop
(``setpoint_refused``), begun the cycle after the refusal arrived: the cut drops
it and everything after it; a stop record refused hands the stop to the controllers.
A plan whose motors did not settle at its end in time ends the same way
(``end_tolerance``): its last set-point holds until they are at rest.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from hw_adapter.controller import StreamMode
from hw_adapter.driver import RobotFeedback
from hw_adapter.errors import HardwareError
from hw_adapter.execution.refusals import SentSetpoint
from hw_adapter.execution.supervision import (
    RestHold,
    StopRequest,
    cut_index,
    host_stall,
    judge,
    reference_samples,
    underrun,
    unsettled,
)
from hw_adapter.protocol import DriveState
from hw_adapter.safety import SetpointTrack, feed_forward_of, stop_track
from hw_adapter.states import EndReason, ExecutionState

if TYPE_CHECKING:
    from hw_adapter.execution.run import ExecutionRun

__all__ = ["run_buffered"]

RESUMED_AFTER = 5
"""A cycle that comes more than this many periods after the last is a host stall."""

STOP_MARGIN = 0.5
"""Extra time, beyond its length and the settle timeout, a queued stop may take, s."""


def _arrived_since(fb: RobotFeedback, t: float) -> bool:
    """``fb.received.min() >= t``: every controller's feedback arrived at ``t`` or later."""
    return all(r >= t for r in fb.received.tolist())


def run_buffered(run: ExecutionRun) -> None:
    """Queue the approach (if any) and the plan ahead of the controllers until a verdict."""
    _BufferedLoop(run).execute()


class _BufferedLoop:
    """The state of one buffered execution between cycles."""

    def __init__(self, run: ExecutionRun) -> None:
        self.run = run
        self.dt = run.track.dt
        parts: list[SetpointTrack] = [run.track]
        if run.approach is not None:
            parts.insert(0, run.approach)
        self.approach_n = 0 if run.approach is None else len(run.approach)
        # Everything (to be) queued, in trajectory-time order: entry j is due at j * dt.
        self.positions = np.concatenate([p.positions for p in parts])
        self.velocities = np.concatenate([p.velocities for p in parts])
        self.accelerations = np.concatenate([p.accelerations for p in parts])
        self.forces = np.concatenate([feed_forward_of(p) for p in parts])
        self.plan_t = np.concatenate([p.plan_t for p in parts])
        self.ahead = max(1, round(run.cfg.lookahead / self.dt))
        self.sent = 0
        self.recorded = 0  # set-points recorded: those the controllers reached
        self.ended = False
        self.stopping: StopRequest | None = None
        self.stop_deadline = math.inf
        self.rest_since: float | None = None  # host trajectory time the wait for rest began
        self.last_j = [0, 0, 0]  # the sample each controller was last seen at
        self.underruns_before = 0
        self.t_run = 0.0
        self.last_send: float | None = None
        self.stop_from = math.inf  # entries from here on are the queued stop's
        self.log: list[SentSetpoint] = []  # entry j: what was sent as set-point j
        self.sending = self.setpoint(0)  # the set-point being sent

    @property
    def n(self) -> int:
        return len(self.plan_t)

    # Sending ----------------------------------------------------------------

    def setpoint(self, j: int, seqs: tuple[int, ...] = ()) -> SentSetpoint:
        """Entry ``j`` as a refusal would name it."""
        part = "approach" if j < self.approach_n else "stop" if j >= self.stop_from else "plan"
        return SentSetpoint(seqs, j * self.dt, float(self.plan_t[j]), part)

    def send_up_to(self, target: int) -> None:
        run = self.run
        while self.sent < target:
            j = self.sent
            self.sending = s = self.setpoint(j)
            seqs = run.driver.send_buffered(
                j * self.dt, self.positions[j], self.velocities[j], self.forces[j]
            )
            del self.log[j:]  # what a cut dropped was replaced
            self.log.append(SentSetpoint(seqs, s.t, s.plan_t, s.part))
            self.sent += 1
            self.last_send = time.monotonic()

    def record_executed(self, upto: int) -> None:
        """Record the set-points before ``upto`` that the controllers reached.

        A set-point is recorded once the controllers' trajectory time passed
        it, not when it was queued: what a cut dropped, or a hand-over left
        in the queues, was never executed and is never recorded (it was shown
        after an abort, and after a stop beside the stopping profile that
        replaced it, at the same due times).
        """
        while self.recorded < min(upto, self.sent):
            j = self.recorded
            due = self.t_run - self.run.started_at + j * self.dt
            self.run.setpoint(due, float(self.plan_t[j]), self.positions[j])
            self.recorded += 1

    def queue_stop(self, now: float) -> None:
        """Replace what is queued beyond the controllers by a stopping profile."""
        run = self.run
        j = self.sent - 1
        stop = stop_track(
            run.robot, run.limits, self.positions[j], self.velocities[j], self.accelerations[j],
            self.dt,
        )  # fmt: skip
        keep = slice(0, self.sent)
        self.positions = np.concatenate([self.positions[keep], stop.positions[1:]])
        self.velocities = np.concatenate([self.velocities[keep], stop.velocities[1:]])
        self.accelerations = np.concatenate([self.accelerations[keep], stop.accelerations[1:]])
        self.forces = np.concatenate([self.forces[keep], feed_forward_of(stop)[1:]])
        self.plan_t = np.concatenate([self.plan_t[keep], stop.plan_t[1:]])
        self.stop_from = self.sent
        self.ended = False
        sc = run.cfg.safety
        self.stop_deadline = now + (self.n - self.sent) * self.dt + sc.settle_timeout + STOP_MARGIN

    # Decisions --------------------------------------------------------------

    def supervise(self, fb: RobotFeedback | None, now: float, tau_host: float) -> bool:
        """Judge the feedback and take stop requests; True when the execution has ended."""
        run = self.run
        request = run.take_request()
        sc = run.cfg.safety
        ref = None
        if request is None and fb is not None:
            # Against what the controllers were given, not the whole plan
            # (buffered_reference of the entries sent, as rows of plain floats).
            seen = reference_samples(fb, self.sent, self.dt, self.last_j)
            p = self.positions
            ref = [p[seen[0], 0].tolist(), p[seen[1], 1].tolist(), p[seen[2], 2].tolist()]
            self.last_j = seen
        if request is None:
            request = run.refusal(self.log)
        if request is None:
            verdict = judge(
                fb, ref, now, sc, run.watch, stale_after=sc.buffered_watchdog,
                unread=run.driver.unread,
            )  # fmt: skip
            run.watch = verdict.watch
            if verdict.tracking is not None:
                run.tracked(verdict.tracking)
            request = verdict.stop
        if request is None:
            return False
        return self.begin_stop(request, now, tau_host)

    def begin_stop(self, request: StopRequest, now: float, tau_host: float) -> bool:
        """Cut the queues and queue a stop (or hand it over); True when the execution has ended."""
        run = self.run
        self.stopping = request
        run.begin_stopping(request)
        if request.reason is EndReason.FEEDBACK_LOST:
            run.hand_over(request, why="a controller does not answer (a cut needs every answer)")
            return True
        jc = cut_index(tau_host, run.driver.feedback(), self.dt)
        if jc < self.sent:
            try:
                run.driver.cut(jc * self.dt)
            except HardwareError as exc:
                run.hand_over(request, why=f"cut failed ({exc})")
                return True
            self.sent = jc
            self.recorded = min(self.recorded, jc)  # (the cut is ahead of every controller)
        self.queue_stop(now)
        return False

    def stop_failed(self, fb: RobotFeedback | None, now: float) -> bool:
        """During a queued stop: hand it to the controllers if it cannot finish; True then."""
        run = self.run
        assert self.stopping is not None
        sc = run.cfg.safety
        why = ""
        refused = run.refusal(self.log)
        if refused is not None:  # a controller refusing the queued stop is not following it
            why = f"during the stop, {refused.detail}"
        elif fb is not None and fb.age(now, since=run.watch.resumed_at) > sc.feedback_timeout:
            why = "no feedback during the stop"
        elif fb is not None and any(
            s in (DriveState.STOPPING, DriveState.FAULT, DriveState.DISABLED) for s in fb.states
        ):
            states = ", ".join(f"motor {i} {s.value}" for i, s in enumerate(fb.states))
            why = f"a controller left the queued stop ({states})"
        elif now > self.stop_deadline and self.rest_since is None:
            # (once done, the wait for rest has its own bound: verdict_at_end)
            why = "the queued stop did not finish in time"
        if not why:
            return False
        run.hand_over(self.stopping, why=why)
        return True

    def progress(self, fb: RobotFeedback) -> None:
        """Plan progress (and the end of the approach) from the controllers' trajectory times."""
        run = self.run
        traj_t = fb.traj_t.tolist()
        if not all(math.isfinite(t) for t in traj_t):
            return
        j = int(min(traj_t) / self.dt)
        self.record_executed(j + 1)
        if run.state is ExecutionState.APPROACHING and j >= self.approach_n:
            run.set_state(ExecutionState.RUNNING)
        n_plan = len(run.track)
        run.plan_index = min(max(j - self.approach_n, 0), n_plan - 1)

    def verdict_at_end(self, fb: RobotFeedback | None, tau_host: float) -> bool:
        """Everything queued was executed: completed, stopped, or not settled; True when ended."""
        run = self.run
        if not self.ended or fb is None or not _arrived_since(fb, self.t_run):
            return False
        if not all(s is DriveState.ENABLED for s in fb.states):
            return False
        self.record_executed(self.n)  # every controller executed its whole queue
        sc = run.cfg.safety
        if self.stopping is None:
            if run.settled(self.positions[-1], sc.end_tolerance):
                run.finish_at_last_setpoint(self.log)
                return True
            if tau_host <= (self.n - 1) * self.dt + sc.settle_timeout + run.cfg.lookahead:
                return False
            # Not settled in time: the motion ends, at rest, as after a stop.
            self.stopping = unsettled(sc)
            run.begin_stopping(self.stopping)
        # The queue is done (the plan's, or the stop's): its last set-point holds
        # until every motor is at rest, then they are disabled; past the bound,
        # anyway and named.
        if self.rest_since is None:
            self.rest_since = tau_host
        holding = f"holding the {self.setpoint(self.n - 1).part}'s last set-point"
        hold = RestHold(self.rest_since, sc.rest_timeout, holding)
        return run.end_at_rest(self.stopping, hold, tau_host)

    # The loop ---------------------------------------------------------------

    def execute(self) -> None:
        run = self.run
        driver = run.driver
        cfg = run.cfg
        watchdog = cfg.safety.buffered_watchdog
        run.prepare(StreamMode.BUFFERED)
        # The controllers count underruns over their life; this execution's are the rise.
        self.underruns_before = driver.status().underruns
        run.set_state(ExecutionState.APPROACHING if self.approach_n else ExecutionState.RUNNING)
        try:
            self.send_up_to(min(self.n, self.ahead))
            driver.barrier()  # every reply to the fill is in, refusals too
            refused = run.refusal(self.log)
            if refused is not None:  # a queue with a hole is never started
                run.hand_over(refused, why="refused before RUN: nothing moved")
                return
            self.t_run = time.monotonic()
            driver.run(cfg.start_delay)
        except HardwareError as exc:
            rejected = run.rejected(exc, self.sending)  # before RUN: nothing moves yet
            if rejected is None:
                run.fail(exc)
            else:
                run.hand_over(rejected)
            return
        self.t_run += cfg.start_delay
        run.watch_from(time.monotonic())  # feedback counts from RUN, not from the preparation
        t = run.ticker
        t.start()
        last_cycle = time.monotonic()
        while True:
            k = t.wait()
            now = time.monotonic()
            if now - last_cycle > RESUMED_AFTER * self.dt:
                run.watch = replace(run.watch, resumed_at=now)  # the host itself did not run
            last_cycle = now
            tau_host = now - self.t_run
            if self.sent < self.n:  # queue left ahead of the clock, before this cycle's sends
                left = (self.sent - 1) * self.dt - tau_host
                if run.min_lookahead is None or left < run.min_lookahead:
                    run.min_lookahead = left
            fb = driver.feedback()
            if fb is not None and _arrived_since(fb, run.started_at):
                run.underruns = fb.underruns - self.underruns_before
            estop = run.estop_request
            if estop is not None:  # the manager sent ESTOP to the controllers
                run.hand_over(estop, tell=False)
                return
            # Until END, set-points feed the controllers' watchdog: a host stall
            # past it has them stopping themselves already.
            stall = None if self.ended else host_stall(self.last_send, now, watchdog)
            if stall is not None:
                run.hand_over(stall, tell=False)
                return
            if self.stopping is None:
                dry = underrun(run.underruns, cfg.lookahead, run.min_lookahead)
                if dry is not None:
                    run.hand_over(dry, why="a queue ran dry")
                    return
            try:
                driver.check()  # a link found broken outranks what its last feedback showed
                if self.stopping is None:
                    if self.supervise(fb, now, tau_host):
                        return
                elif self.stop_failed(fb, now):
                    return
                target = min(self.n, int(tau_host / self.dt) + self.ahead + 1)
                if self.sent >= target:
                    driver.poll()  # nothing due: ask for feedback instead
                self.send_up_to(target)
                if self.sent == self.n and not self.ended:
                    driver.end()
                    self.ended = True
            except HardwareError as exc:
                rejected = None if self.stopping is not None else run.rejected(exc, self.sending)
                if rejected is None:
                    run.fail(exc)
                    return
                if self.begin_stop(rejected, now, tau_host):  # refused as it was sent
                    return
            fb = driver.feedback()
            if fb is not None and _arrived_since(fb, run.started_at):
                run.underruns = fb.underruns - self.underruns_before
                self.progress(fb)
            run.flush()
            if self.verdict_at_end(fb, tau_host):
                return
            if run.cycle_hook is not None:
                run.cycle_hook(k)
