"""Load figures of the planning service on loopback (bounded in time; prints, asserts nothing).

1. End-to-end time from create to done for a two-pose path plan (real planner, httpx).
2. GET a stored plan on 64 concurrent keep-alive connections: closed loop (each
   connection sends its next request when the answer arrives: the throughput
   limit, and what ``wrk -c 64`` measures) and open loop (a fixed offered rate
   spread over the 64 connections: the latency at that load): requests/s,
   p50/p99, errors.
3. /healthz p99 while the planning pool is saturated with real plans.

The server is ``planar-robot serve`` (``--workers`` uvicorn processes). The
closed loop is driven by wrk (Debian's ``wrk``) when it is installed, else by
the Python client below; the open-loop phases always use that client: a
minimal asyncio HTTP/1.1 client on raw sockets (httpx's async connection
pool, on the same two cores as the server, tops out near 140 requests/s at 64
connections and would measure itself, not the server).

Run: ``.venv/bin/python benchmarks/bench_api.py [--seconds 5] [--workers 1]``.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TOKEN = "bench-token-0123456789abcdef"
HEADERS = {"Authorization": f"Bearer {TOKEN}"}
HOME = {"position": [0.0, 0.0, 0.13]}
GOAL = {"position": [0.03, 0.01, 0.13], "rpy_deg": [0.0, 0.0, 10.0]}
LONG = [
    {"position": [0.06 * np.cos(a), 0.06 * np.sin(a), 0.13], "rpy_deg": [0, 0, 10 * np.sin(a)]}
    for a in np.linspace(0, 2 * np.pi, 12)
]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(tmp: Path, workers: int = 1, **settings: str) -> tuple[subprocess.Popen, str]:
    port = _port()
    env = {
        **os.environ,
        "PLANAR_DATABASE_URL": f"sqlite:///{tmp / 'bench.sqlite3'}",
        "PLANAR_API_TOKEN": TOKEN,
        "PLANAR_PLANNING_PROCESSES": "2",
        "PLANAR_QUEUE_SIZE": "8",
        **{f"PLANAR_{k.upper()}": v for k, v in settings.items()},
    }
    log = (tmp / f"server-{port}.log").open("wb")
    proc = subprocess.Popen(
        [sys.executable, "-m", "api.cli", "serve", "--port", str(port),
         "--workers", str(workers), "--log-level", "warning"],
        cwd=ROOT, env=env, stdout=log, stderr=log, start_new_session=True,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"
    end = time.monotonic() + 120
    while time.monotonic() < end:
        try:
            if httpx.get(f"{url}/readyz", timeout=1).status_code == 200:
                return proc, url
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    raise RuntimeError("server did not become ready")


def _summary(name: str, latencies: list[float], errors: int, seconds: float) -> None:
    lat = np.asarray(latencies) * 1e3
    if len(lat) == 0:
        print(f"{name}: no successful requests, {errors} errors")
        return
    print(
        f"{name}: {len(lat) / seconds:8.0f} req/s  p50 {np.percentile(lat, 50):6.2f} ms  "
        f"p99 {np.percentile(lat, 99):6.2f} ms  max {lat.max():6.1f} ms  "
        f"n {len(lat)}  errors {errors}"
    )


async def _connection(
    url: str,
    path: str,
    end: float,
    interval: float,
    latencies: list[float],
    errors: list[int],
    index: int,
) -> None:
    """One keep-alive connection sending GET ``path`` until ``end`` (every ``interval`` s, or
    back to back when 0)."""
    host, port = url.removeprefix("http://").split(":")
    reader, writer = await asyncio.open_connection(host, int(port))
    request = f"GET {path} HTTP/1.1\r\nHost: {host}\r\nAuthorization: Bearer {TOKEN}\r\n\r\n"
    next_send = time.perf_counter() + interval * np.random.default_rng(index).random()
    try:
        while time.perf_counter() < end:
            if interval:
                await asyncio.sleep(max(0.0, next_send - time.perf_counter()))
                next_send += interval
            t0 = time.perf_counter()
            writer.write(request.encode())
            head = await reader.readuntil(b"\r\n\r\n")
            length = 0
            for line in head.split(b"\r\n"):
                if line.lower().startswith(b"content-length:"):
                    length = int(line.split(b":")[1])
            await reader.readexactly(length)
            if head.startswith(b"HTTP/1.1 200"):
                latencies.append(time.perf_counter() - t0)
            else:
                errors.append(1)
    except (OSError, asyncio.IncompleteReadError):
        errors.append(1)
    finally:
        writer.close()


async def _load(
    url: str, path: str, concurrency: int, seconds: float, rate: float = 0.0
) -> tuple[list[float], int]:
    """Closed loop (``rate`` 0) or ``rate`` requests/s in all over ``concurrency`` connections."""
    latencies: list[float] = []
    errors: list[int] = []
    interval = concurrency / rate if rate else 0.0
    end = time.perf_counter() + seconds
    await asyncio.gather(
        *(_connection(url, path, end, interval, latencies, errors, i) for i in range(concurrency))
    )
    return latencies, len(errors)


async def _saturate(url: str, stop: asyncio.Event) -> int:
    made = 0
    async with httpx.AsyncClient(base_url=url, headers=HEADERS, timeout=30) as c:
        while not stop.is_set():
            r = await c.post("/v1/plans", json={"waypoints": LONG, "name": "saturate"})
            if r.status_code == 202:
                made += 1
            else:
                await asyncio.sleep(0.02)
    return made


async def _health_under_load(url: str, seconds: float) -> tuple[list[float], int, int]:
    stop = asyncio.Event()
    feeders = [asyncio.create_task(_saturate(url, stop)) for _ in range(2)]
    await asyncio.sleep(0.5)
    latencies, errors = await _load(url, "/healthz", 8, seconds, rate=200.0)
    stop.set()
    made = sum(await asyncio.gather(*feeders))
    return latencies, errors, made


def _wrk(url: str, path: str, connections: int, seconds: float) -> str:
    """wrk's closed loop on ``connections`` connections, summarized in one line."""
    out = subprocess.run(
        ["wrk", "-t", "1", "-c", str(connections), "-d", f"{seconds:.0f}s", "--latency",
         "-H", f"Authorization: Bearer {TOKEN}", url + path],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    rate = re.search(r"Requests/sec:\s+([\d.]+)", out)
    p50 = re.search(r"50%\s+(\S+)", out)
    p99 = re.search(r"99%\s+(\S+)", out)
    bad = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    sockets = re.search(r"Socket errors: (.*)", out)
    if not (rate and p50 and p99):
        return f"wrk gave no figures:\n{out}"
    return (
        f"{float(rate[1]):8.0f} req/s  p50 {p50[1]}  p99 {p99[1]}  "
        f"non-2xx {bad[1] if bad else 0}  socket errors: {sockets[1] if sockets else 'none'}"
    )


def _end_to_end(url: str, n: int) -> list[float]:
    times = []
    with httpx.Client(base_url=url, headers=HEADERS, timeout=30) as c:
        for i in range(n):
            t0 = time.perf_counter()
            r = c.post("/v1/plans", json={"waypoints": [HOME, GOAL], "name": f"e2e-{i}"})
            plan_id = r.json()["id"]
            while True:
                status = c.get(f"/v1/plans/{plan_id}").json()["status"]
                if status in ("done", "failed"):
                    break
                time.sleep(0.002)
            times.append(time.perf_counter() - t0)
    return times


def main() -> int:
    """Run the three measurements and print them."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=5.0, help="length of each load phase")
    parser.add_argument("--workers", type=int, default=1, help="uvicorn worker processes")
    args = parser.parse_args()
    # SIGTERM unwinds as Ctrl-C does: the finally blocks stop the server, which runs in a
    # session of its own and would otherwise outlive this script (with its adapter)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    print(f"planar-robot serve --workers {args.workers}; load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        proc, url = start_server(Path(tmp), args.workers)
        try:
            r = httpx.post(f"{url}/v1/plans", json={"waypoints": [HOME, GOAL]}, headers=HEADERS)
            plan_id = r.json()["id"]
            _end_to_end(url, 3)  # warm
            e2e = np.asarray(_end_to_end(url, 20)) * 1e3
            print(
                f"create -> done, two-pose path plan (real planner): p50 "
                f"{np.percentile(e2e, 50):.1f} ms  p99 {np.percentile(e2e, 99):.1f} ms  "
                f"min {e2e.min():.1f} ms  (n {len(e2e)})"
            )
            path = f"/v1/plans/{plan_id}"
            if shutil.which("wrk"):
                print("GET /v1/plans/{id}, 64 connections, closed loop (wrk): "
                      + _wrk(url, path, 64, args.seconds))  # fmt: skip
            lat, err = asyncio.run(_load(url, path, 64, args.seconds))
            _summary("GET /v1/plans/{id}, 64 connections, closed loop (Python client)", lat, err,
                     args.seconds)  # fmt: skip
            for rate in (200.0, 400.0):
                lat, err = asyncio.run(_load(url, path, 64, args.seconds, rate))
                _summary(f"GET /v1/plans/{{id}}, 64 connections, {rate:.0f}/s offered", lat, err,
                         args.seconds)  # fmt: skip
            lat, err, made = asyncio.run(_health_under_load(url, args.seconds))
            _summary(
                f"GET /healthz at 200/s, pool saturated ({made} plans)", lat, err, args.seconds
            )
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(20)
        # Baseline: the same closed loop with the summary cache off (every GET
        # goes through FastAPI's route and reads the store).
        proc, url = start_server(Path(tmp), args.workers, plan_cache_ttl_s="0")
        try:
            path = f"/v1/plans/{plan_id}"
            if shutil.which("wrk"):
                print("baseline, cache off, closed loop (wrk): "
                      + _wrk(url, path, 64, args.seconds))  # fmt: skip
            lat, err = asyncio.run(_load(url, path, 64, args.seconds))
            _summary("baseline, cache off, closed loop (Python client)", lat, err, args.seconds)
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(20)
    return 0


if __name__ == "__main__":
    sys.exit(main())
