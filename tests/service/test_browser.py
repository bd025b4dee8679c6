"""The operator page in a real headless Chromium, against the real running service.

Debian's ``/usr/bin/chromium`` is driven by Playwright for Python (never a downloaded
browser). The service is :class:`~nnfdi.service.runner.PlantService` on a free port of
127.0.0.1, in a thread, running a demo plant of 8 simulated valves in accelerated time:
faults in V002 (f7) and V004 (f1, incipient) from the start, the flow transmitter of V007
broken (NaN) from 850 s on, the others healthy. The first 900 s are stepped before the
service starts, so the pages have a quarter of an hour of history.

``NNFDI_SCREENSHOTS=1`` writes the screenshots of the overview and the valve page into
``docs/images/`` (otherwise into the test's temporary folder).
"""

from __future__ import annotations

import asyncio
import os
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from _banks import small_bank
from nnfdi.service import EventStore
from nnfdi.service.plant import VALVE_STATES, demo_plant
from nnfdi.service.runner import PlantService

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
DOCS_IMAGES = Path(__file__).resolve().parents[2] / "docs" / "images"
SPEED = 20.0  # simulated seconds per wall second
PRESTEP_S = 900.0
FAULT_STATES = ("fault suspected", "fault isolated")
SEVERITY = {s: len(VALVE_STATES) - 1 - i for i, s in enumerate(VALVE_STATES)}

pytestmark = pytest.mark.skipif(
    not CHROMIUM.is_file(), reason=f"no Chromium at {CHROMIUM} (Debian package 'chromium')"
)


class BrokenTransmitter:
    """A signal source whose one signal of one valve fails (NaN) from a time on.

    It wraps another source and is itself a source (the SignalSource protocol): a broken
    flow transmitter on a simulated valve, which the page must show as a data problem.
    """

    def __init__(self, source, valve, column, from_s):
        self.source = source
        self.name = source.name
        self.valves = source.valves
        self.realtime = source.realtime
        self._row = source.valves.index(valve)
        self._col = source.columns.index(column)
        self.from_s = float(from_s)

    async def start(self):
        await self.source.start()

    async def stop(self):
        await self.source.stop()

    def read(self, t):
        values = np.array(self.source.read(t), dtype=np.float64)
        if t >= self.from_s:
            values[self._row, self._col] = np.nan
        return values

    @property
    def exhausted(self):
        return self.source.exhausted

    @property
    def first_t(self):
        return self.source.first_t

    def status(self):
        return self.source.status()


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """The running service: ``url``, ``plant``, ``events`` (the SQLite store's path)."""
    events = tmp_path_factory.mktemp("browser") / "events.sqlite"
    plant, sim = demo_plant(small_bank(), 8, duration_s=2400.0, faulty_share=0.0, events=events)
    sim.simulate()
    sim.inject("V002", "f7", 0.6, onset_s=300.0)
    sim.inject("V004", "f1", 0.5, onset_s=500.0, ramp_s=300.0)
    source = BrokenTransmitter(sim, "V007", "F", from_s=850.0)
    t = source.first_t
    while t < PRESTEP_S:
        plant.step(t, source.read(t))
        t += plant.dt
    service = PlantService(plant, [source], host="127.0.0.1", port=0, speed=SPEED)
    outcome = {}

    def run():
        try:
            outcome["summary"] = asyncio.run(service.run())
        except BaseException as e:  # reported by the fixture
            outcome["error"] = e

    thread = threading.Thread(target=run, name="nnfdi-service", daemon=True)
    thread.start()
    deadline = time.monotonic() + 30.0
    while service.started is None or not service.started.is_set():
        if not thread.is_alive():
            raise RuntimeError(f"the service did not start: {outcome.get('error')!r}")
        if time.monotonic() > deadline:
            raise TimeoutError("the service did not start within 30 s")
        time.sleep(0.02)
    yield SimpleNamespace(url=f"http://127.0.0.1:{service.port}", plant=plant, events=events)
    service.stop()
    thread.join(15.0)
    alive = thread.is_alive()
    plant.close()
    assert not alive, "the service did not stop within 15 s"
    assert "error" not in outcome, outcome.get("error")


@pytest.fixture(scope="module")
def browser(live):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()  # before the service stops: its event streams end with the pages


@pytest.fixture
def page(browser):
    """A fresh page of 1440 x 900; the test fails on any script error of the page."""
    context = browser.new_context(viewport={"width": 1440, "height": 900})
    page = context.new_page()
    page.set_default_timeout(10_000)
    errors = []
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    page.on("console", lambda m: m.type == "error" and errors.append(f"console: {m.text}"))
    yield page
    context.close()
    assert errors == []


