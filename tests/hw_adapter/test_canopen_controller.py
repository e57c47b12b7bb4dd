"""Cia402Controller against simulated drives on the virtual bus: boot, SDO set-up, the state
machine, each cycle's PDOs, faults. The expected values come from the robot, the limits and
the CiA 402 objects, and are read back from the drives' own object dictionaries.

What depends on time (the state machine's steps, each cycle's PDOs, stop ramps,
heartbeats, SYNC loss, deadlines, stale feedback) runs on virtual time
(``Rig(virtual=True)``: one clock for the bus, the controllers and the drives, moved
by the test cycle by cycle), homing too (stepped beside the controller's wait); boot
and SDO set-up run on the wall clock, with nothing asserted on when."""

import math
import threading

import canopen
import numpy as np
import pytest

from hw_adapter.canopen.cia402 import State402
from hw_adapter.canopen.emcy import EMCY_HEARTBEAT, EMCY_RPDO_TIMEOUT, EMCY_SYNC
from hw_adapter.canopen.objects import EDS_PATH, Comm
from hw_adapter.controller import StreamMode
from hw_adapter.demo import DEMO_LIMITS
from hw_adapter.errors import CommandRejectedError, ControllerFaultError, TransportError
from hw_adapter.protocol import DriveState, Fault
from planner.model.limits import Limits
from planner.robot import Robot
from tests.support.canopen import Rig, controllers_on_virtual_time, wait_for

S = State402
MANUAL = "nodes=1,2,3&mode=csp&rate_hz=250&heartbeat_ms=1000"


def enabled(rig: Rig, watchdog: float) -> None:
    """Homed, in LIVE (CSP) with the set-point deadline ``watchdog`` s, enabled."""
    rig.home()
    rig.driver.configure(StreamMode.LIVE, watchdog)
    rig.driver.enable()


def test_boot_and_sdo_configuration():
    with Rig("nodes=1,2,3&mode=csp&rate_hz=250") as rig:
        params = rig.robot.params
        for motor in range(3):
            d = rig.drive(motor)
            assert any("power on" in h for _, h in d.history)
            assert d.value(Comm.COMM_CYCLE_PERIOD) == 4000  # us at 250 Hz
            assert d.value(Comm.PRODUCER_HEARTBEAT) == 50
            assert d.value(Comm.CONSUMER_HEARTBEAT, 1) == (127 << 16) | 150
            for slot, (table, foot) in enumerate(
                zip(params.table_size, params.motor_footprint, strict=True)
            ):
                off = slot * 0x800
                half = round((table / 2 - foot / 2) * 1e7)
                assert d.value(0x607D + off, 1) == -half and d.value(0x607D + off, 2) == half
                assert d.value(0x607F + off) == round(DEMO_LIMITS.velocity * 1e7)
                rated_n = d.value(0x6076 + off) / 1000
                assert d.value(0x6072 + off) == math.ceil(1000 * DEMO_LIMITS.force / rated_n)
                assert d.value(0x605A + off) == 2
                assert d.value(0x6085 + off) == round(DEMO_LIMITS.acceleration * 1e7)
                assert d.value(0x6092 + off, 1) == 10_000_000 and d.value(0x6092 + off, 2) == 1
                assert d.value(0x6060 + off) == 8 and d.value(0x6061 + off) == 8
            # PDO mapping, as the drive holds it: (index << 16) | (sub << 8) | bits.
            assert d.value(0x1600, 0) == 2
            assert [d.value(0x1600, i) for i in (1, 2)] == [0x607A0020, 0x687A0020]
            assert [d.value(0x1601, i) for i in (1, 2)] == [0x60400010, 0x68400010]
            assert [d.value(0x1A00, i) for i in (1, 2)] == [0x60640020, 0x68640020]
            assert [d.value(0x1A01, i) for i in (1, 2)] == [0x60410010, 0x68410010]
            # The force offsets (INT16 each) do not fit beside two targets: RPDO4, synchronous.
            assert d.value(0x1603, 0) == 2
            assert [d.value(0x1603, i) for i in (1, 2)] == [0x60B20010, 0x68B20010]
            assert d.value(0x1403, 1) == 0x500 + d.id and d.value(0x1403, 2) == 1
            assert d.value(0x60B2) == 0 and d.value(0x68B2) == 0
            assert d.value(0x1400, 1) == 0x200 + d.id and d.value(0x1400, 2) == 1
            assert d.value(0x1800, 1) == 0x180 + d.id and d.value(0x1800, 2) == 1
            assert d.value(0x1801, 2) == 255 and d.value(0x1801, 5) == 100
            assert d.value(0x1803, 1) & 0x80000000  # TPDO4 (IP) not valid in CSP
            assert d.operational
        status = rig.driver.status()
        assert status.states == (DriveState.DISABLED,) * 3
        assert not status.homed


