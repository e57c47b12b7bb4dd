"""The host's side of one CAN bus: the python-can bus, canopen's network, and the cycle.

:class:`CanopenBus` is shared by the three controllers of a robot (one bus,
one :class:`canopen.Network`); the first to connect opens it, the last to
close closes it. It opens a bus of its own on the channel and never claims
the channel: on the ``virtual`` interface other buses on the same channel
(simulated drives, a test's own nodes, a frame recorder) see every frame.

The cycle, every ``1 / rate_hz`` s on absolute deadlines
(:class:`~hw_adapter.streamer.Ticker`; late wake-ups skip cycles, never
burst):

1. each controller sends what it has for this cycle: the RPDOs of its
   process image that changed since the last cycle (the targets, the
   interpolation records that fit, controlwords scheduled for this cycle);
2. SYNC (COB-ID 0x80, no data): the drives latch those RPDOs and answer with
   their synchronous TPDOs;
3. every ``heartbeat_ms`` the host's heartbeat (0x700 + host id, OPERATIONAL);
4. each controller checks its nodes' heartbeats and the previous cycle's
   TPDOs.

A TPDO belongs to the SYNC it answers (:meth:`CanopenBus.cycle_of`): the last
one sent before the frame's receive time. That time is python-can's
timestamp (the kernel's on SocketCAN), taken when the frame arrived, not
when this process's notifier thread got round to it: on a loaded host that
thread can run after the next SYNC went out, and a TPDO counted by its
arrival then belongs to a cycle too late (the host's buffered trajectory
time ran ahead of the drives' by the records handed over in between, a
following error of speed times those cycles). A frame whose timestamp is not
on this clock (an interface with its own time base) is counted by arrival.

So the bus carries at most one set-point frame per node per cycle whatever
the caller's rate, the load is what :mod:`~hw_adapter.canopen.busload`
judged, and if this thread stalls the drives see both SYNC and the host's
heartbeat stop. Tests run the cycle by hand (``thread=False``, :meth:`cycle`)
with an injected clock.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Protocol

import can
import canopen

from hw_adapter.canopen.config import CanopenAddress
from hw_adapter.errors import TransportError
from hw_adapter.streamer import PeriodStats, Ticker

__all__ = ["CanopenBus", "CycleParticipant"]

log = logging.getLogger(__name__)

NMT_OPERATIONAL = 0x05

SYNC_STAMPS = 256
"""SYNC send times kept for :meth:`CanopenBus.cycle_of` (at 1 kHz, a quarter second)."""


class CycleParticipant(Protocol):
    """What the bus calls every cycle (a controller)."""

    def before_sync(self, cycle: int) -> None:
        """Send this cycle's RPDOs (never blocks)."""

    def after_sync(self, cycle: int, now: float) -> None:
        """Check heartbeats and feedback after SYNC ``cycle`` went out (never blocks)."""

    def resume(self, lost: float) -> None:
        """The cycle thread could not run for ``lost`` s: that silence is not the nodes'."""


