"""The live operator page and the HTTP API of the plant's monitoring service.

:func:`create_app` builds a Starlette application over a
:class:`~nnfdi.service.plant.Plant`. Every asset is served by the application
itself (no external CDN): three HTML pages, one script and one style sheet in
``nnfdi/service/static``; the charts are inline SVG drawn by that script.

Pages
-----
``GET /``
    The plant overview: every valve's state, most probable fault, P, CF and
    estimated size, sorted by severity, with a count per state.
``GET /valve/{valve}``
    One valve: the last hour of X and F with the model's estimates, the
    residuals against their thresholds, the candidates' probabilities and CF,
    the size estimate with its interval, and the alarms with Acknowledge,
    Shelve and Unshelve buttons.
``GET /events``
    The event log of the SQLite event store, with filters.

Service
-------
``GET /healthz``
    ``{"status": "ok", "cycle", "t", "valves"}``; 503 with ``status``
    ``"stalled"`` and a ``reason`` when no cycle happened for more than 10
    sample periods after the first.
``GET /metrics``
    Prometheus text metrics of ``plant.metrics.registry``.

JSON API
--------
``GET /api/overview``, ``GET /api/valve/{valve}?seconds=3600``,
``GET /api/events?valve=&kind=&alarm=&since=&until=&limit=``,
``POST /api/valve/{valve}/alarms/{alarm}/acknowledge`` (``{user, comment}``),
``.../shelve`` (``{duration_s, user, reason}``), ``.../unshelve`` (``{user}``),
``POST /api/valve/{valve}/rearm`` (``{user, comment}``: re-arm the decision),
``POST /api/demo/inject`` (``{valve, fault, strength, onset_s, ramp_s}``, demo only),
and ``GET /api/stream``, server-sent events after each cycle: the overview, or
with ``?valve=V`` the valve's state and its samples since the last event.

Errors are JSON ``{"error": message}``: 404 for an unknown valve, 409 for an
alarm action the alarms refuse (:class:`~nnfdi.service.AlarmError`), 400 for a
body or parameter that is not valid.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections import deque
from pathlib import Path

from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from .alarms import EVENT_KINDS, AlarmError

__all__ = ["create_app", "STATIC_DIR", "STALL_PERIODS", "MIN_STALL_S"]

#: Folder of the page's HTML, script and style sheet.
STATIC_DIR = Path(__file__).parent / "static"
#: Sample periods without a cycle after which ``/healthz`` reports the service stalled.
STALL_PERIODS = 10
#: Shortest stall [s] ``/healthz`` reports, whatever the sample period (a fast replay's period
#: of a few milliseconds would otherwise make any pause of the loop a stall).
MIN_STALL_S = 1.0
#: Most events per page an ``/api/events`` request returns.
MAX_EVENTS = 10000


class _BadRequest(Exception):
    """A request body or parameter that is not valid (answered with 400)."""


class _NotFound(Exception):
    """An unknown valve, or a route not served (answered with 404)."""


def _plain(x):
    """JSON-able form of ``x``: numpy scalars and arrays as Python, NaN and inf as None."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if x is None or isinstance(x, str | bool | int):
        return x
    if hasattr(x, "tolist"):  # numpy scalar or array
        return _plain(x.tolist())
    if hasattr(x, "to_dict"):
        return _plain(x.to_dict())
    return str(x)


def _dumps(data) -> bytes:
    try:
        text = json.dumps(data, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError):
        text = json.dumps(_plain(data), allow_nan=False, separators=(",", ":"))
    return text.encode()


class _JSON(Response):
    """A JSON response that writes NaN as null and numpy values as Python ones."""

    media_type = "application/json"

    def render(self, content) -> bytes:
        return _dumps(content)


def _error(status: int, message: str) -> Response:
    return _JSON({"error": message}, status_code=status)


class _EventStream(StreamingResponse):
    """Server-sent events whose generator is always closed when the response ends."""

    async def __call__(self, scope, receive, send):
        try:
            await super().__call__(scope, receive, send)
        finally:
            await self.body_iterator.aclose()


