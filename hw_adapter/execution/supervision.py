"""Supervision of a running execution: decisions as pure functions of their inputs.

Nothing here reads a clock, sleeps, or talks to a controller. Each function
takes the feedback, host times (s, ``time.monotonic`` scale) and thresholds,
and returns a decision; what must be remembered from one cycle to the next
is a frozen :class:`FeedbackWatch` handed back, updated. The real-time loops
(:mod:`~hw_adapter.execution.live`, :mod:`~hw_adapter.execution.buffered`)
call these once per cycle; the tests call them with synthetic feedback.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hw_adapter.driver import RobotFeedback
from hw_adapter.errors import (
    CommandRejectedError,
    ControllerFaultError,
    HardwareError,
    ProtocolError,
    ReplyTimeoutError,
    TransportError,
)
from hw_adapter.link import SETPOINT_OPS
from hw_adapter.protocol import DriveState, Fault
from hw_adapter.safety import SafetyConfig
from hw_adapter.states import EndReason

__all__ = [
    "CLOCK_DRIFT",
    "MOTORS",
    "STILL",
    "FeedbackWatch",
    "RestHold",
    "StopRequest",
    "Tracking",
    "Verdict",
    "buffered_reference",
    "clock_offsets",
    "cut_index",
    "drive_fault",
    "host_stall",
    "judge",
    "live_reference",
    "measured_at",
    "moving_motors",
    "reference_samples",
    "settled",
    "silence_stop",
    "staleness",
    "stop_reason_for",
    "underrun",
    "unsettled",
]

STILL = 0.01
"""Speed below which a motor counts as at rest, m/s."""

MOTORS = (0, 1, 2)
"""The robot's motors, by index."""

CUT_MARGIN = 0.01
"""Buffered stops cut the queues this far beyond where the controllers are, s."""

CLOCK_DRIFT = 1e-4
"""Largest rate a controller's clock may drift from the host's, s/s (100 ppm:
twice a quartz crystal's usual tolerance); see :func:`clock_offsets`."""

_UNKNOWN = (float("nan"),) * 3


@dataclass(frozen=True)
class StopRequest:
    """Why a motion must stop.

    Attributes
    ----------
    reason : EndReason
    detail : str
        What happened, with the values.
    """

    reason: EndReason
    detail: str


@dataclass(frozen=True)
class FeedbackWatch:
    """What feedback supervision remembers from one cycle to the next.

    Attributes
    ----------
    started_at : float
        Host time the execution started, s: feedback received before it is
        not evidence that the controllers are alive.
    resumed_at : float
        Host time the loop last ran again after a stall of its own, s:
        silence while the host did not run is not the controllers' fault.
    last_at : float or None
        Arrival time of the newest feedback already judged, s.
    over_since : float or None
        Since when the following error has been beyond the limit, s.
    offsets, offsets_at : tuple of 3 float
        Each controller's clock offset (host time minus controller time of a
        measurement that came at once, s; NaN until known, or for a controller
        without a clock of its own) and the host time it was last updated, s
        (see :func:`clock_offsets`).
    measured_until : tuple of 3 float
        Host time of each controller's newest measurement seen, s (NaN until
        one is seen; its arrival time for a controller without a clock).
    """

    started_at: float
    resumed_at: float
    last_at: float | None = None
    over_since: float | None = None
    offsets: tuple[float, ...] = _UNKNOWN
    offsets_at: tuple[float, ...] = _UNKNOWN
    measured_until: tuple[float, ...] = _UNKNOWN


@dataclass(frozen=True, eq=False)
class Tracking:
    """A new feedback sample, compared with where the motors should be.

    Attributes
    ----------
    at : float
        Host time the newest of the three replies arrived, s.
    positions : ndarray, shape (3, 2)
        Measured motor centres, m.
    error : float
        Largest distance of a measured motor centre from its reference, m.
    motor : int
        The motor with that distance.
    """

    at: float
    positions: np.ndarray
    error: float
    motor: int


