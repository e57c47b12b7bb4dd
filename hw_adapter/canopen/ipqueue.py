"""The host's queue of interpolated-position records (BUFFERED mode on CiA 402 drives).

Set-points come from the execution in order, one per cycle of trajectory time
(record ``j`` is due at ``j * period``). The queue hands them to the drives a
few at a time so that at most ``depth`` wait in a drive's buffer: what is
still on the host can be cut (a stop), what is in the drive only by the
plug-in (:meth:`~hw_adapter.canopen.ip.IpBuffer.cut`).

From the drive's buffer reports (0x60C4:02 every SYNC) it tells where the
drives are: a drive that took its first record at SYNC ``s0`` reaches record
``j`` at SYNC ``s0 + j + 1``, so trajectory time is ``(taken - 1) * period``
where ``taken`` is the number of records handed over before the report's SYNC
minus those still waiting. A buffer that runs dry before :meth:`IpQueue.end`
is an underrun.

The force feed-forward of a record (0x60B2) is not buffered by the drives:
it goes with every SYNC, the one of the record the drives take at that
SYNC. :meth:`IpQueue.offsets_for` keeps the host's model of that: from the
start, each SYNC takes the next record handed over before it, if any (a
drive's FIFO, whose content the host knows because it filled it).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

__all__ = ["IpQueue", "Record"]


@dataclass(frozen=True)
class Record:
    """One set-point for a motor's two axes.

    Attributes
    ----------
    j : int
        Index: due at ``j * period`` of trajectory time.
    x, y : int
        Positions, position units.
    fx, fy : int
        Force feed-forward, 0x60B2 units.
    """

    j: int
    x: int
    y: int
    fx: int = 0
    fy: int = 0


class IpQueue:
    """Records waiting on the host, and the bookkeeping of those handed to the drives."""

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        """Empty: a new trajectory starts at record 0."""
        self.waiting: collections.deque[Record] = collections.deque()
        self.next_j = 0
        self.sent = 0
        """Records handed to the drives."""
        self.ended = False
        self.start_cycle: int | None = None
        self.underruns = 0
        self._dry = False
        self._sent_at: dict[int, int] = {}
        self._offsets: dict[int, tuple[int, int]] = {}  # handed over, not yet taken
        self.begun = 0
        """Records the drives have taken, in the host's model (:meth:`offsets_for`)."""

    def push(self, record: Record) -> None:
        """Queue the next record (``record.j`` must be :attr:`next_j`)."""
        if record.j != self.next_j:
            raise ValueError(f"record {record.j} out of order: {self.next_j} is next")
        self.waiting.append(record)
        self.next_j = record.j + 1
        self.ended = False

    def note_cycle(self, cycle: int) -> None:
        """Remember how many records had been handed over before SYNC ``cycle``."""
        self._sent_at[cycle] = self.sent
        self._sent_at.pop(cycle - 256, None)

    def in_drive(self, waiting: int | None, cycle: int) -> int:
        """Records handed over and not yet taken, from a report of ``waiting`` at ``cycle``."""
        if waiting is None or self.start_cycle is None:
            return self.sent  # nothing is taken before the start
        return waiting + self.sent - self._sent_at.get(cycle, self.sent)

    def ahead(self, waiting: int | None, cycle: int, now: int) -> int:
        """Records the drives will hold once they took SYNC ``now``, from a report at ``cycle``.

        :meth:`in_drive` less one record for each SYNC after ``cycle`` up to
        ``now`` that takes one (from the start on): a report that answers an
        older SYNC than the last one sent (a drive, or the host's receive
        thread, behind the bus) does not count the records those SYNCs take.
        What the host hands over is kept within the depth by this, not by
        :meth:`in_drive`, or the buffers ran dry by as many records as
        the reports were late.
        """
        held = self.in_drive(waiting, cycle)
        if waiting is None or self.start_cycle is None:
            return held
        taking = max(0, now - max(cycle, self.start_cycle - 1))
        return max(0, held - taking)

    def take(self, room: int) -> list[Record]:
        """Up to ``room`` records to hand over now."""
        out: list[Record] = []
        while self.waiting and len(out) < room:
            out.append(self.waiting.popleft())
        if out:
            self.sent = out[-1].j + 1
        for rec in out:
            self._offsets[rec.j] = (rec.fx, rec.fy)
        return out

    def offsets_for(self, cycle: int) -> tuple[int, int]:
        """The force offsets ``(x, y)`` for SYNC ``cycle``: the record the drives take at it.

        Called once per cycle after :meth:`take`; zero before the start and
        when no record is there for the drives to take.
        """
        if self.start_cycle is None or cycle < self.start_cycle or self.begun >= self.sent:
            return (0, 0)
        j = self.begun
        self.begun += 1
        return self._offsets.pop(j, (0, 0))

    def traj_t(self, waiting: int | None, cycle: int, period: float) -> float | None:
        """Trajectory time the drives are at, s, from a buffer report (None before the start)."""
        if self.start_cycle is None or waiting is None or cycle < self.start_cycle:
            return None
        taken = self._sent_at.get(cycle, self.sent) - waiting
        return (taken - 1) * period

    def finished(self, in_drive: int) -> bool:
        """The end is marked, and every record has been handed over and taken."""
        return self.ended and not self.waiting and in_drive <= 0

    def report(self, dry: bool, cycle: int) -> bool:
        """A buffer report after the start: True when it is a new underrun."""
        if self.start_cycle is None or cycle <= self.start_cycle:
            return False
        done = self.ended and not self.waiting
        new = dry and not done and not self._dry
        if new:
            self.underruns += 1
        self._dry = dry and not done
        return new

    def cut(self, j: int) -> None:
        """Drop the records from ``j`` on that are still on the host."""
        while self.waiting and self.waiting[-1].j >= j:
            self.waiting.pop()
        self.next_j = max(j, self.sent)
        self.ended = False
