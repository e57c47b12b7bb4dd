"""Crash safety: SIGKILL the server while plans are being created, again and again.

After each restart every plan acknowledged with a 2xx is there with what was
asked, every stored plan is whole (a done plan has its trajectory, a failed
one its reason), the interrupted ones are planned to the end, and SQLite's
integrity check passes.
"""

from __future__ import annotations

import random
import sqlite3
import threading
import time

import httpx
import pytest

from planner.plan.plan import Plan
from tests.support.api import ADMIN, GOAL, HOME, LiveServer, sqlite_url

pytestmark = pytest.mark.slow

ROUNDS = 4
CLIENTS = 6


def _hammer(url: str, stop: threading.Event, acked: dict, lock: threading.Lock, seed: int):
    rng = random.Random(seed)
    headers = {"Authorization": f"Bearer {ADMIN}"}
    with httpx.Client(base_url=url, headers=headers, timeout=5.0) as client:
        while not stop.is_set():
            name = f"crash-{seed}-{rng.randrange(10**9)}"
            body = {"waypoints": [HOME, GOAL], "name": name}
            if rng.random() < 0.3:
                body["name"] = f"sleep:{rng.uniform(0.05, 0.3):.3f}"
            try:
                r = client.post("/v1/plans", json=body)
            except httpx.TransportError:
                time.sleep(0.05)
                continue
            if 200 <= r.status_code < 300:
                with lock:
                    acked[r.json()["id"]] = body["name"]


def test_acknowledged_plans_survive_sigkill(tmp_path):
    db = tmp_path / "plans.sqlite3"
    server = LiveServer(sqlite_url(db), tmp_path / "server.log")
    acked: dict[str, str] = {}
    lock = threading.Lock()
    rng = random.Random(7)
    try:
        for round_ in range(ROUNDS):
            server.start()
            stop = threading.Event()
            threads = [
                threading.Thread(
                    target=_hammer, args=(server.url, stop, acked, lock, 100 * round_ + i)
                )
                for i in range(CLIENTS)
            ]
            for t in threads:
                t.start()
            time.sleep(rng.uniform(0.5, 1.5))
            server.kill()
            stop.set()
            for t in threads:
                t.join(10)
        assert len(acked) > 20, "too few plans were created to test anything"

        server.start()
        headers = {"Authorization": f"Bearer {ADMIN}"}
        with httpx.Client(base_url=server.url, headers=headers, timeout=10.0) as client:
            end = time.monotonic() + 120
            pending = dict(acked)
            while pending and time.monotonic() < end:
                for plan_id, name in list(pending.items()):
                    r = client.get(f"/v1/plans/{plan_id}")
                    assert r.status_code == 200, f"acknowledged plan {plan_id} lost: {r.text}"
                    body = r.json()
                    assert body["name"] == name
                    if body["status"] in ("done", "failed"):
                        assert body["status"] == "done", body
                        del pending[plan_id]
                time.sleep(0.2)
            assert not pending, f"{len(pending)} acknowledged plans never finished"
            sample = random.Random(1).sample(sorted(acked), min(10, len(acked)))
            for plan_id in sample:
                r = client.get(f"/v1/plans/{plan_id}/trajectory")
                assert r.status_code == 200 and len(r.json()["times"]) == 41
    finally:
        server.stop()  # the server, and its adapter process

    conn = sqlite3.connect(db)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        for status, blob, duration, error in conn.execute(
            "SELECT status, plan, duration, error FROM plans"
        ):
            if status == "done":
                assert blob is not None and duration is not None
                Plan.from_bytes(blob)
            elif status == "failed":
                assert error is not None
    finally:
        conn.close()