def test_without_an_acceleration_limit_the_quick_stop_is_the_force_limits_bound():
    """0x6085 is the host's own stops' bound: force / (motor + moving mass), 13 N / 1.123 kg
    = 11.6 m/s^2 for the paper's robot (the EDS default, 150 m/s^2, was left before)."""
    limits = Limits(force=13.0, velocity=1.0)
    with Rig("nodes=1,2,3&rate_hz=250", limits=limits) as rig:
        p = rig.robot.params
        bound = limits.force / (p.mass_motor + p.total_moving_mass)
        assert 10.0 < bound < 13.0
        for motor in range(3):
            d = rig.drive(motor)
            for off in (0, 0x800):
                assert d.value(0x6085 + off) == round(bound * 1e7)


def test_single_axis_nodes_and_the_scale():
    with Rig("nodes=1:2,3:4,5:6&mode=csp&rate_hz=250&counts_per_m=1e6", virtual=True) as rig:
        x, y = rig.drive(1, 0), rig.drive(1, 1)
        assert (x.id, y.id) == (3, 4)
        assert x.value(0x6092, 1) == 1_000_000
        # One axis: the force offset rides beside the target (6 bytes), RPDO4 stays unused.
        assert x.value(0x1600, 0) == 2
        assert [x.value(0x1600, i) for i in (1, 2)] == [0x607A0020, 0x60B20010]
        assert x.value(0x1403, 1) & 0x80000000
        rig.home()
        home = rig.robot.inverse_kinematics(rig.robot.home_pose())
        assert np.abs(rig.driver.status().positions - home).max() < 2e-6  # 1 um counts


def test_the_default_mode_is_interpolated_position_at_250_hz():
    # No mode= in the URL: BUFFERED executions in interpolated position (issue 12).
    with Rig("nodes=1,2,3") as rig:
        assert rig.address.stream_mode is StreamMode.BUFFERED
        for motor in range(3):
            d = rig.drive(motor)
            assert d.value(Comm.COMM_CYCLE_PERIOD) == 4000
            assert d.value(0x6060) == 7 and d.value(0x6860) == 7
            # RPDO1: the force offsets of the record taken at each SYNC; RPDO4: the records.
            assert [d.value(0x1600, i) for i in (0, 1, 2)] == [2, 0x60B20010, 0x68B20010]
            assert [d.value(0x1603, i) for i in (0, 1, 2)] == [2, 0x60C10120, 0x68C10120]
            assert d.value(0x1400, 2) == 1 and d.value(0x1403, 2) == 255
        with pytest.raises(CommandRejectedError, match="needs mode=csp"):
            rig.driver.configure(StreamMode.LIVE, 0.1)
        # RPDO1 carries the force offsets every SYNC: the set-point deadline, which
        # the drives' wait for a late SYNC follows, is the watchdog as in CSP.
        rig.driver.configure(StreamMode.BUFFERED, 0.2)
        assert all(rig.drive(m).value(0x1400, 5) == 200 for m in range(3))


