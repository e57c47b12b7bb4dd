"""The web page in a real browser: Playwright driving Debian's headless Chromium.

A real server (uvicorn in its own process, SQLite in a temporary folder, the
real planner) serves the page and the API; the tests open the plan list, a
plan page, the create form and the comparison, check that the plots and the
3D view draw something, that nothing is written to the console, and keep
screenshots under ``build/test-artifacts/ui/``.

Without Playwright or Chromium (``/usr/bin/chromium``, or
``PLANAR_TEST_CHROMIUM``) the tests skip, except with ``CI=true``, where they
fail: ``.ci/run`` installs Chromium.
"""

from __future__ import annotations

import itertools
import os
import re
import shutil
import tempfile
from pathlib import Path

import httpx
import pytest

from tests.support.api import ADMIN, ROOT, live_server, sqlite_url
from tests.support.processes import WALL_CLOCK_FEEDBACK_TIMEOUT_S

CHROMIUM = os.environ.get("PLANAR_TEST_CHROMIUM", "/usr/bin/chromium")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
ARTIFACTS = ROOT / "build" / "test-artifacts" / "ui"
TIMEOUT_MS = 20_000
PLAN_TIMEOUT_MS = 60_000

SHORT = {
    "name": "ui-short",
    "method": "path",
    "waypoints": [
        {"position": [0.0, 0.0, 0.13]},
        {"position": [0.03, 0.01, 0.13], "rpy_deg": [0, 0, 10]},
    ],
}
LONG = {
    "name": "ui-long",
    "method": "path",
    "waypoints": [
        {"position": [0.0, 0.0, 0.13]},
        {"position": [0.08, 0.05, 0.15], "rpy_deg": [5, 0, 20]},
        {"position": [-0.05, 0.06, 0.12], "rpy_deg": [0, -5, -15]},
    ],
}


def _unavailable(message: str) -> None:
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        pytest.fail(f"{message} (CI=true: the browser tests must run; .ci/run installs Chromium)")
    pytest.skip(message)


@pytest.fixture(scope="module")
def playwright_api():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("Playwright is not installed: pip install playwright (the dev extra)")
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        _unavailable(f"no Chromium at {CHROMIUM}: apt-get install chromium")
    return sync_playwright


@pytest.fixture(scope="module")
def server(playwright_api, tmp_path_factory):
    folder = tmp_path_factory.mktemp("ui-browser")
    with live_server(
        sqlite_url(folder / "plans.sqlite3"),
        folder / "server.log",
        PLANAR_PLANNER="api.planning.jobs:run_plan",  # the real planner: real plans render
        PLANAR_PLAN_TIME_BUDGET_S="60",
        PLANAR_CONTROLLER_WATCHDOG_S="0.035",  # a shared machine (as in hw_adapter/test_execution)
        PLANAR_FEEDBACK_TIMEOUT_S=str(WALL_CLOCK_FEEDBACK_TIMEOUT_S),  # not a drive's clock
    ) as srv:
        with httpx.Client(
            base_url=srv.url, headers={"Authorization": f"Bearer {ADMIN}"}, timeout=30
        ) as c:
            ids = [c.post("/v1/plans", json=body).json()["id"] for body in (SHORT, LONG)]
            for plan_id in ids:
                _wait_done(c, plan_id)
        srv.plans = ids
        yield srv


def _wait_done(client: httpx.Client, plan_id: str, timeout: float = 60.0) -> dict:
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        body = client.get(f"/v1/plans/{plan_id}").json()
        if body["status"] in ("done", "failed"):
            assert body["status"] == "done", body
            return body
        time.sleep(0.05)
    raise AssertionError(f"plan {plan_id} not done within {timeout} s")


