"""OPC UA for the plant service: a signal source, and a server of simulated valves.

:class:`OpcUaSource` is the :class:`~nnfdi.service.sources.SignalSource` that
reads a plant's valves over OPC UA (asyncua): one subscription to the node ids
of every valve's signals, a data-change handler that keeps the latest value of
each (valve, signal) with its arrival time, and a background task that
connects, watches the connection and reconnects with exponential backoff.
``read(t)`` returns the values that are fresh; anything else is NaN, which the
decision block's data-quality stage turns into the quality state
"invalid"/"absent", never into a fault. A disconnected server therefore makes
every value of its valves NaN: the data are missing, the valves are not faulty.

:class:`ValveServer` is a real asyncua server that publishes valves, one
Double variable per signal with the string node id ``ns=<idx>;s=<valve>.<signal>``.
It serves the tests, the demo command ``nnfdi opcua-server --demo N``
(:func:`run_demo_server`) and anyone who wants to try the OPC UA path without
a plant.

Logging
-------
asyncua logs every step of a session at INFO and a lost connection with a
traceback at ERROR, although :class:`OpcUaSource` reports both in its
:meth:`~OpcUaSource.status`. When a source or a server is created,
:func:`quiet_asyncua_logging` therefore sets the ``"asyncua"`` logger to
WARNING if the application has not set its level (it is left alone
otherwise), silences a few warnings that only restate what the source does on
purpose (no certificate policies on the localhost server, closing a session
whose connection is already gone), and drops the tracebacks of expected connection
losses (``ConnectionError``/``OSError``/timeouts) from asyncua's client
loggers. No other logger, and no handler of the application, is touched. An
application that wants asyncua's full output sets the level of ``"asyncua"``
to DEBUG (before or after creating a source): then nothing is filtered.

Example::

    server = ValveServer(["V1", "V2"], ["CV", "P1", "P2", "T1", "X", "F"])
    await server.start()
    source = OpcUaSource("opc", [ValveConfig("V1", signals=server.node_ids("V1")), ...],
                         columns=server.columns, url=server.url)
    await source.start()
    await server.publish(values)      # shape (2, 6)
    source.read(t)                    # the same values once they have arrived
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import random
import socket
import time
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .sources import SourceError

__all__ = [
    "DEFAULT_NAMESPACE",
    "DEMO_FAULTS",
    "Backoff",
    "DemoValve",
    "OpcUaSource",
    "ValveServer",
    "demo_config_toml",
    "demo_plan",
    "free_port",
    "quiet_asyncua_logging",
    "run_demo_server",
    "serve_demo",
    "serve_records",
    "simulate_demo",
]

DEFAULT_NAMESPACE = "urn:nnfdi:valves"
DEMO_FAULTS = ("f1", "f7", "f16", "f17", "f18", "f19")
"""Faults the demo injects by default (all allowed in DAMADICS' abrupt-big mode)."""

_CONNECTION_LOSS = (ConnectionError, OSError, asyncio.TimeoutError, TimeoutError)
_QUIET_WARNINGS = (
    "No signing policy available",
    "No encrypting policy available",
    "Requested session timeout",
    "close_session was called but connection is closed",
    "close_session but connection wasn't established",
    "disconnect_socket was called but transport is None",
)


# ---------------------------------------------------------------------------------------
# logging


class _ExpectedLossFilter(logging.Filter):
    """Drop asyncua records that only repeat a connection loss the source reports itself."""

    def filter(self, record: logging.LogRecord) -> bool:
        if logging.getLogger("asyncua").getEffectiveLevel() <= logging.DEBUG:
            return True  # the application asked for everything
        if record.exc_info and isinstance(record.exc_info[1], _CONNECTION_LOSS):
            return False
        if record.levelno <= logging.WARNING:
            message = str(record.msg)
            if message.startswith(_QUIET_WARNINGS):
                return False
        return True


_FILTERED_LOGGERS = (
    "asyncua.client.client",
    "asyncua.client.ua_client",
    "asyncua.client.ua_client.UaClient",
    "asyncua.client.ua_client.UASocketProtocol",
    "asyncua.client.ua_session",
    "asyncua.client.ua_session.UaSession",
    "asyncua.server.server",
)
_FILTER = _ExpectedLossFilter()


def quiet_asyncua_logging() -> None:
    """Quieten asyncua's loggers (only theirs), as the module docstring explains.

    Sets ``logging.getLogger("asyncua")`` to WARNING when its level is unset
    (NOTSET) and adds, once, a filter to asyncua's client and server loggers
    that drops the tracebacks of expected connection losses and a few
    warnings that restate deliberate choices (no certificate policies on the
    localhost server, closing a session whose connection is already gone),
    unless ``"asyncua"`` is at DEBUG. Idempotent.
    """
    root = logging.getLogger("asyncua")
    if root.level == logging.NOTSET:
        root.setLevel(logging.WARNING)
    for name in _FILTERED_LOGGERS:
        logger = logging.getLogger(name)
        if _FILTER not in logger.filters:
            logger.addFilter(_FILTER)


# ---------------------------------------------------------------------------------------
# backoff


class Backoff:
    """Exponential backoff with a little jitter: the delays between reconnection attempts.

    Parameters
    ----------
    initial_s : float
        First delay [s] (> 0).
    maximum_s : float
        Cap of the delays [s] (>= ``initial_s``).
    rng : random.Random
        Source of the jitter (seed it for reproducible delays).
    jitter : float
        Relative jitter in [0, 1): each delay is the nominal one (initial,
        doubling, capped) times a factor in ``[1 - jitter, 1]``, so a delay
        never exceeds the cap.
    """

    def __init__(self, initial_s: float, maximum_s: float, rng: random.Random, jitter: float = 0.1):
        if not (math.isfinite(initial_s) and initial_s > 0):
            raise ValueError(f"backoff_initial_s must be positive, got {initial_s!r}")
        if not (math.isfinite(maximum_s) and maximum_s >= initial_s):
            raise ValueError(
                f"backoff_max_s must be >= backoff_initial_s ({initial_s:g}), got {maximum_s!r}"
            )
        if not 0.0 <= jitter < 1.0:
            raise ValueError(f"jitter must be in [0, 1), got {jitter!r}")
        self.initial_s = float(initial_s)
        self.maximum_s = float(maximum_s)
        self.jitter = float(jitter)
        self._rng = rng
        self._nominal = self.initial_s

    def next(self) -> float:
        """The next delay [s]; the following nominal delay doubles, up to the cap."""
        delay = self._nominal * (1.0 - self.jitter * self._rng.random())
        self._nominal = min(self._nominal * 2.0, self.maximum_s)
        return delay

    def reset(self) -> None:
        """Start again from the initial delay (after a successful connection)."""
        self._nominal = self.initial_s


# ---------------------------------------------------------------------------------------
# the source


@dataclass
class _Valve:
    """The parts of a ValveConfig the source uses."""

    name: str
    signals: dict[str, str] = field(default_factory=dict)


def _valve_entries(valves) -> list[_Valve]:
    """Valves as (name, signals): ValveConfig-like objects, or a mapping name -> signals."""
    if isinstance(valves, Mapping):
        return [_Valve(str(k), dict(v)) for k, v in valves.items()]
    out = []
    for v in valves:
        name = getattr(v, "name", None)
        signals = getattr(v, "signals", None)
        if name is None or signals is None:
            raise SourceError(
                f"expected valves with .name and .signals (ValveConfig), got {type(v).__name__}"
            )
        out.append(_Valve(str(name), dict(signals)))
    return out


class _Handler:
    """asyncua subscription handler: forwards data changes to the source."""

    def __init__(self, source: OpcUaSource, generation: int):
        self._source = source
        self._generation = generation

    def datachange_notification(self, node, val, data) -> None:
        self._source._on_data_change(self._generation, node, val, data)

    def status_change_notification(self, status) -> None:
        self._source._on_status_change(self._generation, status)


class OpcUaSource:
    """Signals of valves read over OPC UA, with reconnection and stale-value detection.

    Parameters
    ----------
    name : str
        Name of the source (in status, metrics and errors).
    valves : sequence of ValveConfig, or mapping valve -> {column: node id}
        The valves this source feeds, in order; each valve's ``signals`` maps
        every column of ``columns`` to a node id string (``"ns=2;s=V1.X"``,
        ``"ns=3;i=1042"``, ...).
    columns : sequence of str
        Signal columns of a sample, in order (``Plant.signal_columns``:
        CV, P1, P2, T1, X, F, ...).
    url : str
        Endpoint of the server, ``opc.tcp://host:port[/path]``.
    stale_after_s : float
        A value older than this [s, wall time] reads as NaN (see Notes).
    backoff_initial_s, backoff_max_s : float
        First and largest delay between reconnection attempts [s]; the delay
        doubles after each failed attempt, with up to 10 % jitter downwards.
    subscription_period_ms : float
        Publishing interval of the subscription (and sampling interval of its
        monitored items) [ms].
    node_template : str, optional
        Node id of a signal a valve's ``signals`` does not name, formatted
        with ``valve`` and ``signal``: ``"ns=2;s={valve}.{signal}"`` is the
        layout of :class:`ValveServer` and of the demo server. Without it,
        every valve must name every signal.
    refresh_on_keepalive : bool
        See Notes. Default True.
    timeout_s : float
        Timeout of a request to the server and of a connection attempt [s].
    watchdog_s : float
        Period of the connection check (a read of the server's
        ServerStatus/CurrentTime node) [s].
    seed : int, optional
        Seed of the backoff jitter; default: derived from ``name`` and ``url``
        (reproducible, yet different for different sources).

    Notes
    -----
    ``read(t)`` gives NaN for a value that never came, whose OPC UA status
    code is not Good, that is older than ``stale_after_s``, or for every value
    while the source is disconnected. A data-change subscription only sends a
    value when it changes; with ``refresh_on_keepalive`` a publish response of
    the subscription (data of any node, or the keep-alive the server sends
    when nothing changed for ``min(1 s, stale_after_s / 3)``, or for one
    publishing interval if that is longer) also confirms that the
    values that did not change are still current, so a constant signal
    (a controller in manual) does not turn into missing data. With
    ``refresh_on_keepalive=False`` a value is fresh only for
    ``stale_after_s`` after its own last change.

    The time ``t`` given to :meth:`read` is not used: OPC UA data are the
    current values of the plant (``realtime`` is True).

    The background task started by :meth:`start` connects, subscribes, checks
    the connection every ``watchdog_s`` and, on a loss or a failed attempt,
    waits for the backoff delay and tries again, for ever, until
    :meth:`stop`. A node id the server does not know is reported in
    ``status()["last_error"]`` and ``status()["missing_nodes"]``; the other
    values are read as usual.
    """

    realtime = True

    def __init__(
        self,
        name: str,
        valves,
        columns: Sequence[str],
        url: str,
        stale_after_s: float = 3.0,
        backoff_initial_s: float = 0.5,
        backoff_max_s: float = 30.0,
        subscription_period_ms: float = 200,
        *,
        node_template: str | None = None,
        refresh_on_keepalive: bool = True,
        timeout_s: float = 4.0,
        watchdog_s: float = 1.0,
        seed: int | None = None,
    ):
        from asyncua import ua

        self.name = str(name)
        self.url = str(url)
        if not self.url.startswith("opc.tcp://"):
            raise SourceError(
                f"OPC UA source {self.name!r}: url must start with opc.tcp://, got {url!r}"
            )
        self.columns = [str(c) for c in columns]
        if not self.columns:
            raise SourceError(f"OPC UA source {self.name!r}: no signal columns")
        entries = _valve_entries(valves)
        if not entries:
            raise SourceError(f"OPC UA source {self.name!r}: no valves")
        self.valves = [v.name for v in entries]
        if len(set(self.valves)) != len(self.valves):
            raise SourceError(f"OPC UA source {self.name!r}: duplicate valve names")
        for label, value in (
            ("stale_after_s", stale_after_s),
            ("subscription_period_ms", subscription_period_ms),
            ("timeout_s", timeout_s),
            ("watchdog_s", watchdog_s),
        ):
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise SourceError(
                    f"OPC UA source {self.name!r}: {label} must be positive, got {value!r}"
                )
        if subscription_period_ms / 1000.0 > stale_after_s / 2.0:
            raise SourceError(
                f"OPC UA source {self.name!r}: subscription_period_ms ({subscription_period_ms:g}) "
                f"must be at most half of stale_after_s ({stale_after_s:g} s), or every value "
                "would go stale between two publications"
            )
        self.stale_after_s = float(stale_after_s)
        self.subscription_period_ms = float(subscription_period_ms)
        self.refresh_on_keepalive = bool(refresh_on_keepalive)
        self.timeout_s = float(timeout_s)
        self.watchdog_s = float(watchdog_s)
        if seed is None:
            seed = zlib.crc32(f"{self.name}|{self.url}".encode())
        try:
            self._backoff = Backoff(backoff_initial_s, backoff_max_s, random.Random(seed))
        except ValueError as exc:
            raise SourceError(f"OPC UA source {self.name!r}: {exc}") from None

        # node id -> list of (valve index, column index); a node may feed several cells.
        self._node_ids: dict[Any, list[tuple[int, int]]] = {}
        self._node_text: dict[Any, str] = {}
        self._cell_text: dict[tuple[str, str], str] = {}
        for i, valve in enumerate(entries):
            for j, column in enumerate(self.columns):
                text = valve.signals.get(column)
                if (text is None or str(text).strip() == "") and node_template:
                    try:
                        text = str(node_template).format(valve=valve.name, signal=column)
                    except (KeyError, IndexError, ValueError) as exc:
                        raise SourceError(
                            f"OPC UA source {self.name!r}: node_template {node_template!r} "
                            f"cannot be formatted (use {{valve}} and {{signal}}): {exc!r}"
                        ) from None
                if text is None or str(text).strip() == "":
                    raise SourceError(
                        f"OPC UA source {self.name!r}: valve {valve.name!r} has no node id "
                        f"for signal {column!r} (give signals.{column} or the source's "
                        f'node_template, e.g. "ns=2;s={{valve}}.{{signal}}")'
                    )
                text = str(text).strip()
                try:
                    node_id = ua.NodeId.from_string(text)
                except Exception as exc:
                    raise SourceError(
                        f"OPC UA source {self.name!r}: valve {valve.name!r}, signal {column!r}: "
                        f"bad node id {text!r} ({exc})"
                    ) from None
                self._node_ids.setdefault(node_id, []).append((i, j))
                self._node_text[node_id] = text
                self._cell_text[valve.name, column] = text

        shape = (len(self.valves), len(self.columns))
        self._values = np.full(shape, np.nan)
        self._arrival = np.full(shape, -np.inf)  # time.monotonic() of the last notification
        self._good = np.zeros(shape, dtype=bool)
        self._connected = False
        self._connected_since: float | None = None
        self._connections = 0
        self._disconnects = 0
        self._attempts = 0
        self._values_received = 0
        self._last_error: str | None = None
        self._missing: list[dict] = []
        self._next_retry_at: float | None = None
        self._generation = 0
        self._client = None
        self._subscription = None
        self._task: asyncio.Task | None = None
        self._stopping = False
        quiet_asyncua_logging()

    def node_id(self, valve: str, column: str) -> str:
        """The node id string the source reads a valve's signal from."""
        try:
            return self._cell_text[valve, column]
        except KeyError:
            raise KeyError(f"OPC UA source {self.name!r} reads no {valve!r}.{column!r}") from None

    # -- the SignalSource protocol -------------------------------------------------------

    @property
    def exhausted(self) -> bool:
        """Always False: a plant's server has no end of data."""
        return False

    async def start(self) -> None:
        """Start the background connection task and return at once (the server may be down)."""
        if self._task is not None and not self._task.done():
            return
        self._stopping = False
        self._task = asyncio.create_task(self._run(), name=f"nnfdi-opcua-{self.name}")

    async def stop(self) -> None:
        """Stop the background task and close the connection; values read as NaN afterwards."""
        self._stopping = True
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        await self._teardown()
        self._set_disconnected()

    def read(self, t: float | None = None) -> np.ndarray:
        """Current values, shape (n_valves, n_columns); NaN where no fresh Good value exists.

        Parameters
        ----------
        t : float, optional
            Time of the sample; not used (the values are the plant's current ones).

        Returns
        -------
        ndarray of float
        """
        out = np.full(self._values.shape, np.nan)
        if not self._connected:
            return out
        now = time.monotonic()
        seen = self._arrival
        if self.refresh_on_keepalive:
            last_publish = self._last_publish()
            if last_publish is not None:
                seen = np.where(np.isfinite(seen), np.maximum(seen, last_publish), seen)
        fresh = self._good & (now - seen <= self.stale_after_s)
        out[fresh] = self._values[fresh]
        return out

    def status(self) -> dict:
        """State of the source, JSON-able.

        Returns
        -------
        dict
            ``connected`` (bool), ``reconnects`` (successful connections after
            the first), ``last_error`` (str or None: the latest error, one
            line), ``values_received`` (data changes since start), ``url``,
            and also ``name``, ``kind`` ("opcua"), ``valves`` (count),
            ``nodes`` (distinct node ids), ``missing_nodes`` (list of
            {valve, column, node_id, status} the server does not serve),
            ``attempts`` (connection attempts), ``disconnects`` (connections
            lost), ``connected_for_s`` and
            ``next_retry_in_s`` (float or None).
        """
        now = time.monotonic()
        return {
            "name": self.name,
            "kind": "opcua",
            "url": self.url,
            "connected": self._connected,
            "reconnects": max(self._connections - 1, 0),
            "last_error": self._last_error,
            "values_received": self._values_received,
            "valves": len(self.valves),
            "nodes": len(self._node_ids),
            "missing_nodes": [dict(m) for m in self._missing],
            "attempts": self._attempts,
            "disconnects": self._disconnects,
            "connected_for_s": (
                round(now - self._connected_since, 3) if self._connected_since is not None else None
            ),
            "next_retry_in_s": (
                round(max(self._next_retry_at - now, 0.0), 3)
                if self._next_retry_at is not None and not self._connected
                else None
            ),
        }

    # -- notifications ------------------------------------------------------------------

    def _on_data_change(self, generation: int, node, val, data) -> None:
        if generation != self._generation:
            return  # a late notification of a connection already torn down
        cells = self._node_ids.get(node.nodeid)
        if cells is None:
            return
        status = None
        with contextlib.suppress(AttributeError):
            status = data.monitored_item.Value.StatusCode
        good = status is None or status.is_good()
        try:
            value = float(val)
        except (TypeError, ValueError):
            value, good = math.nan, False
        now = time.monotonic()
        for i, j in cells:
            self._values[i, j] = value
            self._good[i, j] = good
            self._arrival[i, j] = now
        self._values_received += 1

    def _on_status_change(self, generation: int, status) -> None:
        if generation != self._generation:
            return
        code = getattr(status, "Status", None)
        name = getattr(code, "name", str(code))
        self._last_error = f"{self._where()}: subscription status changed to {name}"

    def _last_publish(self) -> float | None:
        sub = self._subscription
        return None if sub is None else getattr(sub, "last_publish_at", None)

    # -- connection ---------------------------------------------------------------------

    def _where(self) -> str:
        return f"OPC UA source {self.name!r} ({self.url})"

    async def _run(self) -> None:
        """Connect, watch, reconnect with backoff; for ever, until cancelled."""
        while not self._stopping:
            self._attempts += 1
            try:
                await self._connect()
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self._last_error = f"{self._where()}: cannot connect: {_describe(exc)}"
                await self._teardown()
                await self._wait_backoff()
                continue
            self._backoff.reset()
            self._connections += 1
            self._connected_since = time.monotonic()
            self._connected = True
            try:
                await self._watch()
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self._last_error = f"{self._where()}: connection lost: {_describe(exc)}"
            self._disconnects += 1
            self._set_disconnected()
            await self._teardown()
            await self._wait_backoff()

    async def _wait_backoff(self) -> None:
        delay = self._backoff.next()
        self._next_retry_at = time.monotonic() + delay
        await asyncio.sleep(delay)
        self._next_retry_at = None

    def _set_disconnected(self) -> None:
        """Forget every value: while disconnected, everything reads NaN."""
        self._connected = False
        self._connected_since = None
        self._generation += 1
        self._values[:] = np.nan
        self._good[:] = False
        self._arrival[:] = -np.inf

    def _subscription_parameters(self):
        from asyncua import ua

        period = self.subscription_period_ms
        keepalive_ms = min(1000.0, self.stale_after_s * 1000.0 / 3.0)
        keepalive = max(1, int(keepalive_ms // period))
        params = ua.CreateSubscriptionParameters()
        params.RequestedPublishingInterval = period
        params.RequestedMaxKeepAliveCount = keepalive
        # The server drops a subscription left without publish requests this long.
        params.RequestedLifetimeCount = max(3 * keepalive, int(math.ceil(60_000.0 / period)))
        params.MaxNotificationsPerPublish = 0  # no limit
        params.PublishingEnabled = True
        params.Priority = 0
        return params

    async def _connect(self) -> None:
        from asyncua import Client

        self._generation += 1
        generation = self._generation
        client = Client(self.url, timeout=self.timeout_s, watchdog_intervall=self.watchdog_s)
        client.session_timeout = 600_000  # what asyncua's server grants; avoids a warning
        self._client = client
        await asyncio.wait_for(client.connect(), timeout=2 * self.timeout_s)
        subscription = await client.create_subscription(
            self._subscription_parameters(), _Handler(self, generation)
        )
        self._subscription = subscription
        node_ids = list(self._node_ids)
        results = await subscription.subscribe_data_change(
            [client.get_node(n) for n in node_ids],
            sampling_interval=self.subscription_period_ms,
        )
        missing = []
        for node_id, result in zip(node_ids, results, strict=True):
            if isinstance(result, int):
                continue
            code = getattr(result, "name", str(result))
            for i, j in self._node_ids[node_id]:
                missing.append(
                    {
                        "valve": self.valves[i],
                        "column": self.columns[j],
                        "node_id": self._node_text[node_id],
                        "status": code,
                    }
                )
        self._missing = missing
        if missing:
            first = missing[0]
            more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
            self._last_error = (
                f"{self._where()}: valve {first['valve']!r}, signal {first['column']!r}: node id "
                f"{first['node_id']!r} is not served ({first['status']}){more}"
            )

    async def _watch(self) -> None:
        """Return (raise) when the connection is lost; check it every ``watchdog_s``."""
        from asyncua import ua
        from asyncua.client.ua_client import UaClientState

        client = self._client
        current_time = client.get_node(ua.NodeId(ua.ObjectIds.Server_ServerStatus_CurrentTime))
        while not self._stopping:
            async with client.subscribe_state() as changes:
                if client.state is not UaClientState.CONNECTED:
                    raise ConnectionError(f"client state {client.state.value}")
                with contextlib.suppress(asyncio.TimeoutError, TimeoutError):
                    await changes.next_change(self.watchdog_s)
            if client.state is not UaClientState.CONNECTED:
                raise ConnectionError(f"client state {client.state.value}")
            await asyncio.wait_for(current_time.read_value(), timeout=self.timeout_s)

    async def _teardown(self) -> None:
        """Close the client, gracefully when the connection is alive, quietly otherwise."""
        from asyncua.client.ua_client import UaClientState

        client, self._client = self._client, None
        self._subscription = None
        if client is None:
            return
        try:
            if client.state is UaClientState.CONNECTED:
                await asyncio.wait_for(client.disconnect(), timeout=self.timeout_s)
            else:
                await asyncio.wait_for(client.close_session(), timeout=self.timeout_s)
        except (asyncio.CancelledError, Exception):
            pass
        finally:
            with contextlib.suppress(Exception):
                client.disconnect_socket()


def _describe(exc: BaseException) -> str:
    """One line for an exception: its type and message."""
    text = " ".join(str(exc).split())
    name = type(exc).__name__
    if isinstance(exc, asyncio.TimeoutError | TimeoutError) and not text:
        return "timed out"
    return f"{name}: {text}" if text else name


# ---------------------------------------------------------------------------------------
# the server


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that is free now (bind to port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ValveServer:
    """A real OPC UA server (asyncua) that publishes valves' signals.

    Each valve is an object ``ns=<idx>;s=<valve>`` in an object folder
    "Valves"; each of its signals a Double variable ``ns=<idx>;s=<valve>.<column>``.
    Security is None with anonymous login only: this server is for localhost
    tests and demos, not for a plant network.

    Parameters
    ----------
    valves : sequence of str
        Valve names (no ``;``).
    columns : sequence of str
        Signal columns, e.g. ``["CV", "P1", "P2", "T1", "X", "F"]``.
    host : str
        Address to listen on.
    port : int
        TCP port; 0 takes a port that is free now (so :attr:`url` is known
        before :meth:`start`). A stopped server restarts on the same port.
    namespace : str
        Namespace URI of the valve nodes.

    Notes
    -----
    Until the first :meth:`publish`, and for a NaN published, a variable has
    the status BadWaitingForInitialData / BadNoData (a client reads no value).
    """

    def __init__(
        self,
        valves: Sequence[str],
        columns: Sequence[str],
        host: str = "127.0.0.1",
        port: int = 0,
        namespace: str = DEFAULT_NAMESPACE,
    ):
        self.valves = [str(v) for v in valves]
        self.columns = [str(c) for c in columns]
        if not self.valves or not self.columns:
            raise ValueError("ValveServer needs at least one valve and one column")
        names = [*self.valves, *self.columns]
        bad = [n for n in names if ";" in n or not n.strip()]
        if bad:
            raise ValueError(f"ValveServer: invalid valve or column name {bad[0]!r} (empty or ';')")
        ids = [*self.valves, *(f"{v}.{c}" for v in self.valves for c in self.columns)]
        if len(set(ids)) != len(ids):
            raise ValueError("ValveServer: valve and column names give duplicate node ids")
        port = int(port)
        if not 0 <= port <= 65535:
            raise ValueError(f"ValveServer: port must be in 0..65535, got {port}")
        self.host = str(host)
        self.port = port if port else free_port(self.host)
        self.namespace = str(namespace)
        self.namespace_index = 2  # the first namespace a fresh asyncua server registers
        self.cycles = 0
        self._server = None
        self._node_ids: list = []  # ua.NodeId per (valve, column), row-major

    @property
    def url(self) -> str:
        """Endpoint URL, ``opc.tcp://host:port/nnfdi/``."""
        return f"opc.tcp://{self.host}:{self.port}/nnfdi/"

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`stop`."""
        return self._server is not None

    def node_ids(self, valve: str) -> dict[str, str]:
        """Node id strings of a valve's signals, column -> ``"ns=<idx>;s=<valve>.<column>"``."""
        if valve not in self.valves:
            raise KeyError(f"ValveServer has no valve {valve!r}")
        return {c: f"ns={self.namespace_index};s={valve}.{c}" for c in self.columns}

    def node_map(self) -> dict[str, dict[str, str]]:
        """Node ids of every valve: valve -> column -> node id string."""
        return {v: self.node_ids(v) for v in self.valves}

    async def start(self) -> None:
        """Build the address space and listen."""
        from asyncua import Server, ua

        if self._server is not None:
            return
        quiet_asyncua_logging()
        server = Server()
        await server.init()
        server.set_endpoint(self.url)
        server.set_server_name("nnfdi valve server")
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        server.set_identity_tokens([ua.AnonymousIdentityToken])
        idx = await server.register_namespace(self.namespace)
        self.namespace_index = int(idx)
        folder = await server.nodes.objects.add_folder(idx, "Valves")
        initial = ua.DataValue(
            ua.Variant(None, ua.VariantType.Null),
            StatusCode=ua.StatusCode(ua.StatusCodes.BadWaitingForInitialData),
        )
        node_ids = []
        for valve in self.valves:
            obj = await folder.add_object(ua.NodeId(valve, idx), ua.QualifiedName(valve, idx))
            for column in self.columns:
                var = await obj.add_variable(
                    ua.NodeId(f"{valve}.{column}", idx),
                    ua.QualifiedName(column, idx),
                    ua.Variant(0.0, ua.VariantType.Double),
                )
                await server.write_attribute_value(var.nodeid, initial)
                node_ids.append(var.nodeid)
        self._node_ids = node_ids
        try:
            await server.start()
        except OSError as exc:
            with contextlib.suppress(Exception):
                await server.stop()
            raise OSError(f"ValveServer cannot listen on {self.host}:{self.port}: {exc}") from exc
        self._server = server

    async def stop(self) -> None:
        """Stop listening and drop the connections (clients see the connection lost)."""
        server, self._server = self._server, None
        if server is None:
            return
        # asyncua's stop waits for its 1 s clock loop to wake up; end that loop at once.
        clock = getattr(server.iserver, "time_task", None)
        if isinstance(clock, asyncio.Task) and not clock.done():
            clock.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await clock
            server.iserver.time_task = None
        await server.stop()

    async def publish(self, values, source_time: datetime | None = None, uncertain=None) -> None:
        """Write one cycle: every valve's every signal, in one Write call.

        Parameters
        ----------
        values : array-like, shape (n_valves, n_columns)
            Values in the order of ``valves`` and ``columns``; a NaN is
            written as "no data" (status BadNoData, no value).
        source_time : datetime, optional
            Source timestamp of the values (default: now, UTC).
        uncertain : array-like of bool, shape (n_valves, n_columns), optional
            Values written with the status UncertainLastUsableValue (the value
            kept), as a PLC flags a doubtful sensor; a client that wants Good
            values only (as :class:`OpcUaSource`) reads none.
        """
        from asyncua import ua

        if self._server is None:
            raise RuntimeError("ValveServer.publish: the server is not started")
        values = np.asarray(values, dtype=float)
        shape = (len(self.valves), len(self.columns))
        if values.shape != shape:
            raise ValueError(f"ValveServer.publish: values have shape {values.shape}, need {shape}")
        if uncertain is None:
            doubtful = np.zeros(shape, dtype=bool)
        else:
            doubtful = np.asarray(uncertain, dtype=bool)
            if doubtful.shape != shape:
                raise ValueError(
                    f"ValveServer.publish: uncertain has shape {doubtful.shape}, need {shape}"
                )
        stamp = source_time or datetime.now(UTC)
        now = datetime.now(UTC)
        good = ua.StatusCode(ua.StatusCodes.Good)
        unsure = ua.StatusCode(ua.StatusCodes.UncertainLastUsableValue)
        params = ua.WriteParameters()
        for node_id, value, doubt in zip(
            self._node_ids, values.ravel(), doubtful.ravel(), strict=True
        ):
            if math.isfinite(value):
                dv = ua.DataValue(
                    ua.Variant(float(value), ua.VariantType.Double),
                    StatusCode=unsure if doubt else good,
                    SourceTimestamp=stamp,
                    ServerTimestamp=now,
                )
            else:
                dv = ua.DataValue(
                    ua.Variant(None, ua.VariantType.Null),
                    StatusCode=ua.StatusCode(ua.StatusCodes.BadNoData),
                    SourceTimestamp=stamp,
                    ServerTimestamp=now,
                )
            params.NodesToWrite.append(
                ua.WriteValue(NodeId=node_id, AttributeId=ua.AttributeIds.Value, Value=dv)
            )
        results = await self._server.iserver.attribute_service.write(params)
        bad = [(n, r) for n, r in zip(self._node_ids, results, strict=True) if not r.is_good()]
        if bad:
            node_id, code = bad[0]
            raise RuntimeError(
                f"ValveServer.publish: writing {node_id.to_string()} failed ({code.name})"
                + (f" and {len(bad) - 1} more" if len(bad) > 1 else "")
            )
        self.cycles += 1

    async def __aenter__(self) -> ValveServer:
        await self.start()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.stop()


# ---------------------------------------------------------------------------------------
# publishing records, and the demo


async def serve_records(
    server: ValveServer,
    records: Sequence[pd.DataFrame] | Mapping[str, pd.DataFrame],
    period_s: float | None = None,
    speed: float = 1.0,
    *,
    on_publish: Callable[[int, float], Any] | None = None,
    stop: asyncio.Event | None = None,
) -> int:
    """Publish records row by row, one row of every valve per cycle, at real or faster speed.

    Parameters
    ----------
    server : ValveServer
        A started server.
    records : sequence of DataFrame in ``server.valves`` order, or mapping valve -> DataFrame
        One record per valve, with a column ``t`` and every column of
        ``server.columns``; rows are published in order, up to the shortest.
    period_s : float, optional
        Record time between rows [s]; default: the step of the first record's ``t``.
    speed : float
        Record seconds per wall second (1: real time; 20: twenty times faster).
    on_publish : callable, optional
        Called as ``on_publish(k, t)`` after row ``k`` (record time ``t``) is
        written; a coroutine result is awaited.
    stop : asyncio.Event, optional
        Set it to end early.

    Returns
    -------
    int
        Number of rows published.

    Notes
    -----
    Row ``k`` is written at ``start + k * period_s / speed`` wall time (no
    drift); a late cycle is written at once and the schedule is kept.
    """
    if isinstance(records, Mapping):
        missing = [v for v in server.valves if v not in records]
        if missing:
            raise ValueError(f"serve_records: no record for valve(s) {', '.join(missing)}")
        frames = [records[v] for v in server.valves]
    else:
        frames = list(records)
    if len(frames) != len(server.valves):
        raise ValueError(
            f"serve_records: {len(frames)} records for {len(server.valves)} valves of the server"
        )
    for valve, frame in zip(server.valves, frames, strict=True):
        absent = [c for c in ["t", *server.columns] if c not in frame.columns]
        if absent:
            raise ValueError(f"serve_records: the record of {valve!r} lacks {', '.join(absent)}")
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"serve_records: speed must be positive, got {speed!r}")
    n = min(len(f) for f in frames)
    if n == 0:
        return 0
    t = frames[0]["t"].to_numpy(dtype=float)
    if period_s is None:
        period_s = float(np.median(np.diff(t[:n]))) if n > 1 else 1.0
    if not (math.isfinite(period_s) and period_s > 0):
        raise ValueError(f"serve_records: period_s must be positive, got {period_s!r}")
    data = np.stack([f[server.columns].to_numpy(dtype=float)[:n] for f in frames], axis=1)
    wall_period = period_s / speed
    loop = asyncio.get_running_loop()
    start = loop.time()
    done = 0
    for k in range(n):
        if stop is not None and stop.is_set():
            break
        delay = start + k * wall_period - loop.time()
        if delay > 0:
            await asyncio.sleep(delay)
        await server.publish(data[k])
        done += 1
        if on_publish is not None:
            result = on_publish(k, float(t[k]))
            if asyncio.iscoroutine(result):
                await result
    return done


@dataclass(frozen=True)
class DemoValve:
    """One valve of the demo: its name, its seed and its fault (None: fault-free)."""

    name: str
    seed: int
    fault: Any = None  # FaultProfile | None

    def describe(self) -> str:
        """One line: ``V003: f7, strength 0.80 from 412 s`` or ``V001: fault-free``."""
        if self.fault is None:
            return f"{self.name}: fault-free"
        f = self.fault
        return f"{self.name}: {f.fault}, strength {f.strength:.2f} from {f.onset_s:g} s"


def demo_plan(
    n_valves: int,
    duration_s: float,
    seed: int = 0,
    faulty_share: float = 0.3,
    faults: Iterable[str] = DEMO_FAULTS,
) -> list[DemoValve]:
    """Choose the demo's valves: which are faulty, with what fault, size and onset.

    Parameters
    ----------
    n_valves : int
        Number of valves, named ``V001`` .. (three digits at least, as
        :func:`nnfdi.service.plant.demo_plant` names them).
    duration_s : float
        Length of the demo [s]; onsets fall in its middle 20 % .. 70 %.
    seed : int
        Seed of every choice and of the valves' noise.
    faulty_share : float
        Share of faulty valves in [0, 1] (at least one when positive and n > 1;
        the first valve stays fault-free then, as a reference).
    faults : iterable of str, or mapping of str to (float, float)
        Faults to draw from (abrupt, strength 0.5 .. 1.0), or each fault with
        its own strength range (:func:`nnfdi.service.sources.demo_strength_ranges`).

    Returns
    -------
    list of DemoValve
    """
    from nnfdi.damadics import FaultProfile

    n_valves = int(n_valves)
    if n_valves < 1:
        raise ValueError(f"the demo needs at least one valve, got {n_valves}")
    if not 0.0 <= faulty_share <= 1.0:
        raise ValueError(f"faulty_share must be in [0, 1], got {faulty_share!r}")
    ranges = dict(faults) if isinstance(faults, Mapping) else {}
    faults = list(faults)
    width = max(3, len(str(n_valves)))
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 17]))
    n_faulty = int(round(faulty_share * n_valves))
    if faulty_share > 0 and n_valves > 1:
        n_faulty = min(max(n_faulty, 1), n_valves - 1)
    candidates = np.arange(1, n_valves) if n_valves > 1 else np.arange(n_valves)
    size = min(n_faulty, len(candidates))
    faulty = set(rng.choice(candidates, size=size, replace=False).tolist())
    plan = []
    for i in range(n_valves):
        profile = None
        if i in faulty and faults:
            fault = faults[int(rng.integers(len(faults)))]
            onset = float(np.floor(rng.uniform(0.2, 0.7) * duration_s))
            low, high = ranges.get(fault, (0.5, 1.0))
            strength = float(np.clip(np.round(rng.uniform(low, high), 2), low, high))
            profile = FaultProfile(fault, strength, onset_s=onset)
        plan.append(DemoValve(f"V{i + 1:0{width}d}", int(rng.integers(2**31 - 1)), profile))
    return plan