def test_force_offset_per_n_0_maps_no_force_offset():
    with Rig("nodes=1,2,3&mode=csp&rate_hz=250&force_offset_per_n=0") as rig:
        d = rig.drive(0)
        assert d.value(0x1600, 0) == 2 and d.value(0x1403, 1) & 0x80000000


def test_a_missing_node_does_not_boot():
    with pytest.raises(TransportError, match="node 3 sent no boot-up message"):
        rig = Rig("nodes=1,2,3&mode=csp&rate_hz=250")
        del rig.drives.drives[3]
        rig.controllers[2].boot_timeout = 0.3
        with rig:
            pass


def test_the_others_are_tried_on_the_same_bus_when_the_first_node_does_not_boot():
    # The bus stays open between the controllers (RobotDriver.connect holds it):
    # motor 0 failing does not close it, nor restart the simulated drives, for motor 1.
    rig = Rig("nodes=1,2,3&mode=csp&rate_hz=250")
    del rig.drives.drives[1]
    rig.controllers[0].boot_timeout = 0.3
    try:
        with pytest.raises(TransportError) as info:
            rig.driver.connect()
        assert str(info.value) == (
            "1 of 3 controllers failed to connect: motor 0: node 1 sent no boot-up message "
            "within 0.3 s of NMT reset communication (on the bus? at 1000000 bit/s?); "
            "motors 1, 2 connected (closed again)"
        )
        assert rig.bus.network is None and rig.bus.simulator is None  # closed in the end
    finally:
        rig.frames.close()


def test_a_node_that_is_not_a_cia_402_drive_is_refused():
    # The test's own node on the channel: connect does not claim it.
    rig = Rig("nodes=1,2,3&mode=csp&rate_hz=250")
    od = canopen.import_od(EDS_PATH, 3)
    od[0x1000].default = 0x00000191  # an I/O module (CiA 401)
    del rig.drives.drives[3]
    network = canopen.Network()
    network.connect(interface="virtual", channel=rig.channel)
    node = network.create_node(3, od)
    try:
        network.subscribe(0, lambda *a: node.nmt.send_command(0x81) or node.nmt.send_command(0x80))
        with pytest.raises(CommandRejectedError, match="node 3 is device type 0x00000191"):
            with rig:
                pass
    finally:
        network.disconnect()


def test_the_state_machine_is_driven_and_confirmed():
    with Rig(MANUAL, virtual=True) as rig:
        rig.step()
        c = rig.controllers[0]
        d = rig.drive(0)
        c.enable()
        assert [d.state(s) for s in (0, 1)] == [S.OPERATION_ENABLED] * 2
        seen = [h for _, h in d.history if h.startswith("axis A")]
        assert seen[-3:] == [
            "axis A READY TO SWITCH ON SHUTDOWN",
            "axis A SWITCHED ON SWITCH_ON",
            "axis A OPERATION ENABLED ENABLE_OPERATION",
        ]
        rig.step()
        assert c.feedback()[0].state is DriveState.ENABLED
        c.disable()
        assert [d.state(s) for s in (0, 1)] == [S.SWITCH_ON_DISABLED] * 2
        assert c.feedback()[0].state is DriveState.DISABLED


def test_a_drive_that_refuses_to_enable_is_named():
    with Rig(MANUAL, virtual=True) as rig:
        rig.drive(1).refuse_enable = True
        rig.controllers[1].state_timeout = 0.3
        with pytest.raises(CommandRejectedError, match="node 2 axis A stayed READY TO SWITCH ON"):
            rig.driver.enable()
        # RobotDriver.enable disabled the others
        assert all(rig.drive(m).state(0) is S.SWITCH_ON_DISABLED for m in (0, 2))


