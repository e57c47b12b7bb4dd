"""Supervision and recording of executions, without a clock: synthetic feedback, host times given.

Every decision the real-time loops take about feedback (lost, faulted, too far
from where it should be), about the host (stalled, fallen behind) and about
recording is a pure function; these tests feed it made-up feedback and times.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from hw_adapter.driver import RobotFeedback
from hw_adapter.errors import (
    AdapterBusyError,
    AdapterUnavailableError,
    CommandRejectedError,
    ControllerFaultError,
    EStopLatchedError,
    ExecutionRefusedError,
    HardwareError,
    HomingRefusedError,
    ProtocolError,
    Refusal,
    ReplyTimeoutError,
    ResetRefusedError,
    TransportError,
    UnknownExecutionError,
)
from hw_adapter.execution.recording import Finish, Recording, RecordWriter
from hw_adapter.execution.refusals import SentSetpoint, find_sent, first_refusal, refusal_stop
from hw_adapter.execution.supervision import (
    CLOCK_DRIFT,
    STILL,
    FeedbackWatch,
    RestHold,
    buffered_reference,
    clock_offsets,
    cut_index,
    drive_fault,
    host_stall,
    judge,
    live_reference,
    measured_at,
    moving_motors,
    settled,
    staleness,
    stop_reason_for,
    underrun,
    unsettled,
)
from hw_adapter.link import SetpointRefusal
from hw_adapter.protocol import DriveState, Fault
from hw_adapter.recorder import ExecutionEvent, FeedbackBatch, InMemoryRecorder, SetpointBatch
from hw_adapter.safety import SafetyConfig
from hw_adapter.states import EndReason, ExecutionState
from hw_adapter.streamer import LatenessHistogram
from planner.errors import PlanarRobotError

CFG = SafetyConfig(feedback_timeout=0.05, following_error_limit=0.01, following_error_window=0.02)
AT = np.array([[0.1, 0.0], [-0.05, 0.08], [-0.05, -0.08]])
START = 100.0  # host time the execution started, s


def feedback(
    received=(START + 0.01,) * 3,
    positions=AT,
    velocities=None,
    states=(DriveState.MOVING,) * 3,
    faults=(Fault.NONE,) * 3,
    traj_t=(np.nan,) * 3,
    underruns=0,
    measured=(np.nan,) * 3,
) -> RobotFeedback:
    return RobotFeedback(
        measured=np.asarray(measured, dtype=float),
        positions=np.asarray(positions, dtype=float),
        velocities=np.zeros((3, 2)) if velocities is None else np.asarray(velocities),
        received=np.asarray(received, dtype=float),
        traj_t=np.asarray(traj_t, dtype=float),
        states=tuple(states),
        faults=tuple(faults),
        underruns=underruns,
    )


def watch(**kw) -> FeedbackWatch:
    return FeedbackWatch(
        started_at=kw.pop("started_at", START), resumed_at=kw.pop("resumed_at", START), **kw
    )


# Feedback age -------------------------------------------------------------------


def test_no_feedback_is_tolerated_for_the_timeout_then_stops() -> None:
    assert judge(None, None, START + 0.049, CFG, watch()).stop is None
    v = judge(None, None, START + 0.051, CFG, watch())
    assert v.stop is not None and v.stop.reason is EndReason.FEEDBACK_LOST
    assert "since the start" in v.stop.detail


def test_feedback_from_before_the_start_is_no_evidence_of_life() -> None:
    old = feedback(received=(START - 1.0,) * 3)
    v = judge(old, AT, START + 0.06, CFG, watch())
    assert v.stop is not None and v.stop.reason is EndReason.FEEDBACK_LOST
    assert v.tracking is None


def test_feedback_age_is_that_of_the_oldest_controller() -> None:
    fb = feedback(received=(START + 0.10, START + 0.10, START + 0.02))
    v = judge(fb, AT, START + 0.08, CFG, watch())
    assert v.stop is not None and v.stop.reason is EndReason.FEEDBACK_LOST
    assert "60.0 ms" in v.stop.detail  # 0.08 - 0.02


def test_a_stall_of_the_host_itself_is_not_held_against_the_controllers() -> None:
    fb = feedback(received=(START + 0.01,) * 3)
    now = START + 0.30  # 290 ms since the last feedback ...
    assert judge(fb, AT, now, CFG, watch()).stop is not None
    # ... but the host only ran again 10 ms ago: nothing was sent, nothing came back.
    v = judge(fb, AT, now, CFG, watch(resumed_at=now - 0.01))
    assert v.stop is None


def _asked(values):
    """An ``unread`` callable that counts its calls."""
    calls = []

    def unread():
        calls.append(1)
        return values

    return unread, calls


def test_a_silence_whose_replies_wait_in_the_hosts_socket_is_the_hosts_own() -> None:
    """Motor 0's replies came and wait unread (its receive thread did not run): ridden
    through up to the bound, then stopped naming the motor, the wait and the bytes."""
    fb = feedback(received=(START + 0.01, START + 0.079, START + 0.079))
    unread, calls = _asked((5850, 0, 0))
    now = START + 0.08  # motor 0: 70 ms, past the 50 ms timeout; the others 1 ms
    assert judge(fb, AT, now, CFG, watch()).stop is not None  # without the probe: lost
    v = judge(fb, AT, now, CFG, watch(), stale_after=0.3, unread=unread)
    assert v.stop is None and len(calls) == 1
    late = START + 0.01 + 0.301
    fb = feedback(received=(START + 0.01, late - 0.001, late - 0.001))
    v = judge(fb, AT, late, CFG, watch(), stale_after=0.3, unread=unread)
    assert v.stop is not None and v.stop.reason is EndReason.FEEDBACK_LOST
    assert v.stop.detail.startswith("motor 0: its replies waited unread in the host for 301.0 ms")
    assert "(5850 bytes; bound 300 ms)" in v.stop.detail


def test_a_silent_motor_with_nothing_waiting_is_lost_whatever_the_others_wait() -> None:
    fb = feedback(received=(START + 0.01, START + 0.02, START + 0.079))
    now = START + 0.08
    # Named after the motor that did not answer, with how long; one whose replies only
    # waited is named beside it (a steal of one vCPU silences the simulator's threads on
    # it as well as the host's reader: docs/hw_adapter.md, "Measured under load").
    for waiting, detail in (
        (
            (5850, 0, 0),
            "no feedback for 60.0 ms (timeout 50 ms) from motor 1; motor 0's replies waited "
            "unread in the host for 70.0 ms (5850 bytes)",
        ),
        (
            (0, 120, 0),
            "no feedback for 70.0 ms (timeout 50 ms) from motor 0; motor 1's replies waited "
            "unread in the host for 60.0 ms (120 bytes)",
        ),
        ((0, 0, 0), "no feedback for 70.0 ms (timeout 50 ms) from motor 0"),
        ((0, 0, 7), "no feedback for 70.0 ms (timeout 50 ms) from motor 0"),  # 2 answers
    ):
        unread, _ = _asked(waiting)
        v = judge(fb, AT, now, CFG, watch(), stale_after=0.3, unread=unread)
        assert v.stop is not None and v.stop.reason is EndReason.FEEDBACK_LOST, waiting
        assert v.stop.detail == detail
    # Without the probe (live mode), the message it always had.
    v = judge(fb, AT, now, CFG, watch())
    assert v.stop is not None and v.stop.detail == "no feedback for 70.0 ms (timeout 50 ms)"
    unread, _ = _asked((5850, 120, 0))  # both silent motors' replies wait: the host's
    assert judge(fb, AT, now, CFG, watch(), stale_after=0.3, unread=unread).stop is None


def test_stalls_of_the_loop_do_not_restart_the_bound_of_unread_replies() -> None:
    """Motor 0's reader is held (its replies pile up unread) while the others answer,
    and the loop itself stalls every 200 ms (``resumed_at``, each time within the bound):
    the motion stops once motor 0's newest reply was read more than 300 ms ago. Before,
    each stall restarted the count and the motion went on without motor 0's feedback."""
    unread, _ = _asked((5850, 0, 0))
    last = START + 0.01  # motor 0's newest reply read
    w, stop_at = watch(), None
    for k in range(1, 1000):
        now = START + 0.01 + k * 1e-3
        resumed = START + 0.2 * ((now - START) // 0.2)  # a stall of the loop every 200 ms
        w = FeedbackWatch(started_at=START, resumed_at=resumed)
        fb = feedback(received=(last, now, now))
        v = judge(fb, AT, now, CFG, w, stale_after=0.3, unread=unread)
        if v.stop is not None:
            stop_at = now
            break
    assert stop_at is not None, "never stopped"
    assert 0.3 < stop_at - last <= 0.3 + 1.5e-3, stop_at - last
    assert v.stop.reason is EndReason.FEEDBACK_LOST
    assert v.stop.detail.startswith("motor 0: its replies waited unread in the host for 301.0 ms")


def test_a_late_last_frame_of_a_motor_whose_replies_wait_is_lost_not_stale() -> None:
    """A motor with a clock of its own: its last frame came 200 ms late, then its replies
    wait unread. Its knowledge passes the 300 ms bound 101 ms into the silence: a lost
    feedback (handed over to the controllers' own stops at once), not a stale one (a cut,
    whose answer from that motor would wait unread too)."""
    m = LiveMotion()
    v = judge(m.sample(START + 0.005), AT, START + 0.005, CFG, watch(), stale_after=0.3)
    t0 = START + 0.3
    late = m.sample(t0, lag=0.2)  # motor 0's frame of t0 measured 200 ms before
    unread, _ = _asked((5850, 0, 0))
    for k in range(1, 200):
        now = t0 + k * 1e-3
        fresh = m.sample(now)
        fb = feedback(
            received=(t0, now, now),
            positions=np.vstack([late.positions[:1], fresh.positions[1:]]),
            measured=(late.measured[0], fresh.measured[1], fresh.measured[2]),
        )
        v = judge(fb, fb.positions, now, CFG, v.watch, stale_after=0.3, unread=unread)
        if v.stop is not None:
            break
    assert v.stop is not None and v.stop.reason is EndReason.FEEDBACK_LOST, v.stop
    assert 0.100 < now - t0 <= 0.1015, (now - t0, v.stop.detail)
    assert "motor 0: newest measurement" in v.stop.detail
    assert "its replies waited unread in the host for 101.0 ms" in v.stop.detail


def test_a_host_queue_that_cannot_be_asked_is_the_controllers_silence() -> None:
    fb = feedback(received=(START + 0.01, START + 0.079, START + 0.079))

    def broken():
        raise OSError(9, "Bad file descriptor")

    v = judge(fb, AT, START + 0.08, CFG, watch(), stale_after=0.3, unread=broken)
    assert v.stop is not None and v.stop.reason is EndReason.FEEDBACK_LOST
    assert v.stop.detail.startswith("no feedback for 70.0 ms (timeout 50 ms) (the host's")
    assert "Bad file descriptor" in v.stop.detail


def test_the_hosts_socket_is_asked_only_past_the_timeout() -> None:
    fb = feedback(received=(START + 0.01,) * 3)
    unread, calls = _asked((0, 0, 0))
    assert judge(fb, AT, START + 0.05, CFG, watch(), stale_after=0.3, unread=unread).stop is None
    assert calls == []  # 40 ms: within the timeout, no system call per cycle
    # Live mode's bound is the timeout itself: a silence past it stops, waiting or not.
    unread, _ = _asked((99, 99, 99))
    v = judge(fb, AT, START + 0.061, CFG, watch(), unread=unread)
    assert v.stop is not None and "waited unread in the host for 51.0 ms" in v.stop.detail


# Drive states and faults --------------------------------------------------------


def test_a_controller_following_error_fault_is_a_following_error_stop() -> None:
    fb = feedback(
        states=(DriveState.MOVING, DriveState.STOPPING, DriveState.MOVING),
        faults=(Fault.NONE, Fault.FOLLOWING, Fault.NONE),
    )
    stop = judge(fb, AT, START + 0.02, CFG, watch()).stop
    assert stop is not None and stop.reason is EndReason.FOLLOWING_ERROR
    assert stop.detail.startswith("motor 1:") and "FOLLOWING" in stop.detail


@pytest.mark.parametrize(
    ("state", "fault"),
    [
        (DriveState.STOPPING, Fault.NONE),
        (DriveState.FAULT, Fault.WATCHDOG),
        (DriveState.MOVING, Fault.ESTOP),
    ],
)
def test_a_controller_stopping_or_faulted_is_a_controller_fault(state, fault) -> None:
    fb = feedback(
        states=(DriveState.MOVING, DriveState.MOVING, state), faults=(Fault.NONE, Fault.NONE, fault)
    )
    stop = drive_fault(fb)
    assert stop is not None and stop.reason is EndReason.CONTROLLER_FAULT
    assert stop.detail.startswith("motor 2:") and state.value in stop.detail


def test_healthy_drives_are_no_fault() -> None:
    assert drive_fault(feedback()) is None


# Following error ------------------------------------------------------------------


def test_following_error_beyond_the_limit_stops_only_after_the_window() -> None:
    ref = AT.copy()
    off = AT.copy()
    off[2] += [0.0, 0.012]  # 12 mm off on motor 2
    w = watch()
    t = START + 0.010
    v = judge(feedback(received=(t,) * 3, positions=off), ref, t, CFG, w)
    assert v.stop is None and v.tracking is not None
    assert v.tracking.error == pytest.approx(0.012) and v.tracking.motor == 2
    assert v.watch.over_since == t
    t2 = t + 0.019  # still inside the 20 ms window
    v = judge(feedback(received=(t2,) * 3, positions=off), ref, t2, CFG, v.watch)
    assert v.stop is None
    t3 = t + 0.021
    v = judge(feedback(received=(t3,) * 3, positions=off), ref, t3, CFG, v.watch)
    assert v.stop is not None and v.stop.reason is EndReason.FOLLOWING_ERROR
    assert "motor 2" in v.stop.detail and "12.00 mm" in v.stop.detail


def test_following_error_back_within_the_limit_restarts_the_window() -> None:
    off = AT + np.array([[0.011, 0.0], [0.0, 0.0], [0.0, 0.0]])
    t = START + 0.01
    v = judge(feedback(received=(t,) * 3, positions=off), AT, t, CFG, watch())
    v = judge(feedback(received=(t + 0.01,) * 3, positions=AT), AT, t + 0.01, CFG, v.watch)
    assert v.watch.over_since is None
    v = judge(feedback(received=(t + 0.025,) * 3, positions=off), AT, t + 0.025, CFG, v.watch)
    assert v.stop is None  # the window counts from 25 ms, not from 10 ms


def test_the_same_feedback_is_judged_once() -> None:
    fb = feedback()
    v = judge(fb, AT, START + 0.02, CFG, watch())
    assert v.tracking is not None
    again = judge(fb, AT, START + 0.03, CFG, v.watch)
    assert again.tracking is None and again.stop is None


# Stale feedback ----------------------------------------------------------------------

DRIVE_CLOCK = -5000.0
"""The controllers' clocks read host time plus this, s (their own epoch)."""

SPEED = np.array([0.3, 0.0])
"""Every motor's velocity in the motion of these tests, m/s."""


class LiveMotion:
    """A live motion at :data:`SPEED` from :data:`AT`, one set-point per ms from START.

    ``sample(t, lag, error)`` is the feedback arriving at host time ``t`` that
    measured the motors ``lag`` s before a prompt frame would have (on the
    controllers' clocks, whose frames take 2 ms to come), each motor ``error``
    (m, along x) behind the set-point sent then.
    """

    def __init__(self) -> None:
        self.sent = [(START + k * 1e-3, self.at(START + k * 1e-3)) for k in range(400)]

    @staticmethod
    def at(t: float) -> np.ndarray:
        return AT + SPEED * (t - START)

    def sample(self, t: float, lag: float = 0.0, error: float = 0.0) -> RobotFeedback:
        measured = t - 0.002 - lag
        positions = self.at(t - lag) - np.array([error, 0.0])  # the set-point then, less error
        return feedback(
            received=(t,) * 3, positions=positions, measured=(measured + DRIVE_CLOCK,) * 3
        )

    def judge(self, fb: RobotFeedback, w: FeedbackWatch):
        """As the live loop judges: the reference a function of the measurement times."""
        sent = [(at, p) for at, p in self.sent if at <= fb.received.max()]
        return judge(fb, lambda at: live_reference(fb, sent, at), float(fb.received.max()), CFG, w)


def test_a_reference_function_is_asked_once_per_new_feedback_at_the_measured_times() -> None:
    m = LiveMotion()
    asked: list[np.ndarray] = []

    def reference(at: np.ndarray) -> np.ndarray:
        asked.append(at)
        return live_reference(fb, m.sent, at)

    fb = m.sample(START + 0.005)
    v = judge(fb, reference, START + 0.005, CFG, watch())  # prompt: sets the offsets
    fb = m.sample(START + 0.05, lag=0.01)
    v = judge(fb, reference, START + 0.05, CFG, v.watch)
    assert v.stop is None and v.tracking is not None and v.tracking.error < 1e-9
    expected = fb.received - staleness(fb, np.asarray(v.watch.offsets))
    np.testing.assert_allclose(asked[-1], expected, atol=1e-12)
    np.testing.assert_allclose(asked[-1], START + 0.04, atol=1e-9)  # measured 10 ms late
    assert len(asked) == 2
    judge(fb, reference, START + 0.051, CFG, v.watch)  # the same feedback: judged already
    assert len(asked) == 2


def test_stale_feedback_is_feedback_stale_not_a_following_error() -> None:
    """The drives answer from 120 ms ago (a simulator whose clock was held up).

    Their positions are 36 mm behind the set-point the host sent last, exactly
    where it sent them 120 ms before: no following error, and the host cannot
    supervise the motion now. Before, it stopped with a 36 mm following error.
    """
    m = LiveMotion()
    v = m.judge(m.sample(START + 0.005), watch())  # prompt: the clocks' offset
    assert v.stop is None and v.tracking is not None and v.tracking.error < 1e-6
    v = m.judge(m.sample(START + 0.2, lag=0.12), v.watch)
    assert v.stop is not None and v.stop.reason is EndReason.FEEDBACK_STALE, v.stop
    assert "motor 0" in v.stop.detail and "120.0 ms of it on its way" in v.stop.detail


def test_buffered_mode_acts_on_old_knowledge_up_to_its_watchdog() -> None:
    """Buffered, the reference is the trajectory time each controller reports, which a
    late frame does not change: 120 ms late is judged, 310 ms stops (watchdog 300 ms)."""
    m = LiveMotion()
    v = judge(m.sample(START + 0.005), AT, START + 0.005, CFG, watch(), stale_after=0.3)
    late = m.sample(START + 0.2, lag=0.12)
    v = judge(late, late.positions, START + 0.2, CFG, v.watch, stale_after=0.3)
    assert v.stop is None and v.tracking is not None
    later = m.sample(START + 0.5, lag=0.31)
    v = judge(later, later.positions, START + 0.5, CFG, v.watch, stale_after=0.3)
    assert v.stop is not None and v.stop.reason is EndReason.FEEDBACK_STALE
    assert "(bound 300 ms)" in v.stop.detail


def test_one_stale_frame_among_prompt_ones_changes_nothing() -> None:
    """A frame held up 120 ms, then prompt ones: the host knows the present all along."""
    m = LiveMotion()
    v = m.judge(m.sample(START + 0.005), watch())
    for k in range(60):
        lag = 0.12 if k == 30 else 0.0
        v = m.judge(m.sample(START + 0.15 + k * 1e-3, lag=lag), v.watch)
        assert v.stop is None, (k, v.stop)
        assert v.tracking is not None and v.tracking.error < 1e-6


def test_late_feedback_within_the_timeout_is_judged_against_the_setpoint_of_its_time() -> None:
    """40 ms late (under the 50 ms timeout): 12 mm behind the last set-point, on time
    for its own: no stop, no tracking error. Before, a 12 mm following error."""
    m = LiveMotion()
    v = m.judge(m.sample(START + 0.005), watch())
    for k in range(40):
        v = m.judge(m.sample(START + 0.1 + k * 1e-3, lag=0.04), v.watch)
        assert v.stop is None, v.stop
        assert v.tracking is not None and v.tracking.error < 1e-6
    late = m.sample(START + 0.15, lag=0.04)
    arrival = live_reference(late, m.sent[:151])  # what the host compared it with before
    assert np.linalg.norm(arrival - late.positions, axis=1).max() > 0.01


@pytest.mark.parametrize("lag", [0.0, 0.04])
def test_a_real_following_error_still_stops_fresh_or_late(lag: float) -> None:
    """12 mm behind the set-point of its own time: stopped after the window, as before."""
    m = LiveMotion()
    v = m.judge(m.sample(START + 0.005), watch())
    stops = []
    for k in range(30):
        v = m.judge(m.sample(START + 0.1 + k * 1e-3, lag=lag, error=0.012), v.watch)
        stops.append(v.stop)
    assert stops[19] is None  # inside the 20 ms window
    stop = next(s for s in stops if s is not None)
    assert stop.reason is EndReason.FOLLOWING_ERROR and "12.00 mm" in stop.detail


def test_a_silent_controller_is_feedback_lost_not_stale() -> None:
    """Motor 2 stops answering: its newest measurement ages with its newest frame."""
    m = LiveMotion()
    v = m.judge(m.sample(START + 0.005), watch())
    last = m.sample(START + 0.1)
    v = m.judge(last, v.watch)
    reasons = []
    for k in range(1, 80):
        t = START + 0.1 + k * 1e-3
        fb = m.sample(t)
        fb = feedback(
            received=(t, t, last.received[2]),
            positions=np.vstack([fb.positions[:2], last.positions[2:]]),
            measured=(fb.measured[0], fb.measured[1], last.measured[2]),
        )
        v = m.judge(fb, v.watch)
        reasons.append(v.stop and v.stop.reason)
    assert EndReason.FEEDBACK_STALE not in reasons
    assert EndReason.FEEDBACK_LOST in reasons


def test_a_controller_without_a_clock_is_judged_on_arrival() -> None:
    m = LiveMotion()
    fb = m.sample(START + 0.05, lag=0.12)
    fb = feedback(received=fb.received, positions=fb.positions)  # measured: NaN
    w = watch()
    offsets = clock_offsets(fb, w)
    assert np.isnan(offsets).all() and staleness(fb, offsets).max() == 0.0
    np.testing.assert_array_equal(measured_at(fb, offsets), fb.received)


def test_the_clock_offset_follows_a_drifting_clock_and_the_fastest_frame() -> None:
    w = watch()
    rate = 0.5 * CLOCK_DRIFT  # the controller's clock runs slow by 50 ppm
    rng = np.random.default_rng(3)
    worst = 0.0
    for k in range(2000):  # 100 s, a frame every 50 ms, 0-3 ms on its way
        t = START + 0.05 * k
        delay = float(rng.uniform(0.0, 0.003))
        measured = (t - delay - START) * (1 - rate) + DRIVE_CLOCK
        fb = feedback(received=(t,) * 3, measured=(measured,) * 3)
        offsets = clock_offsets(fb, w)
        worst = max(worst, float(staleness(fb, offsets).max()))
        w = FeedbackWatch(START, START, offsets=tuple(offsets), offsets_at=tuple(fb.received))
    assert worst < 0.004  # the link's own spread, not the drift (5 ms by the end)
    step = feedback(received=(t + 0.05,) * 3, measured=(measured + 0.05 - 0.1,) * 3)
    assert staleness(step, clock_offsets(step, w)).max() == pytest.approx(0.1, abs=0.004)


# References -------------------------------------------------------------------------


def test_live_reference_is_the_last_setpoint_sent_before_each_reply() -> None:
    sent = [(START + k * 0.001, AT + k * 1e-3) for k in range(5)]
    fb = feedback(received=(START + 0.0025, START + 0.0040, START - 1.0))
    ref = live_reference(fb, sent)
    np.testing.assert_allclose(ref[0], AT[0] + 2e-3)
    np.testing.assert_allclose(ref[1], AT[1] + 4e-3)
    np.testing.assert_allclose(ref[2], fb.positions[2])  # older than all kept: its own


def test_buffered_reference_follows_each_controllers_trajectory_time() -> None:
    dt = 0.001
    queued = np.stack([AT + k * 1e-4 for k in range(100)])
    fb = feedback(traj_t=(0.0101, 0.0499, np.nan))
    ref, last = buffered_reference(fb, queued, dt, np.array([0, 0, 7]))
    np.testing.assert_allclose(ref[0], queued[10, 0])
    np.testing.assert_allclose(ref[1], queued[50, 1])
    np.testing.assert_allclose(ref[2], queued[7, 2])  # no time: where it was last
    assert list(last) == [10, 50, 7]
    past = feedback(traj_t=(5.0, 5.0, 5.0))
    ref, last = buffered_reference(past, queued, dt, last)
    assert list(last) == [99, 99, 99]


# Host, queues, stops -------------------------------------------------------------------


def test_host_stall_is_judged_against_the_watchdog() -> None:
    assert host_stall(None, START, 0.02) is None
    assert host_stall(START, START + 0.019, 0.02) is None
    stall = host_stall(START, START + 0.0215, 0.02)
    assert stall is not None and stall.reason is EndReason.HOST_STALL
    assert "21.5 ms" in stall.detail and "watchdog 20 ms" in stall.detail


def test_an_underrun_is_a_host_stall_naming_the_lookahead() -> None:
    assert underrun(0, 0.3) is None
    dry = underrun(2, 0.3)
    assert dry is not None and dry.reason is EndReason.HOST_STALL
    assert "2 controller queue(s)" in dry.detail and "300 ms" in dry.detail
    assert "the host fell more than the look-ahead" in dry.detail
    assert "host fell" in underrun(1, 0.3, 0.0).detail  # type: ignore[union-attr]


def test_an_underrun_with_set_points_queued_on_the_host_does_not_blame_the_host() -> None:
    """The walkthrough's "the host fell behind" with 315 of 350 ms still queued."""
    dry = underrun(1, 0.35, 0.315)
    assert dry is not None and dry.reason is EndReason.HOST_STALL
    assert "host fell" not in dry.detail
    assert "at least 315 ms of 350 ms queued ahead" in dry.detail


def test_a_cut_lands_just_ahead_of_the_furthest_controller() -> None:
    dt = 0.001
    assert cut_index(0.1, None, dt) == 110
    ahead = feedback(traj_t=(0.1, 0.2, 0.15))
    assert cut_index(0.1, ahead, dt) == 210
    partial = feedback(traj_t=(0.1, np.nan, 0.3))
    assert cut_index(0.1, partial, dt) == 110  # not every controller reports: the host's time
    # Before trajectory time 0 (the start delay): the first set-point stays.
    assert cut_index(-0.01, None, dt) == 1


def test_settled_needs_position_and_rest() -> None:
    assert not settled(None, AT, 1.0)
    assert settled(feedback(), AT + 5e-4, 1e-3)
    assert not settled(feedback(), AT + 2e-3, 1e-3)
    assert not settled(feedback(velocities=np.full((3, 2), 0.02)), AT, 1e-3)


def test_moving_motors_names_each_motor_at_or_above_still_by_its_faster_axis() -> None:
    assert moving_motors(None) is None  # no feedback: nothing is known to be at rest
    assert moving_motors(feedback()) == ()
    v = np.zeros((3, 2))
    v[0, 1] = -0.999 * STILL  # just below: at rest
    v[1, 0], v[1, 1] = 0.004, -0.3  # the faster axis counts, whatever its sign
    v[2, 0] = STILL  # at the threshold: not at rest (settled needs below it)
    assert moving_motors(feedback(velocities=v)) == ((1, 0.3), (2, STILL))
    assert not settled(feedback(velocities=v), AT, np.inf)


def test_moving_motors_looks_only_at_the_motors_asked() -> None:
    v = np.zeros((3, 2))
    v[0, 0], v[2, 1] = 0.5, 0.2
    assert moving_motors(feedback(velocities=v), (1, 2)) == ((2, 0.2),)
    assert moving_motors(feedback(velocities=v), (1,)) == ()
    assert moving_motors(None, (1,)) is None


def test_a_rest_hold_is_over_at_rest_or_at_its_bound_whichever_first() -> None:
    hold = RestHold(since=10.0, bound=0.5)
    v = np.zeros((3, 2))
    v[1, 0] = 2 * STILL
    moving = feedback(velocities=v)
    assert hold.over(moving, 10.2) is None  # motor 1 moves, 0.2 s of 0.5
    assert hold.over(None, 10.2) is None  # no feedback: not known at rest
    assert hold.over(feedback(), 10.2) == pytest.approx(0.2)  # at rest: over now
    assert hold.over(moving, 10.5) == pytest.approx(0.5)  # the bound: over anyway
    assert hold.over(None, 10.6) == pytest.approx(0.6)
    # Waiting only for motors 0 and 2 (motor 1's drive is off): motor 1 does not count.
    assert RestHold(10.0, 0.5, motors=(0, 2)).over(moving, 10.0) == 0.0


def test_a_plan_or_approach_not_settled_ends_end_tolerance_naming_the_bound() -> None:
    sc = SafetyConfig(end_tolerance=0.001, start_tolerance=0.002, settle_timeout=0.25)
    plan = unsettled(sc)
    assert plan.reason is EndReason.END_TOLERANCE
    assert plan.detail == "not within 1.00 mm of the last set-point after 0.25 s"
    approach = unsettled(sc, approach=True)
    assert approach.reason is EndReason.END_TOLERANCE
    assert approach.detail == (
        "approach not within 2.00 mm of the plan's first set-point after 0.25 s"
    )


# Refused set-points --------------------------------------------------------------------


def refusal(motor: int, seq: int | None, at: float, op: str = "LSP") -> SetpointRefusal:
    return SetpointRefusal(f"motor{motor}", op, "JUMP", f"x 0.05 m (motor {motor})", seq, at)


def test_the_first_refusal_to_arrive_is_the_one_named() -> None:
    assert first_refusal((None, None, None)) is None
    late, early = refusal(0, 7, START + 0.003), refusal(2, 9, START + 0.001)
    assert first_refusal((late, None, early)) == (2, early)
    tie = refusal(1, 8, START + 0.001)
    assert first_refusal((late, tie, early)) == (1, tie)  # the lower motor on a tie


def test_a_refusal_names_the_setpoint_its_frame_carried() -> None:
    sent = [SentSetpoint((10 + k, 20 + k, 30 + k), k * 1e-3, k * 1e-3, "plan") for k in range(5)]
    assert find_sent(sent, 1, 23) is sent[3]
    assert find_sent(sent, 0, 23) is None  # motor 0's frame 23 was never sent
    assert find_sent(sent, 2, None) is None  # refused before it was sent: not among these
    again = SentSetpoint((12, 99, 99), 0.5, float("nan"), "stop")  # seq 12 wrapped around
    assert find_sent([*sent, again], 0, 12) is again  # the newest


@pytest.mark.parametrize(
    ("setpoint", "seq", "when"),
    [
        (
            SentSetpoint((1, 2, 3), 0.4625, 0.4125, "plan"),
            2,
            "at plan t = 0.4125 s (trajectory t = 0.4625 s, frame 2)",
        ),
        (
            SentSetpoint((1, 2, 3), 0.0125, float("nan"), "approach"),
            2,
            "of the approach at trajectory t = 0.0125 s (frame 2)",
        ),
        (
            SentSetpoint((1, 2, 3), 0.9, float("nan"), "stop"),
            2,
            "of the stop at trajectory t = 0.9000 s (frame 2)",
        ),
        (None, 2, "(frame 2, no longer known)"),
        (
            SentSetpoint((), 0.25, 0.25, "plan"),
            None,
            "at plan t = 0.2500 s (trajectory t = 0.2500 s, refused before it was sent)",
        ),
    ],
)
def test_a_refused_setpoint_stops_naming_controller_command_code_and_time(
    setpoint, seq, when
) -> None:
    stop = refusal_stop(1, refusal(1, seq, START, op="SP"), setpoint)
    assert stop.reason is EndReason.SETPOINT_REFUSED
    assert stop.detail == (
        f"motor 1: controller motor1 refused set-point SP {when}: JUMP x 0.05 m (motor 1)"
    )
    assert EndReason.SETPOINT_REFUSED.terminal_state is ExecutionState.ABORTED


def test_a_synchronous_rejection_is_the_same_refusal() -> None:
    exc = CommandRejectedError("motor2", "SP", "ORDER", "expected t = 0.1 s")
    r = SetpointRefusal.of(exc, START)
    assert (r.controller, r.op, r.code, r.detail, r.seq, r.at) == (
        "motor2", "SP", "ORDER", "expected t = 0.1 s", None, START,
    )  # fmt: skip


# Errors ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("exc", "reason"),
    [
        (TransportError("motor0", "closed"), EndReason.LINK_LOST),
        (ReplyTimeoutError("motor1", "END", 7, 0.25), EndReason.LINK_LOST),
        (ProtocolError(b"garbage", "bad checksum"), EndReason.LINK_LOST),
        (CommandRejectedError("motor2", "RUN", "STATE", "FAULT"), EndReason.CONTROLLER_FAULT),
        (CommandRejectedError("motor2", "SP", "ORDER", "t"), EndReason.SETPOINT_REFUSED),
        (CommandRejectedError("motor0", "LSP", "ARG", "x"), EndReason.SETPOINT_REFUSED),
        (ControllerFaultError("motor0", frozenset({"FOLLOWING"})), EndReason.CONTROLLER_FAULT),
    ],
)
def test_stop_reasons_are_named_after_the_error_type(exc, reason) -> None:
    assert stop_reason_for(exc) is reason