@dataclass(frozen=True, eq=False)
class Verdict:
    """What :func:`judge` decided.

    Attributes
    ----------
    stop : StopRequest or None
        Stop now, and why.
    tracking : Tracking or None
        The new feedback sample (None when no new feedback came).
    watch : FeedbackWatch
        What to remember for the next cycle.
    """

    stop: StopRequest | None
    tracking: Tracking | None
    watch: FeedbackWatch


def stop_reason_for(exc: HardwareError) -> EndReason:
    """The end reason of a motion stopped by ``exc``, named after the error's type.

    A broken or silent link, or a garbled frame, is ``link_lost``; a
    controller refusing a set-point (``LSP``, ``SP``) is ``setpoint_refused``;
    one refusing another command or reporting faults is ``controller_fault``.
    """
    if isinstance(exc, TransportError | ReplyTimeoutError | ProtocolError):
        return EndReason.LINK_LOST
    if isinstance(exc, CommandRejectedError) and exc.op in SETPOINT_OPS:
        return EndReason.SETPOINT_REFUSED
    if isinstance(exc, CommandRejectedError | ControllerFaultError):
        return EndReason.CONTROLLER_FAULT
    return EndReason.CONTROLLER_FAULT


def drive_fault(fb: RobotFeedback) -> StopRequest | None:
    """A controller reporting faults, or stopping on its own: the first such motor."""
    for i in range(3):
        if fb.faults[i] or fb.states[i] in (DriveState.STOPPING, DriveState.FAULT):
            names = ",".join(sorted(fb.faults[i].names()))
            if fb.faults[i] & Fault.FOLLOWING:
                return StopRequest(
                    EndReason.FOLLOWING_ERROR,
                    f"motor {i}: the controller's following-error limit "
                    f"({fb.states[i].value}, faults {names})",
                )
            return StopRequest(
                EndReason.CONTROLLER_FAULT, f"motor {i}: {fb.states[i].value} faults {names}"
            )
    return None


def silence_stop(
    received: Sequence[float],
    now: float,
    resumed_at: float,
    timeout: float,
    bound: float,
    unread: Callable[[], Sequence[int]] | None = None,
) -> StopRequest | None:
    """The stop for motors silent past ``timeout``, or None when the silence is the host's own.

    A motor is silent when its newest reply arrived more than ``timeout`` ago
    (counted from ``resumed_at`` when the host's loop itself did not run).
    Its silence is the host's own when bytes of its replies wait unread in the
    host's receive queue: they came, and the host's receive thread did not run
    to read them (on a shared machine, a vCPU the hypervisor held with that
    thread on it, while the loop ran on the other; docs/hw_adapter.md,
    "Measured under load"). That is ridden through while no silent motor's
    newest reply was read more than ``bound`` ago: counted from the reply
    itself, never from ``resumed_at``, so stalls of the loop cannot restart
    it. Past it, when any silent motor has nothing waiting, or when the host's
    receive queues cannot be asked (``unread`` raises), the motion stops
    (``feedback_lost``).

    Parameters
    ----------
    received : sequence of 3 float
        Host arrival time of each motor's newest feedback, s.
    now, resumed_at : float
        Host time, and when the loop last ran again after a stall of its own, s.
    timeout : float
        ``SafetyConfig.feedback_timeout``, s.
    bound : float
        Longest silence of the host's own ridden through, s (the oldest
        knowledge acted on: :func:`judge`'s ``stale_after``).
    unread : callable, optional
        Each motor's bytes waiting unread (asked here only, once); None: every
        silence is the controllers'.

    Returns
    -------
    StopRequest or None
    """
    silences = [now - max(r, resumed_at) for r in received]
    age = max(silences)
    if age <= timeout:
        return None

    def no_feedback(silence: float) -> str:
        return f"no feedback for {silence * 1e3:.1f} ms (timeout {timeout * 1e3:.0f} ms)"

    if unread is None:
        return StopRequest(EndReason.FEEDBACK_LOST, no_feedback(age))
    try:
        waiting = list(unread())
    except Exception as exc:  # advisory only: what cannot be asked is the controllers' silence
        return StopRequest(
            EndReason.FEEDBACK_LOST,
            f"{no_feedback(age)} (the host's receive queues could not be asked: {exc!r})",
        )
    silent = [i for i in MOTORS if silences[i] > timeout]
    unread_for = [now - r for r in received]  # since each motor's newest reply was read
    dead = [i for i in silent if waiting[i] <= 0]
    if dead:  # named: the motor that did not answer, and any whose replies only waited
        j = max(dead, key=lambda k: silences[k])
        behind = "".join(
            f"; motor {k}'s replies waited unread in the host for {unread_for[k] * 1e3:.1f} ms "
            f"({waiting[k]} bytes)"
            for k in silent
            if waiting[k] > 0
        )
        return StopRequest(
            EndReason.FEEDBACK_LOST, f"{no_feedback(silences[j])} from motor {j}{behind}"
        )
    i = max(silent, key=lambda k: unread_for[k])
    if unread_for[i] <= bound:
        return None  # the replies came; the host's receive thread is behind
    return StopRequest(
        EndReason.FEEDBACK_LOST,
        f"motor {i}: its replies waited unread in the host for {unread_for[i] * 1e3:.1f} ms "
        f"({waiting[i]} bytes; bound {bound * 1e3:.0f} ms): the host's receive thread did not run",
    )


