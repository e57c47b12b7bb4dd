"""Plans executed on three simulated CiA 402 drives through the unchanged ExecutionManager.

The frames every execution puts on the bus are recorded by the test's own bus on the
channel and decoded with canopen's object dictionary and the PDO mapping the drives
hold; they must be the plan's motor set-points, sampled independently here
(``plan_track``), within 1 um; their force offsets 0x60B2 must be the plan's stored
force columns less their static part, within one unit. Every fault the simulated drives
can be made to have ends in a controlled stop with its reason named.

Every execution but one runs on virtual time (``Rig(virtual=True)`` and
``virtual_execution``, tests/support/canopen.py): one clock for the host's execution
loop, the bus, the drives (their heartbeats too) and the twin, moved by the
execution thread's own sleeps, cycle by cycle; faults are injected from the loop's
cycle hook at a given progress. So each execution is the same sequence of cycles
whatever the load of the machine, and its timing bounds (watchdogs, heartbeats,
following error) are exact; the homing before each execution runs on the same
time (``controllers_on_virtual_time``: the controllers' waits move the clock), so
every execution starts from the same state of the drives and the twin.
``connect``'s own wiring (boot, set-up, homing) is checked on the wall clock, with
nothing timed.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import canopen
import numpy as np
import pytest

import hw_adapter
from hw_adapter import (
    ExecutionConfig,
    ExecutionManager,
    ExecutionStatus,
    InMemoryRecorder,
    SafetyConfig,
)
from hw_adapter.canopen.cia402 import State402
from hw_adapter.canopen.controller import Cia402Controller
from hw_adapter.canopen.objects import AXIS_OFFSET, EDS_PATH
from hw_adapter.canopen.scaling import ScaleError
from hw_adapter.canopen.sim.drives import SimulatedDrives
from hw_adapter.controller import StreamMode
from hw_adapter.demo import DEMO_LIMITS, demo_plan
from hw_adapter.execution import approve
from hw_adapter.safety import plan_track
from hw_adapter.sim.twin import RobotTwin
from hw_adapter.states import EndReason, ExecutionState
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.planning.toppra.planner import plan_path
from planner.robot import Robot
from tests.support.canopen import (
    REPLY_TIMEOUT,
    Rig,
    controllers_on_virtual_time,
    fresh_channel,
    virtual_execution,
)
from tests.support.realtime import TIMEOUT

# The watchdogs are wider than the defaults, the same for every case, as when these
# executions ran on the wall clock: the faults injected last seconds.
SAFETY = SafetyConfig(watchdog=0.25, feedback_timeout=0.6, following_error_window=0.1)
RATE = "rate_hz=100&heartbeat_ms=200"
CSP = f"mode=csp&{RATE}"
"""LIVE executions need the URL's mode=csp (the default is ip, BUFFERED)."""
UM = 1e-6
TRACKING = 0.001
"""Bound on the drives' own following error on the twin for the demo plan, m. On
virtual time no late cycle adds to it: 0.21 mm live at 100 Hz, 0.02 mm buffered;
1.9 mm both ways when the drives' reference stands still after 2 ms of each period."""


def run(
    m: ExecutionManager,
    plan,
    at: float | None = None,
    then: Callable[[], None] | None = None,
    before: Callable[[], None] | None = None,
) -> ExecutionStatus:
    """Run ``plan`` to its end; ``then()`` from the loop's first cycle past progress ``at``."""
    if before is not None:
        before()
    if then is not None:
        assert at is not None
        m.cycle_hook = once_past(m, at, then)
    eid = m.start(plan)
    return m.wait(eid, plan.duration + TIMEOUT)


def once_past(m: ExecutionManager, progress: float, then: Callable[[], None]):
    """A cycle hook that calls ``then()`` once, at the first cycle past ``progress``."""
    done: list[bool] = []

    def hook(k: int) -> None:
        if not done and m.status().progress > progress:
            done.append(True)
            then()

    return hook