@pytest.fixture(scope="module")
def browser(playwright_api):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    profile = tempfile.mkdtemp(prefix="planar-ui-chromium-")
    with playwright_api() as p:
        context = p.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM,
            headless=True,
            args=FLAGS,
            viewport={"width": 1400, "height": 1000},
            device_scale_factor=1,
            timeout=TIMEOUT_MS,
        )
        context.set_default_timeout(TIMEOUT_MS)
        context.set_default_navigation_timeout(TIMEOUT_MS)
        try:
            yield context
        finally:
            context.close()
            shutil.rmtree(profile, ignore_errors=True)


class Console:
    """Console errors and uncaught exceptions of a page."""

    def __init__(self, page) -> None:
        self.errors: list[str] = []
        page.on("console", lambda m: m.type == "error" and self.errors.append(m.text))
        page.on("pageerror", lambda e: self.errors.append(f"uncaught: {e}"))

    def check(self, allowed: str | None = None) -> None:
        """No errors, but for ``allowed`` (a regex) ones the test provoked on purpose."""
        left = [e for e in self.errors if not (allowed and re.search(allowed, e))]
        assert not left, left


@pytest.fixture
def page(browser):
    page = browser.new_page()  # a new tab: its own, empty sessionStorage
    page.console = Console(page)
    try:
        yield page
    finally:
        page.close()


def shot(page, name: str) -> Path:
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    return path


def canvas_stats(page, selector: str = "#robot-view") -> dict:
    """Pixels of a canvas unlike its background, and distinct colours (coarse)."""
    return page.evaluate(
        """(sel) => {
            const c = document.querySelector(sel);
            const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
            const [r0, g0, b0] = [d[0], d[1], d[2]];
            let drawn = 0; const colours = new Set(); let hash = 0;
            for (let i = 0; i < d.length; i += 4) {
                const diff = Math.abs(d[i] - r0) + Math.abs(d[i+1] - g0) + Math.abs(d[i+2] - b0);
                if (diff > 30) drawn++;
                colours.add((d[i] >> 4) << 8 | (d[i + 1] >> 4) << 4 | (d[i + 2] >> 4));
                hash = (hash * 31 + d[i] + d[i + 1] * 7 + d[i + 2] * 13) >>> 0;
            }
            return { drawn, total: d.length / 4, colours: colours.size, hash };
        }""",
        selector,
    )


def svg_stats(page, selector: str) -> dict:
    return page.evaluate(
        """(sel) => {
            const root = document.querySelector(sel);
            const paths = [...root.querySelectorAll("path.series")];
            return {
                series: paths.filter((p) => (p.getAttribute("d") || "").split("L").length > 20)
                    .length,
                limits: root.querySelectorAll("line.limit").length,
                tables: root.querySelectorAll("rect[data-role=table]").length,
                footprints: root.querySelectorAll("rect[data-role=footprint]").length,
            };
        }""",
        selector,
    )


PAGE_INFO_STARTS = "(s) => document.querySelector('#page-info').textContent.startsWith(s)"
"""Functions, not expressions: the page's CSP forbids eval, which Playwright uses for those."""


def open_with_token(page, server, path: str) -> None:
    page.goto(f"{server.url}{path}#token={ADMIN}")


def test_list_page_with_token_in_url(server, page):
    open_with_token(page, server, "/ui/")
    page.wait_for_selector("#plan-table")
    assert "token=" not in page.url  # taken into sessionStorage, dropped from the address
    assert page.evaluate("sessionStorage.getItem('planar-robot.token')") == ADMIN
    rows = page.locator("#plan-table tbody tr")
    assert rows.count() >= 2
    assert page.locator("#plan-table").get_by_text("ui-long").count() == 1
    assert "of" in page.inner_text("#page-info")
    shot(page, "list")
    page.console.check()


