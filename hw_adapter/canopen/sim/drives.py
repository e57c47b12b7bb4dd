"""The simulated drives of a CANopen address, on their own bus on its virtual channel.

:class:`SimulatedDrives` builds one :class:`~hw_adapter.canopen.sim.drive.SimulatedDrive`
per node the address names, all moving one :class:`~hw_adapter.canopen.sim.plant.Plant`
(the three motors of one robot), and puts them on a python-can ``virtual`` bus
of their own on the address's channel: the host's bus, and any bus a test
opens on the same channel, see their frames. A clock thread calls each drive's
:meth:`~hw_adapter.canopen.sim.drive.SimulatedDrive.watch` every millisecond
(tests without the thread call :meth:`SimulatedDrives.watch` themselves).

Their bus (:class:`PromptVirtualBus`) keeps the timestamp a drive gives a
frame: a drive's answer to a SYNC is stamped with that SYNC's time. A real
drive answers within microseconds of the SYNC; a simulated one is a thread of
a process that may be loaded, and its answer may go out after the host's next
SYNC. Stamped, it is still the answer to its own SYNC for the host
(:meth:`~hw_adapter.canopen.bus.CanopenBus.cycle_of`), as a real drive's
would be.
"""

from __future__ import annotations

import collections
import copy
import logging
import threading
import time
from collections.abc import Callable
from types import TracebackType

import can
import canopen
import numpy as np
from can.interfaces.virtual import VirtualBus

from hw_adapter.canopen.config import CanopenAddress
from hw_adapter.canopen.sim.axes import MotorAxes
from hw_adapter.canopen.sim.drive import SimulatedDrive
from hw_adapter.canopen.sim.plant import LoopbackPlant, Plant
from hw_adapter.sim.twin import LoopGains

__all__ = ["PromptVirtualBus", "SimulatedDrives", "hold_horizon", "twin_gains"]

SYNC_ID = 0x80
PDO_IDS = (0x180, 0x580)
"""The COB-IDs of the predefined connection set's PDOs: ``PDO_IDS[0] <= id < PDO_IDS[1]``."""