def judge(
    fb: RobotFeedback | None,
    reference: np.ndarray | Sequence[Sequence[float]] | Callable[[np.ndarray], np.ndarray] | None,
    now: float,
    config: SafetyConfig,
    watch: FeedbackWatch,
    stale_after: float | None = None,
    unread: Callable[[], Sequence[int]] | None = None,
) -> Verdict:
    """Judge the newest feedback: lost, faulted, stale, or too far from where it should be.

    Stale: the newest measurement of a controller with a clock of its own
    (``fb.measured``, placed on the host's clock by :func:`measured_at`) is
    older than ``stale_after`` (``feedback_timeout`` by default), mostly
    because its frame was late (the controller's clock is behind):
    ``feedback_stale``, not a following error (``feedback_lost`` when mostly
    from the silence since). One late frame among prompt ones changes nothing.
    The following error is judged against ``reference``, which should be where
    the motors should have been when they were measured (see :func:`live_reference` with ``at``).

    Parameters
    ----------
    fb : RobotFeedback or None
        The newest feedback of the three controllers (None until each answered).
    reference : ndarray, shape (3, 2), sequence of 3 (x, y), callable, or None
        Where the motors should be for this feedback, m (see
        :func:`buffered_reference`); or a function of the host times each
        motor was measured, shape (3,) s, that returns it (see
        :func:`live_reference`), called only when a new feedback is judged,
        with the times placed once here; None when ``fb`` is None.
    now : float
        Host time, s.
    config : SafetyConfig
        ``feedback_timeout``, ``following_error_limit``, ``following_error_window``.
    watch : FeedbackWatch
    stale_after : float, optional
        Oldest measurement acted on, s: ``feedback_timeout`` by default (live
        mode, where the host closes the loop every cycle). Buffered mode passes
        its watchdog: there the following error is judged at the trajectory
        time each controller reports, which a late frame does not change, so
        old knowledge is harmless for as long as the motion rides through a
        host that knows nothing.
    unread : callable, optional
        Each controller's bytes that came and wait unread in the host's own
        receive queue (:meth:`~hw_adapter.driver.RobotDriver.unread`), asked
        only when a motor has been silent past the timeout: see
        :func:`silence_stop`. None: every silence is the controller's.

    Returns
    -------
    Verdict
    """
    timeout = config.feedback_timeout
    oldest = timeout if stale_after is None else stale_after
    # Three motors: plain floats (identical IEEE arithmetic, numpy's NaN rules)
    # cost a fraction of numpy's per-call overhead on arrays this small.
    received = fb.received.tolist() if fb is not None else None
    if received is not None and _min3(received) < watch.started_at:
        fb = None  # from before this execution (a status request): not evidence of life
    if fb is None or received is None:
        if now - watch.started_at > timeout:
            return Verdict(
                StopRequest(EndReason.FEEDBACK_LOST, "no feedback since the start"), None, watch
            )
        return Verdict(None, None, watch)
    age = float(now - max(_min3(received), watch.resumed_at))  # fb.age(now, watch.resumed_at)
    if age > timeout:
        lost = silence_stop(received, now, watch.resumed_at, timeout, oldest, unread)
        if lost is not None:
            return Verdict(lost, None, watch)
    fault = drive_fault(fb)
    if fault is not None:
        return Verdict(fault, None, watch)
    newest = _max3(received)
    if watch.last_at is not None and newest <= watch.last_at:
        return Verdict(None, None, watch)  # judged already
    # clock_offsets, staleness, measured_at and the newest knowledge, in one pass
    resumed_at = watch.resumed_at
    offsets, stale, at, newest_measured, known = [], [], [], [], []
    for r, m, p, pa, u in zip(
        received,
        fb.measured.tolist(),
        watch.offsets,
        watch.offsets_at,
        watch.measured_until,
        strict=True,
    ):
        seen = r - m
        o = seen if p != p else _fmin(p + CLOCK_DRIFT * _maximum(r - pa, 0.0), seen)
        d = seen - o
        s = _stale(d)
        a = r - s
        nm = _fmax(u, a)
        offsets.append(o)
        stale.append(s)
        at.append(a)
        newest_measured.append(nm)
        known.append(_maximum(nm, resumed_at))
    if now - _min3(known) > oldest:
        # What the host knows of a motor is older than the timeout. Named after
        # what made it old: the frame's time on its way (a controller whose
        # clock is behind, a simulator held up; compared with where the motors
        # should be now it would be a following error of speed x delay), or
        # the silence since it came.
        i = _argmin3(known)
        on_the_way = stale[i]
        silence = now - max(received[i], resumed_at)
        # A motor silent past the timeout is here only as the host's own silence
        # (silence_stop rode it through: its replies wait unread). Lost, not stale:
        # a stale stop asks the controllers to cut, and that motor's answer would
        # wait unread as well.
        ridden = silence > timeout
        late = on_the_way > silence and not ridden
        reason = EndReason.FEEDBACK_STALE if late else EndReason.FEEDBACK_LOST
        waited = (
            f"; its replies waited unread in the host for {(now - received[i]) * 1e3:.1f} ms"
            if ridden
            else ""
        )
        watch = FeedbackWatch(
            watch.started_at,
            resumed_at,
            watch.last_at,
            watch.over_since,
            tuple(offsets),
            tuple(received),
            tuple(newest_measured),
        )
        return Verdict(
            StopRequest(
                reason,
                f"motor {i}: newest measurement {(now - known[i]) * 1e3:.1f} ms old, "
                f"{on_the_way * 1e3:.1f} ms of it on its way (bound {oldest * 1e3:.0f} ms){waited}",
            ),
            None,
            watch,
        )
    assert reference is not None
    if callable(reference):
        reference = reference(np.array(at))
    ref = reference.tolist() if isinstance(reference, np.ndarray) else reference
    pos = fb.positions.tolist()
    # np.linalg.norm(fb.positions - reference, axis=1) and its np.argmax
    motor, error = 0, math.nan
    for m, ((x, y), (rx, ry)) in enumerate(zip(pos, ref, strict=True)):
        dx, dy = x - rx, y - ry
        d = math.sqrt(dx * dx + dy * dy)
        if d != d:  # NaN: argmax takes the first
            motor, error = m, d
            break
        if m == 0 or d > error:
            motor, error = m, d
    tracking = Tracking(newest, fb.positions, error, motor)
    over_since = watch.over_since
    stop = None
    if tracking.error > config.following_error_limit:
        if over_since is None:
            over_since = now
        elif now - over_since >= config.following_error_window:
            stop = StopRequest(
                EndReason.FOLLOWING_ERROR,
                f"motor {motor}: following error {tracking.error * 1e3:.2f} mm beyond "
                f"{config.following_error_limit * 1e3:.2f} mm for "
                f"{(now - over_since) * 1e3:.0f} ms",
            )
    else:
        over_since = None
    watch = FeedbackWatch(
        watch.started_at,
        resumed_at,
        newest,
        over_since,
        tuple(offsets),
        tuple(received),
        tuple(newest_measured),
    )
    return Verdict(stop, tracking, watch)


