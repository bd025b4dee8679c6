"""The operator page's HTTP side: every route of ``nnfdi.service.web`` against a real Plant.

The plant is a real :func:`~nnfdi.service.plant.demo_plant` on the small test bank, stepped
synchronously; the alarm actions are checked in its real SQLite event store. The server-sent
events are read from a real uvicorn server in a thread while the test steps the plant.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import re
import threading
import time
import warnings

import httpx
import pytest
import uvicorn

with warnings.catch_warnings():  # Starlette 1.x would rather have httpx2; httpx works
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from starlette.testclient import TestClient

from _banks import small_bank
from nnfdi.service import EVENT_KINDS, EventStore
from nnfdi.service.plant import VALVE_STATES, demo_plant
from nnfdi.service.web import STATIC_DIR, create_app

FAULTY = "V002"  # f7 of size 0.6 from t = 100 s: both alarms raised by t = 125 s
STEPS = 300
METRICS = (
    "nnfdi_cycle_seconds",
    "nnfdi_valves_monitored",
    "nnfdi_alarms_active",
    "nnfdi_data_quality_problems",
    "nnfdi_late_cycles_total",
    "nnfdi_behind_seconds",
    "nnfdi_source_connected",
)


def _plant(path, steps=STEPS, n_valves=3):
    """A demo plant of ``n_valves`` with f7 injected into V002 at 100 s, stepped ``steps`` times."""
    plant, source = demo_plant(small_bank(), n_valves, duration_s=900.0, faulty_share=0.0,
                               events=path)  # fmt: skip
    source.simulate()
    source.inject(FAULTY, "f7", 0.6, onset_s=100.0)
    _step(plant, source, steps)
    return plant, source


def _step(plant, source, n):
    t = source.first_t if plant.t is None else plant.t + plant.dt
    for _ in range(n):
        plant.step(t, source.read(t))
        t += plant.dt


def _wait(condition, timeout=5.0):
    """Wait until ``condition()`` is true (False at the timeout)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _strict_json(text):
    """JSON that must not hold NaN or Infinity (which browsers' JSON.parse refuses)."""

    def refuse(name):
        raise ValueError(f"{name} in the JSON")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def stepped(tmp_path_factory):
    """A plant with alarms on V002, for the tests that only read (module-wide)."""
    plant, source = _plant(tmp_path_factory.mktemp("web") / "events.sqlite")
    yield plant, source
    plant.close()


@pytest.fixture
def fresh(tmp_path):
    """A plant of its own, for the tests that act on the alarms."""
    plant, source = _plant(tmp_path / "events.sqlite")
    yield plant, source
    plant.close()


@pytest.fixture(scope="module")
def client(stepped):
    return TestClient(create_app(stepped[0]))


# ---------------------------------------------------------------- pages and assets


def test_the_three_pages_and_their_assets_are_served(client):
    for path, page in (("/", "overview"), (f"/valve/{FAULTY}", "valve"), ("/events", "events")):
        r = client.get(path)
        assert r.status_code == 200, path
        assert r.headers["content-type"].startswith("text/html")
        assert f'data-page="{page}"' in r.text
        assert "/static/app.js" in r.text and "/static/app.css" in r.text
    js = client.get("/static/app.js")
    assert js.status_code == 200 and "javascript" in js.headers["content-type"]
    assert "EventSource" in js.text  # the live updates
    css = client.get("/static/app.css")
    assert css.status_code == 200 and css.headers["content-type"].startswith("text/css")


def test_an_unknown_valve_page_is_404_and_says_so(client):
    r = client.get("/valve/NOPE")
    assert r.status_code == 404
    assert "Unknown valve NOPE" in r.text


def test_every_asset_is_local_no_cdn(client):
    files = sorted(STATIC_DIR.iterdir())
    assert {f.suffix for f in files} == {".html", ".js", ".css"}
    assert (
        sum(f.suffix == ".js" for f in files) == 1 and sum(f.suffix == ".css" for f in files) == 1
    )
    for f in files:
        text = f.read_text()
        # the only absolute address allowed is the SVG namespace, which is never fetched
        urls = set(re.findall(r"(?:https?:)?//[a-z0-9.-]+\.[a-z]{2,}[^\s\"')]*", text))
        assert urls <= {"http://www.w3.org/2000/svg"}, (f.name, urls)
        if f.suffix == ".html":
            for ref in re.findall(r'(?:src|href)="([^"#]+)"', text):
                if ref.startswith("/"):
                    assert client.get(ref.split("?")[0]).status_code == 200, (f.name, ref)
                else:
                    assert ref.startswith("data:"), (f.name, ref)


