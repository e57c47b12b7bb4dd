"""Executions under load: aborts, period error and underruns on ``make run``'s default controller.

The service is ``planar-robot serve`` with its defaults (the in-process
simulator behind the adapter process, buffered mode), a store holding 200
plans. While one CPU-bound process and two threads looping
``GET /v1/plans?limit=200`` with a read-scope token run, it executes a plan
of about 0.6 s (out and back, twice) ``--executions`` times in a row, and
prints how many completed, why the others ended, and the adapter loop's
period error (lateness of its wake-ups behind their deadlines), missed
cycles and buffered-queue underruns, once without real-time priority
(``PLANAR_REALTIME_PRIORITY=0``) and once with it (SCHED_FIFO 50, where the
process may have it), in that order.

    python benchmarks/bench_executions.py [--executions 50] [--priorities 0,50]

Prints figures; asserts nothing (``tests/system/test_executions_under_load.py``
runs ten executions of it and asserts that none aborts).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections import Counter
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ADMIN = "bench-admin-token-0123456789"
READER = "bench-reader-token-0123456789"
WAYPOINTS = [
    {"position": [0.0, 0.0, 0.13]},
    {"position": [0.05, 0.03, 0.13], "rpy_deg": [0, 0, 8]},
    {"position": [0.0, 0.0, 0.13]},
    {"position": [-0.05, -0.03, 0.13], "rpy_deg": [0, 0, -8]},
    {"position": [0.0, 0.0, 0.13]},
]
FINAL = ("completed", "stopped", "aborted")


def _auth(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Server:
    """``planar-robot serve`` in its own session, on loopback."""

    folder: Path
    env: dict[str, str]
    url: str = ""
    proc: subprocess.Popen | None = None
    log_path: Path | None = None

    def start(self, timeout: float = 180.0) -> None:
        port = _port()
        self.url = f"http://127.0.0.1:{port}"
        self.log_path = self.folder / f"server-{port}.log"
        log = self.log_path.open("ab")
        command = [sys.executable, "-m", "api.cli", "serve", "--port", str(port)]
        self.proc = subprocess.Popen(
            [*command, "--log-level", "warning"],
            cwd=ROOT, env=self.env, stdout=log, stderr=log, start_new_session=True,
        )  # fmt: skip
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the server exited; see {log.name}")
            try:
                ready = httpx.get(f"{self.url}/readyz", timeout=1.0).status_code == 200
                controller = httpx.get(f"{self.url}/v1/controller", headers=_auth(READER))
                if ready and controller.json()["homed"]:
                    return
            except (httpx.TransportError, KeyError, ValueError):
                pass
            time.sleep(0.2)
        raise RuntimeError("the server did not become ready")

    def log_tail(self, lines: int = 40, notable: int = 80) -> str:
        """The server's (and its adapter's) log: its last ``notable`` lines that are not
        ``INFO`` (warnings, errors, tracebacks), then its last ``lines`` lines."""
        if self.log_path is None or not self.log_path.exists():
            return "(no server log)"
        text = self.log_path.read_text(errors="replace").splitlines()
        if not text:
            return "(the server log is empty)"
        other = [line for line in text if not line.startswith("INFO ")]
        return "\n".join(
            ["-- not INFO:", *other[-notable:], f"-- last {lines} lines:", *text[-lines:]]
        )

    def stop(self) -> None:
        """Stop the server, then make sure its adapter process is gone too (also on failure)."""
        from hw_adapter.execution.process import stop_adapter

        if self.proc is not None:
            self.proc.send_signal(signal.SIGTERM)  # serve stops its adapter after uvicorn
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
            self.proc = None
        # serve stopped it, unless serve was killed: then it is stopped here
        stop_adapter(self.env["PLANAR_ADAPTER_SOCKET"])


def server_env(folder: Path, priority: int, **extra: str) -> dict[str, str]:
    tokens = [
        {"name": "admin", "token": ADMIN, "scopes": ["read", "plan", "execute"]},
        {"name": "reader", "token": READER, "scopes": ["read"]},
    ]
    return {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "PLANAR_DATABASE_URL": f"sqlite:///{folder / 'bench.sqlite3'}",
        "PLANAR_TOKENS": json.dumps(tokens),
        "PLANAR_REALTIME_PRIORITY": str(priority),
        "PLANAR_ADAPTER_SOCKET": str(folder / f"adapter-{uuid.uuid4().hex[:8]}.sock"),
        **extra,
    }


def plan_and_seed(url: str, database_url: str, copies: int = 199) -> str:
    """Plan the out-and-back path (the real planner); store ``copies`` copies beside it."""
    from api.store import PlanStore, make_engine

    with httpx.Client(base_url=url, headers=_auth(ADMIN), timeout=60.0) as c:
        r = c.post("/v1/plans", json={"name": "bench", "method": "path", "waypoints": WAYPOINTS})
        r.raise_for_status()
        pid = r.json()["id"]
        end = time.monotonic() + 300
        while (plan := c.get(f"/v1/plans/{pid}").json())["status"] not in ("done", "failed"):
            if time.monotonic() > end:
                raise RuntimeError("planning took too long")
            time.sleep(0.05)
    if plan["status"] != "done":
        raise RuntimeError(f"the plan failed: {plan.get('error')}")
    engine = make_engine(database_url)
    store = PlanStore(engine)
    blob = store.get_blob(pid)
    for k in range(copies):
        copy = str(uuid.uuid4())
        store.create(
            plan_id=copy, name=f"copy-{k}", method="path", request={}, waypoint_count=5,
            limits=plan["limits"], idempotency_key=None, request_hash="0" * 64, owner="bench",
            lease_s=60.0,
        )  # fmt: skip
        store.mark_running(copy)
        store.mark_done(
            copy, blob=blob, duration=plan["duration"], samples=plan["samples"],
            certificate=None, planning_time=0.0,
        )  # fmt: skip
    engine.dispose()
    return pid


def _burn(stop) -> None:
    x = 0
    while not stop.is_set():
        for _ in range(10_000):
            x += 1


@dataclass
class Load:
    """One CPU-bound process and two threads reading ``GET /v1/plans?limit=200``."""

    url: str
    readers: int = 2
    requests: int = 0
    errors: int = 0
    seconds: float = 0.0
    _stop: threading.Event = field(default_factory=threading.Event)

    def _read(self) -> None:
        with httpx.Client(base_url=self.url, headers=_auth(READER), timeout=30.0) as c:
            while not self._stop.is_set():
                try:
                    ok = c.get("/v1/plans", params={"limit": 200}).status_code == 200
                except httpx.HTTPError:
                    ok = False
                self.requests += ok
                self.errors += not ok

    @contextmanager
    def running(self):
        stop = mp.Event()
        burner = mp.Process(target=_burn, args=(stop,), daemon=True)
        burner.start()
        threads = [threading.Thread(target=self._read, daemon=True) for _ in range(self.readers)]
        t0 = time.monotonic()
        for t in threads:
            t.start()
        try:
            yield self
        finally:
            self._stop.set()
            stop.set()
            for t in threads:
                t.join(30)
            burner.join(5)
            if burner.is_alive():
                burner.terminate()
            self.seconds = time.monotonic() - t0


def _recover(c: httpx.Client) -> None:
    """After an abort: clear the controllers' faults and home them if asked to."""
    controller = c.get("/v1/controller").json()
    if controller["faults"] or controller["estop_latched"]:
        c.post("/v1/controller/reset").raise_for_status()
    if c.get("/v1/controller").json()["homing_required"]:
        c.post("/v1/controller/home").raise_for_status()