# numpy's elementwise rules on floats, NaN and ties included (see the tests).


def _maximum(a: float, b: float) -> float:
    """``np.maximum``: NaN propagates; ``b`` on a tie."""
    return a if a > b or a != a else b


def _minimum(a: float, b: float) -> float:
    """``np.minimum``: NaN propagates; ``b`` on a tie."""
    return a if a < b or a != a else b


def _fmin(a: float, b: float) -> float:
    """``np.fmin``: NaN ignored where the other is a number; ``a`` on a tie."""
    return a if a <= b or b != b else b


def _fmax(a: float, b: float) -> float:
    """``np.fmax``: NaN ignored where the other is a number; ``a`` on a tie."""
    return a if a >= b or b != b else b


_FLOAT_MAX = float(np.finfo(float).max)


def _stale(d: float) -> float:
    """``np.clip(np.nan_to_num(d, nan=0.0), 0.0, None)``: NaN 0, inf the largest float."""
    if d != d:
        return 0.0
    return _FLOAT_MAX if d == math.inf else _maximum(d, 0.0)


def _min3(v: Sequence[float]) -> float:
    """``ndarray.min`` of three (NaN propagates)."""
    return _minimum(_minimum(v[0], v[1]), v[2])


def _max3(v: Sequence[float]) -> float:
    """``ndarray.max`` of three (NaN propagates)."""
    return _maximum(_maximum(v[0], v[1]), v[2])


