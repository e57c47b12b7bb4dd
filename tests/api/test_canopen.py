"""An execution over HTTP on three simulated CiA 402 drives on the virtual CAN bus.

``PLANAR_CONTROLLER=canopen://virtual/<channel>?nodes=1,2,3&simulate=1``: the
service's adapter process starts the simulated drives on that channel (in its
own interpreter: python-can's virtual bus does not leave a process, so the
frames themselves are checked in tests/hw_adapter/test_canopen_execution.py),
connects to them, homes them (simulated drives start at a known position), and
runs a stored plan to completed.
"""

from __future__ import annotations

import numpy as np

from tests.api.test_executions import execute, short_plan, store_plan, wait_execution
from tests.support.api import READER, auth, running_client, settings_for, sqlite_url
from tests.support.canopen import fresh_channel


def test_an_execution_over_http_completes_on_canopen_drives(tmp_path, monkeypatch):
    url = (
        f"canopen://virtual/{fresh_channel()}?nodes=1,2,3&simulate=1&rate_hz=100"
        "&heartbeat_ms=200&mode=ip"
    )
    monkeypatch.setenv("PLANAR_CONTROLLER", url)
    # The adapter ends with the test's service (no 30 s linger): its simulated drives
    # tick every millisecond in its interpreter, which a lingering adapter would go
    # on doing beside the next module's adapter on a 2-core machine.
    settings = settings_for(
        sqlite_url(tmp_path / "store.sqlite3"), planning_processes=1, adapter_linger_s=0.0
    )
    assert settings.controller == url  # from the environment
    with running_client(settings) as (app, client):
        controller = client.get("/v1/controller", headers=auth(READER)).json()
        assert controller["controller"] == url
        assert controller["connected"] and controller["homed"], controller
        # The bus's SYNC rate and the URL's mode (ip: interpolated position, BUFFERED).
        assert controller["adapter"]["rate_hz"] == 100.0
        assert controller["adapter"]["mode"] == "BUFFERED"
        plan_id = store_plan(app.state.services.store, short_plan())
        r = execute(client, plan_id)
        assert r.status_code == 202, r.text
        done = wait_execution(client, r.json()["id"])
        assert done["state"] == "completed", done
        assert done["reason"] == "completed" and done["progress"] == 1.0
        controller = client.get("/v1/controller", headers=auth(READER)).json()
        assert controller["states"] == ["DISABLED"] * 3
        assert np.allclose(controller["positions"], short_plan().motors[-1], atol=1e-3)