def test_plan_page_renders_plots_3d_view_and_certificate(server, page):
    plan_id = server.plans[1]
    open_with_token(page, server, f"/ui/plans/{plan_id}")
    page.wait_for_selector("main[data-ready=plan]", state="attached")
    page.click("#play")  # it starts playing; pause to hold a frame
    assert page.get_attribute("#play", "aria-pressed") == "false"

    forces = svg_stats(page, "#forces")
    assert forces["series"] == 6 and forces["limits"] == 2, forces
    velocities = svg_stats(page, "#velocities")
    assert velocities["series"] == 6 and velocities["limits"] == 2, velocities
    assert svg_stats(page, "#position")["series"] == 3
    assert svg_stats(page, "#orientation")["series"] == 3
    table = svg_stats(page, "#table-plot")
    assert table["tables"] == 1 and table["footprints"] == 6 and table["series"] == 3, table
    assert "13 N" in page.inner_text("#forces")

    view = canvas_stats(page)
    assert view["drawn"] > 0.2 * view["total"], view  # the table fills much of the view
    assert view["colours"] > 20, view

    duration = httpx.get(
        f"{server.url}/v1/plans/{plan_id}", headers={"Authorization": f"Bearer {ADMIN}"}
    ).json()["duration"]
    page.fill("#time-slider", "500")
    page.wait_for_function(
        "(t) => Math.abs(parseFloat(document.querySelector('#time-readout').textContent) - t)"
        " < 0.002",
        arg=duration / 2,
    )
    moved = canvas_stats(page)
    assert moved["hash"] != view["hash"]  # the robot moved
    page.focus("#robot-view")
    page.keyboard.press("ArrowLeft")
    assert canvas_stats(page)["hash"] != moved["hash"]  # the camera turned

    cert = page.inner_text("#certificate")
    assert "force" in cert and "velocity" in cert and "Binding" in cert
    assert re.search(r"\d+\.\d\d %", cert)
    assert "0.10 %" in page.inner_text("#cert-tolerance")  # the tolerance is stated
    assert "continuous time" in page.inner_text("#cert-motion")
    assert page.locator("#certificate tr.over").count() == 0  # a valid plan: nothing red
    # The plots draw the exact motion: their peaks are the certificate's.
    for name in ("force", "velocity"):
        note = page.locator(f"[data-peak={name}]")
        drawn = float(note.get_attribute("data-drawn"))
        certified = float(note.get_attribute("data-certified"))
        assert drawn == pytest.approx(certified, rel=1e-3), (name, drawn, certified)
    assert page.inner_text("dd[data-key=duration]") == f"{duration:.4f} s"
    page.screenshot(
        path=str(ARTIFACTS / "robot-view.png"), clip=page.locator("#robot-view").bounding_box()
    )
    shot(page, "plan")
    page.click("#play")
    assert page.get_attribute("#play", "aria-pressed") == "true"
    page.console.check()


def _open_altered_plan(server, page, alter) -> dict:
    """Open the first plan's page with its document as ``alter(plan)`` changed it; the plan.

    The service's answer for the plan is replaced in the browser (``page.route``), so
    the page shows what the service itself would not store.
    """
    import json

    plan_id = server.plans[0]
    headers = {"Authorization": f"Bearer {ADMIN}"}
    plan = httpx.get(f"{server.url}/v1/plans/{plan_id}", headers=headers).json()
    alter(plan)
    body = json.dumps(plan)

    def fulfil(route) -> None:
        route.fulfill(status=200, content_type="application/json", body=body)

    page.route(f"**/v1/plans/{plan_id}", fulfil)
    open_with_token(page, server, f"/ui/plans/{plan_id}")
    page.wait_for_selector("main[data-ready=plan]", state="attached")
    return plan