def _argmin3(v: Sequence[float]) -> int:
    """``np.argmin`` of three: the first smallest (the first NaN if any)."""
    best = 0
    for i in (1, 2):
        if v[best] != v[best]:
            break
        if v[i] < v[best] or v[i] != v[i]:
            best = i
    return best


def _offsets(
    received: Sequence[float],
    measured: Sequence[float],
    prev: Sequence[float],
    prev_at: Sequence[float],
) -> list[float]:
    """:func:`clock_offsets` on plain floats."""
    out = []
    for r, m, p, pa in zip(received, measured, prev, prev_at, strict=True):
        seen = r - m
        if p != p:
            out.append(seen)
        else:
            out.append(_fmin(p + CLOCK_DRIFT * _maximum(r - pa, 0.0), seen))
    return out


def _staleness(
    received: Sequence[float], measured: Sequence[float], offsets: Sequence[float]
) -> list[float]:
    """:func:`staleness` on plain floats."""
    out = []
    for r, m, o in zip(received, measured, offsets, strict=True):
        out.append(_stale(r - m - o))
    return out


def live_reference(
    fb: RobotFeedback,
    sent: Sequence[tuple[float, np.ndarray]],
    at: np.ndarray | None = None,
) -> np.ndarray:
    """Live mode: the set-point each motor's feedback answers, the last sent before it was measured.

    Parameters
    ----------
    fb : RobotFeedback
    sent : sequence of (float, ndarray (3, 2))
        Recent set-points, oldest first: host time sent (s) and motor centres (m).
    at : ndarray, shape (3,), optional
        Host time each motor was measured, s (:func:`measured_at`); when it
        arrived (``fb.received``) by default.

    Returns
    -------
    ndarray, shape (3, 2)
        m; a motor whose feedback is older than every set-point kept is its
        own reference (too old to judge: left to the feedback timeout).
    """
    when = fb.received if at is None else at
    out = np.array(fb.positions)
    for i in range(3):
        for sent_at, pos in reversed(sent):
            if sent_at <= when[i]:
                out[i] = pos[i]
                break
    return out