def lag_estimate(tracking: dict) -> dict:
    """How the measured motors relate to the set-points of an execution that did not complete.

    From its ``GET /v1/executions/{id}/tracking``: the largest tracking error
    and where it was, how far the measured motors moved at all, and the time
    shift that best explains the measured positions by the set-points (the
    measured motor at ``t`` compared with the set-points due at ``t - lag``,
    lags 0 to 300 ms): a lag far from 0 means the host compared measurements
    with set-points of the wrong time (a clock offset), a motor that did not
    move shows a large error at every lag.

    Returns
    -------
    dict
        ``samples``, ``max_error_mm``, ``at_s`` (execution time of the largest
        error), ``moved_mm`` (largest distance any motor travelled),
        ``best_lag_ms`` and ``error_at_best_lag_mm`` (over the last 100 ms of
        feedback).
    """
    t = np.asarray(tracking.get("t") or [], dtype=float)
    err = np.asarray(tracking.get("tracking_error") or [], dtype=float)
    if len(t) == 0:
        return {"samples": 0}
    measured = np.asarray(tracking["measured"], dtype=float)  # (N, 3, 2)
    sp_t = np.asarray(tracking["setpoints"]["t"], dtype=float)
    sp = np.asarray(tracking["setpoints"]["positions"], dtype=float)  # (M, 3, 2)
    out: dict = {
        "samples": len(t),
        "max_error_mm": round(float(np.nanmax(err)) * 1e3, 3),
        "at_s": round(float(t[int(np.nanargmax(err))]), 4),
        "moved_mm": round(float(np.linalg.norm(measured - measured[0], axis=2).max()) * 1e3, 3),
    }
    if len(sp_t) < 2:
        return out
    recent = t >= t[-1] - 0.1
    best = None
    for lag in np.arange(0.0, 0.301, 0.001):
        ref = np.stack(
            [[np.interp(t[recent] - lag, sp_t, sp[:, i, j]) for j in range(2)] for i in range(3)]
        )  # (3, 2, n)
        e = float(np.linalg.norm(measured[recent].transpose(1, 2, 0) - ref, axis=1).max())
        if best is None or e < best[1]:
            best = (lag, e)
    assert best is not None
    out["best_lag_ms"] = round(best[0] * 1e3, 1)
    out["error_at_best_lag_mm"] = round(best[1] * 1e3, 3)
    return out


