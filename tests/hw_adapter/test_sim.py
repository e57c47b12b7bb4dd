"""The simulated controllers: at least as strict as a real drive, and impossible to crash.

Each case of issue 12 ("the simulator can run away") is a test here that shows
the motor does not move beyond the following-error limit, and the TCP server
survives every frame. The controllers run on a fake clock, driven cycle by
cycle; nothing here waits on the wall clock except the TCP test's replies.
"""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hw_adapter import safety
from hw_adapter.controller import ProtocolController
from hw_adapter.demo import DEMO_LIMITS
from hw_adapter.mock import MockController, mock_driver
from hw_adapter.protocol import (
    MAX_LINE,
    DriveState,
    Fault,
    Frame,
    Kind,
    LineCodec,
    Op,
    Request,
    StatusReport,
    TrackingReport,
    crc16,
)
from hw_adapter.sim import DriveParams, RobotTwin, SimRack, engine
from hw_adapter.sim.commands import Signature
from hw_adapter.transport import TcpTransport
from planner import Limits, Plan, Pose, Robot, plan_path
from tests.support.realtime import TIMEOUT

PERIOD = 1e-3
FOLLOWING = DriveParams().following_limit


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class Bench:
    """A rack of three controllers on a fake clock, spoken to in frames."""

    def __init__(
        self,
        motors: np.ndarray | None = None,
        robot: Robot | None = None,
        params: DriveParams | None = None,
    ) -> None:
        self.robot = robot or Robot.paper()
        self.clock = FakeClock()
        start = self.robot.inverse_kinematics(self.robot.home_pose()) if motors is None else motors
        self.rack = SimRack.for_robot(start, params, robot=self.robot, clock=self.clock)
        self.start = np.array(start, dtype=float)
        self._rx = [LineCodec() for _ in range(3)]
        self.frames: list[list[Frame]] = [[], [], []]
        self._seq = 0
        for i, c in enumerate(self.rack.controllers):
            c.attach(lambda data, i=i: self.frames[i].extend(self._rx[i].decode(data)))

    def raw(self, i: int, data: bytes) -> list[Frame]:
        """Feed bytes to controller ``i``; the frames it sent in answer."""
        before = len(self.frames[i])
        self.rack.controllers[i].feed(data)
        return self.frames[i][before:]

    def send(self, i: int, op: Op | str, *args: object) -> Frame:
        """One request; its reply."""
        self._seq += 1
        if isinstance(op, Op):
            data = LineCodec().encode(self._seq, Request(op, args))
        else:  # a name the codec would not write
            body = " ".join([str(self._seq), op, *map(str, args)]).encode()
            data = body + b"*%04X\n" % crc16(body)
        replies = [f for f in self.raw(i, data) if f.ack == self._seq]
        assert len(replies) == 1, f"{op} {args}: {replies}"
        return replies[0]

    def ok(self, i: int, op: Op, *args: object) -> Frame:
        reply = self.send(i, op, *args)
        assert reply.kind in (Kind.OK, Kind.FB), f"{op} {args}: {reply.payload}"
        return reply

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / PERIOD)):
            self.clock.t += PERIOD
            self.rack.tick()

    def ready(self, mode: str = "LIVE") -> None:
        """Homed, enabled, in ``mode``, watchdog 50 ms."""
        for i in range(3):
            self.ok(i, Op.HOME)
        self.run(0.1)
        for i in range(3):
            self.ok(i, Op.MODE, mode)
            self.ok(i, Op.WDOG, 50_000)
            self.ok(i, Op.ENABLE)
        self.run(0.05)

    def translate(self, offset: np.ndarray, velocity: np.ndarray) -> None:
        """Live set-points moving every motor by ``offset`` (2,) m at ``velocity`` (2,) m/s.

        The same displacement of the three motors translates the platform; one
        motor moving alone by a few centimetres would tilt it into a
        singularity (the twin would show that too).
        """
        for i in range(3):
            self.ok(i, Op.LSP, *(self.start[i] + offset), *velocity)

    def status(self, i: int) -> StatusReport:
        payload = self.ok(i, Op.STATUS).payload
        assert isinstance(payload, StatusReport)
        return payload

    def positions(self) -> np.ndarray:
        return np.array([c.snapshot().position for c in self.rack.controllers])

    def travel(self) -> float:
        """Largest distance of a motor from where it started, m."""
        return float(np.abs(self.positions() - self.start).max())


@pytest.fixture
def bench() -> Bench:
    b = Bench()
    b.ready()
    return b


# --- The cases of issue 12 ---------------------------------------------------


