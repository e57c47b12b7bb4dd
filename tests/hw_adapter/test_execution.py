"""Executions against the in-process simulator: completion, stalls, link loss, faults, e-stop.

Every execution but one runs on virtual time (``sim_manager(time=RackTime())`` and
``virtual_execution``, tests/support/hw.py): one clock for the host's execution
loop, its links and the simulated controllers, moved only by the sleeps of the
thread that waits (the execution thread, cycle by cycle; the test's own thread
while it homes or lets time pass), every drive cycle due on the way run at its own
time. A host stall is a sleep of exactly its length from the loop's cycle hook: the
controllers' clocks run on through it and the host's does not cycle. So each
execution is the same sequence of cycles whatever the load of the machine, and the
timing bounds (watchdogs, skipped cycles, gaps) are exact, to one drive cycle where
a drive's clock decides. One buffered execution on the wall clock
(``realtime``) checks the real thing still runs.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import replace

import numpy as np
import pytest

from hw_adapter.controller import StreamMode
from hw_adapter.demo import DEMO_LIMITS, demo_plan
from hw_adapter.errors import (
    CommandRejectedError,
    ExecutionRefusedError,
    HardwareError,
    HomingRefusedError,
    InvalidTransitionError,
    ReplyTimeoutError,
    ResetRefusedError,
)
from hw_adapter.execution import ExecutionConfig, approve
from hw_adapter.execution.supervision import STILL
from hw_adapter.protocol import DriveState, Fault, LineCodec, Op
from hw_adapter.recorder import InMemoryRecorder
from hw_adapter.safety import SafetyConfig
from hw_adapter.sim.engine import COMMANDS, Command
from hw_adapter.states import EndReason, ExecutionState, check_transition
from hw_adapter.transport import RecordingTransport, Transport
from planner.planning.motor_profiles import motor_acceleration_limit
from planner.robot import Robot
from tests.support.hw import RackTime, execute, once_at, sim_manager, virtual_execution
from tests.support.processes import WALL_CLOCK_FEEDBACK_TIMEOUT_S
from tests.support.realtime import TIMEOUT, realtime_threads

# The watchdogs the wall-clock version of these tests had (wider than the defaults);
# the live one is shorter than the 50 ms stall, longer than the 30 ms one.
SAFETY = SafetyConfig(watchdog=0.035, feedback_timeout=0.1)
LIVE = ExecutionConfig(mode=StreamMode.LIVE, safety=SAFETY)
BUFFERED = ExecutionConfig(mode=StreamMode.BUFFERED, safety=SAFETY)
MODES = {"live": LIVE, "buffered": BUFFERED}
RT = 10  # SCHED_FIFO for the wall-clock test's real-time thread where permitted
TRACKING = 1e-4
"""Bound on the host's tracking error of the demo plan on virtual time, m (measured
0.005 mm live, 0.010 mm buffered; the wall-clock version needed 5 mm, and more by the
plan's speed times the longest late cycle live)."""
EPS = 1e-9
"""Rounding of virtual times, s (sums of 1 ms periods)."""


@pytest.fixture(scope="module")
def plan():
    return demo_plan()


@pytest.fixture
def clock():
    """The test's virtual time (the rack ``make`` builds runs on it)."""
    return RackTime()


@pytest.fixture
def make(clock):
    """A homed manager on a rack on the test's virtual time (one per test)."""
    with ExitStack() as stack:

        def factory(**kw):
            assert clock.rack is None, "one rack per test: virtual time is patched process-wide"
            rec = kw.pop("recorder", None) or InMemoryRecorder()
            kw.setdefault("config", BUFFERED)
            m, rack, transports = sim_manager(recorder=rec, time=clock, **kw)
            stack.callback(rack.close)
            stack.enter_context(virtual_execution(clock))
            stack.callback(m.close)
            m.open()
            m.home()
            return m, rack, transports, rec

        yield factory


def assert_watchdog_stop(sim, rack, watchdog: float) -> None:
    """``sim`` began its watchdog's stop in its first cycle more than ``watchdog`` s after
    the last set-point it accepted (a drive cycle is ``rack.tick_period``)."""
    (at,) = [t for t, h in sim.history if h.startswith("STOPPING WATCHDOG")]
    silence = at - sim.snapshot().last_rx
    assert watchdog < silence <= watchdog + rack.tick_period + EPS, (silence, sim.history)


def moving_axis(plan) -> tuple[int, int]:
    d = np.abs(plan.motors[-1] - plan.motors[0])
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    return int(i), int(j)


def test_buffered_is_the_default_mode() -> None:
    cfg = ExecutionConfig()
    assert cfg.mode is StreamMode.BUFFERED
    # Rides through host stalls of 200 ms and more; the queues outlast the watchdog.
    assert 0.2 < cfg.safety.buffered_watchdog < cfg.lookahead - cfg.start_delay


@pytest.mark.parametrize("mode", MODES)
def test_full_plan_ends_at_the_last_setpoint(make, plan, mode) -> None:
    m, rack, _, rec = make(config=MODES[mode])
    eid, st = execute(m, plan)
    assert st.state is ExecutionState.COMPLETED, st.detail
    assert st.underruns == 0
    final = np.array([s.snapshot().position for s in rack.controllers])
    assert np.linalg.norm(final - plan.motors[-1], axis=1).max() <= m.config.safety.end_tolerance
    r = rec.executions[eid]
    t, plan_t = r.setpoint_times()
    assert np.all(np.diff(t) > 0)
    plan_part = np.isfinite(plan_t)
    assert plan_t[plan_part].max() <= plan.duration + 1e-12  # never past the plan
    assert r.state is ExecutionState.COMPLETED and r.reason is EndReason.COMPLETED
    assert [e.detail for e in r.events if e.kind == "state"][-1] == "completed"
    # On virtual time the loop is never late: one set-point per cycle, none skipped.
    dt = 1.0 / m.config.rate_hz
    assert st.timing.missed == 0 and st.timing.max < EPS, st.timing
    assert st.timing.longest_gap == pytest.approx(dt, abs=EPS)
    if mode == "buffered":  # never late: the look-ahead kept, less a cycle's rounding
        cfg = m.config
        assert cfg.lookahead - 2 * dt <= st.min_lookahead <= cfg.lookahead + cfg.start_delay
        assert r.summary["min_lookahead"] == st.min_lookahead
    else:
        assert st.min_lookahead is None
    _, err = r.tracking_error()
    assert len(err) > 100
    # Buffered, the drives follow their queues on their own clock; live, every
    # set-point comes within the 2 ms the drives extrapolate one: no late cycle
    # leaves a reference standing still, in either mode.
    assert err.max() < TRACKING, (err.max(), st.timing)


@pytest.mark.realtime
def test_a_buffered_execution_completes_on_the_wall_clock(plan) -> None:
    """The real thing, once: the rack's clock thread and the loop on the wall clock, under
    SCHED_FIFO where permitted (as in the adapter process). Nothing timed is asserted;
    the feedback timeout is the one for the simulator's clock on this machine."""
    safety = replace(SAFETY, feedback_timeout=WALL_CLOCK_FEEDBACK_TIMEOUT_S)
    config = ExecutionConfig(mode=StreamMode.BUFFERED, safety=safety, realtime_priority=RT)
    rec = InMemoryRecorder()
    with realtime_threads():
        m, rack, _ = sim_manager(config=config, recorder=rec)
        try:
            with m:
                m.home()
                eid, st = execute(m, plan)
        finally:
            rack.close()
    assert st.state is ExecutionState.COMPLETED, st.detail
    assert st.underruns == 0
    final = np.array([s.snapshot().position for s in rack.controllers])
    assert np.linalg.norm(final - plan.motors[-1], axis=1).max() <= config.safety.end_tolerance
    assert rec.executions[eid].reason is EndReason.COMPLETED