def evidence(c: httpx.Client, body: dict) -> dict:
    """What the service knows of an execution that did not complete (its tracking's
    :func:`lag_estimate`, and the controllers' state right after it ended)."""
    out: dict = {}
    try:
        r = c.get(f"/v1/executions/{body['id']}/tracking")
        out["tracking"] = lag_estimate(r.json()) if r.status_code == 200 else r.status_code
    except (httpx.HTTPError, KeyError, ValueError) as exc:
        out["tracking"] = f"unavailable: {exc!r}"
    try:
        ctl = c.get("/v1/controller").json()
        out["controller"] = {k: ctl.get(k) for k in ("states", "faults", "homed", "error")}
    except (httpx.HTTPError, ValueError) as exc:
        out["controller"] = f"unavailable: {exc!r}"
    return out


def execute(url: str, plan_id: str, n: int, timeout: float = 60.0) -> list[dict]:
    """Run the plan ``n`` times in a row (recovering after an abort); the final resource of each.

    One that did not complete also has ``evidence`` (see :func:`evidence`).
    """
    out = []
    with httpx.Client(base_url=url, headers=_auth(ADMIN), timeout=30.0) as c:
        for _ in range(n):
            if out and out[-1]["state"] != "completed":
                _recover(c)
            r = c.post("/v1/executions", json={"plan_id": plan_id, "approach": True})
            if r.status_code != 202:
                out.append({"state": "refused", "reason": f"{r.status_code}", "detail": r.text})
                continue
            eid = r.json()["id"]
            end = time.monotonic() + timeout
            while True:
                body = c.get(f"/v1/executions/{eid}").json()
                if body["state"] in FINAL or time.monotonic() > end:
                    break
                time.sleep(0.05)
            if body["state"] != "completed":
                body = {**body, "evidence": evidence(c, body)}
            out.append(body)
    return out