@pytest.mark.parametrize(
    ("offset", "code"),
    [((-0.5, 0.0), "JUMP"), ((0.0, 0.5), "LIMIT"), ((0.5, 0.0), "LIMIT"), ((0.0, 5.0), "LIMIT")],
)
def test_a_setpoint_far_away_is_refused_and_nothing_moves(bench: Bench, offset, code) -> None:
    """Was: one set-point 0.5 m away moved the motor 511 mm; 5 m left it running at 1 m/s."""
    p = bench.start[0] + np.array(offset)
    reply = bench.send(0, Op.LSP, *p, 0.0, 0.0)
    assert reply.kind is Kind.ERR and reply.payload[0] == code, reply.payload
    bench.run(3.0)
    assert bench.travel() < 1e-6
    st = bench.status(0).feedback
    assert st.state is DriveState.ENABLED and not st.faults
    assert np.abs(st.velocity).max() < 1e-6


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e999", "NaN", "0x1p3", "1_0"])
@pytest.mark.parametrize("where", range(4))
def test_non_finite_or_unwritten_numbers_are_refused(bench: Bench, value: str, where: int) -> None:
    """Was: NaN set-points accepted, the position became NaN; inf ran away."""
    args: list[object] = [*bench.start[1], 0.0, 0.0]
    args[where] = value
    reply = bench.send(1, "LSP", *args)
    assert reply.kind is Kind.ERR and reply.payload[0] == "ARG", reply.payload
    assert ["x", "y", "vx", "vy"][where] in reply.payload[1]
    bench.run(0.5)
    assert np.all(np.isfinite(bench.positions())) and bench.travel() < 1e-6


def test_a_setpoint_faster_than_the_motor_is_refused(bench: Bench) -> None:
    reply = bench.send(2, Op.LSP, *bench.start[2], 1.2, 0.0)
    assert reply.kind is Kind.ERR and reply.payload[0] == "SPEED"


def test_a_live_stream_that_jumps_is_refused_and_its_motion_goes_on(bench: Bench) -> None:
    x, y = bench.start[0]
    for k in range(20):
        bench.ok(0, Op.LSP, x + 1e-4 * k, y, 0.1, 0.0)
        bench.run(PERIOD)
    jump = bench.send(0, Op.LSP, x + 0.05, y, 0.1, 0.0)
    assert jump.kind is Kind.ERR and jump.payload[0] == "JUMP"
    assert bench.ok(0, Op.LSP, x + 2e-3, y, 0.1, 0.0).kind is Kind.FB  # the stream continues
    bench.run(0.3)  # no more set-points: the watchdog stops it where it was
    st = bench.status(0).feedback
    assert st.faults & Fault.WATCHDOG
    assert abs(st.position[0] - (x + 2e-3)) < FOLLOWING


def test_a_buffered_step_of_300_mm_in_1_ms_is_refused_and_nothing_moves() -> None:
    """Was: a 300 mm step in 1 ms ran away like the live jumps."""
    b = Bench()
    b.ready("BUFFERED")
    x, y = b.start[0]
    b.ok(0, Op.SP, 0, x, y, 0.0, 0.0)
    step = b.send(0, Op.SP, 1000, x - 0.3, y, 0.0, 0.0)
    assert step.kind is Kind.ERR and step.payload[0] == "SPEED", step.payload
    b.ok(0, Op.SP, 2000, x, y, 0.0, 0.0)
    b.ok(0, Op.RUN, 1000)
    b.ok(0, Op.END)
    b.run(1.0)
    assert b.travel() < 1e-6
    assert b.status(0).feedback.state is DriveState.ENABLED  # the trajectory ran, and was still


def test_a_buffered_trajectory_must_start_where_the_motor_is() -> None:
    b = Bench()
    b.ready("BUFFERED")
    x, y = b.start[1]
    first = b.send(1, Op.SP, 0, x - 0.25, y, 0.0, 0.0)
    assert first.kind is Kind.ERR and first.payload[0] == "JUMP"
    assert b.send(1, Op.RUN, 0).kind is Kind.ERR  # nothing queued
    b.run(0.5)
    assert b.travel() < 1e-6


def test_setpoints_already_due_are_refused_as_late() -> None:
    b = Bench()
    b.ready("BUFFERED")
    b.ok(2, Op.WDOG, 1_000_000)  # no watchdog stop while the queue is dry
    x, y = b.start[2]
    for k in range(5):
        b.ok(2, Op.SP, 10_000 * k, x, y, 0.0, 0.0)
    b.ok(2, Op.RUN, 0)
    b.run(0.06)  # trajectory time is now past the queue: it ran dry, holding
    late = b.send(2, Op.SP, 50_000, x, y, 0.0, 0.0)
    assert late.kind is Kind.ERR and late.payload[0] == "LATE"