def test_plan_page_shows_every_limit_with_units_and_dates_in_utc(server, page):
    """A plan with acceleration, jerk and platform limits set, created at 03:04:05 UTC:
    the Limits row showed only force and speed, the certificate's line had no units,
    and the date was the browser's local time without its zone."""

    def alter(plan: dict) -> None:
        plan["limits"].update(
            {
                "acceleration": 2.0,
                "jerk": 500.0,
                "platform_speed": 0.5,
                "platform_angular_speed": 3.0,
            }
        )
        plan["created_at"] = "2026-12-18T03:04:05.250000Z"

    plan = _open_altered_plan(server, page, alter)
    force, velocity = plan["limits"]["force"], plan["limits"]["velocity"]
    wanted = [
        f"force {force:g} N",
        f"velocity {velocity:g} m/s",
        "acceleration 2 m/s²",
        "jerk 500 m/s³",
        "platform speed 0.5 m/s",
        "platform angular speed 3 rad/s",
    ]
    row = page.inner_text("dd[data-key=limits]")
    line = page.inner_text("#cert-limits")
    for text in wanted:
        assert text in row, (text, row)
        assert text in line, (text, line)
    assert page.inner_text("dd[data-key=created]") == "2026-12-18 03:04:05 UTC"
    page.console.check()


def test_certificate_rows_are_red_only_beyond_the_tolerance(server, page):
    """A certificate at 100.05 % force (within 0.1 %) and 100.3 % velocity (beyond)."""

    def alter(plan: dict) -> None:
        for r in plan["certificate"]["ratios"]:
            r["ratio"] = r["bound"] = {"force": 1.0005, "velocity": 1.003}[r["name"]]

    _open_altered_plan(server, page, alter)
    assert page.locator("#certificate tr[data-limit=force].over").count() == 0
    assert page.locator("#certificate tr[data-limit=velocity].over").count() == 1
    assert "100.05 %" in page.inner_text("#certificate tr[data-limit=force]")
    assert "+0.10 %" in page.inner_text("#certificate tr[data-limit=force]")
    shot(page, "certificate-tolerance")
    page.console.check()


def test_plan_page_shows_executions_and_tracking_error(server, page):
    import time

    plan_id = server.plans[0]
    headers = {"Authorization": f"Bearer {ADMIN}"}
    with httpx.Client(base_url=server.url, headers=headers, timeout=30) as c:
        r = c.post("/v1/executions", json={"plan_id": plan_id, "approach": True})
        assert r.status_code == 202, r.text
        eid = r.json()["id"]
        end = time.monotonic() + 30
        while c.get(f"/v1/executions/{eid}").json()["state"] not in (
            "completed",
            "stopped",
            "aborted",
        ):
            assert time.monotonic() < end
            time.sleep(0.05)
    open_with_token(page, server, f"/ui/plans/{plan_id}")
    page.wait_for_selector("#executions[data-ready=true]", state="attached", timeout=TIMEOUT_MS)
    row = page.locator(f"#execution-table tr[data-execution='{eid}']")
    assert row.count() == 1
    assert row.locator(".badge").inner_text() in ("completed", "stopped", "aborted")
    # the least look-ahead of the (buffered) execution, in ms, at most the configured 350;
    # "—" when the whole motion was queued before it started
    least = row.locator("td.lookahead").inner_text()
    assert least == "—" or (least.endswith(" ms") and 0 < float(least[:-3]) <= 370), least
    paths = page.locator("#tracking-plot path.series")
    assert paths.count() >= 1
    assert len(paths.first.get_attribute("d").split("L")) > 5
    assert "Tracking error" in page.inner_text("#tracking-plot")
    # the chart's text is the size of the other charts' text (not scaled up with its width)
    sizes = page.evaluate(
        """() => ['#tracking-plot', '#forces'].map((sel) => {
            const t = document.querySelector(sel + ' svg text.plot-title');
            return t.getBoundingClientRect().height; })"""
    )
    assert 0.8 < sizes[0] / sizes[1] < 1.25, sizes
    # the headers are apart: a gap between each and the next
    boxes = page.evaluate(
        """() => [...document.querySelectorAll('#execution-table thead th')].map((th) => {
            const r = document.createRange(); r.selectNodeContents(th);
            const b = r.getBoundingClientRect(); return [b.left, b.right]; })"""
    )
    texts = [b for b in boxes if b[1] > b[0]]
    assert all(b[0] - a[1] >= 8 for a, b in itertools.pairwise(texts)), boxes
    first_colour = _execution_colour(page, eid)
    shot(page, "executions")

    # a second execution: the first keeps its colour, in the table and in the chart
    with httpx.Client(base_url=server.url, headers=headers, timeout=30) as c:
        second = c.post("/v1/executions", json={"plan_id": plan_id, "approach": True}).json()["id"]
        end = time.monotonic() + 30
        while c.get(f"/v1/executions/{second}").json()["state"] not in FINAL_STATES:
            assert time.monotonic() < end
            time.sleep(0.05)
    page.click("#executions-refresh")
    page.wait_for_selector(f"#execution-table tr[data-execution='{second}']")
    assert _execution_colour(page, eid) == first_colour
    assert _execution_colour(page, second) != first_colour
    page.console.check()