def _states(page):
    """(valve, state) of the overview's rows, top to bottom."""
    rows = page.locator("[data-testid=valve-row]")
    return [
        (rows.nth(i).get_attribute("data-valve"), rows.nth(i).get_attribute("data-state"))
        for i in range(rows.count())
    ]


def _store(live):
    return EventStore(live.events, read_only=True)


def test_overview_lists_the_demo_valves(page, live):
    page.goto(live.url + "/")
    page.wait_for_function("document.querySelectorAll('[data-testid=valve-row]').length === 8")
    page.wait_for_selector("[data-live=live]")
    states = dict(_states(page))
    assert sorted(states) == live.plant.valves == [f"V00{i}" for i in range(1, 9)]
    assert states["V002"] == states["V004"] == "fault isolated"
    assert states["V007"] == "data problem"
    assert all(states[v] == "normal" for v in ("V001", "V003", "V005", "V006", "V008"))
    order = [SEVERITY[s] for _, s in _states(page)]
    assert order == sorted(order, reverse=True)  # by severity, as the API gives them
    row = page.locator("[data-testid=valve-row][data-valve=V002]")
    assert row.locator("[data-testid=valve-state]").inner_text() == "fault isolated"
    assert row.locator("[data-testid=valve-fault]").inner_text().startswith("f7")
    assert row.locator("[data-testid=valve-unack]").inner_text() == "2"
    v7 = page.locator("[data-testid=valve-row][data-valve=V007] [data-testid=valve-state]")
    assert "F" in v7.inner_text().split("data problem", 1)[1]  # which signal is the problem
    # its decision is suspended: neither a fault nor "fault-free, P = 1.00"
    v7_row = page.locator("[data-testid=valve-row][data-valve=V007]")
    assert v7_row.locator("[data-testid=valve-fault]").inner_text() == "not decided"
    assert v7_row.locator("[data-cell=p]").inner_text() == "–"
    v1_row = page.locator("[data-testid=valve-row][data-valve=V001]")
    assert v1_row.locator("[data-testid=valve-fault]").inner_text() == "fault-free"
    tile = page.locator("[data-testid=count-fault-isolated]")
    assert tile.get_attribute("data-count") == "2"
    assert page.locator("[data-testid=count-data-problem]").get_attribute("data-count") == "1"
    # live: the cycle shown advances without a reload
    cycle = int(page.locator("[data-field=cycle]").inner_text())
    page.wait_for_function(
        f"Number(document.querySelector('[data-field=cycle]').textContent) > {cycle}"
    )


def test_a_fault_injected_in_the_demo_appears_within_5_s(page, live):
    page.goto(live.url + "/")
    row = "[data-testid=valve-row][data-valve=V003]"
    page.wait_for_selector(f"{row}[data-state=normal]")
    start = time.monotonic()
    r = page.request.post(
        live.url + "/api/demo/inject", data={"valve": "V003", "fault": "f1", "strength": 0.6}
    )
    assert r.ok, r.text()
    page.wait_for_function(
        f"['fault suspected', 'fault isolated'].includes("
        f"document.querySelector('{row}').getAttribute('data-state'))",
        timeout=5_000,
    )
    elapsed = time.monotonic() - start
    assert elapsed < 5.0
    assert page.locator(f"{row} [data-testid=valve-state]").inner_text() in FAULT_STATES
    # it moved above every normal valve
    states = _states(page)
    first_normal = next(i for i, (_, s) in enumerate(states) if s == "normal")
    assert [v for v, _ in states].index("V003") < first_normal


def test_acknowledge_on_the_valve_page_changes_the_alarm_in_the_store(page, live):
    page.goto(live.url + "/valve/V002")
    page.locator("[data-testid=operator]").fill("op-browser")
    row = page.locator("[data-testid=alarm-row][data-alarm=fault]")
    row.locator("[data-testid=alarm-state]").wait_for()
    assert row.get_attribute("data-state") == "UNACKNOWLEDGED"
    order = "[...document.querySelectorAll('[data-testid=alarm-row]')].map(r => r.dataset.alarm)"
    assert page.evaluate(order) == ["fault", "f7"]  # both unacknowledged: the detection first
    with _store(live) as store:
        assert [a for a in store.acknowledgements(valve="V002") if a["alarm"] == "fault"] == []
    row.locator("[data-testid=ack-button]").click()
    page.wait_for_selector("[data-testid=alarm-row][data-alarm=fault][data-state=ACKNOWLEDGED]")
    assert row.locator("[data-testid=alarm-state]").inner_text() == "ACKNOWLEDGED"
    assert row.locator("[data-testid=ack-button]").is_hidden()
    assert page.evaluate(order) == ["f7", "fault"]  # the unacknowledged first
    with _store(live) as store:
        acks = [a for a in store.acknowledgements(valve="V002") if a["alarm"] == "fault"]
        events = store.events(valve="V002", alarm="fault", kind="acknowledged")
    assert [(a["user"], a["valve"]) for a in acks] == [("op-browser", "V002")]
    assert [(str(e.state_from), str(e.state_to)) for e in events] == [
        ("UNACKNOWLEDGED", "ACKNOWLEDGED")
    ]
    states = {a["alarm"]: a["state"] for a in live.plant.alarms("V002")}
    assert states["fault"] == "ACKNOWLEDGED" and states["f7"] == "UNACKNOWLEDGED"