@pytest.mark.parametrize("mode", ["LIVE", "BUFFERED"])
def test_sim_refuse_refuses_the_next_setpoints_as_a_drive_would(mode: str) -> None:
    """``SIM REFUSE <n> <code>``: the next ``n`` set-points get ``ERR <code>`` and change
    nothing (not followed, not queued, not fed to the watchdog); the one after is taken."""
    b = Bench()
    b.ready(mode)
    sim = b.rack.controllers[0]
    x, y = b.start[0]

    def setpoint(k: int) -> Frame:
        p = (x + 1e-5 * k, y, 0.01, 0.0)
        return b.send(0, Op.LSP, *p) if mode == "LIVE" else b.send(0, Op.SP, 1000 * k, *p)

    assert b.ok(0, Op.SIM, "REFUSE", 2, "LIMIT").payload == ("SIM", "REFUSE", "2", "LIMIT")
    last_rx = sim.snapshot().last_rx
    b.run(PERIOD)
    replies = [setpoint(k) for k in range(3)]
    assert [(f.kind, f.payload[:1]) for f in replies[:2]] == [(Kind.ERR, ("LIMIT",))] * 2
    assert replies[0].payload[1] == "injected (1 more to refuse)"
    assert replies[1].payload[1] == "injected (0 more to refuse)"
    assert replies[2].kind is Kind.FB  # the third is taken
    assert [h for _, h in sim.history if h.startswith("REFUSED")] == [
        "REFUSED LIMIT injected (1 more to refuse)",
        "REFUSED LIMIT injected (0 more to refuse)",
    ]
    assert sim.snapshot().last_rx > last_rx  # fed by the accepted one only
    if mode == "BUFFERED":
        assert b.status(0).feedback.queue == 1  # only the accepted record is queued
    b.ok(0, Op.SIM, "REFUSE", 5, "JUMP")
    b.ok(0, Op.SIM, "REFUSE", 0, "JUMP")  # 0: refuse nothing more
    assert setpoint(3).kind is Kind.FB


def test_a_controlled_stop_starts_from_the_measured_state_not_the_target(bench: Bench) -> None:
    """Was: the controller's own stop started from its commanded target."""
    sim = bench.rack.controllers[0]
    v = 0.5
    for k in range(60):  # a step to 0.5 m/s: at the force limit, the motors lag their targets
        bench.translate(np.array([v * PERIOD * k, 0.0]), np.array([v, 0.0]))
        bench.run(PERIOD)
        before = sim.snapshot()
        if before.reference[0] - before.position[0] > 3e-3:
            break
    lag = before.reference[0] - before.position[0]
    assert lag > 3e-3, f"the motor should lag its target, lags {lag * 1e3:.2f} mm"
    for i in range(3):
        bench.ok(i, Op.STOP)
    bench.run(PERIOD)
    after = sim.snapshot()
    # The stop's reference continues from the measured state, not from the target:
    np.testing.assert_allclose(
        after.reference, before.position + before.velocity * PERIOD, atol=3e-4
    )
    bench.run(1.0)
    end = sim.snapshot()
    assert end.state is DriveState.DISABLED and np.abs(end.velocity).max() < 1e-3
    speed = abs(before.velocity[0])
    p = sim.params
    bound = speed**2 / (2 * p.stop_acceleration) + speed * p.stop_acceleration / p.stop_jerk
    assert end.position[0] - before.position[0] <= bound + 1e-3


def test_a_stop_that_cannot_be_followed_trips_the_drive() -> None:
    """The drive's own stop is supervised too: past the limit it disables at once.

    A stop asking 300 m/s^2 of a motor that has 13 N leaves it behind its own
    stopping reference; a 3 mm following-error limit then trips the drive,
    whose brake stops the motor.
    """
    params = DriveParams(stop_acceleration=300.0, stop_jerk=1e6, following_limit=0.003)
    b = Bench(params=params)
    b.ready()
    sim = b.rack.controllers[1]
    a, v = -5.0, -0.5  # a gentle ramp to 0.5 m/s the motors follow closely
    for k in range(150):
        t = k * PERIOD
        s, u = (0.5 * a * t * t, a * t) if a * t > v else (v * t - 0.5 * v * v / a, v)
        b.translate(np.array([s, 0.0]), np.array([u, 0.0]))
        b.run(PERIOD)
    moving = sim.snapshot()
    assert moving.state is DriveState.MOVING and moving.velocity[0] < -0.45
    for i in range(3):
        b.ok(i, Op.STOP)
    b.run(0.3)
    snap = sim.snapshot()
    assert snap.state is DriveState.FAULT and snap.faults == Fault.FOLLOWING
    assert any("while_stopping" in h for _, h in sim.history)
    assert np.abs(snap.velocity).max() < 1e-3
    assert abs(snap.position[0] - moving.position[0]) < 0.02  # braked, not run on