def test_plan_page_follows_an_execution_started_after_it_loaded(server, page):
    """No reload: the page picks up a new execution, follows it to its end, and draws
    set-point against measured position over plan time, the approach marked."""
    plan_id = server.plans[1]
    open_with_token(page, server, f"/ui/plans/{plan_id}")
    page.wait_for_selector("#executions[data-ready=true]", state="attached", timeout=TIMEOUT_MS)
    headers = {"Authorization": f"Bearer {ADMIN}"}
    with httpx.Client(base_url=server.url, headers=headers, timeout=30) as c:
        r = c.post("/v1/executions", json={"plan_id": plan_id, "approach": True})
        assert r.status_code == 202, r.text
        eid = r.json()["id"]
    row = f"#execution-table tr[data-execution='{eid}']"
    page.wait_for_selector(row, timeout=TIMEOUT_MS)  # appeared without a reload
    page.wait_for_selector(f"{row}[data-state=completed]", timeout=PLAN_TIMEOUT_MS)
    assert page.get_attribute("#execution-tracking", "data-execution") == eid
    for m in range(3):
        chart = page.locator(f"#tracking-motor-{m}")
        names = [p.get_attribute("data-series") for p in chart.locator("path.series").all()]
        assert names == ["set-point x", "measured x", "set-point y", "measured y"]
        for p in chart.locator("path.series").all():
            assert len(p.get_attribute("d").split("L")) > 5
        assert chart.locator("[data-role=approach]").count() == 1  # the approach, shaded
        assert "plan time, s" in chart.inner_text()
    assert page.inner_text("#executions-live") == ""  # nothing runs any more
    shot(page, "execution-followed")
    page.console.check()


FINAL_STATES = ("completed", "stopped", "aborted")


def _execution_colour(page, eid: str) -> str:
    """The colour of an execution's swatch, checked against its curve in the chart."""
    rows = page.eval_on_selector_all(
        "#execution-table tbody tr", "(rows) => rows.map((r) => r.dataset.execution)"
    )
    k = rows.index(eid)
    swatch = page.get_attribute(
        f"#execution-table tr[data-execution='{eid}'] .swatch", "data-colour"
    )
    strokes = page.eval_on_selector_all(
        "#tracking-plot path.series", "(ps) => ps.map((p) => p.getAttribute('stroke'))"
    )
    assert strokes[k] == swatch, (strokes, swatch, k)
    return swatch