def test_hardware_errors_are_not_planning_errors() -> None:
    assert not issubclass(HardwareError, PlanarRobotError)
    assert issubclass(UnknownExecutionError, LookupError)


@pytest.mark.parametrize(
    "exc",
    [
        TransportError("motor0", "closed"),
        ReplyTimeoutError("motor1", "END", 7, 0.25),
        ProtocolError(b"garbage", "bad checksum"),
        CommandRejectedError("motor2", "RUN", "STATE", "FAULT"),
        ControllerFaultError("motor0", frozenset({"FOLLOWING"})),
        ExecutionRefusedError((Refusal("busy", "running", motor_axis="motor 1 x"),)),
        EStopLatchedError("operator"),
        ResetRefusedError(("motor 1: ESTOP_INPUT",)),
        HomingRefusedError(("motor 1: faults ESTOP; reset first",)),
        UnknownExecutionError("abc"),
        AdapterUnavailableError("/run/a.sock", "cannot connect"),
        AdapterBusyError(4),
    ],
)
def test_every_hardware_error_crosses_a_process_boundary_with_its_fields(exc) -> None:
    back = pickle.loads(pickle.dumps(exc))
    assert type(back) is type(exc)
    assert str(back) == str(exc)
    assert vars(back) == vars(exc)
    assert back.controller == exc.controller


