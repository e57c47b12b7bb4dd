"""The lock files beside an adapter's socket: removed by their holder, and never raced.

:func:`hw_adapter.execution.process._flock` holds an exclusive ``flock`` on a
file that its holder removes before it lets go. The classic race of removing a
lock file: B opens the file, its holder A removes it and lets go, C makes a
new file at the path and locks it, then B's ``flock`` on the removed file
succeeds; B and C would both hold "the" lock. The steps are forced here in
that order, with a patched ``fcntl.flock`` and events (no clock): B must open
the path again and contend with C. Threads stand for processes: a ``flock``
belongs to an open file, not to a process, so two opens in one process
contend as two processes do.
"""

from __future__ import annotations

import fcntl
import os
import threading
from pathlib import Path

import pytest

from hw_adapter.execution import process
from tests.support.realtime import TIMEOUT


def _hold(path: Path) -> int:
    """Another process's lock, by hand: open the file at ``path`` and lock it; its descriptor."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    fcntl.flock(fd, fcntl.LOCK_EX)
    return fd


@pytest.mark.parametrize("blocking", [True, False], ids=["blocking", "non-blocking"])
def test_a_lock_won_on_a_removed_file_is_not_held(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, blocking: bool
) -> None:
    """A holds; B opens the file; A removes it and lets go; C locks a new file there; only
    then B's ``flock`` returns, with the lock of the removed file. B opens the path again:
    blocking, it waits for C and holds the lock only after C let go; not blocking, it is
    refused (C holds it). Against a ``_flock`` that does not check, B holds it beside C."""
    path = tmp_path / "adapter.sock.lock"
    real_flock = fcntl.flock
    opened = threading.Event()  # B has opened A's file and locks it
    c_holds = threading.Event()
    went_on = threading.Event()  # B locks again, or is in its block
    b_calls: list[int] = []
    seen: list[tuple[bool, bool]] = []  # B in its block: (held, C holding then)
    errors: list[BaseException] = []

    def flock(fd: int, operation: int) -> None:
        if threading.current_thread() is not b or operation == fcntl.LOCK_UN:
            return real_flock(fd, operation)
        b_calls.append(operation)
        if len(b_calls) > 1:  # B opened the path again
            went_on.set()
            return real_flock(fd, operation)
        opened.set()
        if blocking:
            real_flock(fd, operation)  # waits while A holds
            assert c_holds.wait(TIMEOUT), "C never locked"
        else:
            assert c_holds.wait(TIMEOUT), "C never locked"
            real_flock(fd, operation)  # A has let go: no wait
        return None

    def b_main() -> None:
        try:
            with process._flock(str(path), blocking) as held:
                seen.append((held, c_holds.is_set()))
                went_on.set()
        except BaseException as exc:
            errors.append(exc)

    b = threading.Thread(target=b_main, name="B", daemon=True)
    monkeypatch.setattr(fcntl, "flock", flock)
    a = _hold(path)
    b.start()
    assert opened.wait(TIMEOUT)
    os.unlink(path)  # A, as every holder does: removes its file, then lets go
    fcntl.flock(a, fcntl.LOCK_UN)
    os.close(a)
    with process._flock(str(path), blocking=False) as c_held:
        assert c_held  # C: a new file at the path
        c_holds.set()
        if blocking:
            assert went_on.wait(TIMEOUT)
            assert seen == [], "B holds the lock beside C"
        else:
            b.join(TIMEOUT)
            assert not b.is_alive()
            assert seen == [(False, True)], "B holds the lock beside C"
        c_holds.clear()
    b.join(TIMEOUT)
    assert not b.is_alive() and errors == []
    assert seen == [(True, False)] if blocking else [(False, True)]
    assert len(b_calls) >= 2  # it opened the path again
    assert not path.exists()  # each holder removed its own file


def test_only_the_holder_removes_the_file(tmp_path: Path) -> None:
    """A try refused while another holds leaves the file; the holder removes it as it lets go."""
    path = tmp_path / "adapter.sock.lock"
    with process._flock(str(path), blocking=False) as held:
        assert held
        inode = path.stat().st_ino
        with process._flock(str(path), blocking=False) as other:
            assert not other
        assert path.stat().st_ino == inode  # untouched
    assert not path.exists()


def test_a_file_left_by_a_killed_holder_is_taken_over_and_removed(tmp_path: Path) -> None:
    path = tmp_path / "adapter.sock.lock"
    path.touch(mode=0o600)  # its holder died: the file is there, nobody holds its lock
    with process._flock(str(path), blocking=True) as held:
        assert held
    assert not path.exists()


def test_a_holder_whose_file_was_replaced_leaves_the_new_one(tmp_path: Path) -> None:
    """Someone removed the holder's file and another process locked a new one there: the
    holder, letting go, does not remove that (it would open the race for its next taker)."""
    path = tmp_path / "adapter.sock.lock"
    with process._flock(str(path), blocking=False) as held:
        assert held
        path.unlink()
        d = _hold(path)
    try:
        assert path.exists() and path.stat().st_ino == os.fstat(d).st_ino
        with process._flock(str(path), blocking=False) as taken:
            assert not taken  # still D's
    finally:
        os.close(d)