# ---------------------------------------------------------------- JSON API


def test_overview_lists_every_valve_by_severity(client, stepped):
    plant, _ = stepped
    data = _strict_json(client.get("/api/overview").text)
    assert data["cycle"] == plant.cycle == STEPS and data["t"] == plant.t
    assert data["demo"] is True
    names = [v["valve"] for v in data["valves"]]
    assert sorted(names) == sorted(plant.valves) == ["V001", "V002", "V003"]
    assert names[0] == FAULTY  # the only faulty valve comes first
    severities = [v["severity"] for v in data["valves"]]
    assert severities == sorted(severities, reverse=True)
    assert set(data["counts"]) == set(VALVE_STATES) and sum(data["counts"].values()) == 3
    first = data["valves"][0]
    assert first["state"] == "fault isolated" and first["most_probable"] == "f7"
    assert 0.5 <= first["probability"] <= 1.0 and 0.0 <= first["confidence"] <= 1.0
    assert first["strength_low"] <= first["strength"] <= first["strength_high"]
    assert {a["alarm"] for a in first["alarms"]} == {"fault", "f7"}
    assert first["unacknowledged"] == 2
    for v in data["valves"][1:]:
        assert v["state"] == "normal" and v["unacknowledged"] == 0


def test_valve_detail_has_the_last_seconds_of_history(client, stepped):
    plant, _ = stepped
    r = client.get(f"/api/valve/{FAULTY}")
    assert r.status_code == 200
    data = _strict_json(r.text)
    assert data["valve"] == FAULTY and data["state"] == "fault isolated"
    assert data["labels"] == ["f1", "f7"]
    assert set(data["thresholds"]) == {"X", "F"} and all(s > 0 for s in data["thresholds"].values())
    hist = data["history"]
    keys = set("t X F X_hat F_hat r_X r_F confidence strength strength_low strength_high".split())
    keys |= {"most_probable", "quality", "probabilities"}
    assert keys <= set(hist)
    assert len(hist["t"]) == STEPS and hist["t"][-1] == plant.t
    assert hist["t"] == sorted(hist["t"])
    for k in keys - {"probabilities"}:
        assert len(hist[k]) == STEPS, k
    assert "f7" in hist["probabilities"] and len(hist["probabilities"]["f7"]) == STEPS
    assert {a["alarm"]: a["state"] for a in data["alarms"]} == {
        "fault": "UNACKNOWLEDGED",
        "f7": "UNACKNOWLEDGED",
    }
    short = client.get(f"/api/valve/{FAULTY}?seconds=60").json()["history"]
    assert len(short["t"]) == 60 and short["t"][-1] == plant.t


@pytest.mark.parametrize(
    ("url", "status", "message"),
    [
        ("/api/valve/NOPE", 404, "unknown valve 'NOPE'"),
        (f"/api/valve/{FAULTY}?seconds=abc", 400, "seconds must be a number"),
        (f"/api/valve/{FAULTY}?seconds=-5", 400, "seconds must be a positive"),
        ("/api/events?kind=exploded", 400, "unknown kind 'exploded'"),
        ("/api/events?limit=many", 400, "limit must be an integer"),
        ("/api/events?limit=0", 400, "limit must be between 1 and"),
        ("/api/events?since=200&until=100", 400, "is before since"),
        ("/api/events?since=soon", 400, "since must be a number"),
        ("/api/stream?valve=NOPE", 404, "unknown valve 'NOPE'"),
    ],
)
def test_bad_requests_get_a_clear_error(client, url, status, message):
    r = client.get(url)
    assert r.status_code == status
    assert message in r.json()["error"]