def clock_offsets(fb: RobotFeedback, watch: FeedbackWatch) -> np.ndarray:
    """Each controller's clock offset, s: host time minus controller time of a prompt measurement.

    The smallest ``received - measured`` seen in the execution (the frame that
    came fastest: a delay only adds to it), allowed to grow by
    :data:`CLOCK_DRIFT` per second since it was last updated, so a clock that
    runs slow is followed without being taken for a delay.

    Parameters
    ----------
    fb : RobotFeedback
    watch : FeedbackWatch
        ``offsets`` and ``offsets_at`` so far.

    Returns
    -------
    ndarray, shape (3,)
        s; NaN for a controller without a clock of its own.
    """
    return np.array(
        _offsets(
            fb.received.tolist(),
            fb.measured.tolist(),
            np.asarray(watch.offsets, dtype=float).tolist(),
            np.asarray(watch.offsets_at, dtype=float).tolist(),
        )
    )


def staleness(fb: RobotFeedback, offsets: np.ndarray) -> np.ndarray:
    """How much older each measurement was when it arrived than a prompt one, s, shape (3,).

    0 for a controller without a clock of its own (nothing to tell by).
    """
    return np.array(
        _staleness(
            fb.received.tolist(), fb.measured.tolist(), np.asarray(offsets, dtype=float).tolist()
        )
    )


def measured_at(fb: RobotFeedback, offsets: np.ndarray) -> np.ndarray:
    """Host time each motor was measured, s, shape (3,) (arrival time without a clock)."""
    return fb.received - staleness(fb, offsets)