# Recording ----------------------------------------------------------------------------


def test_recording_hands_over_batches_at_most_every_interval() -> None:
    rec = Recording(interval=0.05)
    rec.setpoint(0.000, 0.0, AT)
    rec.feedback(0.001, AT, 1e-4)
    first = rec.take(0.0)
    assert [type(b) for b in first] == [SetpointBatch, FeedbackBatch]
    rec.setpoint(0.001, 0.001, AT)
    assert rec.take(0.03) == []  # not due yet
    assert rec.take(0.03, force=True)[0].t.tolist() == [0.001]
    assert rec.take(1.0, force=True) == []  # nothing new


def test_the_writer_dispatches_each_message_type_in_order() -> None:
    store = InMemoryRecorder()
    store.begin("e1", "p1", {})
    w = RecordWriter(store, "e1")
    w.start()
    batch = SetpointBatch(np.array([0.0, 0.001]), np.array([0.0, 0.001]), np.stack([AT, AT]))
    w.put(batch)
    w.put(FeedbackBatch(np.array([0.001]), AT[None], np.array([2e-4])))
    w.put(ExecutionEvent(0.002, "state", "running"))
    w.put(Finish(ExecutionState.COMPLETED, EndReason.COMPLETED, "done", {"underruns": 0}))
    w.close(timeout=5.0)
    r = store.executions["e1"]
    assert r.setpoints == [batch] and len(r.feedback) == 1
    assert [e.detail for e in r.events] == ["running"]
    assert r.state is ExecutionState.COMPLETED and r.summary == {"underruns": 0}
    assert w.finished.is_set()