def test_event_log_filters(client, stepped):
    plant, _ = stepped
    every = client.get("/api/events").json()
    assert every["count"] < every["limit"]  # the whole log, for the filters to be checked on
    assert every["kinds"] == list(EVENT_KINDS) and every["valves"] == plant.valves
    times = [e["t"] for e in every["events"]]
    assert times == sorted(times, reverse=True)  # newest first
    raised = {(e["valve"], e["alarm"]) for e in every["events"] if e["kind"] == "raised"}
    assert raised == {(FAULTY, "fault"), (FAULTY, "f7")}
    only = client.get("/api/events", params={"valve": FAULTY, "alarm": "f7"}).json()["events"]
    assert only and all(e["valve"] == FAULTY and e["alarm"] == "f7" for e in only)
    assert client.get("/api/events", params={"valve": "V001"}).json()["events"] == []
    kind = client.get("/api/events", params={"kind": "raised"}).json()
    assert kind["count"] == 2 and all(e["kind"] == "raised" for e in kind["events"])
    t_fault = next(e["t"] for e in kind["events"] if e["alarm"] == "fault")
    t_f7 = next(e["t"] for e in kind["events"] if e["alarm"] == "f7")
    assert t_fault <= t_f7  # isolation may come with the detection, never before it
    # a time window keeps exactly the events of the full log inside it, bounds included
    window = client.get("/api/events", params={"since": t_fault, "until": t_fault}).json()
    assert window["events"] == [e for e in every["events"] if e["t"] == t_fault]
    assert "fault" in [e["alarm"] for e in window["events"] if e["kind"] == "raised"]
    later = client.get("/api/events", params={"since": t_fault + 0.5}).json()["events"]
    assert later == [e for e in every["events"] if e["t"] >= t_fault + 0.5]
    raised_later = {(e["valve"], e["alarm"]) for e in later if e["kind"] == "raised"}
    assert (FAULTY, "fault") not in raised_later
    one = client.get("/api/events", params={"limit": 1}).json()
    assert one["count"] == 1 and one["events"][0] == every["events"][0]


def test_healthz_reports_ok_then_a_stall(tmp_path):
    plant, source = demo_plant(small_bank(), 2, duration_s=300.0, faulty_share=0.0,
                               events=tmp_path / "e.sqlite")  # fmt: skip
    source.simulate()
    with plant:
        http = TestClient(create_app(plant, sample_period_s=0.01))
        r = http.get("/healthz")  # before the first cycle: starting, not stalled
        assert r.status_code == 200
        assert r.json() == {"status": "ok", "cycle": 0, "t": None, "valves": 2}
        _step(plant, source, 3)
        r = http.get("/healthz")
        assert r.status_code == 200
        assert r.json() == {"status": "ok", "cycle": 3, "t": plant.t, "valves": 2}
        # 10 periods of 0.01 s is below the 1 s floor: stalled once no cycle came for 1 s
        deadline = time.monotonic() + 5.0
        while (r := http.get("/healthz")).status_code == 200 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert r.status_code == 503
        body = r.json()
        assert body["status"] == "stalled" and body["cycle"] == 3
        assert "no cycle for" in body["reason"] and "10 sample periods" in body["reason"]
        _step(plant, source, 1)
        assert http.get("/healthz").status_code == 200


def test_metrics_are_prometheus_text_with_the_plant_metrics(client):
    r = client.get("/metrics")
    assert r.status_code == 200
    assert (
        r.headers["content-type"].startswith("text/plain")
        and "version=" in r.headers["content-type"]
    )
    for name in METRICS:
        assert f"# TYPE {name.removesuffix('_total')}" in r.text, name
    assert "nnfdi_valves_monitored 3.0" in r.text
    assert f"nnfdi_cycle_seconds_count {float(STEPS)}" in r.text
    assert "nnfdi_alarms_active 2.0" in r.text


# ---------------------------------------------------------------- alarm actions