def test_each_cycle_carries_the_set_point_written_before_it():
    with Rig(MANUAL, virtual=True) as rig:
        enabled(rig, 1.0)
        rig.step()
        start = rig.driver.status().positions
        od = canopen.import_od(EDS_PATH, 1)
        rig.frames.clear()
        targets = []
        for k in range(1, 21):
            p = start + 1e-4 * k * np.array([[1.0, -0.5], [0.3, 0.2], [-1.0, 0.7]])
            targets.append(p)
            rig.driver.send_live(p, np.zeros((3, 2)))
            rig.step()
        for motor in range(3):
            frames = rig.frames.of(0x201 + motor)
            assert len(frames) == 20
            for k, data in enumerate(frames):
                x = od[0x607A].decode_raw(data[0:4])
                y = od[0x687A].decode_raw(data[4:8])
                assert (x, y) == tuple(round(v * 1e7) for v in targets[k][motor])
        # The loopback motor follows the target the previous SYNC latched, extrapolated
        # by its slope for about one period (a little more for the axis commanded
        # first: see MotorAxes).
        fb = rig.driver.feedback()
        step = np.abs(targets[-2] - targets[-3])
        assert (np.abs(fb.positions - targets[-2]) <= 1.5 * step + 1e-6).all()


def test_a_set_point_written_twice_in_one_cycle_goes_out_once():
    with Rig(MANUAL, virtual=True) as rig:
        enabled(rig, 1.0)
        rig.step()
        p = rig.driver.status().positions
        rig.frames.clear()
        rig.driver.send_live(p + 1e-5, np.zeros((3, 2)))
        rig.driver.send_live(p + 2e-5, np.zeros((3, 2)))
        rig.step()
        rig.step()  # nothing new: no RPDO
        assert len(rig.frames.of(0x201)) == 1
        assert rig.controllers[0].stats.replaced == 1


def test_quick_stop_ramps_then_disables():
    with Rig(MANUAL, virtual=True) as rig:
        c, d = rig.controllers[0], rig.drive(0)
        enabled(rig, 1.0)
        rig.step()
        p = rig.driver.status().positions.copy()
        v = np.array([[0.2, 0.0], [0.0, 0.0], [0.0, 0.0]])
        for _ in range(10):
            p = p + v * rig.bus.period
            rig.driver.send_live(p, v)
            rig.step()
        c.stop()
        wait_for(lambda: d.state(0) is S.QUICK_STOP_ACTIVE, what="quick stop")
        # The host sees it once the statusword TPDO (inhibit time 1 ms) has come.
        wait_for(lambda: c.feedback()[0].state is DriveState.STOPPING, what="the statusword")
        samples = []
        for _ in range(round(3.0 / rig.bus.period)):
            if d.state(0) is S.SWITCH_ON_DISABLED:
                break
            rig.step()
            fb, at = c.feedback()
            samples.append((at, fb.position[0], fb.velocity[0]))
        assert d.state(0) is S.SWITCH_ON_DISABLED
        wait_for(lambda: c.feedback()[0].state is DriveState.DISABLED, what="the statusword")
        # The ramp at the quick-stop deceleration 0x6085 (2 m/s^2 from the limits).
        t, x, v = (np.array(a) for a in zip(*samples, strict=True))
        moving = v > 0.02
        curvature = np.polyfit(t[moving] - t[0], x[moving], 2)[0]
        assert 2 * curvature == pytest.approx(-DEMO_LIMITS.acceleration, rel=0.25)


def test_estop_latches_until_reset():
    with Rig(MANUAL, virtual=True) as rig:
        enabled(rig, 1.0)
        rig.driver.estop()
        wait_for(lambda: rig.drive(0).state(0) is not S.OPERATION_ENABLED)
        assert rig.driver.status().faults() == {i: frozenset({"ESTOP"}) for i in range(3)}
        with pytest.raises(CommandRejectedError, match="software e-stop"):
            rig.controllers[0].enable()
        assert rig.driver.reset() == {}
        assert rig.driver.status().faults() == {}


