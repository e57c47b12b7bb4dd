"""Helpers for tests and benchmarks: demo plans and ready-made managers on the simulator."""

from __future__ import annotations

import functools

import numpy as np

from hw_adapter.controller import Controller, ProtocolController
from hw_adapter.driver import RobotDriver
from hw_adapter.execution import ExecutionConfig, ExecutionManager
from hw_adapter.recorder import ExecutionRecorder, InMemoryRecorder
from hw_adapter.sim.rack import SimRack
from hw_adapter.transport import RecordingTransport, Transport
from planner.limits import Limits
from planner.path_planner import plan_path
from planner.plan import Plan
from planner.pose import Pose
from planner.robot import Robot

__all__ = ["DEMO_LIMITS", "demo_plan", "sim_manager"]

DEMO_LIMITS = Limits(velocity=0.25, acceleration=2.0)
"""Gentle limits: the demo plan lasts about half a second."""


@functools.cache
def demo_plan(back_and_forth: int = 0) -> Plan:
    """A straight move of 10 cm (``back_and_forth`` > 0: that many loops, longer).

    Cached: plan once per process.
    """
    a = Pose(np.array([-0.05, 0.0, 0.14]), np.eye(3))
    b = Pose(np.array([0.05, 0.02, 0.14]), np.eye(3))
    if back_and_forth:
        c = Pose(np.array([0.0, -0.03, 0.14]), np.eye(3))
        way = [a] + [b, c, a] * back_and_forth
        return plan_path(Robot.paper(), way, DEMO_LIMITS)
    return plan_path(Robot.paper(), [a, b], DEMO_LIMITS)


def sim_manager(
    config: ExecutionConfig | None = None,
    recorder: ExecutionRecorder | None = None,
    start: np.ndarray | None = None,
    record_bytes: bool = False,
    limits: Limits = DEMO_LIMITS,
) -> tuple[ExecutionManager, SimRack, list[Transport]]:
    """A manager on an in-process simulator rack whose motors home to ``start`` (3, 2), m.

    By default they home to the demo plan's first set-point. With
    ``record_bytes`` each transport is a :class:`RecordingTransport`.
    """
    robot = Robot.paper()
    first = demo_plan().motors[0] if start is None else np.asarray(start)
    rack = SimRack.for_robot(first)
    transports: list[Transport] = []
    controllers: list[Controller] = []
    for i in range(3):
        tr: Transport = rack.loopback(i)
        if record_bytes:
            tr = RecordingTransport(tr)
        transports.append(tr)
        controllers.append(ProtocolController(tr, rack.controllers[i].name))
    rack.start()
    manager = ExecutionManager(
        RobotDriver(controllers), robot, limits, recorder or InMemoryRecorder(), config
    )
    return manager, rack, transports
