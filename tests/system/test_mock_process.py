"""The mock's simulated controllers in a child process: started by a connect, kept, ended with us.

Real processes on the wall clock; every wait is a liveness bound
(:data:`~tests.support.processes.START_S`), never a timing assertion.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hw_adapter.demo import DEMO_LIMITS
from hw_adapter.drivers import connect
from hw_adapter.errors import SimProcessError
from hw_adapter.execution import ExecutionManager
from hw_adapter.execution.process import wait_gone
from hw_adapter.mock import SimProcess, SimProcessController
from hw_adapter.recorder import InMemoryRecorder
from planner.robot import Robot
from tests.support.processes import START_S

pytestmark = pytest.mark.realtime

ROOT = Path(__file__).resolve().parents[2]


def _sim_process(driver) -> SimProcess:
    controller = driver.controllers[0]
    assert isinstance(controller, SimProcessController)
    return controller.sim_process


def test_the_simulator_process_outlives_a_connection_and_ends_when_closed() -> None:
    """Like hardware: the robot is where it was at the next connection; close ends it."""
    robot = Robot.paper()
    driver = connect("mock", robot)
    sim = _sim_process(driver)
    assert sim.process is None  # nothing starts before the connect
    with driver:
        first = driver.status()
    pid = sim.process.pid
    home = robot.inverse_kinematics(robot.home_pose())
    np.testing.assert_allclose(first.positions, home, atol=1e-7)  # 7 decimals on the wire
    with driver:
        again = driver.status()
    assert sim.process.pid == pid and sim.process.poll() is None
    np.testing.assert_allclose(again.positions, first.positions, atol=1e-9)
    sim.close()
    assert sim.process.poll() is not None


_PARENT = """
import sys, time
from hw_adapter.drivers import connect
driver = connect("mock")
driver.connect()
print(driver.controllers[0].sim_process.process.pid, flush=True)
time.sleep(600)
"""


def test_the_simulator_process_ends_when_its_parent_is_killed() -> None:
    """``kill -9`` of the adapter leaves no simulator behind (its lifeline, standard input)."""
    parent = subprocess.Popen(
        [sys.executable, "-c", _PARENT], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    try:
        assert parent.stdout is not None
        child = int(parent.stdout.readline())
        assert not wait_gone(child, 0.0)  # it runs
        parent.kill()
        parent.wait(START_S)
        assert wait_gone(child, START_S), f"simulator {child} outlived its parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


def test_a_simulator_that_cannot_start_is_a_clear_error() -> None:
    robot = Robot.paper()
    sim = SimProcess(robot.inverse_kinematics(robot.home_pose()), "no_such_joint_order")
    with pytest.raises(SimProcessError, match=r"ended \(exit code 1\) before it was ready"):
        sim.start()
    with pytest.raises(SimProcessError, match="exit code 1"):  # and stays an error
        sim.start()


def test_a_simulator_that_ended_is_started_again_by_a_reset() -> None:
    """``kill -9`` of the simulator (a crashed rig): the links are lost; while they are
    held nothing starts it again behind the host's back; the manager's reset connects
    the three afresh, which starts a new one (its robot at the power-up pose), and
    homing is required before the next motion."""
    robot = Robot.paper()
    driver = connect("mock", robot)
    sim = _sim_process(driver)
    manager = ExecutionManager(driver, robot, DEMO_LIMITS, InMemoryRecorder())
    manager.open()
    try:
        manager.home()
        old = sim.process
        old.kill()
        old.wait(START_S)
        deadline = time.monotonic() + START_S  # a liveness bound: the links see the EOF
        while not manager.controller_status().error:
            assert time.monotonic() < deadline, "the lost links were never noticed"
            time.sleep(0.05)
        with pytest.raises(SimProcessError, match="ended"):
            sim.start(0)  # held by the three connections: not started again under them
        manager.reset()
        assert sim.process is not old and sim.process.poll() is None
        status = manager.controller_status()
        assert status.connected and status.homing_required, status
        home = robot.inverse_kinematics(robot.home_pose())
        np.testing.assert_allclose(status.positions, home, atol=1e-7)
        manager.home()
        assert not manager.controller_status().homing_required
    finally:
        manager.close()
        sim.close()