class PromptVirtualBus(VirtualBus):
    """A python-can ``virtual`` bus that keeps a frame's timestamp when it has one.

    Frames sent without one (timestamp 0: canopen's own SDO answers,
    heartbeats, EMCY) are stamped when sent, as on any ``virtual`` bus.

    Attributes
    ----------
    lag : int
        Hand a received SYNC or PDO over only once this many SYNCs came behind
        it (0: at once): the drives' cycle behind the bus, as a loaded
        process's threads are, in order (:meth:`SimulatedDrives.answer_late`).
        SDO, NMT, heartbeats and other frames are handed over at once (a
        drive's background services).
    """

    def __init__(self, channel: str) -> None:
        super().__init__(channel=channel, preserve_timestamps=True)
        self.lag = 0
        self._held: collections.deque[can.Message] = collections.deque()
        self._ready: collections.deque[can.Message] = collections.deque()
        self._held_syncs = 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` to every other bus on the channel (stamped now if it has no time)."""
        if not msg.timestamp:
            msg = copy.copy(msg)
            msg.timestamp = time.time()
        super().send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._ready:
            msg, _ = super()._recv_internal(timeout)
            if msg is not None:
                self._hold(msg)
        if self._ready:
            return self._ready.popleft(), False
        return None, False

    def _hold(self, msg: can.Message) -> None:
        cyclic = msg.arbitration_id == SYNC_ID or PDO_IDS[0] <= msg.arbitration_id < PDO_IDS[1]
        if not cyclic or not (self.lag or self._held):
            self._ready.append(msg)
            return
        self._held.append(msg)
        self._held_syncs += msg.arbitration_id == SYNC_ID
        # SYNC k goes (after the frames before it) once SYNC k + lag came.
        while self._held and (not self.lag or self._held_syncs > self.lag):
            first = self._held.popleft()
            self._held_syncs -= first.arbitration_id == SYNC_ID
            self._ready.append(first)


HOLD_PERIODS = 1.5
"""A drive extrapolates its last target by its velocity offset for this many SYNC periods."""


def hold_horizon(address: CanopenAddress) -> float:
    """How long a drive extrapolates its last target, s: 1.5 SYNC periods, at least 4 ms.

    A CSP drive fed once per SYNC moves its reference on between targets (the
    target plus the velocity offset times the time since): over the whole
    period, not only the first milliseconds of it (at 100 Hz a 2 ms horizon
    held the reference still for 8 ms of every 10, tens of millimetres of
    following error on the twin), and stops half a period after a missing
    SYNC.
    """
    return max(0.004, HOLD_PERIODS / address.cycle_hz)


def twin_gains(address: CanopenAddress, force_limit: float) -> LoopGains:
    """The digital twin's position loops for the drives of ``address`` (:func:`hold_horizon`)."""
    return LoopGains(force_limit=force_limit, horizon=hold_horizon(address))


log = logging.getLogger(__name__)


class SimulatedDrives:
    """The drives of ``address`` on its virtual channel.

    Parameters
    ----------
    address : CanopenAddress
        Its ``interface`` must be ``virtual``.
    motors : array_like, shape (3, 2)
        Motor centres at power-on, m.
    home : array_like, shape (3, 2), optional
        Where each motor's home switches are, m (``motors`` by default).
    plant : Plant, optional
        What the drives move (a :class:`LoopbackPlant` at ``motors`` by default;
        the digital twin for dynamics).
    clock : callable, optional
        The drives' and the plant's clock, s.
    thread : bool
        Run the 1 ms watch thread (tests may call :meth:`watch` instead).
    clocked_heartbeat : bool
        The drives send their heartbeats from :meth:`watch` on ``clock``, not on
        python-canopen's wall-clock timers (for a clock a test moves).
    frame_clock : callable or None
        The clock the bus stamps frames on (``time.time``, python-can's): each
        drive runs a SYNC's cycle at the SYNC's own time however late its thread
        handles it (:meth:`SimulatedDrive.sync_time`). None (a test's clock that
        frames are not stamped on): at the time it is handled.

    Attributes
    ----------
    drives : dict of int to SimulatedDrive
        By node id.
    watch_period : float
        s.
    stall : float
        A longer gap of the clock thread is the process stalling: that time does
        not count in the drives' watchdogs (:meth:`SimulatedDrive.resume`), s.
    """

    watch_period = 2e-3
    stall = 0.01

    def __init__(
        self,
        address: CanopenAddress,
        motors: np.ndarray,
        home: np.ndarray | None = None,
        plant: Plant | None = None,
        clock: Callable[[], float] = time.monotonic,
        thread: bool = True,
        clocked_heartbeat: bool = False,
        frame_clock: Callable[[], float] | None = time.time,
    ) -> None:
        if address.interface != "virtual":
            raise ValueError("simulated drives run on python-can's virtual interface only")
        m = np.asarray(motors, dtype=float).reshape(3, 2)
        h = m if home is None else np.asarray(home, dtype=float).reshape(3, 2)
        self.address = address
        horizon = hold_horizon(address)
        self.plant: Plant = plant if plant is not None else LoopbackPlant(m, clock, horizon)
        self._clock = clock
        self._thread_wanted = thread
        self.motor_axes = [
            MotorAxes(self.plant.motor(i), clock, horizon, self._state_age) for i in range(3)
        ]
        self.drives: dict[int, SimulatedDrive] = {}
        for i, layout in enumerate(address.controllers):
            for node in layout.nodes:
                comps = [j for j, a in enumerate(layout.axes) if a.node == node]
                self.drives[node] = SimulatedDrive(
                    node,
                    [(self.motor_axes[i], j) for j in comps],
                    [float(h[i, j]) for j in comps],
                    clock,
                    self._advance_plant,
                    address.eds,
                    name=f"motor{i} node {node}",
                    clocked_heartbeat=clocked_heartbeat,
                    frame_clock=frame_clock,
                )
        self.network: canopen.Network | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _state_age(self) -> float:
        return self.plant.now() - self.plant.time

    def _advance_plant(self, behind: float) -> None:
        """The plant up to its clock less ``behind`` s (0: now)."""
        if behind > 0.0:
            self.plant.advance(self.plant.now() - behind)
        else:
            self.plant.advance()

    def drive(self, motor: int, axis: int = 0) -> SimulatedDrive:
        """The drive of motor ``motor``'s axis ``axis`` (0 x, 1 y)."""
        return self.drives[self.address.controllers[motor].axes[axis].node]

    def start(self) -> SimulatedDrives:
        """Power the drives on their bus (boot-up messages go out)."""
        if self.network is not None:
            return self
        bus = PromptVirtualBus(self.address.channel)
        self.network = canopen.Network(bus)
        for d in self.drives.values():
            d.attach(self.network)
        self.network.connect()
        for d in self.drives.values():
            d.power_on()
        if self._thread_wanted:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="sim-drives", daemon=True)
            self._thread.start()
        return self

    def answer_late(self, syncs: int) -> None:
        """The drives take each SYNC and PDO only once ``syncs`` more SYNCs came (0: at once).

        As the threads of a loaded process would run their cycle: in order,
        ``syncs`` periods behind the bus (SDO, NMT and heartbeats at once).
        Their answers to a SYNC still carry that SYNC's time
        (:class:`PromptVirtualBus`).
        """
        network = self.network
        if network is None or not isinstance(network.bus, PromptVirtualBus):
            raise RuntimeError("the drives are not on their bus (start them first)")
        network.bus.lag = max(0, int(syncs))

    def watch(self) -> None:
        """One round of every drive's own monitoring."""
        for d in self.drives.values():
            d.watch()

    def _run(self) -> None:
        t0 = time.monotonic()
        k = 0
        last = t0
        while not self._stop.is_set():
            now = time.monotonic()
            if now - last > self.stall:
                for d in self.drives.values():
                    d.resume(now - last - self.watch_period)
            last = now
            try:
                self.watch()
            except Exception:  # a drive's bug must not silence the others
                log.exception("simulated drives: watch failed")
            k = max(k + 1, int((time.monotonic() - t0) / self.watch_period))
            delay = t0 + k * self.watch_period - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def close(self) -> None:
        """Stop the clock thread and take the drives off the bus."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.network is not None:
            for d in self.drives.values():
                d.node.nmt.stop_heartbeat()
                d.detach()  # a later start boots them on a new bus
            try:
                self.network.disconnect()
            except Exception as exc:  # already down
                log.debug("simulated drives: disconnect: %s", exc)
            self.network = None

    def __enter__(self) -> SimulatedDrives:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