def test_create_plan_from_the_form(server, page):
    open_with_token(page, server, "/ui/new")
    page.wait_for_selector("#plan-form")
    page.click("#add-waypoint")
    for field, value in {"x": "0.02", "y": "0.03", "z": "0.14", "yaw": "5"}.items():
        page.get_by_label(re.compile(rf"^Via 1 {field} ")).fill(value)
    page.get_by_label(re.compile(r"^Goal x ")).fill("0.05")
    page.fill("#plan-name", "ui-form")
    page.fill("#limit-force", "12")
    shot(page, "form")
    page.click("#create-plan")
    page.wait_for_url(re.compile(r"/ui/plans/[0-9a-f-]+$"), timeout=PLAN_TIMEOUT_MS)
    page.wait_for_selector("main[data-ready=plan]", state="attached")
    plan_id = page.url.rsplit("/", 1)[1]
    plan = httpx.get(
        f"{server.url}/v1/plans/{plan_id}", headers={"Authorization": f"Bearer {ADMIN}"}
    ).json()
    assert plan["status"] == "done" and plan["name"] == "ui-form" and plan["waypoints"] == 3
    assert plan["limits"]["force"] == 12
    assert page.inner_text("dd[data-key=status]") == "done"
    assert page.inner_text("dd[data-key=duration]") == f"{plan['duration']:.4f} s"
    assert "12 N" in page.inner_text("#forces")
    shot(page, "form-result")
    page.console.check()


def test_compare_page(server, page):
    a, b = server.plans
    open_with_token(page, server, f"/ui/compare?a={a}&b={b}")
    page.wait_for_selector("main[data-ready=compare]", state="attached")
    table = svg_stats(page, "#compare-table-plot")
    assert table["series"] == 6 and table["footprints"] == 12, table
    for prefix in ("a", "b"):
        stats = svg_stats(page, f"#{prefix}-forces")
        assert stats["series"] == 6 and stats["limits"] == 2
    text = page.inner_text("#compare-table")
    assert "ui-short" in text and "ui-long" in text
    assert "longer than A" in page.inner_text("#duration-diff")
    shot(page, "compare")
    page.console.check()


def test_list_pages(server, page):
    open_with_token(page, server, "/ui/?limit=1")
    page.wait_for_selector("#plan-table")
    assert page.locator("#plan-table tbody tr").count() == 1
    first = page.get_attribute("#plan-table tbody tr", "data-plan-id")
    assert page.inner_text("#page-info").startswith("1–1 of ")
    page.click("text=Older →")
    page.wait_for_url(re.compile(r"offset=1"))
    page.wait_for_function(PAGE_INFO_STARTS, arg="2–2")
    assert page.get_attribute("#plan-table tbody tr", "data-plan-id") != first
    page.go_back()
    page.wait_for_function(PAGE_INFO_STARTS, arg="1–1")
    page.console.check()


def test_compare_from_the_list(server, page):
    open_with_token(page, server, "/ui/")
    page.wait_for_selector("#plan-table")
    for plan_id in server.plans:
        page.locator(f"tr[data-plan-id='{plan_id}'] input[type=checkbox]").check()
    page.click("#compare-selected")
    page.wait_for_selector("main[data-ready=compare]", state="attached")
    page.console.check()


def test_asks_for_the_token_and_shows_a_refused_one(server, page):
    page.goto(f"{server.url}/ui/")
    page.wait_for_selector("#token-input")
    page.fill("#token-input", "wrong-token-0123456789")
    page.click("text=Use token")
    alert = page.wait_for_selector(".token-form [role=alert]")
    assert "not valid" in alert.inner_text()
    page.fill("#token-input", ADMIN)
    page.click("text=Use token")
    page.wait_for_selector("#plan-table")
    shot(page, "token")
    page.console.check(allowed=r"status of 401")


def test_api_problems_are_shown(server, page):
    open_with_token(page, server, "/ui/plans/no-such-plan")
    problem = page.wait_for_selector("[role=alert].problem")
    assert "Not found (HTTP 404)" in problem.inner_text()
    assert "no-such-plan" in problem.inner_text()

    page.goto(f"{server.url}/ui/new")  # the token is kept for the tab
    page.wait_for_selector("#plan-form")
    page.get_by_label(re.compile(r"^Goal z ")).fill("0.5")  # out of the work volume
    page.click("#create-plan")
    problem = page.wait_for_selector("#create-status [role=alert]")
    text = problem.inner_text()
    assert "HTTP 422" in text and "/waypoints" in text, text
    assert page.locator("tr.pose[data-index='1'] input[aria-invalid=true]").count() >= 1
    shot(page, "problem")
    page.console.check(allowed=r"status of (404|422)")


