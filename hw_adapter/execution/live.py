"""Live mode: one set-point per host cycle, applied by the controllers on arrival.

For controllers without a trajectory queue. The host is in the loop every
cycle: a host stall past the controllers' watchdog stops the motion (they stop
themselves; the host then sends nothing more). Stops the host commands are a
ruckig stopping profile from the last commanded state, streamed like the plan;
its last set-point is streamed on until every motor is at rest (or
``SafetyConfig.rest_timeout`` passed: then the motors still moving are named)
before they are disabled. A plan or approach whose motors did not settle at its
end within ``settle_timeout`` ends the same way (``end_tolerance``): its last
set-point streamed on until they are at rest.
A refused set-point is such a stop (``setpoint_refused``), begun the cycle after
the refusal arrived; a stop set-point refused hands the stop to the controllers.
"""

from __future__ import annotations

import functools
import time
from collections import deque
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from hw_adapter.controller import StreamMode
from hw_adapter.errors import HardwareError
from hw_adapter.execution.refusals import SentSetpoint
from hw_adapter.execution.supervision import (
    RestHold,
    StopRequest,
    host_stall,
    judge,
    live_reference,
    unsettled,
)
from hw_adapter.safety import SetpointTrack, stop_track
from hw_adapter.states import ExecutionState

if TYPE_CHECKING:
    from hw_adapter.execution.run import ExecutionRun

__all__ = ["run_live"]

SENT_KEPT = 16
"""Recent set-points kept to know which one a feedback answers."""

REFUSAL_WINDOW = 1024
"""Recent set-points kept to name the one a refusal answers (1 s at 1 kHz: far
beyond any reply's delay)."""


Commanded = tuple[np.ndarray, np.ndarray, np.ndarray]
"""The last commanded state: positions (3, 2) m, velocities m/s, accelerations m/s^2."""


def _begin_stop(
    run: ExecutionRun, request: StopRequest, cmd: Commanded, k0: int
) -> tuple[StopRequest, SetpointTrack, int, None]:
    """Begin the host's stop for ``request``, from the last commanded state ``cmd``.

    Returns the loop's new stop, segment (the stopping profile, at the period of
    the run's cycles), the cycle of the segment's entry 0 (``k0``) and the time
    its end was reached (none yet).
    """
    run.begin_stopping(request)
    p, v, a = cmd
    return request, stop_track(run.robot, run.limits, p, v, a, run.ticker.period), k0, None


def run_live(run: ExecutionRun) -> None:
    """Stream the approach (if any) and the plan, one set-point per cycle, until a verdict."""
    sc = run.cfg.safety
    driver = run.driver
    run.prepare(StreamMode.LIVE)
    seg: SetpointTrack = run.approach if run.approach is not None else run.track
    run.set_state(
        ExecutionState.APPROACHING if run.approach is not None else ExecutionState.RUNNING
    )
    seg_k0 = 0
    end_since: float | None = None
    stopping: StopRequest | None = None
    last_send: float | None = None
    sent: deque[tuple[float, np.ndarray]] = deque(maxlen=SENT_KEPT)
    log: deque[SentSetpoint] = deque(maxlen=REFUSAL_WINDOW)
    zero = np.zeros((3, 2))
    cmd: Commanded = (seg.positions[0], zero, zero)  # for a continuous stop
    t = run.ticker
    t.start()
    run.watch_from(t.t0)  # feedback counts from the first cycle, not from the preparation
    while True:
        k = t.wait()
        now = time.monotonic()
        estop = run.estop_request
        if estop is not None:  # the manager sent ESTOP to the controllers
            run.hand_over(estop, tell=False)
            return
        stall = host_stall(last_send, now, sc.watchdog)
        if stall is not None:  # their watchdogs are stopping them already
            run.hand_over(stall, tell=False)
            return
        refused = run.refusal(log)
        if stopping is not None and refused is not None:
            # A controller refusing the host's stop is not following it: their own stops.
            run.hand_over(stopping, why=f"during the stop, {refused.detail}")
            return
        request = None
        if stopping is None:
            request = run.take_request() or refused
            if request is None:
                try:
                    driver.check()  # a link found broken outranks what its last feedback showed
                except HardwareError as exc:
                    run.fail(exc)
                    return
                fb = driver.feedback()
                # Where the motors should have been when measured (judge places
                # the measurements on the host's clock, once, for a new feedback).
                ref = None if fb is None else functools.partial(live_reference, fb, sent)
                verdict = judge(fb, ref, now, sc, run.watch)
                run.watch = verdict.watch
                if verdict.tracking is not None:
                    run.tracked(verdict.tracking)
                request = verdict.stop
        if request is not None:  # its entry 0 is the state just sent
            stopping, seg, seg_k0, end_since = _begin_stop(run, request, cmd, k - 1)
        j = min(k - seg_k0, len(seg) - 1)
        at_end = k - seg_k0 >= len(seg) - 1
        pos = seg.positions[j]
        vel = zero if at_end else seg.velocities[j]
        force = zero if at_end or seg.forces is None else seg.forces[j]
        part = "approach" if seg is run.approach else "plan" if seg is run.track else "stop"
        sending = SentSetpoint((), t.deadline(k) - t.t0, float(seg.plan_t[j]), part)
        try:
            seqs = driver.send_live(pos, vel, force)
        except HardwareError as exc:
            rejected = None if stopping is not None else run.rejected(exc, sending)
            if rejected is None:
                run.fail(exc)
                return
            # Refused as it was sent (some controllers may have it): stop from the
            # state last sent to all, its entry 1 next cycle.
            stopping, seg, seg_k0, end_since = _begin_stop(run, rejected, cmd, k)
            continue
        sent_at = time.monotonic()
        stall = host_stall(last_send, sent_at, sc.watchdog)
        if stall is not None:  # held up while sending: the frames arrived that late
            run.hand_over(stall)  # their watchdogs may have fired; STOP those that did not
            return
        last_send = sent_at
        sent.append((last_send, pos))
        log.append(replace(sending, seqs=seqs))
        cmd = (pos, vel, zero if at_end else seg.accelerations[j])
        run.setpoint(t.deadline(k) - run.started_at, float(seg.plan_t[j]), pos)
        if seg is run.track:
            run.plan_index = j
        run.flush()
        if at_end:
            end_since = end_since if end_since is not None else now
            if stopping is None:
                if seg is run.approach and run.settled(pos, sc.start_tolerance):
                    run.set_state(ExecutionState.RUNNING)
                    seg, seg_k0, end_since = run.track, k + 1, None
                elif seg is run.track and run.settled(pos, sc.end_tolerance):
                    run.finish_at_last_setpoint(log)
                    return
                elif now - end_since > sc.settle_timeout:
                    # Not settled in time: the motion ends, its last set-point held
                    # (streamed on) until the motors are at rest, as after a stop.
                    stopping = unsettled(sc, approach=seg is run.approach)
                    run.begin_stopping(stopping)
                    end_since = now
            # Held (and streamed: no watchdog fires) until every motor is at
            # rest, then disabled; past the bound, disabled anyway and named.
            if stopping is not None and end_since is not None:
                hold = RestHold(end_since, sc.rest_timeout, f"holding the {part}'s last set-point")
                if run.end_at_rest(stopping, hold, now):
                    return
        if run.cycle_hook is not None:
            run.cycle_hook(k)