# --- Every command and argument is checked -------------------------------------


@pytest.mark.parametrize(
    ("op", "args", "code"),
    [
        ("BOGUS", (), "OP"),
        ("lsp", (0, 0, 0, 0), "OP"),
        (Op.SIM, ("FAULT", "BOGUS"), "ARG"),
        (Op.SIM, ("FAULT", "NONE"), "ARG"),
        (Op.SIM, ("FAULT",), "ARG"),
        (Op.SIM, ("WARP",), "ARG"),
        (Op.SIM, (), "ARG"),
        (Op.SIM, ("BLOCK", 2, 1), "ARG"),
        (Op.SIM, ("REPLY", "lose", 3), "ARG"),
        (Op.SIM, ("MUTE", -5), "ARG"),
        (Op.SIM, ("REFUSE", 3), "ARG"),
        (Op.SIM, ("REFUSE", 1001, "JUMP"), "ARG"),
        (Op.SIM, ("REFUSE", -1, "JUMP"), "ARG"),
        (Op.SIM, ("REFUSE", 1, "J" * 40), "ARG"),
        (Op.WDOG, (5,), "ARG"),
        (Op.WDOG, ("20000x",), "ARG"),
        (Op.MODE, ("FAST",), "ARG"),
        (Op.LSP, (0.1, 0.0, 0.0), "ARG"),
        (Op.LSP, (0.1, 0.0, 0.0, 0.0, 0.0), "ARG"),
        (Op.SP, (-5, 0.1, 0.0, 0.0, 0.0), "ARG"),
        # The force feed-forward: both or neither, finite.
        (Op.LSP, (0.1, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0), "ARG"),
        (Op.LSP, (0.1, 0.0, 0.0, 0.0, "nan", 0.0), "ARG"),
        (Op.SP, (5, 0.1, 0.0, 0.0, 0.0, 1.0), "ARG"),
        (Op.SP, (5, 0.1, 0.0, 0.0, 0.0, 1.0, "inf"), "ARG"),
        (Op.RUN, ("soon",), "ARG"),
        (Op.PING, (), "ARG"),
        (Op.PING, ("a" * 40,), "ARG"),
        (Op.HELLO, ("extra",), "ARG"),
        (Op.STOP, ("now",), "ARG"),
    ],
)
def test_every_command_name_and_argument_is_checked(bench: Bench, op, args, code) -> None:
    reply = bench.send(0, op, *args)
    assert reply.kind is Kind.ERR and reply.payload[0] == code, reply.payload
    assert bench.send(0, Op.PING, "alive").payload == ("PONG", "alive")
    bench.run(0.1)
    assert bench.travel() < 1e-6


_WORDS = st.sampled_from(
    [
        *[o.value for o in Op],
        "BLOCK", "ESTOPIN", "FAULT", "DRIVE", "LIMIT", "LIVE", "BUFFERED", "drop", "late",
        "0", "1", "-1", "20000", "1e999", "nan", "inf", "0.1", "-0.2", "9" * 30, "\x7f", "é",
    ]
)  # fmt: skip
"""Words for random requests (not ``REPLY`` or ``MUTE``, which silence replies on purpose)."""


@given(st.lists(st.lists(_WORDS, min_size=1, max_size=7), min_size=1, max_size=12))
@settings(max_examples=150, deadline=None, derandomize=True)
def test_no_request_raises_and_each_gets_exactly_one_answer(requests: list[list[str]]) -> None:
    b = Bench()
    c = b.rack.controllers[0]
    for k, words in enumerate(requests):
        body = " ".join([str(k), *words]).encode("utf-8")
        replies = [f for f in b.raw(0, body + b"*%04X\n" % crc16(body)) if f.kind is not Kind.EVT]
        if body.isascii() and len(body) + 6 <= MAX_LINE:
            assert [f.ack for f in replies] == [k], (words, replies)
        b.run(0.005)
    assert np.all(np.isfinite(b.positions()))
    assert b.travel() < FOLLOWING  # no word here makes a set-point near the motor
    assert c.snapshot().state in tuple(DriveState)


def test_garbage_and_overlong_lines_get_no_answer_and_hurt_nothing(bench: Bench) -> None:
    for data in (b"\x00\xff garbage\n", b"A" * 500 + b"\n", b"1 PING x*0000\n", b"*\n" * 3):
        assert bench.raw(0, data) == []
    assert bench.send(0, Op.PING, "still").payload == ("PONG", "still")