def test_buffered_rides_through_a_host_stall_of_200_ms(make, clock, plan) -> None:
    """The host stalls 200 ms mid-plan: the controllers go on from their queues."""
    m, rack, _, rec = make(config=BUFFERED)
    hook = once_at(100, lambda: clock.sleep(0.2))
    eid, st = execute(m, plan, hook)
    assert hook.fired == [100]
    assert st.state is ExecutionState.COMPLETED, st.detail
    assert st.underruns == 0
    assert st.timing.longest_gap == pytest.approx(0.2, abs=EPS)  # the stall, and no other
    # The stall came out of the look-ahead, and it is shown.
    dt = 1.0 / m.config.rate_hz
    assert st.min_lookahead == pytest.approx(m.config.lookahead - 0.2, abs=2 * dt)
    assert not any(s.snapshot().faults for s in rack.controllers)  # no drive fault either
    # The drives' clocks ran on through the stall: the queues, not the host, moved them.
    _, err = rec.executions[eid].tracking_error()
    assert err.max() < TRACKING, err.max()


@pytest.mark.parametrize("mode", MODES)
def test_buffered_and_live_make_approach_moves(make, plan, mode) -> None:
    start = plan.motors[0] + np.array([[0.005, 0.0], [0.0, 0.0], [0.0, -0.004]])
    m, _rack, _, rec = make(config=MODES[mode], start=start)
    eid, st = execute(m, plan, approach=True)
    assert st.state is ExecutionState.COMPLETED, st.detail
    assert st.progress == 1.0
    states = [e.detail for e in rec.executions[eid].events if e.kind == "state"]
    assert states[:2] == ["approaching", "running"]
    assert rec.executions[eid].info["approach_duration"] > 0
    _, plan_t = rec.executions[eid].setpoint_times()
    approach = np.flatnonzero(np.isnan(plan_t))
    assert approach[0] == 0 and np.all(np.diff(approach) == 1)  # one block, first


@pytest.mark.parametrize("stall", [0.002, 0.005, 0.03, 0.04, 0.05])
def test_live_host_stall_causes_no_catch_up_and_past_the_watchdog_a_stop(
    make, clock, plan, stall
) -> None:
    m, rack, _, rec = make(config=LIVE)
    dt = 1.0 / m.config.rate_hz
    # Half a period more: the stall ends between two deadlines, not on one (where the
    # cycle the loop wakes to would be decided by rounding).
    hook = once_at(200, lambda: clock.sleep(stall + dt / 2))
    eid, st = execute(m, plan, hook)
    assert hook.fired == [200]
    at = 200
    r = rec.executions[eid]
    t, plan_t = r.setpoint_times()
    # Every set-point is the plan at its own due time: no burst of missed ones.
    k = np.round((t - t[0]) / dt)
    np.testing.assert_allclose(plan_t, np.minimum(k * dt, plan.duration), atol=1e-12)
    watchdog = m.config.safety.watchdog
    i = int(np.searchsorted(k, at))
    assert np.all(k[: i + 1] == np.arange(i + 1)), "a cycle before the stall skipped"
    if stall < watchdog:
        assert st.state is ExecutionState.COMPLETED, st.detail
        # The next set-point is the one due when the stall ended: the missed ones
        # are never sent, neither late nor in a burst.
        assert k[i + 1] - k[i] == round(stall / dt), "missed cycles were sent late"
        assert st.timing.missed == round(stall / dt) - 1
        assert st.timing.longest_gap == pytest.approx(stall + dt / 2, abs=EPS)
        assert not any(s.snapshot().faults for s in rack.controllers)
    else:
        assert st.state is ExecutionState.ABORTED and st.reason is EndReason.HOST_STALL
        assert len(t) == i + 1  # nothing sent after the stall
        for sim in rack.controllers:
            snap = sim.snapshot()
            assert snap.faults & Fault.WATCHDOG and snap.state is DriveState.FAULT
            assert np.abs(snap.velocity).max() < 1e-3
            assert_watchdog_stop(sim, rack, watchdog)


def test_live_host_held_up_while_sending_is_a_host_stall(make, clock, plan) -> None:
    """The host is held up inside a send, past the controllers' watchdog (its vCPU taken
    away mid-write): their watchdogs stop them, and the host names it its own stall.
    Before, the send's end counted as the last set-point, the stall went unseen, and the
    execution ended as the controllers' fault."""
    m, rack, _, _ = make(config=LIVE)
    stall = m.config.safety.watchdog + 0.025
    send = m.driver.send_live
    calls = []

    def held_up(*args, **kw):
        calls.append(1)
        if len(calls) == 100:
            clock.sleep(stall)
        return send(*args, **kw)

    m.driver.send_live = held_up  # type: ignore[method-assign]
    _, st = execute(m, plan)
    assert st.state is ExecutionState.ABORTED and st.reason is EndReason.HOST_STALL, st.detail
    assert len(calls) == 100  # the frames of the held-up send were the last
    for sim in rack.controllers:
        snap = sim.snapshot()
        assert snap.faults & Fault.WATCHDOG and np.abs(snap.velocity).max() < 1e-3
        assert_watchdog_stop(sim, rack, m.config.safety.watchdog)


def test_buffered_host_stall_past_the_watchdog_is_a_host_stall(make, clock, plan) -> None:
    """A host stall longer than the buffered watchdog: the controllers stop themselves
    while their queues still hold set-points; the host then sends nothing more."""
    m, rack, _, _ = make(config=BUFFERED)
    stall = m.config.safety.buffered_watchdog + 0.005
    _, st = execute(m, plan, once_at(100, lambda: clock.sleep(stall)))
    assert st.state is ExecutionState.ABORTED and st.reason is EndReason.HOST_STALL, st.detail
    assert st.underruns == 0  # stopped by the watchdog, not by running dry
    for sim in rack.controllers:
        snap = sim.snapshot()
        assert snap.faults & Fault.WATCHDOG and snap.state is DriveState.FAULT
        assert np.abs(snap.velocity).max() < 1e-3
        assert_watchdog_stop(sim, rack, m.config.safety.buffered_watchdog)


def test_underruns_are_counted_per_execution(make, clock, plan) -> None:
    """A queue shorter than the watchdog runs dry in a host stall: a controlled stop
    (not a jump when set-points come again). The controllers' counters keep the
    underruns; the next execution's count starts from zero."""
    short = SafetyConfig(watchdog=0.035, feedback_timeout=0.1, buffered_watchdog=0.4)
    cfg = ExecutionConfig(mode=StreamMode.BUFFERED, safety=short, lookahead=0.1)
    m, rack, _, _ = make(config=cfg)
    _, first = execute(m, plan, once_at(100, lambda: clock.sleep(cfg.lookahead + 0.1)))
    assert first.underruns >= 1
    assert first.state is ExecutionState.ABORTED and first.reason is EndReason.HOST_STALL
    assert "ran dry" in first.detail
    assert sum(s.snapshot().underruns for s in rack.controllers) == first.underruns
    if any(s.snapshot().faults for s in rack.controllers):
        m.reset()
    m.home()  # references the motors where the stop left them
    # Each drive stopped on its own, so the platform may be tilted out of the work
    # volume: an approach (a certified plan from the pose the motors hold) brings the
    # robot back onto the plan.
    m.config = BUFFERED  # the default queue for the next one
    _, second = execute(m, plan, approach=True)
    assert second.state is ExecutionState.COMPLETED, second.detail
    assert second.underruns == 0
    assert sum(s.snapshot().underruns for s in rack.controllers) == first.underruns