def test_acknowledge_by_post_changes_the_alarm_in_the_store(fresh):
    plant, _ = fresh
    http = TestClient(create_app(plant))
    url = f"/api/valve/{FAULTY}/alarms/fault/acknowledge"
    r = http.post(url, json={"user": "ana", "comment": "valve team called"})
    assert r.status_code == 200
    body = r.json()
    assert [(e["kind"], e["state_from"], e["state_to"]) for e in body["events"]] == [
        ("acknowledged", "UNACKNOWLEDGED", "ACKNOWLEDGED")
    ]
    assert {a["alarm"]: a["state"] for a in body["alarms"]} == {
        "fault": "ACKNOWLEDGED",
        "f7": "UNACKNOWLEDGED",
    }
    with EventStore(plant.events_path, read_only=True) as store:
        acks = store.acknowledgements()
        events = store.events(valve=FAULTY, alarm="fault", kind="acknowledged")
    assert [(a["valve"], a["alarm"], a["user"], a["comment"], a["t"]) for a in acks] == [
        (FAULTY, "fault", "ana", "valve team called", plant.t)
    ]
    assert [str(e.state_to) for e in events] == ["ACKNOWLEDGED"]
    view = http.get("/api/overview").json()["valves"][0]
    assert view["valve"] == FAULTY and view["unacknowledged"] == 1
    # again: nothing left to acknowledge, nothing stored; without a body
    again = http.post(url)
    assert again.status_code == 200 and again.json()["events"] == []
    with EventStore(plant.events_path, read_only=True) as store:
        assert len(store.acknowledgements()) == 1


def test_rearm_by_post_restarts_the_decision(fresh):
    plant, source = fresh
    http = TestClient(create_app(plant))
    first = plant.sessions[FAULTY].monitor.diagnosis.detection_time
    r = http.post(f"/api/valve/{FAULTY}/rearm", json={"user": "ana", "comment": "checked"})
    assert r.status_code == 200
    assert [(e["alarm"], e["kind"], e["user"]) for e in r.json()["events"]] == [
        ("diagnosis", "rearmed", "ana")
    ]
    at = plant.t
    assert not plant.sessions[FAULTY].monitor.diagnosis.detected
    _step(plant, source, 60)  # f7 goes on: detected again, after the re-arm
    again = plant.sessions[FAULTY].monitor.diagnosis
    assert again.detected and again.detection_time > at > first
    stored = http.get("/api/events", params={"kind": "rearmed"}).json()["events"]
    assert [(e["valve"], e["comment"]) for e in stored] == [(FAULTY, "checked")]
    assert http.post("/api/valve/nope/rearm").status_code == 404
    assert http.post(f"/api/valve/{FAULTY}/rearm", json={"user": 5}).status_code == 400


def test_shelve_and_unshelve_by_post(fresh):
    plant, source = fresh
    http = TestClient(create_app(plant))
    base = f"/api/valve/{FAULTY}/alarms/f7"
    r = http.post(f"{base}/shelve", json={"duration_s": 600, "user": "ana", "reason": "repair"})
    assert r.status_code == 200
    f7 = {a["alarm"]: a for a in r.json()["alarms"]}["f7"]
    assert f7["state"] == "SHELVED" and f7["until_t"] == plant.t + 600
    _step(plant, source, 5)  # still shelved while the fault goes on
    assert {a["alarm"]: a["state"] for a in plant.alarms(FAULTY)}["f7"] == "SHELVED"
    r = http.post(f"{base}/unshelve", json={"user": "ana"})
    assert r.status_code == 200
    assert [e["kind"] for e in r.json()["events"]] == ["unshelved"]
    f7 = {a["alarm"]: a for a in r.json()["alarms"]}["f7"]
    assert f7["state"] == "UNACKNOWLEDGED" and f7["active"]  # the fault is still there
    with EventStore(plant.events_path, read_only=True) as store:
        rows = [(s["alarm"], s["action"], s["user"], s["reason"]) for s in store.shelving()]
    assert rows == [("f7", "shelved", "ana", "repair"), ("f7", "unshelved", "ana", None)]
    # shelved without an end, then unshelved by hand
    r = http.post(f"{base}/shelve", json={})
    assert {a["alarm"]: a for a in r.json()["alarms"]}["f7"]["until_t"] is None


