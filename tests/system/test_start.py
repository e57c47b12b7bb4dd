"""Starting as a newcomer does: the README's command lines, and the ready link of ``serve``.

The README test copies the checkout's files (``git ls-files``) into a scratch
folder beside a link to this checkout's ``.venv`` and runs every line of the
README's "Command line" block there as written, with a ``PATH`` that does not
hold the virtual environment (nobody activated it): the one-shot commands
must end with status 0 and write their files; the service and the simulator
must come up (the ready banner, the simulator's ``ready``) and are then
stopped.
"""

from __future__ import annotations

import os
import queue
import re
import shlex
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import httpx
import pytest

from tests.support.api import FAKE_PLANNER, ROOT, free_port

VENV_BIN = ROOT / ".venv" / "bin"


class Output:
    """The merged stdout and stderr of a process, line by line, read on a thread."""

    def __init__(self, process: subprocess.Popen[str]) -> None:
        self.lines: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._thread = threading.Thread(target=self._read, args=(process,), daemon=True)
        self._thread.start()

    def _read(self, process: subprocess.Popen[str]) -> None:
        assert process.stdout is not None
        for line in process.stdout:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def wait_for(self, pattern: str, timeout: float) -> re.Match[str]:
        """The first line matching ``pattern`` (reading on until it comes)."""
        end = time.monotonic() + timeout
        for line in self.lines:
            if m := re.search(pattern, line):
                return m
        while time.monotonic() < end:
            try:
                line = self._queue.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(line)
            if m := re.search(pattern, line):
                return m
        raise AssertionError(f"no line matching {pattern!r}; output:\n" + "\n".join(self.lines))

    def settle(self, quiet_s: float = 1.0) -> None:
        """Read until nothing has come for ``quiet_s``."""
        while True:
            try:
                line = self._queue.get(timeout=quiet_s)
            except queue.Empty:
                return
            if line is None:
                return
            self.lines.append(line)


def _start(argv: list[str], cwd: Path, env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        argv,
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def _stop(process: subprocess.Popen[str]) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(10)


def _env(**extra: str) -> dict[str, str]:
    """The environment of a shell where the venv is not activated and no token is set."""
    path = [p for p in os.environ.get("PATH", "").split(os.pathsep) if Path(p) != VENV_BIN]
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("PLANAR_") and k not in ("VIRTUAL_ENV", "PYTHONPATH")
    }
    return {**env, "PATH": os.pathsep.join(path), **extra}


START_S = 360.0
"""Liveness bound on a command's first start in the scratch copy, s: a fresh checkout
compiles the numba kernels there (about a minute of one core; several under the suite's load)."""


def _check_ready_banner(output: Output, port: int) -> str:
    """The banner is there, last, and its link's token opens the API; the token."""
    link = output.wait_for(rf"web page\s+(http://127\.0\.0\.1:{port}/ui/#token=(\S+))", START_S)
    token = link.group(2)
    output.settle()
    tail = [line for line in output.lines if line.strip()][-10:]
    assert re.fullmatch(r"=+", tail[-1].strip()), "the banner is not the last output:\n" + (
        "\n".join(output.lines[-30:])
    )
    assert any("planar-robot is ready" in line for line in tail), tail
    r = httpx.get(f"http://127.0.0.1:{port}/v1/robot", headers={"Authorization": f"Bearer {token}"})
    assert r.status_code == 200, r.text
    page = httpx.get(link.group(1).split("#")[0])
    assert page.status_code == 200 and "app.js" in page.text
    return token


@pytest.mark.slow
def test_serve_prints_the_ready_link_last(tmp_path):
    port = free_port()
    argv = [
        str(VENV_BIN / "planar-robot"), "serve", "--port", str(port),
        "--database-url", f"sqlite:///{tmp_path / 'plans.sqlite3'}",
    ]  # fmt: skip
    env = _env(PLANAR_PLANNER=FAKE_PLANNER, PLANAR_PLANNING_PROCESSES="1", PYTHONPATH=str(ROOT))
    process = _start(argv, tmp_path, env)
    try:
        output = Output(process)
        token = _check_ready_banner(output, port)
        warned = [line for line in output.lines if "WARNING" in line and token in line]
        assert warned, "the generated token is also logged"
        assert not [line for line in output.lines if "ready-banner" in line]  # probes unlogged
    finally:
        _stop(process)


def readme_command_lines() -> list[str]:
    """The lines of the README's "Command line" block, comments removed."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Command line", 1)[1]
    block = re.search(r"```sh\n(.*?)```", section, re.S)
    assert block, "the README's Command line section has no sh block"
    lines = [line.split("  #", 1)[0].strip() for line in block.group(1).splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


def _scratch_copy(folder: Path) -> Path:
    """The checkout's tracked files in ``folder``, its .venv linked (installed for this copy)."""
    files = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout.split(b"\0")
    for name in filter(None, files):
        source = ROOT / name.decode()
        if source.is_file():
            target = folder / name.decode()
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    (folder / ".venv").symlink_to(ROOT / ".venv")
    # The linked .venv is installed (make setup ran for this checkout): its stamp
    # must not look older than the copy's pyproject.toml, or `make setup` would
    # reinstall the shared environment from the copy.
    stamp = (ROOT / ".venv" / ".installed").stat().st_mtime
    os.utime(folder / "pyproject.toml", (stamp - 1, stamp - 1))
    return folder


@pytest.mark.slow
def test_readme_command_lines_work_as_written(tmp_path):
    lines = readme_command_lines()
    assert any(line.startswith(".venv/bin/planar-robot serve") for line in lines), lines
    scratch = _scratch_copy(tmp_path / "checkout")
    env = _env(PLANAR_PLANNING_PROCESSES="1")
    for line in lines:
        argv = shlex.split(line)
        program = argv[0]
        if not program.startswith(".venv/bin/") and program != "make":
            pytest.fail(f"{line!r}: not runnable without an activated venv")
        if program != "make":
            assert (scratch / program).exists(), line
        if argv[:2] == [".venv/bin/planar-robot", "serve"]:
            port = free_port()
            process = _start([*argv, "--port", str(port)], scratch, env)
            try:
                _check_ready_banner(Output(process), port)
            finally:
                _stop(process)
        elif "hw_adapter.sim" in argv:
            process = _start(argv, scratch, env)
            try:
                output = Output(process)
                addresses = [output.wait_for(r"^\S+ (tcp://127\.0\.0\.1:\d+)$", START_S)]
                output.wait_for(r"^ready$", 60)
                assert addresses
            finally:
                _stop(process)
        else:
            done = subprocess.run(
                argv, cwd=scratch, env=env, capture_output=True, text=True, timeout=600
            )
            assert done.returncode == 0, (line, done.stdout[-2000:], done.stderr[-2000:])
            if "--out" in argv:
                out = scratch / argv[argv.index("--out") + 1]
                assert out.is_dir() and any(out.iterdir()), line