def test_link_vanishing_stops_the_motion_within_one_watchdog_period(make, clock, plan) -> None:
    m, rack, transports, _ = make(config=LIVE)
    hook = once_at(200, lambda: transports[0].cut())
    _, st = execute(m, plan, hook)
    assert st.state is ExecutionState.ABORTED and st.reason is EndReason.LINK_LOST
    assert "motor 0" in st.detail or "motor0" in st.detail, st.detail  # not only its address
    watchdog = m.config.safety.watchdog
    for _ in range(2000):  # the unreachable controller is not waited for: let time pass
        if all(
            s.snapshot().state in (DriveState.FAULT, DriveState.DISABLED) for s in rack.controllers
        ):
            break
        clock.sleep(0.001)
    # Cut off, motor 0 stops on its watchdog; the others at the host's STOP, at once.
    assert_watchdog_stop(rack.controllers[0], rack, watchdog)
    for sim in rack.controllers:
        snap = sim.snapshot()
        stops = [t for t, h in sim.history if h.startswith("STOPPING")]
        assert stops, sim.history
        assert stops[0] - snap.last_rx <= watchdog + rack.tick_period + EPS, sim.history
        assert snap.state in (DriveState.FAULT, DriveState.DISABLED), sim.history
        assert np.abs(snap.velocity).max() < 1e-3


@pytest.mark.parametrize("mode", MODES)
def test_blocked_axis_trips_the_following_error_limit(make, plan, mode) -> None:
    m, rack, _, _ = make(config=MODES[mode])
    i, j = moving_axis(plan)

    def action() -> None:
        rack.controllers[i].block(j)

    _, st = execute(m, plan, once_at(100, action))
    assert st.state is ExecutionState.ABORTED
    assert st.reason is EndReason.FOLLOWING_ERROR, st.detail
    assert f"motor {i}" in st.detail


@pytest.mark.parametrize("mode", MODES)
def test_stop_is_controlled_within_the_motor_limits(make, plan, mode) -> None:
    m, rack, _, rec = make(config=MODES[mode])
    eid, st = execute(m, plan, once_at(250, lambda: m.stop()))
    assert st.state is ExecutionState.STOPPED and st.reason is EndReason.STOP_REQUESTED
    r = rec.executions[eid]
    p = r.setpoint_positions()
    t, plan_t = r.setpoint_times()
    stop = np.flatnonzero(np.isnan(plan_t))
    assert len(stop) > 10 and stop[-1] == len(p) - 1
    # What was executed, once per due time: no plan set-point the stop's cut dropped (in
    # buffered mode they were recorded when queued, 0.28 s of them beyond the stop).
    assert np.all(np.diff(t) > 0), "recorded set-points go back in time"
    assert np.all(np.isfinite(plan_t[: stop[0]])) and np.all(np.diff(plan_t[: stop[0]]) > 0)
    # Acceleration of the set-points around and along the stop, on their due times.
    s = slice(stop[0] - 3, None)
    v = np.diff(p[s], axis=0) / np.diff(t[s])[:, None, None]
    tm = 0.5 * (t[s][1:] + t[s][:-1])
    acc = np.abs(np.diff(v, axis=0) / np.diff(tm)[:, None, None])
    a_max = motor_acceleration_limit(Robot.paper().params, DEMO_LIMITS)
    assert acc.max() <= a_max * 1.05
    assert np.abs(p[-1] - p[-2]).max() < 1e-6  # at rest (below 1 mm/s)
    for sim in rack.controllers:
        snap = sim.snapshot()
        assert snap.state is DriveState.DISABLED and not snap.faults  # the host stopped it


@pytest.fixture
def disables(monkeypatch):
    """Every ``DISABLE`` a simulated drive receives: (drive, sim time, its motor's speed).

    The speed is the drive's measured one at that instant (the larger axis', m/s),
    read by the drive itself as the request arrives, before it powers off. Starts
    empty; ``clear()`` it to count from a later point (e.g. the first cycle).
    """
    seen: list[tuple[str, float, float]] = []
    command = COMMANDS[Op.DISABLE]

    def disable(sim, seq, now) -> None:
        speed = float(np.abs(sim.snapshot().velocity).max())
        seen.append((sim.name, now, speed))
        command.handler(sim, seq, now)

    monkeypatch.setitem(COMMANDS, Op.DISABLE, Command(command.signature, disable))
    return seen


def from_first_cycle(hook, seen: list) -> object:
    """``hook`` after forgetting what ``seen`` held before the execution's first cycle."""

    def wrapped(k: int) -> None:
        if not wrapped.started:
            wrapped.started = True
            seen.clear()
        hook(k)

    wrapped.started = False
    return wrapped


def jammed_then_freed(sim, axis: int, jam_if, free_if):
    """A hook: jam ``axis`` of ``sim`` in the first cycle where ``jam_if(k, ref, last)``
    holds, free it in the first later one where ``free_if(k, ref, last)`` does.

    ``ref`` is the drive's reference (2,) in that cycle, m; ``last`` the one of the
    cycle before (None in the first). The drive pushes at its force limit while the
    axis is jammed: freed, the motor lurches after its reference and comes to rest
    some 30 ms later. ``hook.freed`` holds the cycle it was freed in.
    """
    last: list[np.ndarray] = []
    jammed: list[int] = []
    freed: list[int] = []

    def hook(k: int) -> None:
        if freed:
            return
        ref = sim.snapshot().reference.copy()
        before = last[0] if last else None
        if not jammed and jam_if(k, ref, before):
            sim.block(axis)
            jammed.append(k)
        elif jammed and free_if(k, ref, before):
            sim.block(axis, False)
            freed.append(k)
        last[:] = [ref]

    hook.freed = freed  # type: ignore[attr-defined]
    return hook


def freed_before_the_stop_ends(m, sim, axis: int):
    """A hook: on a stop at cycle 250, jam ``axis`` of ``sim`` as its reference slows below
    200 mm/s, free it as it slows below 20 mm/s, just before the stop's last set-point
    (the motor then comes to rest some 30 ms after the stop's end; measured: 35 ms)."""
    dt = 1.0 / m.config.rate_hz

    def slower(than: float):
        return lambda k, ref, last: (
            k > 250 and last is not None and float(np.abs(ref - last).max()) / dt < than
        )

    stop = once_at(250, m.stop)
    jam = jammed_then_freed(sim, axis, slower(0.2), slower(0.02))

    def hook(k: int) -> None:
        stop(k)
        jam(k)

    hook.freed = jam.freed  # type: ignore[attr-defined]
    return hook


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("cause", ["stop", "refused", "following"])
def test_a_host_stop_disables_every_motor_at_rest(make, plan, disables, mode, cause) -> None:
    """After a host stop (and the controllers' own, when one faults first), every drive
    is disabled with its motor at rest (below STILL), read by the drive at the DISABLE."""
    m, rack, _, _ = make(config=MODES[mode])
    i, j = moving_axis(plan)
    actions = {
        "stop": lambda: m.stop(),
        "refused": lambda: m.driver.controllers[1].sim("REFUSE", 1, "JUMP"),
        "following": lambda: rack.controllers[i].block(j),
    }
    hook = once_at(150 if cause != "following" else 100, actions[cause])
    _, st = execute(m, plan, from_first_cycle(hook, disables))
    reasons = {
        "stop": EndReason.STOP_REQUESTED,
        "refused": EndReason.SETPOINT_REFUSED,
        "following": EndReason.FOLLOWING_ERROR,
    }
    assert st.reason is reasons[cause], st.detail
    assert sorted(name for name, _, _ in disables) == ["motor0", "motor1", "motor2"]
    for name, at, speed in disables:
        assert speed < STILL, (name, at, speed)
    assert "not at rest" not in st.detail


def assert_disabled_at_rest_by_the_host(rack, disables, events) -> None:
    """Each drive got one ``DISABLE`` (``disables``), its motor at rest (below STILL) then;
    each is DISABLED without a fault of its own (the host disabled it); and no event
    ``not_at_rest`` was recorded."""
    assert sorted(name for name, _, _ in disables) == ["motor0", "motor1", "motor2"]
    for name, at, speed in disables:
        assert speed < STILL, (name, at, speed)
    for sim in rack.controllers:
        snap = sim.snapshot()
        assert snap.state is DriveState.DISABLED and not snap.faults, sim.history[-4:]
    assert not [e for e in events if e.kind == "not_at_rest"]