def test_emcy_is_a_named_fault_and_reset_clears_it():
    with Rig(MANUAL, virtual=True) as rig:
        enabled(rig, 1.0)
        c, d = rig.controllers[2], rig.drive(2)
        d.inject_fault(0x2310, slot=1)
        wait_for(lambda: c.fault_details(), what="the EMCY")
        assert c.fault_details() == ["node 3: EMCY 0x2310 continuous over-current"]
        for _ in range(60):
            rig.step()
            if d.state(1) is S.FAULT:
                break
        assert d.state(1) is S.FAULT and d.state(0) is S.OPERATION_ENABLED
        assert c.faults() == Fault.DRIVE
        wait_for(lambda: c.feedback()[0].state is DriveState.FAULT, what="the statusword")
        rig.driver.disable()
        assert rig.driver.reset() == {}
        assert c.faults() == Fault.NONE and d.state(1) is S.SWITCH_ON_DISABLED


def test_a_persisting_fault_refuses_the_reset():
    with Rig(MANUAL, virtual=True) as rig:
        c, d = rig.controllers[0], rig.drive(0)
        c.state_timeout = 0.3
        d.inject_fault(0x5441, persistent=True)  # safe torque off
        wait_for(lambda: c.faults() & Fault.ESTOP_INPUT)
        assert rig.driver.reset() == {
            0: "ACTIVE node 1 axis A, node 1 axis B still in FAULT after fault reset: "
            "node 1: EMCY 0x5441 safe torque off active"
        }
        d.clear_cause(0x5441)
        assert rig.driver.reset() == {}


def step_until(rig: Rig, done, seconds: float, what: str) -> float:
    """Step cycles until ``done()``, at most ``seconds`` of virtual time; the time it took, s."""
    t0 = rig.clock()
    while not done():
        assert rig.clock() - t0 < seconds, f"not within {seconds} s: {what}"
        rig.step()
    return rig.clock() - t0


def test_a_drive_whose_heartbeat_stops_is_lost_and_quick_stopped():
    with Rig("nodes=1,2,3&mode=csp&rate_hz=250&heartbeat_ms=100", virtual=True) as rig:
        enabled(rig, 1.0)
        c, d = rig.controllers[1], rig.drive(1)
        d.mute_heartbeat()

        def lost() -> bool:
            try:
                c.check()
            except TransportError as exc:
                assert "node 2: no heartbeat for" in str(exc)
                return True
            return False

        took = step_until(rig, lost, 2.0, "the heartbeat loss")
        # The host's limit is heartbeat_misses periods (and one cycle) after the last
        # beat, which came at most one heartbeat period before the mute.
        limit = c.heartbeat_misses * 0.1 + rig.bus.period
        assert limit - 0.1 < took <= limit + rig.bus.period + 1e-9, took
        step_until(rig, lambda: d.state(0) is S.SWITCH_ON_DISABLED, 2.0, "its quick stop")
        with pytest.raises(TransportError):
            c.send_live(np.zeros(2), np.zeros(2))
        rig.controllers[0].check()  # the others are there


def test_the_host_heartbeat_lost_faults_a_powered_drive():
    with Rig("nodes=1,2,3&mode=csp&rate_hz=250&heartbeat_ms=100", virtual=True) as rig:
        enabled(rig, 1.0)
        c, d = rig.controllers[0], rig.drive(0)
        d.drop_host_heartbeat(1.0)
        step_until(rig, lambda: c.faults() & Fault.HEARTBEAT, 1.0, "the EMCY")
        assert "node 1: EMCY 0x8130 heartbeat lost" in c.fault_details()
        step_until(rig, lambda: d.state(0) is S.FAULT, 1.0, "the fault reaction")
        assert EMCY_HEARTBEAT in d._emcy_active
        assert all(rig.drive(m).state(0) is S.OPERATION_ENABLED for m in (1, 2))