def test_a_failing_store_does_not_stop_the_writer() -> None:
    class Broken(InMemoryRecorder):
        def record_event(self, execution_id, event):
            raise OSError("disk full")

    store = Broken()
    store.begin("e1", None, {})
    w = RecordWriter(store, "e1")
    w.start()
    w.put(ExecutionEvent(0.0, "state", "running"))
    w.put(Finish(ExecutionState.ABORTED, EndReason.ESTOP, "e-stop", {}))
    w.close(timeout=5.0)
    assert store.executions["e1"].reason is EndReason.ESTOP and w.finished.is_set()


# Timing statistics ---------------------------------------------------------------------


def test_lateness_percentiles_match_numpy_within_the_bin_width() -> None:
    rng = np.random.default_rng(7)
    late = np.concatenate([rng.exponential(60e-6, 50_000), rng.uniform(1e-3, 30e-3, 500)])
    h = LatenessHistogram()
    for x in late:
        h.add(float(x))
    for q in (0.5, 0.99):
        exact = float(np.quantile(late, q, method="inverted_cdf"))
        got = h.quantile(q)
        assert exact <= got <= max(exact + 1e-6, exact * 1.02) + 1e-12, (q, exact, got)
    assert h.max == late.max() and h.n == len(late)
    assert LatenessHistogram().quantile(0.5) == 0.0