def test_shelve_and_unshelve_on_the_valve_page(page, live):
    page.goto(live.url + "/valve/V002")
    page.locator("[data-testid=operator]").fill("op-browser")
    row = page.locator("[data-testid=alarm-row][data-alarm=f7]")
    row.locator("[data-testid=alarm-state]").wait_for()
    row.locator("[data-testid=shelve-button]").click()
    form = page.locator("[data-testid=shelve-form][data-alarm=f7]")
    form.locator("[data-testid=shelve-duration]").select_option("900")
    form.locator("[data-testid=shelve-reason]").fill("transmitter check")
    form.locator("[data-testid=shelve-confirm]").click()
    page.wait_for_selector("[data-testid=alarm-row][data-alarm=f7][data-state=SHELVED]")
    # the form closes when the page's shelve request returns, which can come after a refresh of
    # the rows has already shown the new state
    form.wait_for(state="hidden")
    assert form.is_hidden()
    assert row.locator("[data-testid=alarm-until]").inner_text() not in ("", "–")
    with _store(live) as store:
        rows = [s for s in store.shelving(valve="V002") if s["alarm"] == "f7"]
    assert [(s["action"], s["user"], s["reason"]) for s in rows] == [
        ("shelved", "op-browser", "transmitter check")
    ]
    assert rows[0]["until_t"] == rows[0]["t"] + 900
    row.locator("[data-testid=unshelve-button]").click()
    page.wait_for_selector("[data-testid=alarm-row][data-alarm=f7][data-state=UNACKNOWLEDGED]")
    with _store(live) as store:
        actions = [s["action"] for s in store.shelving(valve="V002") if s["alarm"] == "f7"]
    assert actions == ["shelved", "unshelved"]


def test_a_reason_being_typed_keeps_its_focus_across_live_updates(page, live):
    # the rows are updated at every cycle (20 a second here); typing must not be interrupted
    page.goto(live.url + "/valve/V002")
    row = page.locator("[data-testid=alarm-row][data-alarm=f7]")
    row.locator("[data-testid=shelve-button]").click()
    reason = page.locator("[data-testid=shelve-form][data-alarm=f7] [data-testid=shelve-reason]")
    reason.click()
    page.keyboard.type("transmitter ")
    cycle = live.plant.cycle
    deadline = time.monotonic() + 10.0
    while live.plant.cycle < cycle + 20 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert live.plant.cycle >= cycle + 20
    page.wait_for_timeout(300)  # the page's updates of those cycles
    page.keyboard.type("check")
    assert reason.input_value() == "transmitter check"
    focused = "document.activeElement && document.activeElement.dataset.testid"
    assert page.evaluate(focused) == "shelve-reason"
    page.locator("[data-testid=shelve-form][data-alarm=f7] button", has_text="Cancel").click()


def test_marker_labels_close_in_time_do_not_overlap(page, live):
    # V002's f7 is injected at 300 s and detected 2 s later: two markers a pixel or so apart
    page.goto(live.url + "/valve/V002")
    labels = "[...document.querySelectorAll('[data-chart=X] text')]"
    page.wait_for_function(labels + ".some(t => t.textContent === 'detected')")
    boxes = page.evaluate(
        labels
        + """.filter(t => t.textContent === 'detected' || t.textContent === 'f7 injected')
            .map(t => t.getBBox()).map(b => [b.x, b.y, b.x + b.width, b.y + b.height])"""
    )
    assert len(boxes) == 2
    (ax0, ay0, ax1, ay1), (bx0, by0, bx1, by1) = boxes
    assert ax1 <= bx0 or bx1 <= ax0 or ay1 <= by0 or by1 <= ay0  # apart in x or in y