def test_a_simulator_bug_is_answered_and_the_controller_lives_on(
    bench: Bench, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*args: object) -> None:
        raise ZeroDivisionError("a bug")

    monkeypatch.setitem(engine.COMMANDS, Op.STATUS, engine.Command(Signature(), broken))
    reply = bench.send(0, Op.STATUS)
    assert reply.kind is Kind.ERR and reply.payload == ("INTERNAL", "ZeroDivisionError")
    assert bench.send(0, Op.PING, "ok").payload == ("PONG", "ok")


def test_no_frame_kills_the_tcp_server() -> None:
    """Was: the well-formed frame ``SIM FAULT BOGUS`` killed that controller's server."""
    robot = Robot.paper()
    rack = SimRack.for_robot(robot.inverse_kinematics(robot.home_pose()))
    try:
        port = rack.serve_tcp()[0]
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            frames = LineCodec()

            def ask(seq: int, body: bytes) -> Frame:
                line = b"%d " % seq + body
                s.sendall(line + b"*%04X\n" % crc16(line))
                while True:
                    got = [f for f in frames.decode(s.recv(4096)) if isinstance(f, Frame)]
                    mine = [f for f in got if f.ack == seq]
                    if mine:
                        return mine[0]

            assert ask(1, b"SIM FAULT BOGUS").payload[0] == "ARG"
            s.sendall(b"\xff\xfe rubbish\n" + b"Z" * 1000 + b"\n")
            assert ask(2, b"NOPE 1 2 3").payload[0] == "OP"
            assert ask(3, b"LSP nan nan nan nan").payload[0] == "ARG"
            assert ask(4, b"PING alive").payload == ("PONG", "alive")
        # A new connection is served too.
        c = ProtocolController(TcpTransport("127.0.0.1", port), "m0")
        with c:
            assert c.status().feedback.state is DriveState.DISABLED
    finally:
        rack.close()


# --- Tracking: a plan that needs more than the force limit shows it ----------------


def execute_buffered(
    b: Bench,
    plan: Plan,
    feed_forward: bool = True,
    stall: tuple[float, float] | None = None,
) -> tuple[list[TrackingReport], list[DriveState]]:
    """Queue the whole plan at 1 kHz and run it: each drive's tracking report and end state.

    With ``feed_forward`` each ``SP`` carries the plan's force feed-forward
    (what the host sends). ``stall`` ``(at, length)``, s: the rack's clock
    thread runs no cycle for ``length`` from ``at`` into the motion, then
    catches up in one tick.
    """
    times = np.arange(0.0, plan.duration, PERIOD)
    smp = plan.sample(np.append(times, plan.duration))
    forces = safety.feed_forward(plan, smp)
    t_us = np.round(np.append(times, plan.duration) * 1e6).astype(int)
    t_us[-1] = max(t_us[-1], t_us[-2] + 1)
    for i in range(3):
        for k in range(len(t_us)):
            ff = forces[k, i] if feed_forward else ()
            b.ok(i, Op.SP, int(t_us[k]), *smp.motors[k, i], *smp.motor_velocity[k, i], *ff)
    for i in range(3):
        b.ok(i, Op.RUN, 5_000)
        b.ok(i, Op.END)
    if stall is not None:
        at, length = stall
        b.run(0.005 + at)
        b.clock.t += length
        b.rack.tick()
        b.run(plan.duration + 0.3 - at - length)
    else:
        b.run(plan.duration + 0.3)
    reports, states = [], []
    for i in range(3):
        states.append(b.status(i).feedback.state)
        payload = b.ok(i, Op.TRACK).payload
        assert isinstance(payload, TrackingReport)
        reports.append(payload)
    return reports, states


def _path(robot: Robot) -> list[Pose]:
    home = robot.home_pose()
    return [home, Pose(home.position + np.array([0.08, 0.04, 0.0]), np.eye(3))]


def test_a_feasible_plan_is_tracked_closely_and_never_saturates() -> None:
    robot = Robot.paper()
    plan = plan_path(robot, _path(robot), DEMO_LIMITS)
    b = Bench()
    b.ready("BUFFERED")
    reports, states = execute_buffered(b, plan)
    assert states == [DriveState.ENABLED] * 3  # done, holding the last set-point
    for r in reports:
        assert r.window >= plan.duration
        assert r.saturated_time.max() == 0.0
        assert r.peak_following_error.max() < 2e-4
        assert r.peak_force.max() < 13.0
    assert np.abs(b.positions() - plan.motors[-1]).max() < 1e-5


