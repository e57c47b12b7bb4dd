"""The optimal-control problem as compiled C: the same solution as CasADi's SX virtual
machine, and the background compile of the default mode leaves a library for the next
process without making this one wait."""

from __future__ import annotations

import os
import stat
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from planner import Limits, Robot
from planner.planning.optimal import compiled
from planner.planning.optimal.problem import Problem, _build, cached_problem
from tests.support.optimal import solve_move

_INTERVALS = 6  # small: a real compile takes a minute or more even so


def _solve(robot: Robot, limits: Limits) -> tuple[Problem, np.ndarray, dict]:
    """One IPOPT solve of the yaw move on the cached problem, from the path's time law."""
    return solve_move(robot, limits, "yaw -40 to +40 deg", _INTERVALS)


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    monkeypatch.setenv("PLANAR_CACHE_DIR", str(tmp_path))
    _build.cache_clear()
    yield tmp_path / "optimal"
    _build.cache_clear()


@pytest.mark.slow
def test_compiled_c_gives_the_sx_solution(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The same problem, bounds and start: the same functions, and IPOPT's same optimum."""
    robot, limits = Robot.paper(), Limits()
    monkeypatch.setenv(compiled.CODEGEN_ENV, "0")
    sx, w_sx, stats_sx = _solve(robot, limits)
    _build.cache_clear()
    monkeypatch.setenv(compiled.CODEGEN_ENV, "1")
    c, w_c, stats_c = _solve(robot, limits)
    assert not sx.compiled and c.compiled
    assert stats_sx["success"] and stats_c["success"]
    # The cost, the constraints, the gradient and the constraint Jacobian IPOPT
    # evaluates, at both solutions: equal to rounding (the expanded SX graph and
    # the C of the unexpanded one order their operations differently).
    p = np.concatenate([np.eye(3).ravel(), [0.13]])
    for name in ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g"):
        of_sx, of_c = sx.solver().get_function(name), c.solver().get_function(name)
        for w in (w_sx, w_c):
            out_sx, out_c = of_sx(x=w, p=p), of_c(x=w, p=p)
            for key, value in out_sx.items():
                expected = np.asarray(value.full())
                scale = max(1.0, float(np.abs(expected).max()))
                np.testing.assert_allclose(out_c[key].full(), expected, rtol=0, atol=1e-12 * scale)
    # Those last bits steer IPOPT's iterates apart (on this yaw move 17 against 18
    # iterations): the same optimum within its tolerance (the cost is nearly flat
    # along some controls: the roll and pitch accelerations of a yaw move), the
    # duration far closer.
    assert w_c[0] == pytest.approx(w_sx[0], rel=1e-6)
    for part_c, part_sx in zip(c.split(w_c)[1:], sx.split(w_sx)[1:], strict=True):
        scale = float(np.abs(part_sx).max())
        np.testing.assert_allclose(part_c, part_sx, rtol=0, atol=1e-4 * scale)
    # And a fresh build finds the library on disk instead of compiling again.
    _build.cache_clear()
    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert cached_problem(robot.params, robot.mode, limits, _INTERVALS).source == c.source


def _fake_compiler(path: Path, log: Path, delay_s: float) -> str:
    """A ``cc`` that records its arguments, waits, and writes its ``-o`` output."""
    path.write_text(
        "#!/bin/sh\n"
        f'echo "$@" >> {log}\n'
        f"sleep {delay_s}\n"
        'while [ "$#" -gt 0 ]; do if [ "$1" = "-o" ]; then echo lib > "$2"; fi; shift; done\n'
    )
    path.chmod(path.stat().st_mode | stat.S_IEXEC)
    return str(path)


def test_auto_compiles_in_the_background_and_uses_sx_meanwhile(
    cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = tmp_path / "cc.log"
    monkeypatch.setenv("CC", _fake_compiler(tmp_path / "fake-cc", log, 1.0))
    monkeypatch.setenv(compiled.CODEGEN_ENV, "auto")
    lib = compiled.library_path("key")
    source = compiled.compiled_solver(_tiny_nlp(), "key")
    assert isinstance(source, dict)  # SX now: the compiler runs detached
    assert lib.with_suffix(".lock").exists()
    # A second process missing the same library does not start a second compile.
    assert (
        compiled._compile_in_background(_tiny_nlp(), lib, os.environ["CC"], "limited-memory")
        is False
    )
    deadline = time.monotonic() + 60.0
    while (not lib.exists() or lib.with_suffix(".lock").exists()) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert lib.read_text() == "lib\n"
    assert not lib.with_suffix(".lock").exists()
    assert [p for p in cache.iterdir() if p.is_dir()] == []  # the working directory is gone
    assert len(log.read_text().splitlines()) == 1
    assert compiled.compiled_solver(_tiny_nlp(), "key") == str(lib)  # the next process's view


def test_a_stale_lock_is_taken_over(
    cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("CC", _fake_compiler(tmp_path / "fake-cc", tmp_path / "cc.log", 0.0))
    lib = compiled.library_path("key")
    lib.parent.mkdir(parents=True)
    lock = lib.with_suffix(".lock")
    lock.touch()
    old = time.time() - compiled.STALE_LOCK_S - 1
    os.utime(lock, (old, old))
    assert compiled._compile_in_background(_tiny_nlp(), lib, os.environ["CC"], "limited-memory")


def test_codegen_off_never_compiles(
    cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = tmp_path / "cc.log"
    monkeypatch.setenv("CC", _fake_compiler(tmp_path / "fake-cc", log, 0.0))
    monkeypatch.setenv(compiled.CODEGEN_ENV, "0")
    assert isinstance(compiled.compiled_solver(_tiny_nlp(), "key"), dict)
    assert not log.exists() and not cache.exists()


def _tiny_nlp() -> dict:
    import casadi as ca

    x = ca.MX.sym("x", 2)
    return {"x": x, "f": ca.sumsqr(x), "g": x[0] + x[1]}


def test_the_cache_keeps_the_most_recently_used_libraries(cache: Path) -> None:
    cache.mkdir(parents=True)
    now = time.time()
    libraries = [cache / f"optimal_{i:020d}.so" for i in range(6)]
    for age, lib in enumerate(libraries):  # libraries[0] the newest
        lib.write_bytes(b"")
        os.utime(lib, (now - 3600 * (age + 1), now - 3600 * (age + 1)))
    other = cache / "notes.txt"
    other.write_text("not a library")
    used = libraries[5]  # the oldest, then used: it is kept
    used_key = used.name
    assert compiled._used(used)
    assert not compiled._used(cache / "optimal_missing.so")

    removed = compiled.prune_cache(keep=3)

    assert [p.name for p in removed] == [libraries[4].name, libraries[3].name, libraries[2].name]
    assert sorted(p.name for p in cache.iterdir()) == sorted(
        [libraries[0].name, libraries[1].name, used_key, other.name]
    )
    assert compiled.prune_cache(keep=3) == []
