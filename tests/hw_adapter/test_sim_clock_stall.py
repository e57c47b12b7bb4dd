"""A stall of the simulator's clock in the middle of a motion leaves nothing behind.

Issue 12's ten-executions failure: all ten aborted, the first on the drives' own
following-error fault, every later one, after reset, on the host's following
error of ~15 mm for 20 ms. Reproduced here on virtual time
(``sim_manager(time=RackTime())``), with exactly that signature on the old code:
the adapter process is held 0.4 s mid-motion (the clock moves on, no drive cycle
runs). The rack used to cover a backlog over 0.25 s by one cycle: the twin held
the motors where they were while the drives' references ran on, then the drives
pulled them from centimetres behind at their force limits and threw the platform
into another assembly of the same motor positions (through the motors' plane, or
tilted 60-70 degrees), where no later motion could be followed. Now every missed
cycle is replayed, however long the backlog, while the robot is not at rest.

The oracle of "the same assembly" is the robot's forward kinematics, not the
twin: of the poses that put the motors where the twin has them, the one in
the work volume nearest the home pose.
"""

from __future__ import annotations

from contextlib import ExitStack

import numpy as np
import pytest

from hw_adapter.execution import ExecutionConfig
from hw_adapter.protocol import Fault
from hw_adapter.recorder import InMemoryRecorder
from hw_adapter.sim.rack import SimRack
from hw_adapter.states import ExecutionState
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.planning.toppra.planner import plan_path
from planner.robot import Robot
from tests.support.hw import RackTime, execute, once_at, sim_manager, virtual_execution

WAYPOINTS = [
    ([0.0, 0.0, 0.13], [0, 0, 0]),
    ([0.05, 0.03, 0.13], [0, 0, 8]),
    ([0.0, 0.0, 0.13], [0, 0, 0]),
    ([-0.05, -0.03, 0.13], [0, 0, -8]),
    ([0.0, 0.0, 0.13], [0, 0, 0]),
]
"""The benchmark's out-and-back path (benchmarks/bench_executions.py), at the service's limits."""

STALL = 0.4
"""How long the adapter process is held, s (more than the 0.25 s the rack used to replay)."""


@pytest.fixture(scope="module")
def plan():
    robot = Robot.paper()
    poses = [Pose.from_rpy(np.array(p), np.radians(rpy)) for p, rpy in WAYPOINTS]
    return plan_path(robot, poses, Limits())


@pytest.fixture
def rig():
    """A homed manager on the service's defaults (buffered), on virtual time."""
    robot = Robot.paper()
    clock = RackTime()
    rec = InMemoryRecorder()
    home = robot.inverse_kinematics(robot.home_pose())
    with ExitStack() as stack:
        m, rack, _ = sim_manager(
            config=ExecutionConfig(), recorder=rec, limits=Limits(), start=home, time=clock
        )
        stack.callback(rack.close)
        stack.enter_context(virtual_execution(clock))
        stack.callback(m.close)
        m.open()
        m.home()
        yield m, rack, clock, rec


def assembly_offset(rack: SimRack) -> float:
    """Distance of the twin's platform from the work-volume assembly of its motors, m."""
    robot = rack.twin.robot
    motors = rack.twin.motors
    home = robot.home_pose()
    assemblies = [
        p
        for p in robot.forward_kinematics(motors)
        if np.abs(robot.solve_inverse(p).motors - motors).max() < 1e-7
    ]
    ours = min(assemblies, key=lambda p: float(np.linalg.norm(p.position - home.position)))
    pose = rack.twin.pose
    return float(
        np.linalg.norm(pose.position - ours.position)
        + np.abs(pose.rotation - ours.rotation).max() * 0.1  # 0.1 m per unit of rotation
    )


def test_after_a_stall_of_the_simulators_clock_mid_motion_the_next_execution_tracks_as_a_fresh_one(
    rig, plan
) -> None:
    m, rack, clock, rec = rig
    eid, fresh = execute(m, plan, approach=True)
    assert fresh.state is ExecutionState.COMPLETED, fresh.detail
    _, fresh_err = rec.executions[eid].tracking_error()

    # The whole adapter process is held STALL s at cycle 300 (the hypervisor took its
    # vCPU): the clock moves on, no drive cycle runs, the host sends nothing.
    hook = once_at(300, lambda: setattr(clock.clock, "t", clock.clock.t + STALL))
    eid, stalled = execute(m, plan, hook, approach=True)
    assert hook.fired == [300]
    # The plan's end was queued (and END sent) before the stall: the drives' own clocks
    # ride through it, as real drives would. The old code covered the backlog by one
    # cycle: the drives' following-error fault, and the platform in another assembly.
    assert stalled.state is ExecutionState.COMPLETED, stalled.detail
    assert not any(c.snapshot().faults for c in rack.controllers)
    assert assembly_offset(rack) < 1e-6  # the platform is where its motors put it

    eid, after = execute(m, plan, approach=True)
    assert after.state is ExecutionState.COMPLETED, after.detail
    _, err = rec.executions[eid].tracking_error()
    # As good as the fresh one (0.2 mm): the old code aborted every later execution at
    # 15 mm beyond the 10 mm bound, the motors unable to follow in the other assembly.
    assert err.max() <= 1.5 * fresh_err.max(), (err.max(), fresh_err.max())
    assert assembly_offset(rack) < 1e-6


def test_a_long_stall_mid_motion_is_a_host_stall_and_leaves_the_robot_recoverable(
    rig, plan
) -> None:
    """Held longer than the buffered watchdog before END was sent: every drive stops on
    its watchdog inside the replay (the host was silent), from the measured state, and
    the platform stays in its assembly; after a reset the next execution approaches the
    plan and completes."""
    m, rack, clock, rec = rig
    hook = once_at(20, lambda: setattr(clock.clock, "t", clock.clock.t + 2 * STALL))
    _, stalled = execute(m, plan, hook, approach=True)
    assert stalled.state is ExecutionState.ABORTED, stalled.detail
    assert stalled.reason.value == "host_stall", stalled.detail
    assert all(c.snapshot().faults & Fault.WATCHDOG for c in rack.controllers)
    assert assembly_offset(rack) < 1e-6
    m.reset()
    eid, after = execute(m, plan, approach=True)
    assert after.state is ExecutionState.COMPLETED, after.detail
    assert rec.executions[eid].info["approach_duration"] > 0
    _, err = rec.executions[eid].tracking_error()
    # The approach is a plan and carries its force feed-forward: 0.19 mm measured (3.0 mm
    # when it was a ruckig move without one), under a tenth of the bound.
    assert err.max() < 0.1 * m.config.safety.following_error_limit, err.max()
    assert assembly_offset(rack) < 1e-6