def simulate_demo(
    plan: Sequence[DemoValve],
    columns: Sequence[str],
    duration_s: float,
    start_s: float | None = None,
) -> list[pd.DataFrame]:
    """Simulate the valves of a demo plan with :func:`nnfdi.simulate`: one record per valve.

    Parameters
    ----------
    plan : sequence of DemoValve
    columns : sequence of str
        Signals kept (besides ``t``); a ``Ps`` column (chamber pressure Ps')
        makes the simulation extended.
    duration_s : float
        Simulated duration [s].
    start_s : float, optional
        Rows before it (the simulator's start-up transient) are left out;
        default ``nnfdi.defaults.DEFAULT_START_S``.

    Returns
    -------
    list of DataFrame
        ``t`` and ``columns``, one per valve of ``plan``.
    """
    from nnfdi.damadics import simulate
    from nnfdi.damadics.records import with_pressure
    from nnfdi.defaults import DEFAULT_START_S

    start_s = DEFAULT_START_S if start_s is None else float(start_s)

    columns = list(columns)
    pressure = "Ps" in columns
    frames = []
    for valve in plan:
        df = simulate(duration_s, valve.fault, seed=valve.seed, extended=pressure)
        if pressure:
            df = with_pressure(df)
        absent = [c for c in columns if c not in df.columns]
        if absent:
            raise ValueError(f"the simulator gives no column(s) {', '.join(absent)}")
        frames.append(df.loc[df["t"] >= start_s, ["t", *columns]].reset_index(drop=True))
    return frames


