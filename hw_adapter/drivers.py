"""Drivers from controller URLs: :func:`connect`, the one entry point for every controller.

``connect(url)`` builds the :class:`~hw_adapter.driver.RobotDriver` a URL of
:mod:`hw_adapter.addresses` names, not yet connected (``with driver:`` or
:meth:`~hw_adapter.execution.ExecutionManager.open` connects it):

* ``mock``: the simulator in a child process on loopback TCP
  (:func:`~hw_adapter.mock.mock_process_driver`);
* ``tcp://...`` / ``serial://...``: three
  :class:`~hw_adapter.controller.ProtocolController` over TCP or serial;
* ``canopen://...``: three :class:`~hw_adapter.canopen.controller.Cia402Controller`
  on one shared :class:`~hw_adapter.canopen.bus.CanopenBus`; with
  ``simulate=1`` the bus starts the simulated drives on its virtual channel
  when it opens.
"""

from __future__ import annotations

from hw_adapter.addresses import (
    CanopenAddress,
    ControllerAddress,
    LineAddress,
    LineEndpoint,
    parse_controller_url,
)
from hw_adapter.controller import Controller, ProtocolController
from hw_adapter.driver import RobotDriver
from hw_adapter.mock import mock_process_driver
from hw_adapter.transport import SerialTransport, TcpTransport, Transport
from planner.model.limits import Limits
from planner.robot import Robot

__all__ = ["connect", "driver_for", "transport_for"]


def transport_for(endpoint: LineEndpoint) -> Transport:
    """The transport of one line-protocol controller."""
    if endpoint.scheme == "serial":
        return SerialTransport(endpoint.device)
    return TcpTransport(endpoint.host, endpoint.port)


def connect(url: str, robot: Robot | None = None, limits: Limits | None = None) -> RobotDriver:
    """The driver of the controllers ``url`` names (see :mod:`hw_adapter.addresses`).

    Parameters
    ----------
    url : str
    robot : Robot, optional
        ``Robot.paper()`` by default: the mock's start pose, and for CiA 402
        drives the table and footprint of their software position limits.
    limits : Limits, optional
        ``Limits()`` by default: a CiA 402 drive's velocity and force limits.

    Raises
    ------
    hw_adapter.addresses.ControllerUrlError
        The URL is not in the grammar.
    hw_adapter.canopen.busload.BusLoadError
        The CANopen configuration would load the bus beyond 70 %.
    """
    return driver_for(parse_controller_url(url), robot, limits)


def driver_for(
    address: ControllerAddress, robot: Robot | None = None, limits: Limits | None = None
) -> RobotDriver:
    """The driver of a parsed address; see :func:`connect`."""
    robot = robot or Robot.paper()
    if isinstance(address, LineAddress):
        controllers: list[Controller] = [
            ProtocolController(transport_for(e), f"motor{i}")
            for i, e in enumerate(address.endpoints)
        ]
        return RobotDriver(controllers)
    if isinstance(address, CanopenAddress):
        from hw_adapter.canopen.connect import canopen_driver

        return canopen_driver(address, robot, limits or Limits())
    return mock_process_driver(robot)