# How an execution ends ------------------------------------------------------------------


class _QuietDriver:
    """Just enough of a RobotDriver for an ExecutionRun that never starts its thread."""

    def stats(self):
        return []

    def feedback(self):
        return None


def _run():
    from hw_adapter.execution.config import ExecutionConfig
    from hw_adapter.execution.run import ExecutionRun
    from hw_adapter.safety import Preflight, SetpointTrack

    n = 5
    track = SetpointTrack(
        0.001, np.arange(n) * 0.001, np.stack([AT] * n), np.zeros((n, 3, 2)), np.zeros((n, 3, 2))
    )
    return ExecutionRun(
        "e1", None, Preflight(track, None), _QuietDriver(), None, None,
        ExecutionConfig(), InMemoryRecorder(), lambda run: None,
    )  # fmt: skip


def test_a_stop_that_fails_midway_is_aborted_and_says_both() -> None:
    from hw_adapter.execution.supervision import StopRequest

    run = _run()
    run.set_state(ExecutionState.RUNNING)
    run.begin_stopping(StopRequest(EndReason.STOP_REQUESTED, "stop requested"))
    run.finish(EndReason.LINK_LOST, "motor1: closed")
    assert run.state is ExecutionState.ABORTED and run.reason is EndReason.STOP_REQUESTED
    assert run.detail == "stop requested; then link_lost: motor1: closed"