def buffered_reference(
    fb: RobotFeedback, positions: np.ndarray, dt: float, last: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Buffered mode: the queued set-point at the trajectory time each controller reports.

    A controller reporting no trajectory time (not started yet, or done)
    holds the sample it was last at: the first before the start, the last
    after the end.

    Parameters
    ----------
    fb : RobotFeedback
    positions : ndarray, shape (N, 3, 2)
        Queued set-points, entry ``j`` at trajectory time ``j * dt``, m.
    dt : float
        s.
    last : ndarray of int, shape (3,)
        The sample each controller was last seen at.

    Returns
    -------
    reference : ndarray, shape (3, 2)
        m.
    last : ndarray of int, shape (3,)
        Updated.
    """
    seen = reference_samples(fb, len(positions), dt, last)
    return positions[seen, _MOTOR_INDEX], np.array(seen)


_MOTOR_INDEX = np.arange(3)


def reference_samples(
    fb: RobotFeedback, n: int, dt: float, last: Sequence[int] | np.ndarray
) -> list[int]:
    """The samples :func:`buffered_reference` takes: ``clip(round(traj_t / dt), 0, n - 1)``.

    Or, for a controller reporting no trajectory time, the one in ``last``.
    (Python's ``round`` of a float is numpy's: to the nearest, ties to even.)

    Parameters
    ----------
    fb : RobotFeedback
    n : int
        Set-points queued.
    dt : float
        s.
    last : sequence of 3 int
        The sample each controller was last seen at.
    """
    tau = fb.traj_t.tolist()
    prev = last.tolist() if isinstance(last, np.ndarray) else last
    return [
        min(max(round(t / dt), 0), n - 1) if math.isfinite(t) else int(k)
        for t, k in zip(tau, prev, strict=True)
    ]


def host_stall(last_send: float | None, now: float, watchdog: float) -> StopRequest | None:
    """Live mode: the host sent nothing for longer than the controllers' watchdog.

    They are stopping themselves by then; the host must send nothing more.
    """
    if last_send is None or now - last_send <= watchdog:
        return None
    gap = now - last_send
    return StopRequest(
        EndReason.HOST_STALL,
        f"no set-point for {gap * 1e3:.1f} ms (watchdog {watchdog * 1e3:.0f} ms)",
    )


def underrun(
    underruns: int, lookahead: float, min_lookahead: float | None = None
) -> StopRequest | None:
    """Buffered mode: a controller's queue ran dry during this execution.

    That controller holds while trajectory time runs on, and what comes next
    would be a jump: a stop, named after its cause. The host fell behind
    when what it had queued ahead (``min_lookahead``, s, the least so far)
    ran out; when it never did, the set-points did not reach the
    controller's queue in time (the hand-over between them), and the detail
    says that instead.
    """
    if underruns <= 0:
        return None
    if min_lookahead is not None and min_lookahead > 0:
        why = (
            f"the host still had at least {min_lookahead * 1e3:.0f} ms of "
            f"{lookahead * 1e3:.0f} ms queued ahead: the set-points did not reach the "
            "controllers' queues in time"
        )
    else:
        why = f"the host fell more than the look-ahead ({lookahead * 1e3:.0f} ms) behind"
    return StopRequest(EndReason.HOST_STALL, f"{underruns} controller queue(s) ran dry: {why}")


def cut_index(tau_host: float, fb: RobotFeedback | None, dt: float) -> int:
    """Buffered stop: the first queued sample to drop, just ahead of every controller.

    Never the first sample (index 0): before trajectory time 0 (within the start
    delay of RUN) the cut would come at a negative time, which a controller
    refuses; the first set-point (the start, at rest) stays, and the stop is
    queued from it.

    Parameters
    ----------
    tau_host : float
        Trajectory time by the host's clock, s.
    fb : RobotFeedback or None
        The controllers' own trajectory times, when all three report one.
    dt : float
        s.
    """
    tau = tau_host
    if fb is not None and np.isfinite(fb.traj_t).all():
        tau = max(tau, float(fb.traj_t.max()))
    return max(1, int(np.ceil((tau + CUT_MARGIN) / dt - 1e-9)))


def settled(fb: RobotFeedback | None, target: np.ndarray, tolerance: float) -> bool:
    """Every motor within ``tolerance`` (m) of ``target`` (3, 2) and at rest."""
    if fb is None:
        return False
    near = np.linalg.norm(fb.positions - target, axis=1).max() <= tolerance
    return bool(near) and moving_motors(fb) == ()


def moving_motors(
    fb: RobotFeedback | None, motors: Sequence[int] = MOTORS
) -> tuple[tuple[int, float], ...] | None:
    """Those of ``motors`` not at rest, with their speeds (None without feedback).

    Each is ``(motor, m/s)``. A motor's speed here is the larger of its two
    axes' (what :data:`STILL` bounds). Empty when every one of ``motors`` is at
    rest.
    """
    if fb is None:
        return None
    speeds = np.abs(fb.velocities).max(axis=1)
    return tuple((i, float(speeds[i])) for i in motors if not speeds[i] < STILL)


@dataclass(frozen=True)
class RestHold:
    """The wait for rest before the drives are disabled at the end of a motion.

    A motion that ends other than completed (a host stop, a plan or approach
    that did not settle, a stop handed to the controllers) disables the drives
    only once every motor it waits for is below :data:`STILL`, or once it has
    waited ``bound`` s (then the motors still moving are named).

    Attributes
    ----------
    since : float
        When the wait began, s (on the clock the caller judges it with).
    bound : float
        Longest wait, s (:attr:`SafetyConfig.rest_timeout`).
    holding : str
        What held the motors meanwhile, as the detail names it ("holding the
        stop's last set-point").
    motors : tuple of int
        The motors waited for (the others' drives are off already).
    """

    since: float
    bound: float
    holding: str = "holding the stop's last set-point"
    motors: tuple[int, ...] = MOTORS

    def over(self, fb: RobotFeedback | None, now: float) -> float | None:
        """How long it held, s, if the wait is over at ``now`` (at rest, or bound passed).

        None while it goes on.
        """
        held = now - self.since
        if held >= self.bound or moving_motors(fb, self.motors) == ():
            return held
        return None


def unsettled(sc: SafetyConfig, approach: bool = False) -> StopRequest:
    """The stop of a plan (or an approach) whose motors did not settle at its end in time."""
    if approach:
        return StopRequest(
            EndReason.END_TOLERANCE,
            f"approach not within {sc.start_tolerance * 1e3:.2f} mm of the plan's first "
            f"set-point after {sc.settle_timeout:.2f} s",
        )
    return StopRequest(
        EndReason.END_TOLERANCE,
        f"not within {sc.end_tolerance * 1e3:.2f} mm of the last set-point "
        f"after {sc.settle_timeout:.2f} s",
    )