def test_failed_plan_shows_the_planners_explanation(server, page):
    headers = {"Authorization": f"Bearer {ADMIN}"}
    with httpx.Client(base_url=server.url, headers=headers, timeout=30) as c:
        body = {**SHORT, "name": "ui-infeasible", "limits": {"force": 0.5}}  # below gravity
        plan_id = c.post("/v1/plans", json=body).json()["id"]
        import time

        end = time.monotonic() + 60
        while c.get(f"/v1/plans/{plan_id}").json()["status"] not in ("done", "failed"):
            assert time.monotonic() < end
            time.sleep(0.05)
        assert c.get(f"/v1/plans/{plan_id}").json()["status"] == "failed"
    open_with_token(page, server, f"/ui/plans/{plan_id}")
    problem = page.wait_for_selector("[role=alert].problem")
    assert "force" in problem.inner_text()
    assert page.inner_text("dd[data-key=status]") == "failed"
    # the request that failed, as sent: limits, method and every waypoint
    page.wait_for_selector("main[data-ready=plan]", state="attached")
    request = page.inner_text("#plan-request")
    assert "The request that failed" in request
    assert "force 0.5" in page.inner_text("dd[data-key=request-limits]")
    assert page.inner_text("dd[data-key=request-method]") == "path"
    rows = page.locator("#request-waypoints tbody tr")
    assert rows.count() == 2
    assert rows.nth(1).inner_text().split("\t")[:4] == ["Goal", "0.0300", "0.0100", "0.1300"]
    assert "rpy [0.00, 0.00, 10.00]°" in rows.nth(1).inner_text()
    shot(page, "failed")

    page.goto(f"{server.url}/ui/")
    page.wait_for_selector("#plan-table")
    page.select_option("select[name=status]", "failed")
    page.wait_for_url(re.compile(r"status=failed"))
    page.wait_for_function("() => document.querySelectorAll('#plan-table tbody tr').length === 1")
    assert page.locator("#plan-table").get_by_text("ui-infeasible").count() == 1
    page.console.check()


def test_plan_page_shows_the_payload(server, page):
    part = {
        "mass_kg": 0.2,
        "com_m": [0.0, 0.0, 0.03],
        "inertia_kg_m2": [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1.5e-4]],
    }
    headers = {"Authorization": f"Bearer {ADMIN}"}
    with httpx.Client(base_url=server.url, headers=headers, timeout=30) as c:
        loaded = c.post("/v1/plans", json={**SHORT, "name": "ui-payload", "payload": part})
        failed = c.post(
            "/v1/plans",
            json={**SHORT, "name": "ui-payload-failed", "payload": part, "limits": {"force": 0.5}},
        )
        loaded_id, failed_id = loaded.json()["id"], failed.json()["id"]
        _wait_done(c, loaded_id)
        import time

        end = time.monotonic() + 60
        while c.get(f"/v1/plans/{failed_id}").json()["status"] != "failed":
            assert time.monotonic() < end
            time.sleep(0.05)
    open_with_token(page, server, f"/ui/plans/{loaded_id}")
    page.wait_for_selector("main[data-ready=plan]", state="attached")
    shown = page.inner_text("dd[data-key=payload]")
    assert shown == (
        "0.2000 kg at [0.0000, 0.0000, 0.0300] m in K, inertia [[1.00e-4, 0.00e+0, 0.00e+0], "
        "[0.00e+0, 1.00e-4, 0.00e+0], [0.00e+0, 0.00e+0, 1.50e-4]] kg m²"
    )
    open_with_token(page, server, f"/ui/plans/{server.plans[0]}")
    page.wait_for_selector("main[data-ready=plan]", state="attached")
    assert page.inner_text("dd[data-key=payload]") == "none"
    open_with_token(page, server, f"/ui/plans/{failed_id}")
    page.wait_for_selector("#plan-request")
    page.wait_for_selector("main[data-ready=plan]", state="attached")
    assert page.inner_text("dd[data-key=request-payload]").startswith("0.2000 kg at [0.0000")
    page.console.check()