def demo_config_toml(
    url: str,
    valves: Sequence[str],
    bank: str = "bank",
    namespace_index: int = 2,
    port: int = 8050,
) -> str:
    """A plant configuration (TOML) that monitors the valves of a :class:`ValveServer`.

    Parameters
    ----------
    url : str
        The server's endpoint (``ValveServer.url``).
    valves : sequence of str
        Its valves.
    bank : str
        Folder of the calibrated bank (relative to the configuration file).
    namespace_index : int
        The server's namespace index (``ValveServer.namespace_index``).
    port : int
        Port of the service's page.

    Returns
    -------
    str
        For ``nnfdi serve --config``: one OPC UA source with the node template
        ``ns=<idx>;s={valve}.{signal}`` and one ``[[valves]]`` table per valve.
    """
    lines = [
        "[service]",
        f"port = {int(port)}",
        'events = "events.sqlite"',
        "",
        "[banks]",
        f"default = {_toml_string(bank)}",
        "",
        "[sources.opc]",
        'kind = "opcua"',
        f"url = {_toml_string(url)}",
        f"node_template = {_toml_string(f'ns={int(namespace_index)};s={{valve}}.{{signal}}')}",
        "stale_after_s = 3.0",
    ]
    for valve in valves:
        lines += ["", "[[valves]]", f"name = {_toml_string(valve)}", 'source = "opc"']
    return "\n".join(lines) + "\n"