def test_an_estop_during_a_controlled_stop_ends_it_as_an_estop() -> None:
    from hw_adapter.execution.supervision import StopRequest

    run = _run()
    run.set_state(ExecutionState.RUNNING)
    run.begin_stopping(StopRequest(EndReason.STOP_REQUESTED, "stop requested"))
    assert run.estop("operator") == "stop_requested"
    assert run.estop_request is not None
    run.finish(EndReason.STOP_REQUESTED, "stop requested")
    assert run.state is ExecutionState.ABORTED and run.reason is EndReason.ESTOP
    assert "during a stop for stop_requested" in run.detail


def test_an_estop_between_the_loop_taking_a_stop_and_beginning_it_escalates_it() -> None:
    from hw_adapter.execution.supervision import StopRequest

    run = _run()
    run.set_state(ExecutionState.RUNNING)
    run.request_stop(StopRequest(EndReason.STOP_REQUESTED, "stop requested"))
    taken = run.take_request()  # the loop has it; its next step begins the stop
    assert run.estop("operator") == "stop_requested"
    assert taken is not None
    run.begin_stopping(taken)
    run.finish(EndReason.STOP_REQUESTED, "stop requested")
    assert run.state is ExecutionState.ABORTED and run.reason is EndReason.ESTOP
    assert run.detail == "e-stop: operator (during a stop for stop_requested: stop requested)"


