"""Starting the three queues together: :meth:`RobotDriver.barrier`, then :meth:`RobotDriver.run`.

A line-protocol controller starts its queue a delay after its RUN arrives and
handles requests in order, so the driver first has every controller answer a
request sent after its queue's fill (a barrier), then sends the three RUNs back
to back, then waits for their acknowledgements. These tests check that order
with controllers that only log what is asked of them (no clock involved), and
the two halves of :meth:`Link.ask` against the simulator.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from hw_adapter.controller import ProtocolController
from hw_adapter.driver import RobotDriver
from hw_adapter.errors import CommandRejectedError, ReplyTimeoutError
from hw_adapter.protocol import Op
from hw_adapter.sim import SimRack
from planner.robot import Robot


class _LoggingController:
    """Logs ``(what, motor)`` for every send and every wait; may fail either."""

    def __init__(self, index: int, log: list[tuple[str, int]], fail: str = "") -> None:
        self.index, self.log, self.fail = index, log, fail

    def _two_halves(self, what: str) -> Callable[[], None]:
        self.log.append((f"{what} sent", self.index))

        def wait() -> None:
            self.log.append((f"{what} answered", self.index))
            if self.fail == what:
                raise CommandRejectedError(f"motor{self.index}", what.upper(), "STATE", "refused")

        return wait

    def send_barrier(self) -> Callable[[], None]:
        return self._two_halves("barrier")

    def send_run(self, delay: float) -> Callable[[], None]:
        assert delay == 0.02
        return self._two_halves("run")


def _driver(fail: dict[int, str] | None = None) -> tuple[RobotDriver, list[tuple[str, int]]]:
    log: list[tuple[str, int]] = []
    fail = fail or {}
    controllers = [_LoggingController(i, log, fail.get(i, "")) for i in range(3)]
    return RobotDriver(controllers), log  # type: ignore[arg-type]


def _phases(log: list[tuple[str, int]]) -> list[str]:
    """The log with the motors dropped, runs of one kind collapsed."""
    out: list[str] = []
    for what, _ in log:
        if not out or out[-1] != what:
            out.append(what)
    return out


def test_every_fill_is_taken_in_before_any_run_and_the_runs_go_out_before_any_reply() -> None:
    driver, log = _driver()
    driver.barrier()
    driver.run(0.02)
    assert _phases(log) == ["barrier sent", "barrier answered", "run sent", "run answered"]
    assert [m for what, m in log if what == "run sent"] == [0, 1, 2]
    assert len(log) == 12


def test_a_refused_run_is_raised_after_every_acknowledgement_was_waited_for() -> None:
    driver, log = _driver({1: "run", 2: "run"})
    driver.barrier()
    with pytest.raises(CommandRejectedError) as err:
        driver.run(0.02)
    assert err.value.controller == "motor1"  # the first refusal
    assert [m for what, m in log if what == "run answered"] == [0, 1, 2]


def test_no_run_is_sent_when_a_controller_does_not_confirm_its_fill() -> None:
    driver, log = _driver({2: "barrier"})
    with pytest.raises(CommandRejectedError):
        driver.barrier()
    assert not [entry for entry in log if entry[0].startswith("run")]
    assert [m for what, m in log if what == "barrier answered"] == [0, 1, 2]


@pytest.fixture
def controller():
    robot = Robot.paper()
    rack = SimRack.for_robot(robot.inverse_kinematics(robot.home_pose())).start()
    c = ProtocolController(rack.loopback(0), "m0")
    with c:
        yield c
    rack.close()


def test_ask_sends_now_and_each_reply_is_waited_for_in_any_order(controller) -> None:
    link = controller.link
    sent = link.stats.sent
    first, second = link.ask(Op.PING, "a"), link.ask(Op.PING, "b")
    assert link.stats.sent == sent + 2  # both went out before either was waited for
    assert second().payload == ("PONG", "b")
    assert first().payload == ("PONG", "a")


def test_ask_raises_what_request_raises(controller) -> None:
    controller.sim("REPLY", "drop", 1)  # the simulator drops the next reply
    wait = controller.link.ask(Op.PING, "lost", timeout=0.05)
    with pytest.raises(ReplyTimeoutError):
        wait()
    with pytest.raises(CommandRejectedError):  # RUN with nothing queued
        controller.link.ask(Op.RUN, 20_000)()