def report(label: str, results: list[dict], load: Load | None) -> None:
    states = Counter(r["state"] for r in results)
    reasons = Counter(r["reason"] for r in results if r["state"] != "completed")
    timing = [r["timing"] for r in results if r.get("timing")]
    p50 = np.array([t["p50"] for t in timing]) * 1e6
    p99 = np.array([t["p99"] for t in timing]) * 1e6
    worst = np.array([t["max"] for t in timing]) * 1e3
    missed = sum(t["missed"] for t in timing)
    cycles = sum(t["cycles"] for t in timing)
    underruns = sum(r.get("underruns") or 0 for r in results)
    print(f"{label}: {len(results)} executions, {states['completed']} completed, "
          f"{states['aborted']} aborted, {states['stopped']} stopped, {states['refused']} refused"
          + (f" ({dict(reasons)})" if reasons else ""))  # fmt: skip
    if len(timing):
        print(f"  adapter loop: period error p50 {np.median(p50):.0f} us (median over executions), "
              f"p99 {np.median(p99):.0f} us median / {p99.max():.0f} us worst, "
              f"max {worst.max():.2f} ms; {missed} of {cycles + missed} cycles missed; "
              f"{underruns} underruns")  # fmt: skip
    if load is not None and load.seconds:
        print(f"  load: {load.requests / load.seconds:.0f} reads/s of GET /v1/plans?limit=200 "
              f"({load.errors} errors), one CPU-bound process")  # fmt: skip


def failure_report(results: list[dict], log_tail: str) -> str:
    """Every execution that did not complete (reason, detail, evidence), then the log tail."""
    lines = []
    for k, r in enumerate(results):
        if r["state"] == "completed":
            continue
        lines.append(f"execution {k}: {r['state']} {r['reason']}: {r.get('detail', '')}")
        if r.get("evidence"):
            lines.append(f"  evidence: {json.dumps(r['evidence'])}")
    return "\n".join([*lines, "server log (tail):", log_tail])


def run_case(
    executions: int,
    priority: int,
    folder: Path,
    loaded: bool = True,
    feedback_timeout_s: float | None = None,
) -> tuple[list[dict], Load, str]:
    """One server, its plans, then ``executions`` executions (under load when ``loaded``).

    ``feedback_timeout_s`` sets the host's ``PLANAR_FEEDBACK_TIMEOUT_S`` (None:
    the service's default, 50 ms).

    Returns the executions' final resources, the load, and, when one did not
    complete, the :func:`failure_report` (also printed; empty otherwise).
    """
    extra = {}
    if feedback_timeout_s is not None:
        extra["PLANAR_FEEDBACK_TIMEOUT_S"] = str(feedback_timeout_s)
    env = server_env(folder, priority, **extra)
    server = Server(folder, env)
    try:
        server.start()
        plan_id = plan_and_seed(server.url, env["PLANAR_DATABASE_URL"])
        load = Load(server.url)
        if loaded:
            with load.running():
                results = execute(server.url, plan_id, executions)
        else:
            results = execute(server.url, plan_id, executions)
        label = f"PLANAR_REALTIME_PRIORITY={priority}{' under load' if loaded else ', idle'}"
        report(label, results, load if loaded else None)
        failure = ""
        if any(r["state"] != "completed" for r in results):
            failure = failure_report(results, server.log_tail())
            print(failure)
        return results, load, failure
    finally:
        server.stop()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--executions", type=int, default=50)
    ap.add_argument("--priorities", default="0,50", help="comma-separated; 0: no SCHED_FIFO")
    ap.add_argument(
        "--feedback-timeout",
        type=float,
        default=None,
        help="the host's feedback timeout, s (default: the service's, 50 ms)",
    )
    args = ap.parse_args(argv)
    # SIGTERM unwinds as Ctrl-C does: the finally blocks stop the server, which runs in a
    # session of its own and would otherwise outlive this script (with its adapter)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    print(f"machine: {os.cpu_count()} CPUs, running as uid {os.getuid()}")
    for prio in (int(p) for p in args.priorities.split(",")):
        with tempfile.TemporaryDirectory(prefix="bench-exec-") as tmp:
            run_case(args.executions, prio, Path(tmp), feedback_timeout_s=args.feedback_timeout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