def test_token_pasted_into_the_address_works_without_a_reload(server, page):
    page.goto(f"{server.url}/ui/")
    page.wait_for_selector("#token-input")
    page.evaluate("() => { window.notReloaded = true; }")
    page.evaluate(f"() => {{ location.hash = 'token={ADMIN}'; }}")
    page.wait_for_selector("#plan-table")
    assert page.evaluate("() => window.notReloaded") is True  # the same document
    assert "token=" not in page.url
    assert page.evaluate("sessionStorage.getItem('planar-robot.token')") == ADMIN
    page.console.check()


@pytest.mark.parametrize("path", ["/ui/settings", "/ui/plans/a/b"])
def test_unknown_pages_show_the_pages_own_not_found(server, page, path):
    response = page.goto(f"{server.url}{path}")  # no token needed to be told
    assert response.status == 404
    box = page.wait_for_selector("#not-found")
    text = box.inner_text()
    assert "No such page" in text and path in text
    page.click("#not-found a[href='/ui/']")
    page.wait_for_selector("#token-input")
    shot(page, "not-found")
    page.console.check(allowed=r"status of 404")


def test_base_url_opens_the_page(server, page):
    page.goto(f"{server.url}/#token={ADMIN}")
    page.wait_for_selector("#plan-table")
    assert page.url.startswith(f"{server.url}/ui/")
    page.console.check()


def test_compare_captions_name_the_style_of_each_plan(server, page):
    a, b = server.plans
    open_with_token(page, server, f"/ui/compare?a={a}&b={b}")
    page.wait_for_selector("main[data-ready=compare]", state="attached")
    text = page.inner_text("#compare-table-plot")
    assert "A blue solid, B orange dashed" in text, text
    assert "Plan A (ui-short): blue, solid paths; plan B" not in text
    assert "Plan A (ui-short): blue, solid paths; Plan B (ui-long): orange, dashed paths" in text
    # and the drawing agrees: B's paths dashed, A's not, each in its colour
    styles = page.evaluate(
        """() => [...document.querySelectorAll('#compare-table-plot path.series')]
            .map((p) => [p.getAttribute('stroke'), p.getAttribute('stroke-dasharray')])"""
    )
    assert {tuple(x) for x in styles[:3]} == {("#1f6fb4", None)}, styles
    assert {tuple(x) for x in styles[3:6]} == {("#d9480f", "6 4")}, styles
    page.console.check()


@pytest.mark.parametrize(
    ("path", "rendered"),
    [
        ("/docs", ".swagger-ui .info .title"),
        ("/redoc", ".redoc-wrap h1"),
    ],
)
def test_api_docs_render_with_the_network_closed(server, page, path, rendered):
    """Everything from this server; any other host would be refused (and counted)."""
    from urllib.parse import urlsplit

    local = urlsplit(server.url).netloc
    outside: list[str] = []

    def only_local(route):
        url = route.request.url
        if urlsplit(url).netloc == local or url.startswith(("data:", "blob:")):
            route.continue_()
        else:
            outside.append(url)
            route.abort("internetdisconnected")

    page.route("**/*", only_local)
    page.goto(f"{server.url}{path}")  # no token: the schema is open, as docs/api.md says
    title = page.wait_for_selector(rendered, timeout=TIMEOUT_MS)
    assert "planar-robot planning service" in title.inner_text()
    page.wait_for_function(
        "(text) => document.body.innerText.includes(text)", arg="/v1/plans/{plan_id}"
    )
    assert outside == []
    shot(page, f"api-docs-{path.strip('/')}")
    page.console.check()