def test_a_plan_at_the_force_limit_is_tracked_to_a_fraction_of_a_millimetre() -> None:
    """The fastest plan of this robot (an axis at 13 N most of the time), with feed-forward.

    The certificate says the plan needs at most the limit; the twin (the same
    dynamics, integrated independently by RK4 from the drives' forces) shows
    it: with the force feed-forward the position loop only corrects, and the
    peak following error stays far below a millimetre (0.12 mm), while the
    same plan without feed-forward falls about a centimetre behind (the loop
    must build the force from error, and an axis at its limit has no force
    left to catch up).
    """
    robot = Robot.paper()
    plan = plan_path(robot, _path(robot), Limits())
    assert plan.certificate is not None and plan.certificate.ratio("force").ratio > 0.99
    errors = {}
    for feed_forward in (True, False):
        b = Bench()
        b.ready("BUFFERED")
        reports, states = execute_buffered(b, plan, feed_forward)
        errors[feed_forward] = max(r.peak_following_error.max() for r in reports)
        if feed_forward:
            assert states == [DriveState.ENABLED] * 3
            assert np.abs(b.positions() - plan.motors[-1]).max() < 1e-5
    assert errors[True] < 5e-4, f"{errors[True] * 1e3:.3f} mm"
    assert errors[False] > 5e-3, f"{errors[False] * 1e3:.3f} mm"


def test_a_stalled_simulator_catches_up_cycle_by_cycle_and_tracks_as_if_it_had_not() -> None:
    """150 ms without a cycle mid-motion (a busy machine): the twin replays them in order.

    Each replayed cycle sees the queue as it was by its time, so the motion is
    the one an unstalled simulator makes (a real drive's clock never stalls).
    """
    robot = Robot.paper()
    plan = plan_path(robot, _path(robot), Limits())
    runs = []
    for stall in (None, (0.1, 0.15)):
        b = Bench()
        b.ready("BUFFERED")
        reports, states = execute_buffered(b, plan, stall=stall)
        assert states == [DriveState.ENABLED] * 3
        runs.append((max(r.peak_following_error.max() for r in reports), b.positions()))
    assert runs[1][0] == pytest.approx(runs[0][0], rel=1e-6, abs=1e-9)
    assert np.abs(runs[1][1] - runs[0][1]).max() < 1e-9


@pytest.mark.parametrize("why", ["lighter_robot", "forces_above_the_limit"])
def test_an_infeasible_plan_shows_in_the_tracking(why: str) -> None:
    """Planned for a robot a third as heavy, or with 30 N per axis: the twin saturates.

    The drives may also stop on their following-error limit: either way the
    tracking report shows the plan needed more force than the motors have.
    """
    robot = Robot.paper()
    if why == "lighter_robot":
        light = Robot.paper(mass_motor=0.15, mass_link=0.02, mass_platform=0.16)
        plan = plan_path(light, _path(light), Limits())
    else:
        plan = plan_path(robot, _path(robot), Limits(force=30.0))
    fast = plan_path(robot, _path(robot), Limits())  # the fastest this robot can do
    assert plan.duration < 0.9 * fast.duration
    b = Bench()
    b.ready("BUFFERED")
    reports, states = execute_buffered(b, plan)
    for i, state in enumerate(states):
        if state is not DriveState.ENABLED:  # stopped on following error or overspeed
            faults = b.status(i).feedback.faults
            assert faults and faults & (Fault.FOLLOWING | Fault.DRIVE) == faults, faults
    worst_saturated = max(r.saturated_time.max() for r in reports)
    worst_error = max(r.peak_following_error.max() for r in reports)
    assert worst_saturated > 0.02, f"{why}: saturated only {worst_saturated * 1e3:.1f} ms"
    assert worst_error > 5e-4, f"{why}: peak error {worst_error * 1e3:.3f} mm"
    assert max(r.peak_force.max() for r in reports) == pytest.approx(13.0)


def test_the_mock_of_make_run_drives_the_twin_and_reports_tracking() -> None:
    robot = Robot.paper(mass_platform=0.6)
    driver = mock_driver(robot)
    controller = driver.controllers[0]
    assert isinstance(controller, MockController)
    twin = controller.sim.port.twin
    assert isinstance(twin, RobotTwin) and twin.robot is robot
    assert all(c.sim.port.twin is twin for c in driver.controllers)  # one robot
    with controller:
        # The rack's clock thread runs the cycles; wait for its first one (a
        # liveness bound, not a timing assertion: a fast connect can beat it).
        deadline = time.monotonic() + 30.0
        report = controller.tracking()
        while report.window <= 0.0 and time.monotonic() < deadline:
            time.sleep(0.001)
            report = controller.tracking()
        assert isinstance(report, TrackingReport) and report.window > 0  # since power-up
        assert report.saturated_time.max() == 0.0 and report.peak_force.max() < 13.0


