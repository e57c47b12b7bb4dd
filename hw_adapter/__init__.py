"""Streaming plans to the robot's three two-axis motor controllers, safely.

Layers, each a module with one job (see docs/hw_adapter.md):

* :mod:`~hw_adapter.transport` (bytes: TCP, serial, loopback) and
  :mod:`~hw_adapter.protocol` (the line protocol's codec, docs/protocol.md);
* :mod:`~hw_adapter.link` (sequence numbers, reply association, link checks) and
  :mod:`~hw_adapter.controller` (the :class:`Controller` interface);
* :mod:`~hw_adapter.driver` (three controllers as one robot);
* :mod:`~hw_adapter.streamer` (absolute-deadline cycles), :mod:`~hw_adapter.safety`
  (checks before motion, stopping profiles), :mod:`~hw_adapter.states`,
  :mod:`~hw_adapter.recorder`, :mod:`~hw_adapter.execution` (the
  :class:`ExecutionManager`, its real-time loops, and the adapter process the
  service talks to through a bounded channel);
* :mod:`~hw_adapter.sim` (a simulated controller) and :mod:`~hw_adapter.mock`;
* :mod:`~hw_adapter.addresses` (the controller URLs) and :func:`connect`
  (:mod:`~hw_adapter.drivers`: a driver for any URL);
* :mod:`~hw_adapter.canopen` (CiA 402 drives over CANopen, and simulated ones).
"""

import logging

from hw_adapter.addresses import ControllerUrlError, parse_controller_url
from hw_adapter.controller import Controller, ProtocolController, StreamMode
from hw_adapter.driver import RobotDriver, RobotFeedback, RobotStatus
from hw_adapter.drivers import connect, driver_for
from hw_adapter.errors import (
    AdapterBusyError,
    AdapterUnavailableError,
    CommandRejectedError,
    ControllerFaultError,
    EStopLatchedError,
    ExecutionRefusedError,
    HardwareError,
    HomingRefusedError,
    InvalidTransitionError,
    ProtocolError,
    Refusal,
    ReplyTimeoutError,
    ResetRefusedError,
    SimProcessError,
    TransportError,
    UnknownExecutionError,
)
from hw_adapter.execution import (
    Admission,
    ControllerSummary,
    EStopOutcome,
    ExecutionConfig,
    ExecutionManager,
    ExecutionStatus,
    approve,
)
from hw_adapter.mock import MockController, SimProcess, mock_driver, mock_process_driver
from hw_adapter.recorder import (
    ExecutionEvent,
    ExecutionRecorder,
    FeedbackBatch,
    InMemoryRecorder,
    JsonlRecorder,
    SetpointBatch,
)
from hw_adapter.safety import SafetyConfig
from hw_adapter.states import TRANSITIONS, EndReason, ExecutionState
from hw_adapter.streamer import PeriodStats, Ticker
from hw_adapter.transport import SerialTransport, TcpTransport, Transport

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
    "TRANSITIONS",
    "AdapterBusyError",
    "AdapterUnavailableError",
    "Admission",
    "CommandRejectedError",
    "Controller",
    "ControllerFaultError",
    "ControllerSummary",
    "ControllerUrlError",
    "EStopLatchedError",
    "EStopOutcome",
    "EndReason",
    "ExecutionConfig",
    "ExecutionEvent",
    "ExecutionManager",
    "ExecutionRecorder",
    "ExecutionRefusedError",
    "ExecutionState",
    "ExecutionStatus",
    "FeedbackBatch",
    "HardwareError",
    "HomingRefusedError",
    "InMemoryRecorder",
    "InvalidTransitionError",
    "JsonlRecorder",
    "MockController",
    "PeriodStats",
    "ProtocolController",
    "ProtocolError",
    "Refusal",
    "ReplyTimeoutError",
    "ResetRefusedError",
    "RobotDriver",
    "RobotFeedback",
    "RobotStatus",
    "SafetyConfig",
    "SerialTransport",
    "SetpointBatch",
    "SimProcess",
    "SimProcessError",
    "StreamMode",
    "TcpTransport",
    "Ticker",
    "Transport",
    "TransportError",
    "UnknownExecutionError",
    "approve",
    "connect",
    "driver_for",
    "mock_driver",
    "mock_process_driver",
    "parse_controller_url",
]