def _toml_string(text: str) -> str:
    """A TOML basic string."""
    escaped = str(text).replace("\\", "\\\\").replace('"', '\\"')
    return f'"{escaped}"'


async def serve_demo(
    n_valves: int,
    bank_columns: Sequence[str] = ("CV", "P1", "P2", "T1", "X", "F"),
    port: int = 4840,
    speed: float = 1.0,
    duration_s: float = 3600.0,
    seed: int = 0,
    *,
    host: str = "127.0.0.1",
    faulty_share: float = 0.3,
    faults: Iterable[str] = DEMO_FAULTS,
    config_path: str | Path | None = None,
    bank: str = "bank",
    announce: Callable[[str], Any] | None = print,
    ready: Callable[[ValveServer, list[DemoValve]], Any] | None = None,
) -> int:
    """Simulate ``n_valves`` valves and publish them on a :class:`ValveServer` until done.

    Parameters are those of :func:`run_demo_server`; ``ready(server, plan)``
    is called once the server listens. Returns the number of cycles published.
    """
    plan = demo_plan(n_valves, duration_s, seed=seed, faulty_share=faulty_share, faults=faults)
    records = simulate_demo(plan, bank_columns, duration_s)
    server = ValveServer([v.name for v in plan], list(bank_columns), host=host, port=port)
    await server.start()
    try:
        if config_path is not None:
            text = demo_config_toml(server.url, server.valves, bank, server.namespace_index)
            Path(config_path).write_text(text, encoding="utf-8")
        if announce is not None:
            announce(
                f"OPC UA server at {server.url}: {n_valves} simulated valves, "
                f"{duration_s:g} s at {speed:g}x; node ids ns={server.namespace_index};"
                f"s=<valve>.<signal> (signals {', '.join(server.columns)})"
            )
            for valve in plan:
                announce("  " + valve.describe())
            if config_path is not None:
                announce(f"plant configuration for these valves: {config_path} (bank {bank!r})")
        if ready is not None:
            result = ready(server, plan)
            if asyncio.iscoroutine(result):
                await result
        return await serve_records(server, records, period_s=1.0, speed=speed)
    finally:
        await server.stop()