@pytest.mark.parametrize("mode", MODES)
def test_a_motor_still_moving_at_the_stops_end_is_held_until_at_rest(
    make, plan, disables, mode
) -> None:
    """A jammed axis freed just before the stop's last set-point is still moving when
    the stop ends: the host holds the last set-point (streamed, or queued last: no
    watchdog fires) until every motor is at rest, and only then disables them. Before,
    it disabled them 20 ms after the stop's end, the freed motor still moving."""
    m, rack, _, rec = make(config=MODES[mode])
    i, j = moving_axis(plan)
    hook = freed_before_the_stop_ends(m, rack.controllers[i], j)
    eid, st = execute(m, plan, from_first_cycle(hook, disables))
    assert hook.freed, "the axis was never freed"
    assert st.state is ExecutionState.STOPPED and st.reason is EndReason.STOP_REQUESTED
    assert st.detail == "stop requested"
    assert_disabled_at_rest_by_the_host(rack, disables, rec.executions[eid].events)


@pytest.mark.parametrize("mode", MODES)
def test_motors_not_at_rest_within_the_bound_are_disabled_and_named(
    make, plan, disables, mode
) -> None:
    """The same freed axis with a bound (``rest_timeout``) shorter than it needs to come
    to rest: the drives are disabled when the bound passes, and the execution's detail
    and an event name the motor still moving and its speed."""
    bound = 0.005
    safety = replace(SAFETY, rest_timeout=bound)
    m, rack, _, rec = make(config=replace(MODES[mode], safety=safety))
    i, j = moving_axis(plan)
    hook = freed_before_the_stop_ends(m, rack.controllers[i], j)
    eid, st = execute(m, plan, from_first_cycle(hook, disables))
    assert st.state is ExecutionState.STOPPED and st.reason is EndReason.STOP_REQUESTED
    fast = {name: speed for name, _, speed in disables if speed >= STILL}
    assert list(fast) == [f"motor{i}"], disables  # the freed one, and only it
    (ev,) = [e for e in rec.executions[eid].events if e.kind == "not_at_rest"]
    assert ev.data["motors"] == [i]
    # The speed named is the host's last feedback, a drive cycle before the DISABLE.
    (named,) = ev.data["speeds"]
    assert named >= STILL and named == pytest.approx(fast[f"motor{i}"], rel=0.2)
    assert bound - EPS <= ev.data["held"] <= bound + 1.0 / m.config.rate_hz + EPS
    assert st.detail.startswith("stop requested; disabled not at rest after holding")
    assert f"motor {i} at {named * 1e3:.1f} mm/s" in st.detail, st.detail


def jammed_at_the_end_freed_before_the_verdict(sim, axis: int, plan, still_cycles: int):
    """A hook: jam ``axis`` of ``sim`` as its reference comes within 2 mm of the plan's
    last set-point, free it once the reference has stood still ``still_cycles`` cycles.

    The motor stays short of the end (beyond ``end_tolerance``, within the following
    error limit); freed a few cycles before the settle verdict, it is still lurching
    to its reference at the verdict. ``hook.freed`` holds the cycle it was freed in.
    """
    end = plan.motors[-1][int(sim.name[-1]), axis]
    still = [0]

    def stood_still(k, ref, last) -> bool:
        still[0] = still[0] + 1 if last is not None and ref[axis] == last[axis] else 0
        return still[0] >= still_cycles

    return jammed_then_freed(
        sim, axis, lambda k, ref, last: abs(ref[axis] - end) < 2e-3, stood_still
    )


def unsettled_at_the_verdict(make, plan, disables, mode: str, rest_timeout: float):
    """An execution of ``plan`` whose moving axis is jammed short of the end and freed 5
    cycles before the settle verdict (``settle_timeout`` 0.1 s); the rack, the recorder,
    the moving motor, the execution's id and final status."""
    safety = replace(SAFETY, settle_timeout=0.1, rest_timeout=rest_timeout)
    cfg = replace(MODES[mode], safety=safety)
    m, rack, _, rec = make(config=cfg)
    i, j = moving_axis(plan)
    # The verdict comes settle_timeout after the plan's end (live), or after the
    # look-ahead too (buffered: host time, not the controllers').
    wait = safety.settle_timeout + (cfg.lookahead if mode == "buffered" else 0.0)
    hook = jammed_at_the_end_freed_before_the_verdict(
        rack.controllers[i], j, plan, round(wait * cfg.rate_hz) - 5
    )
    eid, st = execute(m, plan, from_first_cycle(hook, disables))
    assert hook.freed, "the axis was never freed"
    return rack, rec, i, eid, st


@pytest.mark.parametrize("mode", MODES)
def test_a_plan_that_did_not_settle_is_disabled_at_rest(make, plan, disables, mode) -> None:
    """A motor jammed short of the plan's end and freed just before the settle timeout
    is moving when the execution ends ``end_tolerance``: the host holds the last
    set-point until every motor is at rest, then disables them, as after a stop.
    Before, it disabled them at the verdict, the freed motor at 80-95 mm/s."""
    rack, rec, _, eid, st = unsettled_at_the_verdict(make, plan, disables, mode, 0.5)
    assert st.state is ExecutionState.ABORTED and st.reason is EndReason.END_TOLERANCE
    assert st.detail == "not within 1.00 mm of the last set-point after 0.10 s"
    assert_disabled_at_rest_by_the_host(rack, disables, rec.executions[eid].events)


@pytest.mark.parametrize("mode", MODES)
def test_a_plan_not_settled_nor_at_rest_within_the_bound_is_named(
    make, plan, disables, mode
) -> None:
    """The same, with a ``rest_timeout`` shorter than the freed motor needs: disabled
    when the bound passes, the detail naming the plan's last set-point held, the
    motor and its speed."""
    bound = 0.003
    _, rec, i, eid, st = unsettled_at_the_verdict(make, plan, disables, mode, bound)
    assert st.reason is EndReason.END_TOLERANCE
    (ev,) = [e for e in rec.executions[eid].events if e.kind == "not_at_rest"]
    assert ev.data["motors"] == [i]
    assert bound - EPS <= ev.data["held"] <= bound + 0.001 + EPS
    (speed,) = ev.data["speeds"]
    assert st.detail == (
        "not within 1.00 mm of the last set-point after 0.10 s; disabled not at rest after "
        f"holding the plan's last set-point {ev.data['held'] * 1e3:.0f} ms: "
        f"motor {i} at {speed * 1e3:.1f} mm/s"
    )


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("cause", ["estop", "fault"])
def test_a_handed_over_stop_past_stop_timeout_is_disabled_at_rest(
    make, plan, disables, mode, cause
) -> None:
    """The controllers' own stops (after an e-stop, or a drive fault and the host's
    ``STOP`` to the others) outlast ``stop_timeout``: the host waits for rest before it
    disables them, at most ``rest_timeout`` more. Before, it disabled them when
    ``stop_timeout`` passed, mid-ramp at up to ~240 mm/s."""
    cfg = replace(MODES[mode], safety=replace(SAFETY, stop_timeout=0.005))
    m, _, _, rec = make(config=cfg)
    actions = {
        "estop": lambda: m.estop("test"),
        "fault": lambda: m.driver.controllers[1].sim("FAULT", "DRIVE"),
    }
    eid, st = execute(m, plan, from_first_cycle(once_at(250, actions[cause]), disables))
    assert st.state is ExecutionState.ABORTED, st.detail
    if cause == "estop":
        assert st.reason is EndReason.ESTOP
    else:  # live, the faulted drive's refusal of the next set-point may come first
        assert st.reason in (EndReason.CONTROLLER_FAULT, EndReason.SETPOINT_REFUSED)
    assert len(disables) == 3
    for name, at, speed in disables:
        assert speed < STILL, (name, at, speed)
    events = rec.executions[eid].events
    assert any("still stopping after 0.01 s" in e.detail for e in events if e.kind == "link")
    assert "not at rest" not in st.detail
    assert not [e for e in events if e.kind == "not_at_rest"]