class _Health:
    """Is the plant still stepping? The wall time of its last cycle against its sample period.

    Parameters
    ----------
    plant : Plant
        Read: ``cycle``, ``wall_time`` (epoch seconds of the last cycle) and ``dt``.
    period_s : float or None
        Wall-clock seconds per cycle; None: measured from the cycles seen by the
        requests (the plant's ``dt`` until two were seen).
    """

    def __init__(self, plant, period_s=None):
        self.plant = plant
        self.period_s = None if period_s is None else float(period_s)
        self.seen = deque(maxlen=32)  # (cycle, wall time of that cycle)
        self.own = None  # (cycle, time.time() when first seen), for a plant without wall_time

    def last_wall(self) -> float | None:
        """Epoch seconds of the last cycle, or None before the first."""
        cycle = self.plant.cycle
        if not cycle:
            return None
        wall = getattr(self.plant, "wall_time", None)
        if wall is None:
            if self.own is None or self.own[0] != cycle:
                self.own = (cycle, time.time())
            wall = self.own[1]
        return float(wall)

    def observe(self) -> None:
        """Note the plant's last cycle (for the measured sample period)."""
        wall = self.last_wall()
        if wall is not None and (not self.seen or self.seen[-1][0] != self.plant.cycle):
            self.seen.append((self.plant.cycle, wall))

    def period(self) -> float:
        """Wall-clock seconds per cycle."""
        if self.period_s is not None:
            return self.period_s
        if len(self.seen) >= 2:
            (c0, w0), (c1, w1) = self.seen[0], self.seen[-1]
            if c1 > c0 and w1 > w0:
                return (w1 - w0) / (c1 - c0)
        return float(getattr(self.plant, "dt", 1.0))

    def stall(self) -> str | None:
        """Why the service is stalled, or None when it is not (or has not started)."""
        self.observe()
        wall = self.last_wall()
        if wall is None:
            return None
        period = self.period()
        limit = max(STALL_PERIODS * period, MIN_STALL_S)
        idle = time.time() - wall
        if idle <= limit:
            return None
        return (
            f"no cycle for {idle:.1f} s, more than {STALL_PERIODS} sample periods "
            f"({STALL_PERIODS} x {period:.3g} s, at least {MIN_STALL_S:g} s)"
        )


def _float_param(request, name, default=None, positive=False):
    raw = request.query_params.get(name)
    if raw is None or raw == "":
        return default
    try:
        value = float(raw)
    except ValueError:
        raise _BadRequest(f"{name} must be a number, got {raw!r}") from None
    if not math.isfinite(value) or (positive and value <= 0):
        kind = "a positive finite number" if positive else "a finite number"
        raise _BadRequest(f"{name} must be {kind}, got {raw!r}")
    return value


def _str_param(request, name):
    raw = request.query_params.get(name)
    return None if raw is None or raw == "" else raw


async def _body(request, allowed: dict) -> dict:
    """The request's JSON object, checked against ``allowed`` (name -> accepted types)."""
    raw = await request.body()
    if not raw.strip():
        return {}
    try:
        body = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as e:
        raise _BadRequest(f"the body is not valid JSON ({e})") from None
    if body is None:
        return {}
    if not isinstance(body, dict):
        raise _BadRequest(f"the body must be a JSON object, got {type(body).__name__}")
    unknown = sorted(set(body) - set(allowed))
    if unknown:
        raise _BadRequest(f"unknown fields {unknown}; known: {sorted(allowed)}")
    for name, types in allowed.items():
        value = body.get(name)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, types):
            names = " or ".join(t.__name__ for t in types)
            raise _BadRequest(f"{name} must be {names} or null, got {value!r}")
    return body