@contextmanager
def executing(
    query: str,
    mode: StreamMode = StreamMode.LIVE,
    loops: int = 0,
    twin: bool = False,
    at_home: bool = False,
) -> Iterator[tuple[Rig, ExecutionManager]]:
    """A virtual-time rig at the demo plan's first set-point (or home), its manager, homed."""
    if "nodes=" not in query:
        query = f"nodes=1,2,3&{query}"
    motors = None if at_home else demo_plan(loops).motors[0]
    rig = Rig(query, motors=motors, connect=False, twin=twin, virtual=True)
    config = ExecutionConfig(rate_hz=rig.address.cycle_hz, mode=mode, safety=SAFETY)
    with (
        rig,
        ExecutionManager(rig.driver, rig.robot, DEMO_LIMITS, InMemoryRecorder(), config) as m,
        virtual_execution(rig),
    ):
        with controllers_on_virtual_time(rig):  # the same cycles on every run
            m.home()
        assert any(still(rig, 1e-8) for _ in range(40)), "the motors still after homing"
        yield rig, m


def decoded(rig: Rig, number: int) -> dict[int, np.ndarray]:
    """Every RPDO ``number`` frame of every node, decoded: node -> (frames, axes) positions, m.

    The mapping is the one the drive holds (0x1600 + number - 1), the types those of
    canopen's object dictionary from the EDS, the scale the drive's feed constant 0x6092.
    """
    out = {}
    for node_id, drive in rig.drives.drives.items():
        od = canopen.import_od(EDS_PATH, node_id)
        mapping = 0x1600 + number - 1
        entries = [drive.value(mapping, i) for i in range(1, drive.value(mapping, 0) + 1)]
        rows = []
        for data in rig.frames.of(0x200 + (number - 1) * 0x100 + node_id):
            offset, row = 0, []
            for entry in entries:
                index, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
                obj = od[index]
                if not isinstance(obj, canopen.objectdictionary.ODVariable):
                    obj = obj[sub]
                counts = obj.decode_raw(data[offset : offset + bits // 8])
                slot = 1 if index & AXIS_OFFSET else 0
                row.append(counts / drive.value(0x6092 + slot * AXIS_OFFSET, 1))
                offset += bits // 8
            rows.append(row)
        out[node_id] = np.array(rows)
    return out


def match_in_order(frames: np.ndarray, track: np.ndarray) -> list[int]:
    """The plan sample each frame is (within 1 um), never going back; fails otherwise."""
    ks, k = [], 0
    for i, p in enumerate(frames):
        while k < len(track) and np.abs(track[k] - p).max() > UM:
            k += 1
        assert k < len(track), f"frame {i} {p} is no set-point of the plan at or after {ks[-1:]}"
        ks.append(k)
    return ks


def test_connect_wires_three_controllers_on_one_bus_to_the_twin():
    # hw_adapter.connect's own wiring, on the wall clock: boot, set-up and homing,
    # nothing timed (the executions below run on virtual time).
    robot = Robot.paper()
    url = f"canopen://virtual/{fresh_channel()}?nodes=1,2,3&simulate=1&{RATE}"
    driver = hw_adapter.connect(url, robot, DEMO_LIMITS)
    controllers = driver.controllers
    assert all(isinstance(c, Cia402Controller) for c in controllers)
    bus = controllers[0].bus
    assert all(c.bus is bus for c in controllers)
    # No mode= in the URL: interpolated position, BUFFERED executions (issue 12's default).
    assert bus.address.stream_mode is StreamMode.BUFFERED
    for c in controllers:  # the simulated drives answer from a thread on a loaded machine
        c.sdo_timeout = c.boot_timeout = REPLY_TIMEOUT
    with driver:
        drives = bus.simulator
        assert isinstance(drives, SimulatedDrives) and isinstance(drives.plant, RobotTwin)
        driver.home()
        status = driver.status()
        assert status.homed
        home = robot.inverse_kinematics(robot.home_pose())
        assert np.abs(status.positions - home).max() < 2e-6  # 1 um counts


def test_an_approach_then_the_plan_complete_on_the_twin():
    # From the home pose to the plan's start, then the plan: BUFFERED, on the twin. The
    # approach is a plan: its force feed-forward goes out as 0x60B2 like the plan's.
    plan = demo_plan()
    with executing(f"{RATE}&mode=ip", StreamMode.BUFFERED, twin=True, at_home=True) as (rig, m):
        approved = approve(plan, m.robot, m.limits, m.admit(), approach=True)
        assert approved.approach is not None
        eid = m.launch(approved).execution_id
        st = m.wait(eid, plan.duration + TIMEOUT)
        assert st.state is ExecutionState.COMPLETED, (st.reason, st.detail)
        assert st.max_tracking_error < TRACKING  # the host's: feedback against what was queued
        assert st.link[0]["sent"] > 50 and st.link[0]["emcy"] == 0
        # The approach's feed-forward, then the plan's, as each SYNC's offset.
        forces = np.concatenate([approved.approach.forces, approved.track.forces])
        want = assert_offsets_in_order(rig, forces)
        assert np.abs(want[: len(approved.approach)]).max() > 100  # not all ~0


@pytest.mark.parametrize("query", ["nodes=1,2,3", "nodes=1:2,3:4,5:6&velocity_offset=1"])
def test_live_frames_are_the_plans_set_points(query):
    plan = demo_plan()
    with executing(f"{query}&{CSP}") as (rig, m):
        st = run(m, plan, before=rig.frames.clear)
        assert st.state is ExecutionState.COMPLETED, (st.reason, st.detail)
        track = plan_track(plan, rig.address.cycle_hz)
        frames = decoded(rig, 1)
        for motor, layout in enumerate(rig.address.controllers):
            if len(layout.nodes) == 1:
                got = frames[layout.nodes[0]]
            else:
                got = np.stack([frames[layout.nodes[0]][:, 0], frames[layout.nodes[1]][:, 0]], 1)
            ks = match_in_order(got, track.positions[:, motor])
            # On virtual time no host cycle is late: one set-point each cycle, every
            # one of the plan once, in order.
            assert ks == list(range(len(track))), ks


@pytest.fixture(scope="module")
def buffered_run() -> Iterator[tuple[Rig, object]]:
    """The demo plan executed BUFFERED (interpolated position), its frames recorded: (rig, plan)."""
    plan = demo_plan()
    with executing(f"{RATE}&mode=ip", StreamMode.BUFFERED) as (rig, m):
        st = run(m, plan, before=rig.frames.clear)
        assert st.state is ExecutionState.COMPLETED, (st.reason, st.detail)
        assert st.underruns == 0
        yield rig, plan


LATE_SYNCS = 6
"""How many SYNCs late the drives answer: one more than the 50 ms of records the host
hands a drive at 100 Hz, so that a host counting the reports by arrival, or counting
the records they took, would be out by more than the buffer holds."""


def test_drives_answering_late_are_tracked_as_if_on_time():
    """Drives whose cycle runs SYNCs behind the bus (a loaded process's simulated drives;
    for the host, a loaded receive thread is the same) are where their reports say.

    Each TPDO answers the SYNC its timestamp follows. Counted by arrival, the trajectory
    time ran 6 cycles (60 ms) ahead of the drives and the following error tripped
    (v x 60 ms); handing records over without counting those the late SYNCs take ran
    the buffers dry. The drives lag from the loop's first cycle to the plan's end, at
    rest both (enabling and disabling wait for the statusword on the wall clock, and
    virtual time stands still meanwhile)."""
    plan = demo_plan()
    with executing(f"{RATE}&mode=ip", StreamMode.BUFFERED, twin=True) as (rig, m):
        traj: list[float] = []
        lags: list[int] = []

        def lagging(k: int) -> None:
            progress = m.status().progress
            rig.drives.answer_late(LATE_SYNCS if progress < 1.0 else 0)
            fb = rig.driver.feedback()
            if fb is not None and np.isfinite(fb.traj_t).all():
                traj.append(float(fb.traj_t.min()))
            x = rig.controllers[0]._axes[0]
            lags.append(rig.bus.cycles - x.ip_waiting_cycle)

        m.cycle_hook = lagging
        st = run(m, plan)
        assert st.state is ExecutionState.COMPLETED, (st.reason, st.detail)
        assert st.underruns == 0
        assert st.max_tracking_error < TRACKING, st.max_tracking_error
        assert len(traj) > 50 and np.all(np.diff(traj) >= 0), "the drives' time never goes back"
        assert max(lags) >= LATE_SYNCS, "the reports did come late"


def test_buffered_records_are_every_set_point_once_in_order(buffered_run):
    rig, plan = buffered_run
    track = plan_track(plan, rig.address.cycle_hz)
    frames = decoded(rig, 4)
    for motor in range(3):
        got = frames[motor + 1]
        assert got.shape == track.positions[:, motor].shape
        assert np.abs(got - track.positions[:, motor]).max() < UM


@pytest.mark.parametrize(
    ("query", "mode"), [("&mode=csp", StreamMode.LIVE), ("&mode=ip", StreamMode.BUFFERED)]
)
def test_a_stop_is_controlled(query, mode):
    # Buffered: the generic IP buffer cannot drop what the drives hold, so the
    # queued stop gives way to the drives' quick stop, a controlled stop as well.
    plan = demo_plan(3)
    with executing(RATE + query, mode, 3) as (rig, m):
        st = run(m, plan, 0.2, lambda: m.stop(m.status().execution_id))
        assert st.state is ExecutionState.STOPPED and st.reason is EndReason.STOP_REQUESTED
        assert_at_rest(rig)


@pytest.mark.parametrize(
    ("query", "mode"), [("&mode=csp", StreamMode.LIVE), ("&mode=ip", StreamMode.BUFFERED)]
)
def test_a_plan_completes_on_the_digital_twin(query, mode):
    # The three nodes move one twin of the robot: its dynamics under force-limited
    # position loops, so the motors lag their targets as a real robot's would.
    plan = demo_plan()
    with executing(RATE + query, mode, twin=True) as (rig, m):
        twin = rig.drives.plant
        # From the execution's start, not the homing's.
        st = run(m, plan, before=lambda: [twin.motor(i).reset_tracking() for i in range(3)])
        assert st.state is ExecutionState.COMPLETED, (st.reason, st.detail)
        error = np.linalg.norm(twin.motors - plan.motors[-1], axis=1).max()
        assert error < SAFETY.end_tolerance
        # The drives' own following error (0x60F4, from the twin): small, not zero
        # (the drives extrapolate their reference over the whole SYNC period).
        peak = max(
            float(np.abs(twin.motor(i).tracking().peak_following_error).max()) for i in range(3)
        )
        assert 0 < peak < TRACKING, st.timing


def test_a_jammed_axis_trips_the_following_error():
    plan = demo_plan(3)
    with executing(CSP, loops=3, twin=True) as (rig, m):
        st = run(m, plan, 0.15, lambda: rig.drives.plant.motor(0).block(0))
        assert st.state is ExecutionState.ABORTED, (st.reason, st.detail)
        # The robot is coupled: the jammed motor or one it drags trips first.
        assert st.reason is EndReason.FOLLOWING_ERROR and "following" in st.detail, st.detail
        assert_at_rest(rig)


def assert_at_rest(rig: Rig) -> None:
    """Every axis powered off, and the motors still (within 1 s of virtual time)."""

    def off() -> bool:
        return all(
            ax.state in (State402.SWITCH_ON_DISABLED, State402.FAULT)
            for d in rig.drives.drives.values()
            for ax in d.axes
        )

    for _ in range(100):
        if off():
            break
        rig.sleep(0.01)
    assert off(), "every axis stopped and powered off"

    # Powered off and braked: coming to rest (the twin's brakes and a jam are stiff
    # springs that settle; the loopback does not move at all).
    assert any(still(rig, 1e-5) for _ in range(20)), "the motors at rest"


def still(rig: Rig, within: float) -> bool:
    """Whether no motor moves more than ``within`` (m) in the next 50 ms of virtual time."""
    before = rig.drives.plant.motors
    rig.sleep(0.05)
    return bool(np.abs(rig.drives.plant.motors - before).max() < within)


Inject = Callable[[Rig, ExecutionManager], None]
FAULTS: list[tuple[str, Inject, EndReason, str]] = [
    ("sync lost", lambda r, m: r.drive(1).drop_sync(2.0), EndReason.CONTROLLER_FAULT, "SYNC"),
    (
        "drive heartbeat",
        lambda r, m: r.drive(2).mute_heartbeat(),
        EndReason.LINK_LOST,
        "node 3: no heartbeat for",
    ),
    (
        "host heartbeat",
        lambda r, m: r.drive(0).drop_host_heartbeat(2.0),
        EndReason.CONTROLLER_FAULT,
        "HEARTBEAT",
    ),
    ("emcy", lambda r, m: r.drive(1).inject_fault(0x4310), EndReason.CONTROLLER_FAULT, "DRIVE"),
    # The drive holds its last target while the host streams on: the host's
    # following-error check stops first (the drive's RPDO deadline would later).
    (
        "dropped rpdos",
        lambda r, m: r.drive(0).drop_rpdo(0.5),
        EndReason.FOLLOWING_ERROR,
        "motor 0: following error",
    ),
    (
        "dropped tpdos",
        lambda r, m: r.drive(2).drop_tpdo(1.0),
        EndReason.FEEDBACK_LOST,
        "no feedback for",
    ),
    ("e-stop", lambda r, m: m.estop("test"), EndReason.ESTOP, "e-stop: test"),
]


@pytest.mark.parametrize(("name", "inject", "reason", "detail"), FAULTS, ids=[f[0] for f in FAULTS])
def test_every_fault_ends_in_a_controlled_stop_with_the_reason_named(name, inject, reason, detail):
    plan = demo_plan(6)
    with executing(CSP, loops=6) as (rig, m):
        st = run(m, plan, 0.15, lambda: inject(rig, m))
        assert st.state is ExecutionState.ABORTED, (st.reason, st.detail)
        assert st.reason is reason and detail in st.detail, st.detail
        assert st.progress < 1.0
        assert_at_rest(rig)


class RefusingScale:
    """A controller's drive units that refuse the next set-point (a value that does not
    fit: ``CommandRejectedError`` ``ARG`` from the send), then convert as before."""

    def __init__(self, scale, what: str) -> None:
        self.scale, self.what, self.left = scale, what, 1

    def counts(self, metres: float, what: str = "position") -> int:
        if what == self.what and self.left:
            self.left -= 1
            raise ScaleError(what, metres, "refused by the test")
        return self.scale.counts(metres, what)

    def __getattr__(self, name: str):
        return getattr(self.scale, name)


@pytest.mark.parametrize(
    ("query", "mode", "op", "what"),
    [
        (CSP, StreamMode.LIVE, "LSP", "target position"),
        (f"{RATE}&mode=ip", StreamMode.BUFFERED, "SP", "interpolation record"),
    ],
)
def test_a_rejected_setpoint_ends_setpoint_refused(query, mode, op, what):
    """The CANopen controller checks a set-point as it is sent and raises: the same stop
    as a line-protocol ERR, ``setpoint_refused``, naming controller, command and code
    (before, ``controller_fault``). Buffered, the cut the host's stop needs gives way to
    the drives' quick stops (the generic IP buffer cannot drop what the drives hold)."""
    plan = demo_plan(3)
    with executing(query, mode, 3) as (rig, m):
        c = rig.controllers[1]

        def refuse() -> None:
            c.scale = RefusingScale(c.scale, what)

        st = run(m, plan, 0.2, refuse)
        assert st.state is ExecutionState.ABORTED, (st.reason, st.detail)
        assert st.reason is EndReason.SETPOINT_REFUSED, st.detail
        assert st.detail.startswith(
            f"motor 1: controller {c.name} refused set-point {op} at plan t = "
        ), st.detail
        assert "refused before it was sent): ARG interpolation record" in st.detail or (
            "refused before it was sent): ARG target position" in st.detail
        ), st.detail
        assert 0.2 < st.progress < 1.0
        assert c.scale.left == 0
        recorded = m.recorder.executions[st.execution_id]
        (ev,) = [e for e in recorded.events if e.kind == "refused"]
        stop = next(e for e in recorded.events if e.kind == "stop")
        assert stop.t == ev.t and stop.data["reason"] == "setpoint_refused"  # at once
        assert_at_rest(rig)


def test_a_drive_that_refuses_to_enable_stops_the_start_naming_it():
    plan = demo_plan()
    with executing(CSP) as (rig, m):
        rig.drive(1).refuse_enable = True
        rig.controllers[1].state_timeout = 0.3
        st = run(m, plan)
        assert st.state is ExecutionState.ABORTED
        assert "node 2 axis A stayed READY TO SWITCH ON after switch on" in st.detail
        assert st.progress == 0.0
        assert_at_rest(rig)


def test_after_an_estop_the_reset_clears_and_a_plan_runs_again():
    plan = demo_plan()
    with executing(CSP) as (_, m):
        m.estop("operator")
        assert m.controller_status().faults == {0: ["ESTOP"], 1: ["ESTOP"], 2: ["ESTOP"]}
        m.reset()
        st = run(m, plan)
        assert st.state is ExecutionState.COMPLETED, (st.reason, st.detail)


def test_a_reset_reconnects_a_lost_drive_and_homing_is_required_after():
    """A drive whose heartbeat stopped is lost (every command raises); once it beats
    again the reset connects the three afresh (boot, SDO set-up, NMT start), asks for
    homing, and after homing the plan runs on the drives."""
    plan = demo_plan()
    with executing(CSP) as (rig, m):
        drive = rig.drive(1)
        drive.mute_heartbeat()
        for _ in range(1000):  # cycles of virtual time, far beyond 3 heartbeat periods
            if "no heartbeat" in m.controller_status().error:
                break
            rig.step()
        assert "node 2: no heartbeat" in m.controller_status().error
        drive.mute_heartbeat(False)
        m.reset()
        status = m.controller_status()
        assert status.connected and status.homing_required, status
        with controllers_on_virtual_time(rig):
            m.home()
        st = run(m, plan)
        assert st.state is ExecutionState.COMPLETED, (st.reason, st.detail)


# The force feed-forward (0x60B2) ------------------------------------------------


def feed_forward_of(plan, t: np.ndarray) -> np.ndarray:
    """The plan's stored motor forces less their static part at times ``t``, (N, 3, 2) N.

    From the plan's stored columns (forces and poses at its sample times, linear
    between them), the static part being the planner's own inverse dynamics of the
    same poses at rest: nothing of the adapter's set-point code.
    """
    rest = np.zeros((len(plan.times), 6))
    static = plan.robot_model().inverse_dynamics(plan.poses, rest, rest)
    ff = plan.motor_force - static
    cols = [[np.interp(t, plan.times, ff[:, m, c]) for c in range(2)] for m in range(3)]
    return np.array(cols).transpose(2, 0, 1)


def raw_frames(rig: Rig, number: int) -> dict[int, list[dict[int, int]]]:
    """Every RPDO ``number`` frame of every node: node -> frames, each {object index: value}."""
    out = {}
    for node_id, drive in rig.drives.drives.items():
        od = canopen.import_od(EDS_PATH, node_id)
        mapping = 0x1600 + number - 1
        entries = [drive.value(mapping, i) for i in range(1, drive.value(mapping, 0) + 1)]
        rows = []
        for data in rig.frames.of(0x200 + (number - 1) * 0x100 + node_id):
            offset, row = 0, {}
            for entry in entries:
                index, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
                obj = (
                    od[index]
                    if isinstance(od[index], canopen.objectdictionary.ODVariable)
                    else od[index][sub]
                )
                row[index] = obj.decode_raw(data[offset : offset + bits // 8])
                offset += bits // 8
            rows.append(row)
        out[node_id] = rows
    return out


def units_per_n(rig: Rig, motor: int, axis: int) -> float:
    """0x60B2 units per newton of an axis: per mille of its rated force 0x6076 (mN)."""
    ref = rig.address.controllers[motor].axes[axis]
    return 1e6 / rig.drives.drives[ref.node].value(0x6076 + ref.slot * AXIS_OFFSET)


def axis_values(rig: Rig, frames: dict, motor: int, obj: int) -> np.ndarray:
    """Object ``obj`` (axis A's index) of a motor's x and y axes in each frame, (F, 2)."""
    refs = rig.address.controllers[motor].axes
    cols = [[f[obj + r.slot * AXIS_OFFSET] for f in frames[r.node]] for r in refs]
    n = min(len(c) for c in cols)
    return np.array([c[:n] for c in cols]).T


def assert_offsets_in_order(rig: Rig, expected: np.ndarray) -> np.ndarray:
    """Each SYNC's 0x60B2 (RPDO1) is that of the record the drives take at it.

    ``expected`` (N, 3, 2), N: every sample once, in order, within one unit, zero
    before and after. Returns the units wanted, (N, 3, 2).
    """
    frames = raw_frames(rig, 1)
    n = len(expected)
    wanted = np.empty_like(expected)
    for motor in range(3):
        got = axis_values(rig, frames, motor, 0x60B2)
        per_n = np.array([units_per_n(rig, motor, a) for a in range(2)])
        want = np.round(expected[:, motor] * per_n)
        errors = [np.abs(got[s : s + n] - want).max() for s in range(len(got) - n + 1)]
        s = int(np.argmin(errors))
        assert errors[s] <= 1.0, (motor, errors[s])
        assert not got[:s].any() and not got[s + n :].any()
        wanted[:, motor] = want
    return wanted


@pytest.mark.parametrize("nodes", ["nodes=1,2,3", "nodes=1:2,3:4,5:6"])
def test_live_force_offsets_are_the_plans_feed_forward(nodes):
    # Two-axis nodes: targets in RPDO1, offsets in RPDO4 (one frame each per cycle);
    # single-axis nodes: the offset beside the target in RPDO1.
    plan = demo_plan()
    with executing(f"{nodes}&{CSP}") as (rig, m):
        st = run(m, plan, before=rig.frames.clear)
        assert st.state is ExecutionState.COMPLETED, (st.reason, st.detail)
        track = plan_track(plan, rig.address.cycle_hz)
        expected = feed_forward_of(plan, track.plan_t)
        targets = raw_frames(rig, 1)
        two_axis = len(rig.address.controllers[0].nodes) == 1
        offsets = raw_frames(rig, 4) if two_axis else targets
        checked = 0
        for motor in range(3):
            got_p = axis_values(rig, targets, motor, 0x607A) / 1e7
            got_f = axis_values(rig, offsets, motor, 0x60B2)
            assert len(got_p) == len(got_f) > 0.5 * len(track)
            per_n = np.array([units_per_n(rig, motor, a) for a in range(2)])
            ks = match_in_order(got_p, track.positions[:, motor])
            for i, k in enumerate(ks):
                if k == len(track) - 1:
                    continue  # the last set-point: at rest, no feed-forward
                assert np.abs(got_f[i] - expected[k, motor] * per_n).max() <= 1.0, (i, k)
                checked += 1
        assert checked > 1.5 * len(track)
        assert np.abs(expected).max() * per_n.min() > 100  # the offsets are not all ~0


def test_buffered_force_offsets_go_with_the_record_the_drives_take(buffered_run):
    # The records go ahead of time (RPDO4); each SYNC carries in RPDO1 the offset of
    # the record the drives take at it: the plan's feed-forward, every sample once,
    # in order, zero before and after.
    rig, plan = buffered_run
    track = plan_track(plan, rig.address.cycle_hz)
    want = assert_offsets_in_order(rig, feed_forward_of(plan, track.plan_t))
    assert np.abs(want).max() > 100


@functools.cache
def brisk_plan():
    """An 8 cm move at 4 m/s^2: inertial forces of a few newtons, within the 13 N limit."""
    robot = Robot.paper()
    home = robot.home_pose()
    way = [home, Pose(home.position + np.array([0.08, 0.04, 0.0]), np.eye(3))]
    return plan_path(robot, way, Limits(velocity=0.5, acceleration=4.0))


def tracking_on_virtual_time(query: str, plan, mode: StreamMode) -> float:
    """``plan`` run on the twin, SYNC by SYNC on virtual time, through the driver alone.

    No wall-clock timing enters the motion, so two runs differ only by what their
    URLs configure. BUFFERED: the whole plan queued, then run; LIVE: one set-point
    written before each cycle. Returns the drives' peak following error (the twin's), m.
    """
    start = plan.motors[0]
    with Rig(query, motors=start, limits=Limits(), twin=True, virtual=True) as rig:
        driver, twin, bus = rig.driver, rig.drives.plant, rig.bus
        track = plan_track(plan, rig.address.cycle_hz)
        for drive in rig.drives.drives.values():
            for ax in drive.axes:
                ax.zero = 0.0  # what homing to the switches sets: counts from the table centre
        driver.configure(mode, 1.0)
        driver.enable()
        rig.step()
        for i in range(3):
            twin.motor(i).reset_tracking()
        if mode is StreamMode.BUFFERED:
            for j in range(len(track)):
                p, v, f = track.positions[j], track.velocities[j], track.forces[j]
                driver.send_buffered(j * track.dt, p, v, f)
            driver.end()
            driver.barrier()
            driver.run(2 * bus.period)
            rig.step(len(track) + 25)
            assert all(c._ipq.underruns == 0 for c in rig.controllers)
        else:
            for j in range(len(track)):
                driver.send_live(track.positions[j], track.velocities[j], track.forces[j])
                rig.step()
            rig.step(25)
        assert np.abs(twin.motors - plan.motors[-1]).max() < 1e-3, twin.motors - plan.motors[-1]
        return max(
            float(np.abs(twin.motor(i).tracking().peak_following_error).max()) for i in range(3)
        )


@pytest.mark.parametrize(
    ("query", "mode", "gain"),
    [
        ("nodes=1,2,3", StreamMode.BUFFERED, 0.6),
        ("nodes=1:2,3:4,5:6", StreamMode.BUFFERED, 0.6),
        ("nodes=1,2,3&mode=csp&rate_hz=250", StreamMode.LIVE, 0.9),
        ("nodes=1:2,3:4,5:6&mode=csp&rate_hz=250&velocity_offset=1", StreamMode.LIVE, 0.9),
    ],
)
def test_the_force_feed_forward_makes_the_twin_track_better(query, mode, gain):
    # The same plan twice on the digital twin, with and without the force offsets, on
    # virtual time: with them the position loop only corrects; without, it must build
    # the inertial force from following error. Measured (peak following error): ip
    # at 250 Hz, the default, 0.037 mm against 0.080 mm; csp at 250 Hz 0.18 against
    # 0.22 mm (0.12 against 0.15 with the velocity offset): there the drive's reference,
    # extrapolated from each target over the SYNC period, jumps at every SYNC, and that
    # error the force feed-forward cannot remove.
    plan = brisk_plan()
    with_ff = tracking_on_virtual_time(query, plan, mode)
    without = tracking_on_virtual_time(f"{query}&force_offset_per_n=0", plan, mode)
    assert with_ff < gain * without, (with_ff, without)