def test_a_handed_over_stop_not_at_rest_within_the_bound_is_named(make, plan, disables) -> None:
    """The same e-stop with a ``rest_timeout`` shorter than the controllers' ramps need:
    disabled when the bound passes, the motors still moving named with their speeds."""
    bound = 0.003
    safety = replace(SAFETY, stop_timeout=0.005, rest_timeout=bound)
    m, _, _, rec = make(config=replace(LIVE, safety=safety))
    eid, st = execute(m, plan, from_first_cycle(once_at(250, lambda: m.estop("test")), disables))
    assert st.reason is EndReason.ESTOP
    (ev,) = [e for e in rec.executions[eid].events if e.kind == "not_at_rest"]
    fast = sorted(int(name[-1]) for name, _, speed in disables if speed >= STILL)
    assert fast and ev.data["motors"] == fast, (ev.data, disables)
    assert bound - EPS <= ev.data["held"] <= bound + 0.005 + EPS  # one poll of the rest wait
    assert "disabled not at rest after waiting 0.01 s for their own stops, then" in st.detail
    for i, speed in zip(ev.data["motors"], ev.data["speeds"], strict=True):
        assert f"motor {i} at {speed * 1e3:.1f} mm/s" in st.detail, st.detail


@pytest.mark.parametrize("mode", MODES)
def test_feedback_loss_stops_the_motion(make, plan, mode) -> None:
    m, rack, _transports, _ = make(config=MODES[mode])
    sim = rack.controllers[2]

    def action() -> None:
        sim.mute(0.4)  # what "SIM MUTE 400" does

    _, st = execute(m, plan, once_at(50, action))
    assert st.state is ExecutionState.ABORTED
    # On virtual time the feedback timeout (0.1 s) expires before any request to the
    # muted controller is left unanswered: lost feedback, never the link.
    assert st.reason is EndReason.FEEDBACK_LOST, st.detail
    # Judged in the first host cycle past the timeout (the detail rounds to 0.1 ms).
    found = re.search(r"no feedback for ([0-9.]+) ms", st.detail)
    assert found is not None, st.detail
    timeout, dt = m.config.safety.feedback_timeout, 1.0 / m.config.rate_hz
    assert timeout - 5e-5 <= float(found.group(1)) * 1e-3 <= timeout + dt + 5e-5, st.detail
    assert not rack.controllers[0].snapshot().faults & Fault.WATCHDOG


class _HeldReader(RecordingTransport):
    """A host end whose reader can be held: replies then wait unread, as in the socket
    of a receive thread that does not run (a vCPU the hypervisor holds), until released."""

    def __init__(self, inner: Transport) -> None:
        super().__init__(inner)
        self.held = False
        self._waiting = bytearray()

    def notify(self, data: bytes) -> None:
        if self.held:
            self._waiting += data
        else:
            super().notify(data)

    def unread(self) -> int:
        return len(self._waiting)

    def release(self) -> None:
        self.held = False
        data = bytes(self._waiting)
        self._waiting.clear()
        if data:
            super().notify(data)


def _held_motor_0(readers: list[_HeldReader]) -> Callable[[int, Transport], Transport]:
    """The ``wrap`` that gives motor 0's host end a :class:`_HeldReader` (into ``readers``)."""

    def wrap(i: int, tr: Transport) -> Transport:
        if i:
            return tr
        readers.append(_HeldReader(tr))
        return readers[0]

    return wrap


@pytest.mark.parametrize(("held_s", "completes"), [(0.2, True), (0.45, False)])
def test_replies_the_host_has_not_read_are_its_own_silence_up_to_the_bound(
    make, held_s, completes
) -> None:
    """Motor 0's replies come but wait unread for ``held_s`` mid-plan (buffered).

    Past the feedback timeout (0.1 s) the motion rides through, as through a stall of
    the loop, up to the buffered watchdog (0.3 s); past that it stops, named. Before,
    any wait past the timeout ended it ``feedback_lost``, "no feedback".
    """
    readers: list[_HeldReader] = []
    wrap = _held_motor_0(readers)
    m, _, _, _ = make(config=BUFFERED, wrap=wrap)
    (reader,) = readers
    held_cycles = round(held_s * m.config.rate_hz)
    plan = demo_plan(2)  # long enough that END (a request waited for) comes after the hold
    assert plan.duration > 0.1 + held_s + m.config.lookahead + 0.1

    def hook(k: int) -> None:
        if k == 100:
            reader.held = True
        elif k == 100 + held_cycles:
            reader.release()

    _, st = execute(m, plan, hook)
    bound = m.config.safety.buffered_watchdog
    if completes:
        assert (st.state, st.reason) == (ExecutionState.COMPLETED, EndReason.COMPLETED), st.detail
        return
    assert st.reason is EndReason.FEEDBACK_LOST, st.detail
    found = re.search(r"motor 0: its replies waited unread in the host for ([0-9.]+) ms", st.detail)
    assert found is not None, st.detail
    dt = 1.0 / m.config.rate_hz
    assert bound - 5e-5 <= float(found.group(1)) * 1e-3 <= bound + 2 * dt + 5e-5, st.detail
    assert f"bound {bound * 1e3:.0f} ms" in st.detail


def test_a_dead_controller_beside_a_held_reader_stops_at_the_timeout(make) -> None:
    """Motor 0's replies wait unread (ridden through) when motor 2's controller goes
    silent for real: the motion stops at the feedback timeout counted from motor 2's
    silence, named after motor 2, with motor 0's wait beside it (buffered)."""
    readers: list[_HeldReader] = []
    wrap = _held_motor_0(readers)
    m, rack, _, _ = make(config=BUFFERED, wrap=wrap)
    (reader,) = readers
    plan = demo_plan(2)

    def hook(k: int) -> None:
        if k == 100:
            reader.held = True
        elif k == 120:
            rack.controllers[2].mute(1.0)

    _, st = execute(m, plan, hook)
    assert st.reason is EndReason.FEEDBACK_LOST, st.detail
    found = re.search(
        r"no feedback for ([0-9.]+) ms \(timeout \d+ ms\) from motor 2; motor 0's replies "
        r"waited unread in the host for ([0-9.]+) ms \((\d+) bytes\)",
        st.detail,
    )
    assert found is not None, st.detail
    timeout, dt = m.config.safety.feedback_timeout, 1.0 / m.config.rate_hz
    assert timeout - 5e-5 <= float(found.group(1)) * 1e-3 <= timeout + dt + 5e-5, st.detail
    waited = float(found.group(2)) * 1e-3  # held 20 cycles before motor 2 fell silent
    assert timeout + 20 * dt - dt - 5e-5 <= waited <= timeout + 20 * dt + 2 * dt + 5e-5, st.detail
    assert int(found.group(3)) > 0, st.detail


@pytest.mark.parametrize(
    ("error", "reason"),
    [
        (ReplyTimeoutError("motor1", "END", 99, 0.25), EndReason.LINK_LOST),
        (CommandRejectedError("motor1", "END", "STATE", "STOPPING"), EndReason.CONTROLLER_FAULT),
    ],
)
def test_a_failed_end_is_named_after_the_error_not_internal_error(
    make, plan, error, reason
) -> None:
    m, rack, _, _ = make(config=BUFFERED)

    def end() -> None:
        raise error

    m.driver.end = end  # type: ignore[method-assign]
    _, st = execute(m, plan)
    assert st.state is ExecutionState.ABORTED and st.reason is reason, st.detail
    assert type(error).__name__ in st.detail
    for sim in rack.controllers:  # stopped by their own STOP, then disabled
        assert sim.snapshot().state in (DriveState.DISABLED, DriveState.FAULT)
        assert np.abs(sim.snapshot().velocity).max() < 1e-3


def setpoint_frames(tr) -> list[tuple[str, tuple[str, ...]]]:
    """Every request a recording transport wrote, in order: (op, args as sent)."""
    out = []
    for item in LineCodec().decode_requests(bytes(tr.sent)):
        assert isinstance(item, tuple), item
        _, req = item
        out.append((req.op.value, tuple(str(a) for a in req.args)))
    return out