def test_an_estop_outranks_a_pending_request_and_a_completion() -> None:
    from hw_adapter.execution.supervision import StopRequest

    run = _run()
    run.set_state(ExecutionState.RUNNING)
    run.request_stop(StopRequest(EndReason.STOP_REQUESTED, "stop requested"))
    assert run.estop("panel") == "stop_requested"
    assert run.take_request() is None
    run.request_stop(StopRequest(EndReason.SHUTDOWN, "bye"))  # ignored: e-stopped
    assert run.take_request() is None
    run.finish(EndReason.COMPLETED, "at the last set-point")
    assert run.reason is EndReason.ESTOP and run.state is ExecutionState.ABORTED
    assert run.estop("again") is None  # ended: nothing to escalate


def test_a_stop_before_the_motion_began_is_an_abort() -> None:
    run = _run()
    run.finish(EndReason.STOP_REQUESTED, "stop requested")
    assert run.state is ExecutionState.ABORTED


def test_an_estop_named_after_it_latched_keeps_what_it_escalated() -> None:
    from hw_adapter.execution.supervision import StopRequest

    run = _run()
    run.set_state(ExecutionState.RUNNING)
    run.begin_stopping(StopRequest(EndReason.FOLLOWING_ERROR, "motor 1: 12 mm"))
    run.estop("operator")
    run.name_estop("light curtain")
    run.finish(EndReason.FOLLOWING_ERROR, "motor 1: 12 mm")
    assert run.reason is EndReason.ESTOP
    assert run.detail == "e-stop: light curtain (during a stop for following_error: motor 1: 12 mm)"


def test_the_end_of_an_estop_whose_name_follows_is_recorded_with_the_name(monkeypatch) -> None:
    """The service latches first and reads the reason after; a motion over before the
    reason came waits for it (here up to 60 s: the name decides, not the clock)."""
    import threading

    import hw_adapter.execution.run as run_module

    monkeypatch.setattr(run_module, "ESTOP_NAME_WAIT", 60.0)
    run = _run()
    run.set_state(ExecutionState.RUNNING)
    run.estop("operator", name_follows=True)
    ended = threading.Thread(target=run.finish, args=(EndReason.ESTOP, "e-stop: operator"))
    ended.start()  # the controllers stopped: the end waits for the name
    run.name_estop("door opened")
    ended.join(60.0)
    assert not ended.is_alive()
    assert run.reason is EndReason.ESTOP and run.detail == "e-stop: door opened"