def test_a_stall_while_every_drive_is_idle_is_skipped_not_replayed() -> None:
    """200 ms without a cycle while the robot stands enabled (a host busy between motions).

    Nothing moves and nothing is due, so the rack skips the missed cycles: the
    drives' next cycle is of now. Replayed at a few times real time instead,
    they left the drives answering from the past when the next motion started
    (feedback ~0.1 s old, which the host took for a following error).
    """
    b = Bench()
    b.ready("LIVE")
    before, skipped = b.positions(), b.rack.skipped
    b.clock.t += 0.2
    assert not b.rack.tick()  # no backlog left
    assert b.rack.skipped - skipped == pytest.approx(200, abs=1)
    assert b.rack.twin.now() - b.rack.twin.time < PERIOD
    assert np.abs(b.positions() - before).max() < 1e-9  # at rest it stayed at rest
    b.translate(np.array([0.002, 0.0]), np.array([0.0, 0.0]))  # and a motion follows
    b.run(0.1)
    assert b.travel() == pytest.approx(0.002, abs=2e-4)


def test_a_stall_while_homing_or_moving_is_replayed_not_skipped() -> None:
    b = Bench()
    for i in range(3):
        b.ok(i, Op.HOME)
    b.clock.t += 0.05
    while b.rack.tick():
        pass
    assert b.rack.skipped == 0  # every cycle of the homing ran
    assert all(c.state is DriveState.ENABLED and c.homed for c in b.rack.controllers)


class _Frames:
    """A host end's receiver: the frames it was sent."""

    def __init__(self) -> None:
        self.codec = LineCodec()
        self.frames: list[Frame] = []

    def notify(self, data: bytes) -> None:
        self.frames.extend(f for f in self.codec.decode(data) if isinstance(f, Frame))

    def on_error(self, exc: BaseException) -> None:
        pass


class _HeldTick:
    """A thread inside a tick, held there (its vCPU taken away) until :meth:`go_on`.

    It enters the rack's next cycle and stops in the middle of it, holding the
    clock, as the rack's clock thread does when the hypervisor takes its vCPU.
    """

    def __init__(self, rack: SimRack) -> None:
        self.rack = rack
        self.entered = threading.Event()
        self._go_on = threading.Event()
        sim = rack.controllers[-1]
        supervise = sim.supervise

        def held(t: float) -> None:
            if not self.entered.is_set():
                self.entered.set()
                self._go_on.wait()
            supervise(t)

        sim.supervise = held  # type: ignore[method-assign]
        self.thread = threading.Thread(target=rack.tick, name="held-clock", daemon=True)
        self.thread.start()
        assert self.entered.wait(TIMEOUT), "never entered the tick"

    def go_on(self) -> None:
        self._go_on.set()
        self.thread.join(TIMEOUT)


def test_a_request_received_while_the_clock_is_held_is_applied_at_its_arrival() -> None:
    """The clock thread is held inside a tick while the host stalls 80 ms, past the
    drive's 50 ms watchdog, and then sends a set-point: the host's send returns within
    ``keep_up_wait`` (the held thread does not hold it up), and the set-point is
    applied at its arrival, after the cycles due before it, which see the stall: the
    watchdog stops the drive at 50 ms, the late set-point is refused (``STATE``), and
    its reply, sent when the clock goes on, describes the robot at the arrival's cycle.

    Before, the set-point was applied at once, ahead of the 80 cycles still due: it
    fed their watchdog (the drive ran on, MOVING, as if the host had never stalled).
    """
    b = Bench()
    b.ready("LIVE")  # watchdog 50 ms
    host, rx = b.rack.loopback(0), _Frames()
    host.open(rx)
    v = np.array([0.05, 0.0])
    seq = 100

    def lsp(t: float) -> int:
        nonlocal seq
        seq += 1
        host.write(LineCodec().encode(seq, Request(Op.LSP, (*(b.start[0] + v * t), *v))))
        return seq

    t0 = b.clock.t
    for k in range(1, 21):  # streaming, the clock ticking
        b.clock.t = t0 + k * PERIOD
        b.rack.tick()
        lsp(k * PERIOD)
    sim = b.rack.controllers[0]
    assert sim.state is DriveState.MOVING
    last_rx = sim.snapshot().last_rx
    b.clock.t += PERIOD
    held = _HeldTick(b.rack)  # inside cycle 21
    b.clock.t += 0.08  # the host stalls 80 ms, then sends
    arrived = b.clock.t
    started = time.monotonic()
    late = lsp(arrived - t0)
    waited = time.monotonic() - started
    assert not held._go_on.is_set()  # the send returned while the clock was still held
    assert waited < 1.0, waited  # about keep_up_wait (10 ms), not the held thread's time
    assert not [f for f in rx.frames if f.ack == late]  # not handled ahead of its cycles
    held.go_on()
    while b.rack.tick():  # the clock goes on: the backlog, then the request at its cycle
        pass
    stops = [t for t, h in sim.history if h.startswith("STOPPING WATCHDOG")]
    assert stops, sim.history[-5:]
    assert 0.05 < stops[0] - last_rx <= 0.05 + PERIOD + 1e-9, (stops, last_rx)
    (reply,) = [f for f in rx.frames if f.ack == late]
    assert reply.kind is Kind.ERR and reply.payload[0] == "STATE", reply.payload
    assert sim.snapshot().last_rx == last_rx  # the refused set-point fed no watchdog