@pytest.mark.parametrize("mode", MODES)
def test_a_refused_setpoint_stops_the_motion_naming_it(make, clock, plan, mode) -> None:
    """Motor 1's simulator refuses one set-point mid-plan (``SIM REFUSE 1 JUMP``).

    Before, the ERR only counted in ``setpoint_errors``: the execution streamed on and
    ended ``completed``. Now it ends ``setpoint_refused`` naming the controller, the
    command, the drive's code and text and the set-point's plan time; the stop begins
    within one host cycle of the ERR's arrival, and after it begins every frame to every
    controller is the stop's (the frames, read back from the bytes, are the recording).
    """
    m, rack, transports, rec = make(config=MODES[mode], record_bytes=True)
    op = "LSP" if mode == "live" else "SP"
    dt = 1.0 / m.config.rate_hz
    eid, st = execute(
        m, plan, once_at(150, lambda: m.driver.controllers[1].sim("REFUSE", 1, "JUMP"))
    )
    assert st.state is ExecutionState.ABORTED, st.detail
    assert st.reason is EndReason.SETPOINT_REFUSED, st.detail
    # The set-point refused: motor 1's first set-point frame after the SIM frame, the
    # k-th it was sent.
    frames1 = setpoint_frames(transports[1])
    at = next(i for i, (o, a) in enumerate(frames1) if o == "SIM" and a[0] == "REFUSE")
    after = next(i for i in range(at, len(frames1)) if frames1[i][0] == op)
    refused = frames1[after][1]
    k = sum(o == op for o, _ in frames1[:after])
    r = rec.executions[eid]
    p = r.setpoint_positions()
    _, plan_t = r.setpoint_times()
    # The set-points recorded are those executed, in order: live, every set-point frame
    # sent to every controller; buffered, the records queued before the cut that it kept,
    # then the stop's (what the cut dropped was never executed, and is not recorded).
    xy = slice(0, 2) if op == "LSP" else slice(1, 3)
    for i, tr in enumerate(transports):
        frames = setpoint_frames(tr)
        if mode == "live":
            executed = [a for o, a in frames if o == op]
        else:
            (at_cut,) = [j for j, (o, _) in enumerate(frames) if o == "CUT"]
            cut = int(frames[at_cut][1][0])
            executed = [a for o, a in frames[:at_cut] if o == op and int(a[0]) < cut]
            executed += [a for o, a in frames[at_cut:] if o == op]
        sent = np.array([[float(v) for v in a[xy]] for a in executed])
        assert sent.shape == p[:, i].shape, (i, sent.shape, p.shape)
        np.testing.assert_allclose(sent, p[:, i], atol=1e-7)
    if mode == "live":
        assert plan_t[k] == pytest.approx(151 * dt, abs=EPS)  # the cycle after the hook's
        refused_plan_t = plan_t[k]
    else:
        refused_plan_t = int(refused[0]) * 1e-6  # no approach: trajectory time is plan time
        assert np.nanmax(plan_t) < refused_plan_t  # cut with what came after it: never run
    assert (
        f"motor 1: controller motor1 refused set-point {op} at plan t = {refused_plan_t:.4f} s"
        in st.detail
    ), st.detail
    assert st.detail.endswith("JUMP injected (0 more to refuse)"), st.detail
    # Within one host cycle of the ERR's arrival, the stop began ...
    (ev,) = [e for e in r.events if e.kind == "refused"]
    assert ev.data["controller"] == "motor1" and ev.data["op"] == op
    assert ev.data["code"] == "JUMP" and ev.data["plan_t"] == pytest.approx(refused_plan_t)
    stop = next(e for e in r.events if e.kind == "stop")
    assert stop.data["reason"] == "setpoint_refused"
    assert 0.0 <= stop.t - ev.data["arrived"] <= dt + EPS, (stop.t, ev.data)
    # ... and from then on only the stop was sent: no set-point of the plan to anyone.
    first_stop = int(np.flatnonzero(np.isnan(plan_t))[0])
    assert np.isnan(plan_t[first_stop:]).all()
    if mode == "live":
        assert first_stop == k + 1  # the very next cycle
    else:  # the cut dropped the refused record and everything after it, on every
        # controller; every record sent after it is the stop's
        for tr in transports:
            frames = setpoint_frames(tr)
            (at_cut,) = [i for i, (o, _) in enumerate(frames) if o == "CUT"]
            cut = int(frames[at_cut][1][0])
            assert cut <= int(refused[0])
            after_cut = [int(a[0]) for o, a in frames[at_cut:] if o == "SP"]
            assert len(after_cut) == len(plan_t) - first_stop and min(after_cut) >= cut
    sims = rack.controllers
    assert [sum("REFUSED" in h for _, h in s.history) for s in sims] == [0, 1, 0]
    clock.sleep(0.05)  # disabled near rest (below 10 mm/s): the brakes hold them
    for sim in sims:  # the host's controlled stop, then disabled: no drive fault
        snap = sim.snapshot()
        assert snap.state is DriveState.DISABLED and not snap.faults, sim.history[-5:]
        assert np.abs(snap.velocity).max() < 1e-3


def test_a_stop_before_trajectory_time_0_is_the_hosts_own_stop(make, clock, plan) -> None:
    """A stop asked in the loop's first cycle, before the queues start (``start_delay``).

    The cut keeps the first set-point (the start) and the host's stop is queued from
    it: the motion ends ``stop_requested`` under the host's control, with no failed cut
    and no controller's own stop. (Before, the cut was at -9 ms, which the controllers
    refused, and their own stops ended the motion.) The stop ramps down the plan's
    first acceleration like any stop, so the motors move a little (0.55 mm here).
    """
    m, rack, _, rec = make(config=BUFFERED)
    before = [sim.snapshot().position.copy() for sim in rack.controllers]
    eid, st = execute(m, plan, once_at(0, m.stop))
    assert st.state is ExecutionState.STOPPED and st.reason is EndReason.STOP_REQUESTED, st.detail
    stops = [e.detail for e in rec.executions[eid].events if e.kind == "stop"]
    assert not any("cut failed" in d or "own stop" in d for d in stops), stops
    clock.sleep(0.05)
    for sim, p0 in zip(rack.controllers, before, strict=True):
        snap = sim.snapshot()
        assert snap.state is DriveState.DISABLED and not snap.faults, sim.history[-5:]
        assert np.linalg.norm(snap.position - p0) < 1e-3


def test_a_setpoint_refused_in_the_fill_means_no_queue_is_started(make, clock, plan) -> None:
    """Motor 1 refuses the first set-point of the buffered fill (``SIM REFUSE 1 JUMP``).

    The driver's barrier waits for every reply to the fill, the refusal among them,
    before RUN: the motion ends ``setpoint_refused`` naming that set-point, no RUN is
    sent to any controller, and no motor moves. (Before, the three queues started and
    the first cycle stopped them, one of them with a hole in its queue.)
    """
    m, rack, transports, rec = make(config=BUFFERED, record_bytes=True)
    m.driver.controllers[1].sim("REFUSE", 1, "JUMP")
    before = [sim.snapshot().position.copy() for sim in rack.controllers]
    eid, st = execute(m, plan)
    assert st.state is ExecutionState.ABORTED, st.detail
    assert st.reason is EndReason.SETPOINT_REFUSED, st.detail
    assert "motor 1: controller motor1 refused set-point SP at plan t = 0.0000 s" in st.detail
    stops = [e.detail for e in rec.executions[eid].events if e.kind == "stop"]
    assert any(d.startswith("refused before RUN: nothing moved") for d in stops), stops
    for tr in transports:
        assert "RUN" not in [op for op, _ in setpoint_frames(tr)]
    clock.sleep(0.05)
    for sim, p0 in zip(rack.controllers, before, strict=True):
        snap = sim.snapshot()
        assert snap.state is DriveState.DISABLED and not snap.faults, sim.history[-5:]
        np.testing.assert_allclose(snap.position, p0, atol=1e-12)