class CanopenBus:
    """One CAN bus shared by a robot's CiA 402 controllers.

    Parameters
    ----------
    address : CanopenAddress
    clock : callable, optional
        s (``time.monotonic``); heartbeat and PDO arrival times use it.
    thread : bool
        Run the cycle on its own thread (tests step :meth:`cycle` by hand).
    simulator : callable, optional
        Called with no argument when the bus opens, before the host's bus:
        returns an object with ``close()`` (the simulated drives of
        ``simulate=1``); its result is :attr:`simulator`.
    frame_clock : callable, optional
        The clock of python-can's frame timestamps, s since the epoch
        (``time.time``): each SYNC's send time on it is kept for
        :meth:`cycle_of`.

    Attributes
    ----------
    network : canopen.Network or None
        While open.
    cycles : int
        SYNCs sent since the bus opened.
    stall : float
        A longer gap of the cycle thread is a stall of this process: the
        participants are told (``resume``), so that the time does not count
        against the nodes, s.
    """

    stall = 0.02

    def __init__(
        self,
        address: CanopenAddress,
        clock: Callable[[], float] = time.monotonic,
        thread: bool = True,
        simulator: Callable[[], object] | None = None,
        frame_clock: Callable[[], float] = time.time,
    ) -> None:
        self.address = address
        self.period = 1.0 / address.cycle_hz
        self._clock = clock
        self._thread_wanted = thread
        self._simulator_factory = simulator
        self.simulator: object | None = None
        self.network: canopen.Network | None = None
        self.cycles = 0
        self.last_sync_at = 0.0
        self._frame_clock = frame_clock
        self._sync_stamps = [math.inf] * SYNC_STAMPS  # cycle k's send time at k % SYNC_STAMPS
        self._participants: list[CycleParticipant] = []
        self._lock = threading.Lock()
        self._users = 0
        self._holds = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ticker = Ticker(self.period)
        self._hb_every = max(1, round(address.heartbeat_ms * 1e-3 * address.cycle_hz))
        self._cycle_lock = threading.Lock()
        self.error: BaseException | None = None
        self._start: tuple[int, float] | None = None

    def now(self) -> float:
        """The bus clock, s."""
        return self._clock()

    # Lifecycle -----------------------------------------------------------------

    def acquire(self, participant: CycleParticipant) -> None:
        """One more controller on the bus (the first opens it, unless it is still :meth:`held`)."""
        with self._lock:
            if self.network is None:
                self._open()
            self._users += 1
            self._participants.append(participant)

    def release(self, participant: CycleParticipant) -> None:
        """One controller fewer (the last closes the bus)."""
        with self._lock:
            if participant in self._participants:
                self._participants.remove(participant)
                self._users -= 1
            if self._users == 0 and self._holds == 0 and self.network is not None:
                self._close()

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """Keep the bus open (once a controller opened it) until the block ends.

        :meth:`RobotDriver.connect <hw_adapter.driver.RobotDriver.connect>`
        holds it while it tries the robot's controllers one after another, so
        that one that fails (and releases the bus) does not close it for the
        next one to open again, restarting the simulated drives of
        ``simulate=1``. Nesting is allowed; the last to end closes a bus no
        controller is on.
        """
        with self._lock:
            self._holds += 1
        try:
            yield
        finally:
            with self._lock:
                self._holds -= 1
                if self._users == 0 and self._holds == 0 and self.network is not None:
                    self._close()

    def _open(self) -> None:
        if self._simulator_factory is not None:
            self.simulator = self._simulator_factory()
        try:
            bus = can.Bus(
                interface=self.address.interface,
                channel=self.address.channel,
                bitrate=self.address.bitrate,
            )
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            self._close_simulator()
            raise TransportError(
                f"{self.address.interface}/{self.address.channel}",
                f"cannot open the CAN interface: {exc}",
            ) from exc
        self.network = canopen.Network(bus)
        self.network.connect()
        self.cycles = 0
        self._sync_stamps = [math.inf] * SYNC_STAMPS
        self.error = None
        if self._thread_wanted:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="canopen-cycle", daemon=True)
            self._thread.start()

    def _close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.network is not None:
            try:
                self.network.disconnect()
            except Exception as exc:  # the receive thread had failed: nothing left to stop
                log.warning("CAN bus %s: %s", self.address.channel, exc)
            self.network = None
        self._close_simulator()

    def _close_simulator(self) -> None:
        sim, self.simulator = self.simulator, None
        close = getattr(sim, "close", None)
        if close is not None:
            close()

    # The cycle -----------------------------------------------------------------

    def _run(self) -> None:
        t = self._ticker
        t.start()
        last = time.monotonic()
        while not self._stop.is_set():
            t.wait()
            now = time.monotonic()
            if now - last > self.stall:  # the host itself did not run
                for p in list(self._participants):
                    p.resume(now - last - self.period)
            last = now
            try:
                self.cycle()
            except Exception as exc:  # the bus broke: every controller sees it in check()
                log.exception("CAN bus %s: cycle failed", self.address.channel)
                self.error = exc
                return

    def cycle(self) -> int:
        """One cycle: RPDOs, SYNC, host heartbeat, checks; returns its number (from 1)."""
        network = self.network
        if network is None:
            raise TransportError(self.address.channel, "the CAN bus is closed")
        with self._cycle_lock:
            k = self.cycles + 1
            parts = list(self._participants)
            for p in parts:
                p.before_sync(k)
            # Before SYNC (and its send time before its number): the TPDOs it
            # triggers belong to cycle k.
            self._sync_stamps[k % SYNC_STAMPS] = self._frame_clock()
            self.cycles = k
            self.last_sync_at = self._clock()
            network.send_message(0x80, b"")
            if k % self._hb_every == 1 or self._hb_every == 1:
                network.send_message(0x700 + self.address.host_id, bytes([NMT_OPERATIONAL]))
            for p in parts:
                p.after_sync(k, self.last_sync_at)
            return k

    def cycle_of(self, timestamp: float | None) -> int:
        """The cycle whose SYNC a frame received at ``timestamp`` answers.

        The last SYNC sent before ``timestamp`` (python-can's receive time, s
        since the epoch). A timestamp before every SYNC kept (another time
        base, or none) gives the cycle now: the frame is counted by its
        arrival.

        Parameters
        ----------
        timestamp : float or None
            The frame's ``can.Message.timestamp`` (canopen's ``PdoMap.timestamp``).
        """
        now = self.cycles
        if timestamp is None or not math.isfinite(timestamp):
            return now
        stamps = self._sync_stamps
        oldest = max(1, now - SYNC_STAMPS + 1)
        if now < 1 or timestamp < stamps[oldest % SYNC_STAMPS]:
            return now  # another time base: no search through every stamp, per frame
        for k in range(now, oldest - 1, -1):
            if stamps[k % SYNC_STAMPS] <= timestamp:
                return k
        return now

    def schedule_start(self, delay: float) -> int:
        """The cycle that starts buffered motion ``delay`` s from now, the same for every caller.

        The controllers of a robot call this one after the other; a start
        still ahead that was asked for within ``delay`` is shared, so that
        every drive begins at the same SYNC.
        """
        with self._lock:
            now = self._clock()
            pending = self._start
            if pending is not None and pending[0] > self.cycles and now - pending[1] <= delay:
                return pending[0]
            cycle = self.cycles + max(1, math.ceil(delay / self.period))
            self._start = (cycle, now)
            return cycle

    def check(self) -> None:
        """Raise what broke the bus (the cycle thread or the receive thread)."""
        if self.error is not None:
            raise TransportError(self.address.channel, f"the CAN cycle stopped: {self.error}")
        if self.network is None:
            raise TransportError(self.address.channel, "the CAN bus is closed")
        try:
            self.network.check()
        except Exception as exc:
            raise TransportError(self.address.channel, f"CAN receive failed: {exc}") from exc

    def timing(self) -> PeriodStats:
        """Timing of the cycle thread's wake-ups (SYNC jitter as the host produced it)."""
        return self._ticker.stats()