def test_requests_bring_a_held_up_clock_up_to_now() -> None:
    """The clock thread is held up 120 ms mid-motion while the host streams on.

    On a shared machine the hypervisor takes a vCPU away for ~100 ms at a time
    (docs/hw_adapter.md); the host's threads on the other one go on. Each
    request received first runs the cycles due, so every reply describes the
    robot now, and the motors follow the stream as if the clock had ticked.
    Before, the replies stood still at the stall's start: feedback 120 ms old,
    which the host took for a 12-17 mm following error.
    """
    b = Bench()
    b.ready("LIVE")
    hosts, rx = [], []
    for i in range(3):
        host, frames = b.rack.loopback(i), _Frames()
        host.open(frames)
        hosts.append(host)
        rx.append(frames)
    v = np.array([0.1, 0.0])
    seq = 100

    def stream(t: float) -> list[Frame]:
        nonlocal seq
        replies = []
        for i in range(3):
            seq += 1
            hosts[i].write(LineCodec().encode(seq, Request(Op.LSP, (*(b.start[i] + v * t), *v))))
            replies.append(next(f for f in rx[i].frames if f.ack == seq))
        return replies

    t0 = b.clock.t
    for k in range(1, 201):
        b.clock.t = t0 + k * PERIOD
        if k <= 80:  # the clock thread ticks, then is held up for the last 120 cycles
            b.rack.tick()
        for reply in stream(k * PERIOD):
            assert reply.kind is Kind.FB, reply.payload
            fb = reply.payload
            assert b.clock.t - fb.t < PERIOD + 1e-9  # the drive's own time: now
    travel = b.positions()[:, 0] - b.start[:, 0]
    assert travel == pytest.approx(v[0] * 0.2, abs=3e-3)  # followed the stream throughout
    assert b.rack.kept_up >= 119
    assert all(c.state is DriveState.MOVING for c in b.rack.controllers)


def test_a_controllers_history_keeps_the_latest_changes_and_stays_bounded() -> None:
    """A long-lived mock adapter must not grow without bound: about 12 entries per execution."""
    bench = Bench()
    bench.ready()
    sim = bench.rack.controllers[0]
    cycles = engine.HISTORY_LENGTH + 100  # two state changes each
    for k in range(cycles):
        bench.ok(0, Op.DISABLE)
        bench.ok(0, Op.ENABLE)
        assert len(sim.history) <= 2 * engine.HISTORY_LENGTH, k
    assert len(sim.history) >= engine.HISTORY_LENGTH
    # The newest are kept, in order: the last change is the last ENABLE.
    assert sim.history[-1][1].startswith(DriveState.ENABLED.value)
    assert sim.history[-2][1].startswith(DriveState.DISABLED.value)
    # The controllers that saw nothing kept their short histories.
    assert len(bench.rack.controllers[1].history) < 20


@given(
    st.lists(st.floats(-0.3, 0.3), min_size=8, max_size=8),
    st.floats(1e-4, 0.01),
    st.floats(0.0, 1.0),
)
@settings(max_examples=200, deadline=None, derandomize=True)
def test_the_buffered_reference_is_the_cubic_hermite_of_its_two_setpoints(
    values: list[float], h: float, s: float
) -> None:
    """The drive's interpolation between set-points against SciPy's cubic Hermite spline."""
    from scipy.interpolate import CubicHermiteSpline

    x0, y0, vx0, vy0, x1, y1, vx1, vy1 = values
    t0 = 0.25
    t1, t = t0 + h, t0 + s * h
    p, v = engine._hermite(t0, t1, (x0, y0), (vx0, vy0), (x1, y1), (vx1, vy1), t)
    spline = CubicHermiteSpline([t0, t1], [[x0, y0], [x1, y1]], [[vx0, vy0], [vx1, vy1]])
    np.testing.assert_allclose(p, spline(t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(v, spline(t, 1), rtol=0, atol=1e-9)  # m/s: a 1/h of rounding