def create_app(
    plant,
    *,
    demo=None,
    sample_period_s: float | None = None,
    keepalive_s: float = 15.0,
    stream_interval_s: float = 0.25,
):
    """The Starlette application of the operator page and the HTTP API over ``plant``.

    Parameters
    ----------
    plant : nnfdi.service.plant.Plant
        The monitored plant (its overview, valves, alarms, events, metrics and
        cycle notifications); its methods are called from the event loop.
    demo : object, bool or None, default None
        The demo's simulator, whose ``inject(valve, fault, strength, onset_s=None)``
        ``POST /api/demo/inject`` calls: None takes ``plant.demo`` (no demo
        route when that is None), False serves no demo route, True requires
        ``plant.demo``.
    sample_period_s : float, optional
        Wall-clock seconds per cycle (the plant's ``dt`` over the replay
        speed), for ``/healthz``; None: measured from the cycles seen.
    keepalive_s : float, default 15.0
        Seconds between two keep-alive comments of an idle event stream.
    stream_interval_s : float, default 0.25
        Shortest interval [s] between two events of one stream: faster cycles
        (accelerated time) are coalesced into the latest state.

    Returns
    -------
    starlette.applications.Starlette
        The application. ``app.state.plant`` is the plant;
        ``await app.state.close_streams()`` ends the open event streams and
        refuses new ones (call it in the event loop before shutting the server
        down, which otherwise waits for the streams to end);
        ``app.state.streams_open()`` counts them.

    Raises
    ------
    ValueError
        ``demo=True`` for a plant without ``demo``.
    """
    if demo is None:
        demo = getattr(plant, "demo", None)
    elif demo is True:
        demo = getattr(plant, "demo", None)
        if demo is None:
            raise ValueError("demo=True needs a plant with a demo source (plant.demo is None)")
    elif demo is False:
        demo = None
    keepalive_s = float(keepalive_s)
    stream_interval_s = float(stream_interval_s)
    health = _Health(plant, sample_period_s)
    streams: set[asyncio.Queue] = set()
    closing = asyncio.Event()  # set by close_streams: every stream ends

    def valves() -> list[str]:
        return list(plant.valves)

    def check_valve(valve: str) -> None:
        if valve not in plant.valves:
            raise _NotFound(f"unknown valve {valve!r} ({len(plant.valves)} valves monitored)")

    def overview() -> dict:
        health.observe()
        data = dict(plant.overview())
        data["demo"] = demo is not None
        return data

    def valve_detail(valve: str, seconds: float) -> dict:
        check_valve(valve)
        health.observe()
        data = dict(plant.valve_detail(valve, seconds=seconds))
        data["cycle"] = plant.cycle
        data["t"] = plant.t
        data["demo"] = demo is not None
        return data

    def handle(func):
        async def endpoint(request: Request) -> Response:
            try:
                return await func(request)
            except _NotFound as e:
                return _error(404, str(e))
            except _BadRequest as e:
                return _error(400, str(e))
            except AlarmError as e:
                return _error(409, str(e))

        endpoint.__name__ = func.__name__
        endpoint.__doc__ = func.__doc__
        return endpoint

    # ---- pages

    async def page_overview(request):
        """The plant overview page."""
        return FileResponse(STATIC_DIR / "overview.html")

    async def page_valve(request):
        """One valve's page (404 for an unknown valve)."""
        valve = request.path_params["valve"]
        if valve not in plant.valves:
            return HTMLResponse(_not_found_page(valve), status_code=404)
        return FileResponse(STATIC_DIR / "valve.html")

    async def page_events(request):
        """The event log page."""
        return FileResponse(STATIC_DIR / "events.html")

    # ---- service

    async def healthz(request):
        """Health: 200 while cycles come, 503 once they stopped for 10 sample periods."""
        data = {"status": "ok", "cycle": plant.cycle, "t": plant.t, "valves": len(plant.valves)}
        reason = health.stall()
        if reason is not None:
            data.update(status="stalled", reason=reason)
            return _JSON(data, status_code=503)
        return _JSON(data)

    async def metrics(request):
        """Prometheus text metrics."""
        return Response(generate_latest(plant.metrics.registry), media_type=CONTENT_TYPE_LATEST)

    # ---- API

    @handle
    async def api_overview(request):
        """Every valve's state, by severity."""
        return _JSON(overview())

    @handle
    async def api_valve(request):
        """One valve's state, history and alarms."""
        seconds = _float_param(request, "seconds", 3600.0, positive=True)
        return _JSON(valve_detail(request.path_params["valve"], seconds))

    @handle
    async def api_events(request):
        """Events of the store, newest first, filtered."""
        kind = _str_param(request, "kind")
        if kind is not None and kind not in EVENT_KINDS:
            raise _BadRequest(f"unknown kind {kind!r}; known: {', '.join(EVENT_KINDS)}")
        limit_raw = request.query_params.get("limit") or "500"
        try:
            limit = int(limit_raw)
        except ValueError:
            raise _BadRequest(f"limit must be an integer, got {limit_raw!r}") from None
        if not 1 <= limit <= MAX_EVENTS:
            raise _BadRequest(f"limit must be between 1 and {MAX_EVENTS}, got {limit}")
        since = _float_param(request, "since")
        until = _float_param(request, "until")
        if since is not None and until is not None and until < since:
            raise _BadRequest(f"until={until} is before since={since}")
        filters = {
            "valve": _str_param(request, "valve"),
            "kind": kind,
            "alarm": _str_param(request, "alarm"),
            "since": since,
            "until": until,
        }
        events = plant.events(**filters, limit=limit)
        return _JSON(
            {"events": events, "count": len(events), "limit": limit, "filters": filters,
             "kinds": list(EVENT_KINDS), "valves": valves(), "t": plant.t}
        )  # fmt: skip

    def action(name, allowed, call):
        @handle
        async def endpoint(request):
            valve = request.path_params["valve"]
            alarm = request.path_params["alarm"]
            check_valve(valve)
            body = await _body(request, allowed)
            events = call(valve, alarm, body)
            return _JSON(
                {"valve": valve, "alarm": alarm, "events": [_event(e) for e in events],
                 "alarms": plant.alarms(valve), "cycle": plant.cycle, "t": plant.t}
            )  # fmt: skip

        endpoint.__name__ = f"api_{name}"
        return endpoint

    def shelve(valve, alarm, body):
        duration = body.get("duration_s")
        if duration is not None and (not math.isfinite(duration) or duration <= 0):
            raise _BadRequest(f"duration_s must be a positive number or null, got {duration!r}")
        return plant.shelve(
            valve, alarm, duration_s=duration, user=body.get("user"), reason=body.get("reason")
        )

    text = (str,)
    api_acknowledge = action(
        "acknowledge",
        {"user": text, "comment": text},
        lambda v, a, b: plant.acknowledge(v, a, user=b.get("user"), comment=b.get("comment")),
    )
    api_shelve = action(
        "shelve", {"duration_s": (int, float), "user": text, "reason": text}, shelve
    )
    api_unshelve = action(
        "unshelve", {"user": text}, lambda v, a, b: plant.unshelve(v, a, user=b.get("user"))
    )

    @handle
    async def api_rearm(request):
        """Re-arm a valve's decision (the latched detection clears)."""
        valve = request.path_params["valve"]
        check_valve(valve)
        body = await _body(request, {"user": text, "comment": text})
        events = plant.rearm(valve, user=body.get("user"), comment=body.get("comment"))
        return _JSON(
            {"valve": valve, "events": [_event(e) for e in events],
             "alarms": plant.alarms(valve), "cycle": plant.cycle, "t": plant.t}
        )  # fmt: skip

    @handle
    async def api_inject(request):
        """Inject a fault into a simulated valve of the demo."""
        number = (int, float)
        body = await _body(
            request,
            {"valve": text, "fault": text, "strength": number, "onset_s": number,
             "ramp_s": number},
        )  # fmt: skip
        for name in ("valve", "fault", "strength"):
            if body.get(name) is None:
                raise _BadRequest(f"{name} is required")
        check_valve(body["valve"])
        options = {k: body[k] for k in ("onset_s", "ramp_s") if body.get(k) is not None}
        try:
            injected = demo.inject(body["valve"], body["fault"], body["strength"], **options)
        except KeyError as e:
            raise _NotFound(str(e.args[0]) if e.args else "unknown valve") from None
        except ValueError as e:
            raise _BadRequest(str(e)) from None
        return _JSON({"injected": injected if isinstance(injected, dict) else body, "t": plant.t})

    @handle
    async def api_stream(request):
        """Server-sent events after each cycle."""
        valve = _str_param(request, "valve")
        if valve is not None:
            check_valve(valve)
        if closing.is_set():
            return _error(503, "the service is shutting down")
        queue = plant.subscribe()
        streams.add(queue)

        async def events():
            last_t = None
            last_sent = -math.inf
            try:
                while True:
                    if valve is None:
                        payload = overview()
                    else:
                        since = plant.t if last_t is None else last_t
                        seconds = 1.0 if since is None else plant.t - since
                        payload = valve_detail(valve, seconds + 1.0)
                        hist = payload["history"]
                        keep = [i for i, t in enumerate(hist["t"]) if last_t is None or t > last_t]
                        payload["history"] = _subset(hist, keep)
                        if keep:
                            last_t = hist["t"][keep[-1]]
                        elif last_t is None:
                            last_t = plant.t
                    last_sent = time.monotonic()
                    yield b"event: " + (b"overview" if valve is None else b"valve") + b"\n"
                    yield b"data: " + _dumps(payload) + b"\n\n"
                    while True:
                        try:
                            item = await asyncio.wait_for(queue.get(), keepalive_s)
                        except TimeoutError:
                            yield b": keep-alive\n\n"
                            continue
                        break
                    if item is None or closing.is_set():
                        return
                    wait = stream_interval_s - (time.monotonic() - last_sent)
                    if wait > 0:
                        await asyncio.sleep(wait)
                    while not queue.empty():
                        queue.get_nowait()  # the cycles since: only the latest state is sent
                    if closing.is_set():
                        return
            finally:
                streams.discard(queue)
                with contextlib.suppress(KeyError, ValueError):
                    plant.unsubscribe(queue)

        return _EventStream(
            events(),
            media_type="text/event-stream",
            headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
        )

    async def close_streams():
        closing.set()
        for queue in list(streams):  # wake every stream up (the plant's queues are bounded)
            if queue.full():
                queue.get_nowait()
            queue.put_nowait(None)

    alarm_path = "/api/valve/{valve}/alarms/{alarm}"
    routes = [
        Route("/", page_overview),
        Route("/valve/{valve}", page_valve),
        Route("/events", page_events),
        Route("/healthz", healthz),
        Route("/metrics", metrics),
        Route("/api/overview", api_overview),
        Route("/api/valve/{valve}", api_valve),
        Route("/api/events", api_events),
        Route("/api/stream", api_stream),
        Route(alarm_path + "/acknowledge", api_acknowledge, methods=["POST"]),
        Route(alarm_path + "/shelve", api_shelve, methods=["POST"]),
        Route(alarm_path + "/unshelve", api_unshelve, methods=["POST"]),
        Route("/api/valve/{valve}/rearm", api_rearm, methods=["POST"]),
    ]
    if demo is not None:
        routes.append(Route("/api/demo/inject", api_inject, methods=["POST"]))
    routes.append(Mount("/static", StaticFiles(directory=STATIC_DIR), name="static"))
    app = Starlette(routes=routes)
    app.state.plant = plant
    app.state.close_streams = close_streams
    app.state.streams_open = lambda: len(streams)
    return app


def _event(e):
    return e.to_dict() if hasattr(e, "to_dict") else e


def _subset(history: dict, keep: list[int]) -> dict:
    """The entries ``keep`` of every list of a valve's history (and of its probabilities)."""
    out = {}
    for key, values in history.items():
        if isinstance(values, dict):
            out[key] = _subset(values, keep)
        else:
            out[key] = [values[i] for i in keep]
    return out


def _not_found_page(valve: str) -> str:
    import html

    name = html.escape(valve)
    return (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        '<title>Unknown valve</title><link rel="stylesheet" href="/static/app.css"></head>'
        '<body><main class="page"><section class="panel notice" data-testid="not-found">'
        f"<h1>Unknown valve {name}</h1><p>This plant monitors no valve of that name.</p>"
        '<p><a href="/">Back to the plant overview</a></p></section></main></body></html>'
    )