@pytest.mark.parametrize("mode", MODES)
def test_a_controller_refusing_the_stop_too_gets_its_own_stop(make, clock, plan, mode) -> None:
    """Motor 1 refuses every set-point from mid-plan on, the host's stop's too: the
    controllers' own stops (``STOP``) end the motion, still named after the first refusal."""
    m, rack, _, rec = make(config=MODES[mode])
    eid, st = execute(
        m, plan, once_at(150, lambda: m.driver.controllers[1].sim("REFUSE", 1000, "LIMIT"))
    )
    assert st.state is ExecutionState.ABORTED and st.reason is EndReason.SETPOINT_REFUSED
    assert st.detail.startswith("motor 1: controller motor1 refused set-point"), st.detail
    assert "LIMIT injected (999 more to refuse)" in st.detail, st.detail
    stops = [e.detail for e in rec.executions[eid].events if e.kind == "stop"]
    assert any("during the stop, motor 1: controller motor1 refused" in d for d in stops), stops
    assert any(d.endswith("the controllers' own stop") for d in stops), stops
    clock.sleep(0.05)
    for sim in rack.controllers:
        snap = sim.snapshot()
        assert snap.state in (DriveState.DISABLED, DriveState.FAULT), sim.history[-5:]
        assert np.abs(snap.velocity).max() < 1e-3


def test_a_refusal_from_before_the_execution_does_not_stop_it(make, plan) -> None:
    """A refusal the links kept from earlier (here: a set-point sent outside any
    execution) is not this execution's."""
    m, _, _, _ = make(config=LIVE)
    c = m.driver.controllers[0]
    c.configure(StreamMode.LIVE, 0.035)
    c.send_live(np.array([5.0, 0.0]), np.zeros(2))  # refused: LIMIT (the motor is disabled)
    _, st = execute(m, plan)
    assert st.state is ExecutionState.COMPLETED, st.detail


@pytest.mark.parametrize("mode", MODES)
def test_estop_goes_to_the_controllers_at_once_and_latches(make, plan, mode) -> None:
    m, rack, _, rec = make(config=MODES[mode])
    outcome = []
    eid, st = execute(m, plan, once_at(150, lambda: outcome.append(m.estop("test"))))
    assert st.state is ExecutionState.ABORTED and st.reason is EndReason.ESTOP, (st.detail, outcome)
    (done,) = outcome
    assert done.execution_id == eid and done.escalated is None and not done.already_latched
    assert done.controllers == ("latched",) * 3
    for sim in rack.controllers:
        assert sim.snapshot().faults & Fault.ESTOP
    assert rec.executions[eid].reason is EndReason.ESTOP


@pytest.mark.parametrize("mode", MODES)
def test_an_estop_during_a_controlled_stop_escalates_it(make, plan, mode) -> None:
    """The first e-stop escalates the stop under way; a second one at once after (the
    execution still stopping) escalates nothing: the first did."""
    m, rack, _, rec = make(config=MODES[mode])
    outcome = []

    def hook(k: int) -> None:
        if k >= 150 and not hook.stopped:
            hook.stopped = True
            m.stop()
        elif hook.stopped and not outcome and m.status().state is ExecutionState.STOPPING:
            outcome.append(m.estop("during the stop"))
            assert m.status().state is ExecutionState.STOPPING  # the loop is here: not yet
            outcome.append(m.estop("second"))

    hook.stopped = False
    eid, st = execute(m, plan, hook)
    first, second = outcome
    assert first.escalated == "stop_requested" and not first.already_latched
    assert second.escalated is None, second
    assert second.already_latched and second.reason == "during the stop"
    assert second.execution_id == eid
    assert st.state is ExecutionState.ABORTED and st.reason is EndReason.ESTOP, st.detail
    assert "during a stop for stop_requested" in st.detail
    assert rec.executions[eid].reason is EndReason.ESTOP
    for sim in rack.controllers:
        assert sim.snapshot().faults & Fault.ESTOP  # the controllers received it


@pytest.mark.parametrize("mode", MODES)
def test_a_drain_stops_the_motion_and_refuses_new_ones_until_released(make, plan, mode) -> None:
    m, rack, _, rec = make(config=MODES[mode])
    stopped = []
    eid, st = execute(m, plan, once_at(150, lambda: stopped.append(m.drain(1, "SIGTERM"))))
    assert stopped == [eid]
    assert st.state is ExecutionState.STOPPED and st.reason is EndReason.SHUTDOWN, st.detail
    assert "the service is shutting down (SIGTERM)" in st.detail
    assert st.plan_time is not None and st.plan_time < plan.duration
    for sim in rack.controllers:  # a controlled stop: no fault latched (no e-stop)
        assert not sim.snapshot().faults, sim.history[-5:]
    assert m.drain(2, "SIGINT") is None  # nothing moving now
    for attempt in (lambda: m.start(plan, approach=True), m.home):
        with pytest.raises(ExecutionRefusedError) as info:
            attempt()
        assert [r.check for r in info.value.refusals] == ["shutdown"]
        assert "the service is shutting down (SIGTERM)" in info.value.refusals[0].detail
    m.release_drain(1)
    with pytest.raises(ExecutionRefusedError):  # holder 2 still holds one
        m.admit()
    m.release_drain(2)
    m.release_drain(3)  # holds none: nothing happens
    _, again = execute(m, plan, approach=True)
    assert again.state is ExecutionState.COMPLETED, again.detail
    assert rec.executions[eid].reason is EndReason.SHUTDOWN


def test_a_drain_that_comes_while_a_launch_checks_stops_it_in_its_first_cycle(
    make, plan, monkeypatch
) -> None:
    """Drained after the launch's checks passed and before it started: the new
    execution's stop is asked for in its first cycle (reason shutdown)."""
    import hw_adapter.execution.manager as manager_module

    m, _, _, rec = make()
    checks = manager_module.check_track

    def check_then_drain(*args, **kwargs):
        refusals = checks(*args, **kwargs)
        m.drain(7, "SIGTERM")  # the admission is already past: only the launch can see it
        return refusals

    monkeypatch.setattr(manager_module, "check_track", check_then_drain)
    eid, st = execute(m, plan)
    assert st.state is ExecutionState.STOPPED and st.reason is EndReason.SHUTDOWN, st.detail
    stops = [e for e in rec.executions[eid].events if e.kind == "stop"]
    assert stops and stops[0].data["reason"] == "shutdown", stops
    assert stops[0].t <= 1.0 / m.config.rate_hz, stops  # asked for in its first cycle


def test_estop_latches_until_reset_and_reset_refused_while_fault_persists(make, plan) -> None:
    m, rack, _, _ = make()
    _, st = execute(m, plan, once_at(150, lambda: m.estop("test")))
    assert st.state is ExecutionState.ABORTED and st.reason is EndReason.ESTOP
    again = m.estop("second")
    assert again.already_latched and again.reason == "test" and again.execution_id is None
    with pytest.raises(ExecutionRefusedError) as info:
        m.start(plan, approach=True)
    assert {r.check for r in info.value.refusals} >= {"estop"}
    with rack.controllers[1].lock:
        rack.controllers[1].estop_input = True
    with pytest.raises(ResetRefusedError) as refused:
        m.reset()
    assert "ESTOP_INPUT" in str(refused.value)
    with rack.controllers[1].lock:
        rack.controllers[1].estop_input = False
    m.reset()
    _, st = execute(m, plan, approach=True)
    assert st.state is ExecutionState.COMPLETED, st.detail


def _replug(rack, transports, motor: int) -> None:
    """Mend a :meth:`~hw_adapter.transport.LoopbackTransport.cut` link, as a cable plugged in."""
    peer = transports[motor].peer
    peer.broken = False
    rack.controllers[motor].attach(peer.write)