BAD_ACTIONS = [
    ("NOPE/alarms/fault/acknowledge", {}, 404, "unknown valve 'NOPE'"),
    (f"{FAULTY}/alarms/f99/acknowledge", {}, 409, "no alarm 'f99'"),
    (f"{FAULTY}/alarms/data-quality/shelve", {}, 409, "no alarm 'data-quality'"),
    (f"{FAULTY}/alarms/fault/acknowledge", "{not json", 400, "not valid JSON"),
    (f"{FAULTY}/alarms/fault/acknowledge", "[1, 2]", 400, "must be a JSON object"),
    (f"{FAULTY}/alarms/fault/acknowledge", {"usr": "x"}, 400, "unknown fields ['usr']"),
    (f"{FAULTY}/alarms/fault/acknowledge", {"user": 5}, 400, "user must be str"),
    (f"{FAULTY}/alarms/f7/shelve", {"duration_s": -1}, 400, "duration_s must be a positive"),
    (f"{FAULTY}/alarms/f7/shelve", {"duration_s": "1h"}, 400, "duration_s must be int"),
    (f"{FAULTY}/alarms/f7/shelve", {"duration_s": True}, 400, "duration_s must be int"),
]


def test_bad_alarm_actions_are_refused_and_change_nothing(fresh):
    plant, _ = fresh
    http = TestClient(create_app(plant))
    for path, body, status, message in BAD_ACTIONS:
        if isinstance(body, str):
            r = http.post(f"/api/valve/{path}", content=body,
                          headers={"content-type": "application/json"})  # fmt: skip
        else:
            r = http.post(f"/api/valve/{path}", json=body)
        assert r.status_code == status, (path, body)
        assert message in r.json()["error"], (path, body)
    assert {a["state"] for a in plant.alarms(FAULTY)} == {"UNACKNOWLEDGED"}
    with EventStore(plant.events_path, read_only=True) as store:
        assert store.acknowledgements() == [] and store.shelving() == []


def test_alarm_actions_accept_only_post(client):
    assert client.get(f"/api/valve/{FAULTY}/alarms/fault/acknowledge").status_code == 405


# ---------------------------------------------------------------- demo


def test_demo_inject_puts_a_fault_into_a_simulated_valve(fresh):
    plant, source = fresh
    http = TestClient(create_app(plant))
    r = http.post("/api/demo/inject", json={"valve": "V003", "fault": "f1", "strength": 0.6})
    assert r.status_code == 200
    injected = r.json()["injected"]
    assert injected["valve"] == "V003" and injected["fault"] == "f1"
    assert injected["onset_s"] == plant.t + 1.0
    _step(plant, source, 30)
    v3 = {v["valve"]: v for v in http.get("/api/overview").json()["valves"]}["V003"]
    assert v3["state"] in ("fault suspected", "fault isolated")
    for body, status, message in (
        ({"valve": "V003", "fault": "f19", "strength": 0.5}, 400, "not one of the demo's faults"),
        ({"valve": "V003", "fault": "f1", "strength": 2.0}, 400, "strength must be in (0, 1]"),
        ({"valve": "V003", "fault": "f1"}, 400, "strength is required"),
        ({"valve": "NOPE", "fault": "f1", "strength": 0.5}, 404, "unknown valve 'NOPE'"),
    ):
        r = http.post("/api/demo/inject", json=body)
        assert r.status_code == status and message in r.json()["error"], body


def test_no_demo_route_without_a_demo(stepped):
    http = TestClient(create_app(stepped[0], demo=False))
    r = http.post("/api/demo/inject", json={"valve": "V003", "fault": "f1", "strength": 0.5})
    assert r.status_code == 404
    assert http.get("/api/overview").json()["demo"] is False


# ---------------------------------------------------------------- server-sent events


@contextlib.contextmanager
def serving(app):
    """``app`` served by a real uvicorn on a free port of 127.0.0.1, in a thread; its URL."""
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=0, log_level="warning",
                                           lifespan="off"))  # fmt: skip
    loop = {}

    async def main():
        loop["loop"] = asyncio.get_running_loop()
        await server.serve()

    thread = threading.Thread(target=asyncio.run, args=(main(),), daemon=True)
    thread.start()
    deadline = time.monotonic() + 10.0
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.01)
    port = server.servers[0].sockets[0].getsockname()[1]
    try:
        yield f"http://127.0.0.1:{port}", loop["loop"]
    finally:
        asyncio.run_coroutine_threadsafe(app.state.close_streams(), loop["loop"]).result(5)
        server.should_exit = True
        thread.join(10.0)
        assert not thread.is_alive(), "uvicorn did not stop"