def test_sync_lost_faults_the_drive():
    with Rig("nodes=1,2,3&mode=csp&rate_hz=250", virtual=True) as rig:
        enabled(rig, 0.03)
        c, d = rig.controllers[2], rig.drive(2)
        d.drop_sync(1.0)
        took = step_until(rig, lambda: c.faults() & Fault.SYNC, 1.0, "the EMCY")
        assert c.fault_details() == ["node 3: EMCY 0x8700 SYNC lost"]
        # Declared once no SYNC came for the set-point deadline (0.03 s, longer than
        # sync_timeout_periods cycles here), at the drive's next look.
        assert 0.03 < took <= 0.03 + 2 * rig.bus.period + 1e-9, took
        step_until(rig, lambda: d.state(0) is S.FAULT, 1.0, "the fault reaction")
        assert EMCY_SYNC in d._emcy_active


def test_set_points_that_stop_coming_trip_the_drives_deadline():
    with Rig("nodes=1,2,3&mode=csp&rate_hz=250", virtual=True) as rig:
        rig.home()
        rig.driver.configure(StreamMode.LIVE, 0.1)
        assert rig.drive(0).value(0x1400, 5) == 100  # ms
        rig.driver.enable()
        p = rig.driver.status().positions
        rig.driver.send_live(p, np.zeros((3, 2)))  # the deadline is armed by the first
        c = rig.controllers[0]
        took = step_until(rig, lambda: c.faults() & Fault.WATCHDOG, 1.0, "the RPDO timeout")
        assert 0.1 < took <= 0.1 + 3 * rig.bus.period + 1e-9, took
        assert "node 1: EMCY 0x8250 RPDO timeout" in c.fault_details()
        assert EMCY_RPDO_TIMEOUT in rig.drive(0)._emcy_active


def test_dropped_tpdos_are_counted_and_age_the_feedback():
    with Rig("nodes=1,2,3&mode=csp&rate_hz=250", virtual=True) as rig:
        c, d = rig.controllers[0], rig.drive(0)
        step_until(rig, lambda: c.feedback(), 1.0, "feedback")
        d.drop_tpdo(0.2)
        before = c.stats.gaps
        step_until(rig, lambda: rig.bus.now() - c.feedback()[1] > 0.1, 0.15, "stale feedback")
        step_until(rig, lambda: c.stats.gaps > before + 20, 0.2, "the gaps counted")
        # Once the drive sends again, the feedback is fresh at every cycle.
        step_until(rig, lambda: rig.bus.now() - c.feedback()[1] == 0, 0.2, "fresh feedback")


def test_homing_goes_to_the_switches():
    robot = Robot.paper()
    robot_home = robot.inverse_kinematics(robot.home_pose())
    start = robot_home + np.array([[0.01, -0.02], [0.0, 0.01], [-0.01, 0.0]])
    query = "nodes=1,2,3&mode=csp&rate_hz=250"
    with Rig(query, motors=start, home=robot_home, virtual=True) as rig:
        with controllers_on_virtual_time(rig):
            rig.driver.home()
        assert all(c._homed for c in rig.controllers)
        assert np.abs(rig.driver.status().positions - robot_home).max() < 2e-7
        assert np.abs(rig.drives.plant.motors - robot_home).max() < 1e-9
        assert rig.driver.status().homed


def test_homing_fails_when_a_drive_faults():
    with Rig("nodes=1,2,3&mode=csp&rate_hz=250", virtual=True) as rig:
        rig.drive(0).homing_time = 5.0
        c = rig.controllers[0]

        def fault_soon():  # while the drive is homing
            wait_for(lambda: rig.drive(0).axes[0].homing is not None)
            rig.drive(0).inject_fault(0x7305)

        threading.Thread(target=fault_soon, daemon=True).start()
        with pytest.raises(ControllerFaultError, match="EMCY 0x7305"):
            rig.stepping(lambda: c.home(timeout=3.0))