def test_a_reset_reconnects_a_lost_link_and_homing_is_required_after(make, plan) -> None:
    """A pulled cable at rest: every command fails (the link is lost) until a reset,
    which closes and connects the three again (one still unplugged: the reset fails,
    naming it, and the next one tries again); the position is unknown then, so a start
    is refused until homing, after which a plan runs to its end."""
    m, rack, transports, _ = make()
    transports[0].cut()
    assert "link cut" in m.controller_status().error
    with pytest.raises(HardwareError, match="motor 0: no reply to HELLO"):
        m.reset()  # still unplugged
    _replug(rack, transports, 0)
    m.reset()
    status = m.controller_status()
    assert status.connected and status.homing_required, status
    with pytest.raises(ExecutionRefusedError) as info:
        m.start(plan, approach=True)
    assert [r.check for r in info.value.refusals] == ["homing"], info.value.refusals
    m.home()
    assert not m.controller_status().homing_required
    _, st = execute(m, plan, approach=True)
    assert st.state is ExecutionState.COMPLETED, st.detail


def test_a_reset_leaves_an_estop_latched_during_it(make, monkeypatch) -> None:
    """An e-stop pressed while a reset runs (here: while it clears the controllers'
    faults) stays latched: the reset is refused, saying so, instead of releasing it."""
    m, _, _, _ = make()
    clear = m.driver.reset

    def pressed_meanwhile():
        refused = clear()
        m.estop("pressed during the reset")
        return refused

    monkeypatch.setattr(m.driver, "reset", pressed_meanwhile)
    with pytest.raises(ResetRefusedError, match="an e-stop latched during the reset"):
        m.reset()
    assert m.estop_reason == "pressed during the reset"
    monkeypatch.setattr(m.driver, "reset", clear)
    m.reset()  # a reset after it releases it
    assert m.estop_reason is None


def _in_thread(target) -> threading.Thread:
    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread


def _held(monkeypatch, target: object, name: str) -> tuple[threading.Event, threading.Event]:
    """``target.name()`` waits, once called, until released: (called, release)."""
    inside, release = threading.Event(), threading.Event()
    method = getattr(target, name)

    def held() -> None:
        inside.set()
        assert release.wait(TIMEOUT), "never released"
        method()

    monkeypatch.setattr(target, name, held)
    return inside, release


def test_the_history_is_read_while_homing_holds_the_manager(make, monkeypatch) -> None:
    """The telemetry reads the executions' history every period: it must not wait for a
    homing (seconds on real drives; the service then said the adapter was not
    answering)."""
    m, _, _, _ = make()
    inside, release = _held(monkeypatch, m.driver, "home")
    homing = _in_thread(m.home)
    try:
        assert inside.wait(TIMEOUT)
        reader = _in_thread(lambda: m.recent())
        reader.join(TIMEOUT)  # a liveness bound
        assert not reader.is_alive(), "the history waited for the homing"
    finally:
        release.set()
        homing.join(TIMEOUT)
    assert not homing.is_alive()


def test_the_controller_status_during_a_reconnect_says_so_at_once(make, monkeypatch) -> None:
    """While a reset reconnects the controllers, their status is not asked (the driver is
    being closed and connected) and does not wait: it says it is reconnecting."""
    m, rack, transports, _ = make()
    transports[0].cut()
    _replug(rack, transports, 0)
    inside, release = _held(monkeypatch, m.driver, "connect")
    resetting = _in_thread(m.reset)
    try:
        assert inside.wait(TIMEOUT)
        seen = []
        reader = _in_thread(lambda: seen.append(m.controller_status()))
        reader.join(TIMEOUT)  # a liveness bound
        assert seen, "the status waited for the reconnect"
        assert not seen[0].connected and "reconnecting" in seen[0].error, seen[0]
        assert seen[0].homing_required
    finally:
        release.set()
        resetting.join(TIMEOUT)
    assert not resetting.is_alive()
    assert m.controller_status().connected


def test_homing_checks_every_controller_before_moving_any(make) -> None:
    m, rack, _, _ = make()
    m.driver.controllers[1].sim("FAULT", "FOLLOWING")
    before = [len(s.history) for s in rack.controllers]
    with pytest.raises(HomingRefusedError) as info:
        m.home()
    assert info.value.problems == ("motor 1: faults FOLLOWING; reset first",)
    for sim, n in zip(rack.controllers, before, strict=True):
        assert not any("HOMING" in h for _, h in sim.history[n:])  # nothing moved


def test_start_beyond_tolerance_is_refused_unless_an_approach_is_asked(make, plan) -> None:
    start = plan.motors[0] + np.array([[0.005, 0.0], [0.0, 0.0], [0.0, -0.004]])
    m, _rack, transports, _ = make(start=start, record_bytes=True)
    with pytest.raises(ExecutionRefusedError) as info:
        m.start(plan)
    assert info.value.refusals[0].check == "start_tolerance"
    assert info.value.refusals[0].motor_axis == "motor 0"
    for tr in transports:
        assert not {"LSP", "SP"} & set(tr.sent_ops())
    _, st = execute(m, plan, approach=True)
    assert st.state is ExecutionState.COMPLETED, st.detail


def test_launch_checks_again_that_the_motors_did_not_move_since_the_approval(make, plan) -> None:
    m, _rack, _, _ = make()
    approved = approve(plan, m.robot, m.limits, m.admit())
    _, st = execute(m, plan)  # the motors end 10 cm away
    assert st.state is ExecutionState.COMPLETED
    with pytest.raises(ExecutionRefusedError) as info:
        m.launch(approved)
    assert [r.check for r in info.value.refusals] == ["start_tolerance"]
    assert "moved since the plan was checked" in info.value.refusals[0].detail


def test_crash_marker_aborts_on_restart_and_requires_homing(clock, plan) -> None:
    rec = InMemoryRecorder()
    rec.begin("crashed", "p1", {})
    m, rack, _ = sim_manager(recorder=rec, time=clock)
    with virtual_execution(clock), m:
        assert m.recovered == ["crashed"]
        assert rec.executions["crashed"].state is ExecutionState.ABORTED
        assert rec.executions["crashed"].reason is EndReason.ADAPTER_CRASH
        with pytest.raises(ExecutionRefusedError) as info:
            m.start(plan)
        assert info.value.refusals[0].check == "homing"
        assert m.controller_status().homing_required
        m.home()
        assert not m.homing_required
    rack.close()


def test_transition_table() -> None:
    check_transition(ExecutionState.PENDING, ExecutionState.RUNNING)
    check_transition(ExecutionState.STOPPING, ExecutionState.STOPPED)
    for old, new in [
        (ExecutionState.COMPLETED, ExecutionState.RUNNING),
        (ExecutionState.STOPPED, ExecutionState.ABORTED),
        (ExecutionState.RUNNING, ExecutionState.PENDING),
        (ExecutionState.STOPPING, ExecutionState.RUNNING),
    ]:
        with pytest.raises(InvalidTransitionError):
            check_transition(old, new)
    assert EndReason.SHUTDOWN.terminal_state is ExecutionState.STOPPED
    assert EndReason.FOLLOWING_ERROR.terminal_state is ExecutionState.ABORTED


def test_an_abort_is_logged_at_warning_a_completion_at_info(make, plan, caplog) -> None:
    """What the adapter process's log shows of an execution's end."""
    import logging

    caplog.set_level(logging.INFO, logger="hw_adapter.execution")
    m, _, _, _ = make()
    done, st = execute(m, plan)
    assert st.state is ExecutionState.COMPLETED, st.detail
    eid, st = execute(m, plan, once_at(50, lambda: m.estop("log test")), approach=True)
    assert st.state is ExecutionState.ABORTED
    ends = {
        r.getMessage().split(":")[0]: r.levelno
        for r in caplog.records
        if r.getMessage().startswith(("execution " + done[:8], "execution " + eid[:8]))
    }
    assert ends[f"execution {done[:8]} completed"] == logging.INFO, ends
    assert ends[f"execution {eid[:8]} aborted"] == logging.WARNING, ends