def run_demo_server(
    n_valves: int,
    bank_columns: Sequence[str] = ("CV", "P1", "P2", "T1", "X", "F"),
    port: int = 4840,
    speed: float = 1.0,
    duration_s: float = 3600.0,
    seed: int = 0,
    *,
    host: str = "127.0.0.1",
    faulty_share: float = 0.3,
    faults: Iterable[str] = DEMO_FAULTS,
    config_path: str | Path | None = None,
    bank: str = "bank",
    announce: Callable[[str], Any] | None = print,
) -> int:
    """Run an OPC UA server of simulated valves until the simulation ends (blocking).

    For ``nnfdi opcua-server --demo N``. The valves ``V001`` .. are
    simulated with :func:`nnfdi.simulate` (DGen inputs, noise); about
    ``faulty_share`` of them (never the first) get an abrupt fault of
    ``faults`` with a random size (0.5 .. 1.0) and onset (20 % .. 70 % of the
    duration), all from ``seed``. Publishing starts after the simulator's
    start-up transient (``nnfdi.defaults.DEFAULT_START_S``), one sample per
    ``1 / speed`` s. Each valve's signal ``c`` is the node
    ``ns=2;s=<valve>.<c>`` at ``opc.tcp://host:port/nnfdi/``.

    Parameters
    ----------
    n_valves : int
        Number of valves.
    bank_columns : sequence of str
        Signals to publish (the bank's: CV, P1, P2, T1, X, F, and Ps for a
        bank with the pressure output).
    port : int
        TCP port (0: a free one, printed).
    speed : float
        Simulated seconds per wall second.
    duration_s : float
        Simulated duration [s].
    seed : int
        Seed of the plan and of the noise.
    host : str
        Address to listen on (default localhost only: the server has no security).
    faulty_share : float
        Share of faulty valves.
    faults : iterable of str, or mapping of str to (float, float)
        Faults to draw from (default :data:`DEMO_FAULTS`; with a bank, pass
        ``nnfdi.service.sources.bank_demo_faults(bank, (0.5, 1.0))``: the
        faults it can show, each drawn clear of its detection limit).
    config_path : str or Path, optional
        Write there a plant configuration that monitors these valves
        (:func:`demo_config_toml`), for ``nnfdi serve --config``.
    bank : str
        The bank folder that configuration names.
    announce : callable, optional
        Receives the lines describing the server and the valves (default print).

    Returns
    -------
    int
        Number of cycles published. Ctrl+C raises KeyboardInterrupt after the
        server has stopped.
    """
    return asyncio.run(
        serve_demo(
            n_valves,
            bank_columns,
            port=port,
            speed=speed,
            duration_s=duration_s,
            seed=seed,
            host=host,
            faulty_share=faulty_share,
            faults=faults,
            config_path=config_path,
            bank=bank,
            announce=announce,
        )
    )