@pytest.mark.parametrize("follows", [False, True], ids=["no-name-follows", "none-came"])
def test_an_estop_without_a_name_to_come_is_recorded_at_once(monkeypatch, follows) -> None:
    """No name announced: no wait. Announced, and the body had none (None): no more wait."""
    import hw_adapter.execution.run as run_module

    monkeypatch.setattr(run_module, "ESTOP_NAME_WAIT", 60.0)
    run = _run()
    run.set_state(ExecutionState.RUNNING)
    run.estop("operator", name_follows=follows)
    if follows:
        run.name_estop(None)
    run.finish(EndReason.ESTOP, "e-stop: operator")  # would hang 60 s if it waited
    assert run.detail == "e-stop: operator"


def test_a_failed_link_names_its_motor_not_only_its_address() -> None:
    """A TCP controller's transport error names ``tcp://host:port``; the stop's detail
    says which motor that is (a CANopen controller's own name, ``motor1``, says it)."""
    from types import SimpleNamespace

    from hw_adapter.controller import ProtocolController
    from hw_adapter.errors import TransportError
    from hw_adapter.execution.run import ExecutionRun

    class _Named:
        def __init__(self, name: str) -> None:
            self.name = name

    controllers = [
        ProtocolController(_Named(f"tcp://10.0.0.{i}:4001"), f"motor{i}")  # type: ignore[arg-type]
        for i in range(3)
    ]
    run = SimpleNamespace(driver=SimpleNamespace(controllers=controllers))
    named = ExecutionRun._motor_named
    assert named(run, TransportError("tcp://10.0.0.2:4001", "closed")) == "motor 2: "  # type: ignore[arg-type]
    assert named(run, TransportError("motor1", "closed")) == ""  # type: ignore[arg-type]
    assert named(run, TransportError("", "closed")) == ""  # type: ignore[arg-type]


# The plain-float arithmetic against numpy's formulation ---------------------------

SPECIAL = (0.0, -0.0, np.nan, np.inf, -np.inf, 1e-3, 2e-3)


def _draw(rng: np.random.Generator, n: int, scale: float = 1e-2) -> np.ndarray:
    """``n`` values: a quarter special (NaN, inf, signed zeros, ties), the rest random."""
    out = rng.uniform(-scale, scale, n)
    special = rng.random(n) < 0.25
    out[special] = rng.choice(SPECIAL, int(special.sum()))
    return out


def _bits(a: np.ndarray) -> bytes:
    """The values' bits: the sign of zero counts; every NaN is one (a NaN's sign is no value)."""
    a = np.array(a, dtype=float)
    a[np.isnan(a)] = np.nan
    return a.tobytes()


def test_the_placement_of_measurements_is_numpys_to_the_bit() -> None:
    """clock_offsets, staleness and measured_at (plain floats, one motor at a time) give
    exactly what the numpy expressions they stand for give, NaN, inf and -0.0 included."""
    rng = np.random.default_rng(7)
    for _ in range(3000):
        received = START + rng.choice([0.0, 1e-3, 0.01], 3) + _draw(rng, 3, 1e-3)
        with np.errstate(invalid="ignore"):
            measured = received - _draw(rng, 3)
        w = watch(offsets=tuple(_draw(rng, 3)), offsets_at=tuple(START + _draw(rng, 3, 0.1)))
        fb = feedback(received=received, measured=measured)
        prev, prev_at = np.asarray(w.offsets), np.asarray(w.offsets_at)
        with np.errstate(invalid="ignore"):
            seen = received - measured
            grown = prev + CLOCK_DRIFT * np.maximum(received - prev_at, 0.0)
            expected = np.where(np.isnan(prev), seen, np.fmin(grown, seen))
            offsets = clock_offsets(fb, w)
            assert _bits(offsets) == _bits(expected)
            stale = np.clip(np.nan_to_num(received - measured - offsets, nan=0.0), 0.0, None)
        assert _bits(staleness(fb, offsets)) == _bits(stale)
        assert _bits(measured_at(fb, offsets)) == _bits(received - stale)


def test_the_buffered_reference_is_numpys_indexing() -> None:
    rng = np.random.default_rng(8)
    dt = 1e-3
    for _ in range(2000):
        positions = rng.uniform(-0.1, 0.1, (int(rng.integers(1, 40)), 3, 2))
        tau = rng.choice([np.nan, np.inf, -0.004, 0.0105, 0.0115, 0.012, 1.0], 3)
        last = rng.integers(0, len(positions), 3)
        fb = feedback(traj_t=tau)
        with np.errstate(invalid="ignore", over="ignore"):
            k = np.clip(np.round(np.nan_to_num(tau) / dt), 0, len(positions) - 1)
        seen = np.where(np.isfinite(tau), k, last).astype(int)
        ref, got = buffered_reference(fb, positions, dt, last)
        assert got.tolist() == seen.tolist()
        assert _bits(ref) == _bits(positions[seen, np.arange(3)])


def test_the_tracking_error_is_numpys_norm_and_argmax() -> None:
    """judge's following error (plain floats) is ``np.linalg.norm(..., axis=1)`` and its
    ``argmax`` (the first largest; the first NaN), to the bit."""
    rng = np.random.default_rng(9)
    for _ in range(3000):
        positions = AT + _draw(rng, 6).reshape(3, 2)
        reference = AT + _draw(rng, 6).reshape(3, 2)
        if rng.random() < 0.2:  # ties
            positions[1] = positions[0] - AT[0] + AT[1]
            reference[1] = reference[0] - AT[0] + AT[1]
        v = judge(feedback(positions=positions), reference, START + 0.011, CFG, watch())
        with np.errstate(invalid="ignore"):
            dist = np.linalg.norm(positions - reference, axis=1)
        motor = int(np.argmax(dist))
        assert v.tracking is not None
        assert v.tracking.motor == motor
        assert _bits(np.array([v.tracking.error])) == _bits(dist[motor : motor + 1])