def test_valve_page_draws_signals_residuals_probabilities_and_size(page, live):
    page.goto(live.url + "/valve/V004")
    page.wait_for_function("Number(document.body.dataset.drawn) > 800")
    assert page.locator("[data-testid=valve-state]").inner_text() == "fault isolated"
    assert page.locator("[data-testid=fact-fault]").inner_text() == "f1"
    size = page.locator("[data-testid=fact-size]").inner_text()
    assert "[" in size and "–" in size  # the estimate and its interval
    for chart, series in (
        ("X", ["X measured", "X̂ model"]),
        ("F", ["F measured", "F̂ model"]),
        ("rX", ["r X"]),
        ("rF", ["r F"]),
        ("P", ["P f1", "CF"]),
        ("S", ["estimated size"]),
    ):
        box = page.locator(f"[data-testid=chart-{chart}] svg")
        for name in series:
            assert box.locator(f"path[data-series='{name}']").count() >= 1, (chart, name)
    # the thresholds drawn at +-S of NNFM(0) on the residual charts
    for chart in ("rX", "rF"):
        lines = page.locator(f"[data-testid=chart-{chart}] svg line[data-hline=threshold]")
        assert lines.count() == 2
    assert page.locator("[data-testid=chart-S] svg path[data-band=interval]").count() >= 1
    # the data problem of V007 shades its charts and names the signal
    page.goto(live.url + "/valve/V007")
    page.wait_for_function("Number(document.body.dataset.drawn) > 800")
    assert page.locator("[data-testid=valve-state]").inner_text() == "data problem"
    assert "F" in page.locator("[data-testid=fact-quality]").inner_text()
    assert page.locator("[data-testid=fact-fault]").inner_text() == "not decided (data quality)"
    assert page.locator("[data-testid=chart-F] svg rect[data-span]").count() >= 1


def test_event_log_filters(page, live):
    page.goto(live.url + "/events?valve=V004")
    page.wait_for_selector("[data-testid=event-row]")
    valves = page.locator("[data-testid=event-row]").evaluate_all(
        "rows => rows.map(r => r.dataset.valve)"
    )
    assert valves and set(valves) == {"V004"}
    assert page.locator("[data-testid=filter-valve]").input_value() == "V004"
    page.locator("[data-testid=filter-valve]").select_option("")
    page.locator("[data-testid=filter-kind]").select_option("raised")
    page.locator("[data-testid=filter-apply]").click()
    page.wait_for_url("**/events?kind=raised*")
    page.wait_for_function(  # every valve's raised events, and nothing else
        "(rows => rows.length > 0 && rows.every(r => r.dataset.kind === 'raised')"
        " && rows.some(r => r.dataset.valve === 'V002'))"
        "([...document.querySelectorAll('[data-testid=event-row]')])"
    )
    rows = page.locator("[data-testid=event-row]").evaluate_all(
        "rows => rows.map(r => [r.dataset.valve, r.dataset.alarm])"
    )
    with _store(live) as store:
        stored = {(e.valve, e.alarm) for e in store.events(kind="raised")}
    assert {tuple(r) for r in rows} <= stored
    assert {("V002", "fault"), ("V002", "f7"), ("V004", "fault"), ("V004", "f1")} <= stored
    assert {("V002", "fault"), ("V004", "f1")} <= {tuple(r) for r in rows}


def test_screenshots_of_the_overview_and_the_valve_page(page, live, tmp_path):
    folder = DOCS_IMAGES if os.environ.get("NNFDI_SCREENSHOTS") == "1" else tmp_path
    folder.mkdir(parents=True, exist_ok=True)
    page.goto(live.url + "/")
    page.wait_for_function("document.querySelectorAll('[data-testid=valve-row]').length === 8")
    page.wait_for_selector("[data-live=live]")
    overview = folder / "service-overview.png"
    page.screenshot(path=str(overview), full_page=True)
    page.goto(live.url + "/valve/V004")
    page.wait_for_function("Number(document.body.dataset.drawn) > 800")
    page.wait_for_selector("[data-live=live]")
    valve = folder / "service-valve.png"
    page.screenshot(path=str(valve), full_page=True)
    for png in (overview, valve):
        data = png.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, png


def test_rearm_on_the_valve_page_restarts_the_decision(page, live):
    # last in the file: it restarts V004's decision, which the pages above show
    page.goto(live.url + "/valve/V004")
    page.locator("[data-testid=operator]").fill("op-browser")
    page.wait_for_selector("[data-testid=rearm]:not([hidden])", timeout=20_000)
    before = live.plant.sessions["V004"].monitor.diagnosis.detection_time
    page.locator("[data-testid=rearm-button]").click()
    with _store(live) as store:
        deadline = time.monotonic() + 5.0
        while not store.events(valve="V004", kind="rearmed") and time.monotonic() < deadline:
            time.sleep(0.05)
        (event,) = store.events(valve="V004", kind="rearmed")
    assert (event.alarm, event.user, str(event.state_from)) == (
        "diagnosis",
        "op-browser",
        "detected",
    )
    after = live.plant.sessions["V004"].monitor.diagnosis
    assert not after.detected or after.detection_time > before