def _events(response):
    """(event name, data or None for a comment) of a text/event-stream, as they come."""
    name, data = None, []
    for line in response.iter_lines():
        if line.startswith(":"):
            yield "comment", line[1:].strip()
        elif line.startswith("event:"):
            name = line[6:].strip()
        elif line.startswith("data:"):
            data.append(line[5:].strip())
        elif line == "" and data:
            yield name, _strict_json("\n".join(data))
            name, data = None, []


def test_stream_sends_the_overview_after_cycles(fresh):
    plant, source = fresh
    app = create_app(plant, stream_interval_s=0.05)
    with serving(app) as (url, _), httpx.Client(timeout=10.0) as http:
        with http.stream("GET", f"{url}/api/stream") as r:
            assert r.status_code == 200
            assert r.headers["content-type"].startswith("text/event-stream")
            events = _events(r)
            name, first = next(events)  # the state at once
            assert name == "overview" and first["cycle"] == plant.cycle
            assert [v["valve"] for v in first["valves"]][0] == FAULTY
            _step(plant, source, 3)
            name, second = next(events)
            assert name == "overview" and first["cycle"] < second["cycle"] <= plant.cycle
            assert second["t"] > first["t"]
        assert _wait(lambda: app.state.streams_open() == 0)  # unsubscribed on disconnect


def test_stream_of_a_valve_sends_its_new_samples(fresh):
    plant, source = fresh
    app = create_app(plant, stream_interval_s=0.05)
    with serving(app) as (url, _), httpx.Client(timeout=10.0) as http:
        with http.stream("GET", f"{url}/api/stream", params={"valve": FAULTY}) as r:
            events = _events(r)
            name, first = next(events)
            assert name == "valve" and first["valve"] == FAULTY
            assert first["state"] == "fault isolated" and first["history"]["t"] == [plant.t]
            seen = first["history"]["t"]
            _step(plant, source, 4)
            t_end = plant.t
            while seen[-1] < t_end:
                name, data = next(events)
                assert name == "valve" and data["alarms"] and data["thresholds"]
                new = data["history"]["t"]
                assert new and new[0] > seen[-1]  # only the samples since the last event
                for k in ("X", "F", "X_hat", "r_F", "most_probable"):
                    assert len(data["history"][k]) == len(new), k
                seen += new
            assert seen == [seen[0] + k * plant.dt for k in range(5)]


def test_stream_keeps_alive_and_is_closed_for_shutdown(stepped):
    plant, _ = stepped
    app = create_app(plant, keepalive_s=0.2)
    with serving(app) as (url, loop), httpx.Client(timeout=10.0) as http:
        with http.stream("GET", f"{url}/api/stream") as r:
            events = _events(r)
            assert next(events)[0] == "overview"
            start = time.monotonic()
            assert next(events) == ("comment", "keep-alive")  # no cycle: a keep-alive comment
            assert time.monotonic() - start < 2.0
            assert app.state.streams_open() == 1
            asyncio.run_coroutine_threadsafe(app.state.close_streams(), loop).result(5)
            assert list(events) == []  # the server ended the stream
        assert _wait(lambda: app.state.streams_open() == 0)
        r = http.get(f"{url}/api/stream")  # and opens no new one
        assert r.status_code == 503 and "shutting down" in r.json()["error"]


def test_a_stream_still_open_does_not_hold_up_the_shutdown(fresh):
    plant, _ = fresh
    app = create_app(plant)
    http = httpx.Client(timeout=10.0)
    with serving(app) as (url, _):  # its exit closes the streams, then stops uvicorn
        r = http.send(http.build_request("GET", f"{url}/api/stream"), stream=True)
        events = _events(r)
        assert next(events)[0] == "overview"
        assert app.state.streams_open() == 1
    assert list(events) == []  # ended by the server while the client still listened
    r.close()
    http.close()
