"""A plant's valves monitored together: one decision step for all valves per sample period.

:class:`Plant` is what ``nnfdi serve`` runs, and what a user embeds in a
system of their own. It holds, for every valve, the decision block's monitor
and the valve's ISA-18.2 alarms (a :class:`~nnfdi.service.MonitoringSession`),
one SQLite event store for all valves, and the last hour of each valve's
signals, model estimates, residuals, probabilities and size estimate for the
operator page. :meth:`Plant.step` processes one sample period of every valve.

The configuration (:class:`PlantConfig`, a TOML file) names each valve's bank,
its signal source and its alarm settings::

    [service]
    port = 8050
    events = "events.sqlite"   # the SQLite event store
    state = "state"            # optional: a folder of restartable valve states

    [alarms]                   # AlarmSettings of every valve
    on_delay_s = 10.0

    [banks]
    default = "bank"           # key = a calibrated bank's folder

    [sources.opc]
    kind = "opcua"             # or "csv" (replay) or "simulator"
    url = "opc.tcp://127.0.0.1:4840"

    [[valves]]
    name = "V101"
    source = "opc"             # bank = "default" when there is one bank
    signals = { CV = "ns=2;s=V101.CV", P1 = "ns=2;s=V101.P1", ... }
    alarms = { on_delay_s = 5.0 }

Relative paths are taken from the configuration file's folder.
"""

from __future__ import annotations

import asyncio
import math
import sys
import tempfile
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nnfdi.defaults import (
    CHECKPOINT_EVERY,
    DEFAULT_SCHEME,
    DEFAULT_WINDOW_S,
    DEMO_DURATION_S,
    DEMO_FAULTY_SHARE,
    DETECTION_CONFIRMATION,
)

from .alarms import AlarmError, AlarmSettings
from .events import EventStore
from .monitoring import MonitoringSession
from .sources import (
    CsvReplaySource,
    SimulatorSource,
    SourceError,
    ValveConfig,
    bank_demo_faults,
)

__all__ = [
    "Plant",
    "PlantConfig",
    "PlantConfigError",
    "PlantMetrics",
    "VALVE_STATES",
    "HISTORY_S",
    "demo_plant",
    "valve_state",
]

#: Valve states of the overview, most severe first; the severity is 4 for the first, 0 for "normal".
VALVE_STATES = (
    "fault isolated",
    "fault suspected",
    "outside the training envelope",
    "data problem",
    "normal",
)
_SEVERITY = {s: len(VALVE_STATES) - 1 - i for i, s in enumerate(VALVE_STATES)}
#: Seconds of history kept per valve for the operator page.
HISTORY_S = 3600.0
_QUALITY_CODES = ("ok", "absent", "invalid", "frozen", "refilling", "outside", "no sample yet")
_FAULT_FREE = "fault-free"


class PlantConfigError(ValueError):
    """A plant configuration that cannot be used (one line naming the file and the key)."""


def _none(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def _quality_code(quality):
    head = quality.split(":", 1)[0]
    if head.startswith("outside"):
        return 5
    try:
        return _QUALITY_CODES.index(head)
    except ValueError:
        return 2


def decided(decision) -> bool:
    """Whether a valve's last decision says anything of its faults.

    A fault once detected stays the decision (detection is latched) whatever the data
    quality of the later samples; before that, a sample whose data quality suspends the
    decision (absent, frozen, invalid, outside the training envelope, refilling) decides
    nothing, and the valve is neither faulty nor fault-free.
    """
    return bool(decision.detected) or decision.quality == "ok"


def valve_state(decision, settings):
    """The overview state of a valve from its last decision.

    Parameters
    ----------
    decision : SampleDecision or None
        None before the valve's first sample.
    settings : AlarmSettings
        ``p_on`` and ``cf_on`` say when a detected fault counts as isolated.

    Returns
    -------
    str
        One of :data:`VALVE_STATES`: ``"fault isolated"`` when the decision is
        detected and a fault is isolated by thresholds, or is the most probable
        with P >= p_on and CF >= cf_on; ``"fault suspected"`` when detected
        otherwise; ``"outside the training envelope"`` or ``"data problem"``
        when the sample's data quality suspends the decision; else ``"normal"``.
    """
    if decision is None:
        return "data problem"
    if decision.detected:
        best = decision.most_probable
        if decision.isolated:
            return "fault isolated"
        if best in decision.candidates and best != _FAULT_FREE:
            p = decision.candidate_probabilities[decision.candidates.index(best)]
            cf = decision.confidence
            if p >= settings.p_on and cf >= settings.cf_on:
                return "fault isolated"
        return "fault suspected"
    if decision.quality.startswith("outside"):
        return "outside the training envelope"
    if decision.quality != "ok":
        return "data problem"
    return "normal"


# ---------------------------------------------------------------- configuration


@dataclass
class PlantConfig:
    """A plant's monitoring configuration (``nnfdi serve --config plant.toml``).

    Attributes
    ----------
    valves : list of ValveConfig
    banks : dict of str to Path
        Bank key to a calibrated bank's folder.
    sources : dict of str to dict
        Source name to its settings (``kind`` and the source's options).
    alarms : dict
        AlarmSettings fields for every valve (a valve's ``alarms`` override them).
    service : dict
        ``host``, ``port``, ``events``, ``state``, ``history_s``, ``window_s``,
        ``scheme``, ``confirmation``, ``checkpoint_every``, ``speed``.
    path : Path or None
        The file it was read from.
    """

    valves: list = field(default_factory=list)
    banks: dict = field(default_factory=dict)
    sources: dict = field(default_factory=dict)
    alarms: dict = field(default_factory=dict)
    service: dict = field(default_factory=dict)
    path: Path | None = None

    _SERVICE_KEYS = ("host", "port", "events", "state", "history_s", "window_s", "scheme",
                     "confirmation", "checkpoint_every", "speed")  # fmt: skip
    _SOURCE_KINDS = ("opcua", "csv", "simulator")

    @classmethod
    def from_toml(cls, path):
        """Read a configuration file.

        Raises
        ------
        PlantConfigError
            One line naming the file and the key: unreadable, not TOML, an
            unknown key or kind, a valve without a source, a bank or source
            that is not defined, two valves of one name.
        """
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as e:
            raise PlantConfigError(f"{path}: cannot read ({e.strerror or e})") from e
        except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
            raise PlantConfigError(f"{path}: not a TOML file ({e})") from e
        return cls.from_dict(doc, path)

    @classmethod
    def from_dict(cls, doc, path=None):
        """A configuration from the parsed TOML (relative paths from ``path``'s folder)."""
        where = str(path) if path is not None else "plant configuration"
        base = Path(path).parent if path is not None else Path.cwd()

        def fail(key, what):
            return PlantConfigError(f"{where}: {key}: {what}")

        unknown = sorted(set(doc) - {"service", "alarms", "banks", "sources", "valves"})
        if unknown:
            raise fail(unknown[0], "unknown table (known: service, alarms, banks, sources, valves)")
        service = dict(doc.get("service", {}))
        for key in service:
            if key not in cls._SERVICE_KEYS:
                raise fail(f"service.{key}", f"unknown key (known: {', '.join(cls._SERVICE_KEYS)})")
        for key in ("events", "state"):
            if key in service:
                service[key] = base / str(service[key])
        alarms = dict(doc.get("alarms", {}))
        try:
            AlarmSettings.from_dict(alarms)
        except (ValueError, TypeError) as e:
            raise fail("alarms", str(e)) from e
        banks = {str(k): base / str(v) for k, v in dict(doc.get("banks", {})).items()}
        if not banks:
            raise fail("banks", 'no bank; give at least one, e.g. default = "bank"')
        sources = {}
        for name, settings in dict(doc.get("sources", {})).items():
            if not isinstance(settings, dict) or "kind" not in settings:
                raise fail(f"sources.{name}", f"needs a kind ({', '.join(cls._SOURCE_KINDS)})")
            if settings["kind"] not in cls._SOURCE_KINDS:
                raise fail(f"sources.{name}.kind", f"{settings['kind']!r} is not one of "
                           f"{', '.join(cls._SOURCE_KINDS)}")  # fmt: skip
            sources[str(name)] = dict(settings)
        valves, seen = [], set()
        for j, v in enumerate(doc.get("valves", [])):
            key = f"valves[{j}]"
            if not isinstance(v, dict) or not v.get("name"):
                raise fail(key, "a valve needs a name")
            name = str(v["name"])
            key = f"valves[{j}] ({name})"
            if name in seen:
                raise fail(key, "two valves of this name")
            seen.add(name)
            bank = str(v.get("bank", "default" if "default" in banks else next(iter(banks))))
            if bank not in banks:
                raise fail(key, f"bank {bank!r} is not in [banks] ({', '.join(banks)})")
            source = v.get("source")
            if source is None and len(sources) == 1:
                source = next(iter(sources))
            if source not in sources:
                raise fail(key, f"source {source!r} is not in [sources] ({', '.join(sources)})")
            named = ("name", "bank", "source", "signals", "alarms")
            options = {k: val for k, val in v.items() if k not in named}
            for opt in ("file", "mapping"):
                if opt in options:
                    options[opt] = base / str(options[opt])
            valve_alarms = dict(v.get("alarms", {}))
            try:
                AlarmSettings.from_dict({**alarms, **valve_alarms})
            except (ValueError, TypeError) as e:
                raise fail(f"{key}.alarms", str(e)) from e
            valves.append(ValveConfig(name, bank, str(source), dict(v.get("signals", {})),
                                      valve_alarms, options))  # fmt: skip
        if not valves:
            raise fail("valves", "no valve; add [[valves]] tables")
        return cls(valves, banks, sources, alarms, service, None if path is None else Path(path))

    def build(self, events=None, state=None):
        """Load the banks and make the plant and its sources.

        Returns
        -------
        plant : Plant
        sources : list of SignalSource
        """
        from nnfdi.nn import load_bank

        loaded = {}
        for key, folder in self.banks.items():
            if any(v.bank == key for v in self.valves):
                try:
                    loaded[key] = load_bank(folder)
                except (OSError, ValueError) as e:
                    raise PlantConfigError(f"{self.path}: banks.{key}: {e}") from e
        s = self.service
        plant = Plant(
            self.valves, loaded, alarm_settings=self.alarms,
            events=events if events is not None else s.get("events"),
            state_dir=state if state is not None else s.get("state"),
            history_s=float(s.get("history_s", HISTORY_S)),
            window=float(s.get("window_s", DEFAULT_WINDOW_S)),
            scheme=str(s.get("scheme", DEFAULT_SCHEME)),
            confirmation=int(s.get("confirmation", DETECTION_CONFIRMATION)),
            checkpoint_every=int(s.get("checkpoint_every", CHECKPOINT_EVERY)),
        )  # fmt: skip
        sources = [self._source(name, plant) for name in self.sources]
        return plant, [s for s in sources if s is not None]

    def _source(self, name, plant):
        settings = dict(self.sources[name])
        kind = settings.pop("kind")
        valves = [v for v in self.valves if v.source == name]
        if not valves:
            return None
        columns = plant.signal_columns
        try:
            if kind == "csv":
                return CsvReplaySource(name, valves, columns, **settings)
            if kind == "simulator":
                return SimulatorSource(name, valves, columns, **settings)
            from .opcua import OpcUaSource

            return OpcUaSource(name, valves, columns, **settings)
        except TypeError as e:
            raise PlantConfigError(f"{self.path}: sources.{name}: {e}") from e
        except SourceError as e:
            raise PlantConfigError(f"{self.path}: sources.{name}: {e}") from e


# ---------------------------------------------------------------- metrics


class PlantMetrics:
    """Prometheus metrics of a plant, in a registry of its own (``registry``).

    ``nnfdi_cycle_seconds`` (histogram of the decision step's time),
    ``nnfdi_valves_monitored``, ``nnfdi_alarms_active`` (alarms active and not
    shelved), ``nnfdi_data_quality_problems`` (valves whose last sample's
    decision was suspended), ``nnfdi_late_cycles_total`` and
    ``nnfdi_behind_seconds`` (how far the service lags its clock),
    ``nnfdi_source_connected`` (per source).
    """

    def __init__(self, plant):
        from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

        self.registry = CollectorRegistry()
        r = self.registry
        buckets = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)
        self.cycle_seconds = Histogram(
            "nnfdi_cycle_seconds", "Time of one decision step over all valves [s].",
            buckets=buckets, registry=r,
        )  # fmt: skip
        self.valves = Gauge("nnfdi_valves_monitored", "Valves monitored.", registry=r)
        self.valves.set(len(plant.valves))
        self.alarms_active = Gauge(
            "nnfdi_alarms_active", "Alarms active and not shelved.", registry=r
        )
        self.alarms_active.set_function(plant.n_alarms_active)
        self.quality = Gauge(
            "nnfdi_data_quality_problems",
            "Valves whose last decision is suspended by data quality.",
            registry=r,
        )
        self.quality.set_function(plant.n_quality_problems)
        self.late_cycles = Counter(
            "nnfdi_late_cycles", "Cycles that ended after the next one was due.", registry=r
        )
        self.behind = Gauge("nnfdi_behind_seconds", "How far the service lags its clock [s].",
                            registry=r)  # fmt: skip
        self.source_connected = Gauge(
            "nnfdi_source_connected", "Source connected (1) or not (0).", ["source"], registry=r
        )
        self.samples = Counter("nnfdi_samples", "Valve samples processed.", registry=r)


# ---------------------------------------------------------------- the plant


class Plant:
    """Many valves monitored together, one decision step per sample period.

    Parameters
    ----------
    valves : list of ValveConfig or of str
        The valves (names alone: every valve on the bank ``"default"``).
    banks : dict of str to bank, or a bank
        Calibrated banks by key (one bank: shared by every valve). All must
        take the same signals.
    alarm_settings : AlarmSettings or dict, optional
        Alarm settings of every valve; a ValveConfig's ``alarms`` override them.
    events : str or Path, optional
        SQLite event store of all valves (default: a temporary file, removed
        by :meth:`close`).
    state_dir : str or Path, optional
        Folder of the valves' state files: resumed from when present, written
        every ``checkpoint_every`` cycles (spread over the cycles, a few valves
        at a time) and by :meth:`close`.
    history_s : float, default 3600.0
        Seconds of history kept per valve for :meth:`valve_detail`.
    window, scheme, confirmation :
        The decision block's window T [s], scheme and detection confirmation
        (``nnfdi.fdi.Diagnoser``).
    checkpoint_every : int, default ``nnfdi.defaults.CHECKPOINT_EVERY``
    dt : float, default 1.0
        Sample period [s].

    Attributes
    ----------
    sessions : dict of str to MonitoringSession
        Each valve's monitor and alarms.
    cycle : int
        Decision steps done.
    t : float or None
        Time of the last one [s].
    demo : SimulatorSource or None
        The demo's source (set by :func:`demo_plant` and ``nnfdi serve --demo``).
    """

    def __init__(self, valves, banks, alarm_settings=None, events=None, state_dir=None,
                 history_s=HISTORY_S, window=DEFAULT_WINDOW_S, scheme=DEFAULT_SCHEME,
                 confirmation=DETECTION_CONFIRMATION, checkpoint_every=CHECKPOINT_EVERY,
                 dt=1.0):  # fmt: skip
        from nnfdi.fdi import Diagnoser

        configs = [v if isinstance(v, ValveConfig) else ValveConfig(str(v)) for v in valves]
        if not configs:
            raise ValueError("a plant needs at least one valve")
        names = [v.name for v in configs]
        if len(set(names)) != len(names):
            raise ValueError("two valves of one name")
        if not isinstance(banks, dict):
            banks = {v.bank: banks for v in configs}
        if isinstance(alarm_settings, AlarmSettings):
            alarm_settings = alarm_settings.to_dict()
        base_alarms = dict(alarm_settings or {})
        diagnosers, columns = {}, None
        for key in sorted({v.bank for v in configs}):
            if key not in banks:
                raise ValueError(f"no bank {key!r} (banks: {', '.join(map(str, banks))})")
            diagnosers[key] = Diagnoser(banks[key], window=window, scheme=scheme,
                                        confirmation=confirmation)  # fmt: skip
            cols = diagnosers[key].monitor().signal_columns
            if columns is not None and cols != columns:
                raise ValueError(f"bank {key!r} takes {cols}, another bank {columns}: one plant "
                                 "needs banks of the same signals")  # fmt: skip
            columns = cols
        self.signal_columns = list(columns)
        self.valves = names
        self.configs = {v.name: v for v in configs}
        self.dt = float(dt)
        self.checkpoint_every = int(checkpoint_every)
        self.state_dir = None if state_dir is None else Path(state_dir)
        if self.state_dir is not None:
            self.state_dir.mkdir(parents=True, exist_ok=True)
        self._tmp = None
        if events is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="nnfdi-events-")
            events = Path(self._tmp.name) / "events.sqlite"
        self.events_path = Path(events)
        self.store = EventStore(self.events_path, check_same_thread=False)
        self.sessions = {}
        self.settings = {}
        for v in configs:
            settings = AlarmSettings.from_dict({**base_alarms, **v.alarms})
            state = None if self.state_dir is None else self.state_dir / f"{v.name}.npz"
            self.sessions[v.name] = MonitoringSession(
                diagnosers[v.bank], valve=v.name, alarm_settings=settings, state=state,
                checkpoint_every=sys.maxsize,
            )  # fmt: skip
            self.settings[v.name] = settings
        self._monitors = [self.sessions[n].monitor for n in names]
        self._handlers = [self.sessions[n].alarms for n in names]
        self._sessions = [self.sessions[n] for n in names]
        self._lock = threading.RLock()
        self._subscribers = []
        self.cycle = 0
        self.t = None
        self.wall_time = None
        self.demo = None
        self.late_cycles = 0
        self.behind_s = 0.0
        self._last = [None] * len(names)
        self._init_history(history_s)
        self.metrics = PlantMetrics(self)

    # ---- history

    def _init_history(self, history_s):
        n, ny = len(self.valves), len(self.signal_columns) - 4
        self._h = h = max(1, int(round(history_s / self.dt)))
        labels = []
        for m in self._monitors:
            for lab in m.labels:
                if lab not in labels:
                    labels.append(lab)
        self.labels = labels
        self._label_index = {lab: j for j, lab in enumerate(labels)}
        self._outputs = self.signal_columns[4:]
        self._ht = np.full(h, np.nan)
        self._hy = np.full((n, h, ny), np.nan, np.float32)
        self._hr = np.full((n, h, ny), np.nan, np.float32)
        self._hs = np.full((n, h, 4), np.nan, np.float32)  # CF, strength, low, high
        self._hbest = np.full((n, h), -1, np.int16)
        self._hq = np.zeros((n, h), np.int8)
        self._hp = np.full((n, h, len(labels)), np.nan, np.float16)
        self._sp = np.empty((n, len(labels)))
        self._nan_outputs = np.full(ny, np.nan)
        self._candidate_index = {}

    # ---- the decision step

    def step(self, t, values):
        """One sample period of every valve: decisions, alarms, events, history.

        Parameters
        ----------
        t : float
            Time of the sample [s], after the last step's.
        values : array_like of shape (n_valves, n_signals)
            Per valve (in the order of :attr:`valves`) the signals
            :attr:`signal_columns`; NaN where a value is missing.

        Returns
        -------
        list of AlarmEvent
            The events of this step (already in the event store).
        """
        start = time.perf_counter()
        values = np.asarray(values, dtype=np.float64)
        shape = (len(self.valves), len(self.signal_columns))
        if values.shape != shape:
            raise ValueError(f"values must have shape {shape}; got {values.shape}")
        t = float(t)
        with self._lock:
            if self.t is not None and not t > self.t:
                raise ValueError(f"t={t:g} s is not after the last step's {self.t:g} s")
            events = []
            row = np.empty(1 + shape[1])
            row[0] = t
            label_index = self._label_index
            n = len(self._sessions)
            nan = math.nan
            skipped = []
            residuals, scalars, best, quality = [], [], [], []
            sp = self._sp
            sp.fill(nan)
            candidate_index = self._candidate_index
            for i, session in enumerate(self._sessions):
                row[1:] = values[i]
                decisions, ev = session.update(row)
                if ev:
                    events.extend(ev)
                if not decisions:  # a resumed valve skips the samples it had done
                    skipped.append(i)
                    residuals.append(self._nan_outputs)
                    scalars.append((nan, nan, nan, nan))
                    best.append(-1)
                    quality.append(6)
                    continue
                d = decisions[-1]
                self._last[i] = d
                residuals.append(self._monitors[i].reference_residuals)
                scalars.append((d.confidence, d.strength, d.strength_low, d.strength_high))
                idx = candidate_index.get(d.candidates)
                if idx is None:
                    idx = [label_index[c] for c in d.candidates]
                    if len(candidate_index) < 4096:  # bounded, as the monitor's own cache
                        candidate_index[d.candidates] = idx
                sp[i, idx] = d.candidate_probabilities
                best.append(label_index.get(d.most_probable, -1))
                quality.append(_quality_code(d.quality))
            if events:
                self.store.append(events)
            k = self.cycle % self._h
            self._ht[k] = t
            self._hy[:, k] = values[:, 4:]
            if skipped:
                self._hy[skipped, k] = nan
            self._hr[:, k] = residuals if n else self._hr[:, k]
            self._hs[:, k] = scalars
            self._hbest[:, k] = best
            self._hq[:, k] = quality
            self._hp[:, k] = sp
            self.cycle += 1
            self.t = t
            self.wall_time = time.time()
            self._checkpoint_some()
            self.metrics.samples.inc(len(self.valves))
        self.metrics.cycle_seconds.observe(time.perf_counter() - start)
        self._notify()
        return events

    def _checkpoint_some(self):
        if self.state_dir is None:
            return
        every, n = self.checkpoint_every, len(self._sessions)
        # a few valves per cycle rather than all at once every ``every`` cycles
        for i in range(self.cycle % every, n, every):
            self._sessions[i].checkpoint()

    def record_lateness(self, behind_s, late):
        """Note how far the service lags its clock (called by the runner after each cycle)."""
        self.behind_s = max(0.0, float(behind_s))
        self.metrics.behind.set(self.behind_s)
        if late:
            self.late_cycles += 1
            self.metrics.late_cycles.inc()

    # ---- live updates

    def subscribe(self):
        """An asyncio queue that gets ``{"cycle", "t"}`` after each step (call in the loop)."""
        loop = asyncio.get_running_loop()
        queue = asyncio.Queue(maxsize=8)
        with self._lock:
            self._subscribers.append((loop, queue))
        return queue

    def unsubscribe(self, queue):
        """Stop sending to a queue from :meth:`subscribe`."""
        with self._lock:
            self._subscribers = [(lp, q) for lp, q in self._subscribers if q is not queue]

    def _notify(self):
        if not self._subscribers:
            return
        message = {"cycle": self.cycle, "t": self.t}
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        for loop, queue in list(self._subscribers):
            if loop is running:
                _offer(queue, message)
            elif not loop.is_closed():
                loop.call_soon_threadsafe(_offer, queue, message)

    # ---- what the page reads

    def _entry(self, i):
        name = self.valves[i]
        d = self._last[i]
        settings = self.settings[name]
        state = valve_state(d, settings)
        handler = self._handlers[i]
        alarms = [_status_dict(s) for s in handler.active()]
        entry = {
            "valve": name,
            "state": state,
            "severity": _SEVERITY[state],
            "bank": self.configs[name].bank,
            "quality": "no sample yet" if d is None else d.quality,
            "alarms": alarms,
            "unacknowledged": sum(a["state"] in ("UNACKNOWLEDGED", "RTN_UNACK") for a in alarms),
            "alarms_active": sum(
                a["active"] and a["state"] not in ("SHELVED", "OUT_OF_SERVICE") for a in alarms
            ),  # fmt: skip
        }
        if d is None or not decided(d):
            # a suspended decision says nothing of faults: the page must not read "fault-free,
            # P = 1, CF = 1" for a valve whose flow transmitter is broken
            entry.update(decided=False, most_probable=None, probability=None, confidence=None,
                         strength=None, strength_low=None, strength_high=None,
                         growth_per_hour=None, detection_time=None, candidates=[],
                         isolated="", t=None if d is None else d.t)  # fmt: skip
            return entry
        p = None
        if d.most_probable in d.candidates:
            p = d.candidate_probabilities[d.candidates.index(d.most_probable)]
        entry.update(
            decided=True, t=d.t, most_probable=d.most_probable, probability=_none(_float(p)),
            confidence=_none(_float(d.confidence)), strength=_none(_float(d.strength)),
            strength_low=_none(_float(d.strength_low)),
            strength_high=_none(_float(d.strength_high)),
            growth_per_hour=_none(_float(d.growth_per_hour)), detection_time=d.detection_time,
            candidates=list(d.candidates), isolated=d.isolated,
        )  # fmt: skip
        return entry

    def overview(self):
        """Every valve's state, most severe first (then by name); see the module's design.

        Returns
        -------
        dict
            ``t``, ``wall_time``, ``cycle``, ``valves`` (one dict per valve:
            ``valve``, ``state``, ``severity``, ``decided``, ``most_probable``,
            ``probability``, ``confidence``, ``strength``, ``strength_low``,
            ``strength_high``, ``growth_per_hour``, ``quality``,
            ``detection_time``, ``candidates``, ``alarms``, ``unacknowledged``),
            ``counts`` (valves per state), ``late_cycles``, ``behind_s``.
            JSON-able. ``decided`` is False before a valve's first sample and while
            the data quality suspends its decision with no fault detected
            (:func:`decided`); ``most_probable``, ``probability`` and ``confidence``
            are then None.
        """
        with self._lock:
            entries = [self._entry(i) for i in range(len(self.valves))]
            counts = {s: 0 for s in VALVE_STATES}
            for e in entries:
                counts[e["state"]] += 1
            entries.sort(key=lambda e: (-e["severity"], _natural(e["valve"])))
            return {
                "t": self.t, "wall_time": self.wall_time, "cycle": self.cycle,
                "valves": entries, "counts": counts, "late_cycles": self.late_cycles,
                "behind_s": self.behind_s, "demo": self.demo is not None,
            }  # fmt: skip

    def _index(self, valve):
        try:
            return self.valves.index(valve)
        except ValueError:
            raise KeyError(f"no valve {valve!r}") from None

    def valve_detail(self, valve, seconds=HISTORY_S):
        """A valve's state and the history of its last ``seconds`` [s] (see the module's design).

        Raises
        ------
        KeyError
            An unknown valve.
        """
        i = self._index(valve)
        with self._lock:
            entry = self._entry(i)
            n = min(self.cycle, self._h, max(1, int(round(float(seconds) / self.dt))))
            idx = (np.arange(self.cycle - n, self.cycle) % self._h) if n else np.arange(0)
            hist = {"t": _list(self._ht[idx])}
            y, r, s = self._hy[i][idx], self._hr[i][idx], self._hs[i][idx]
            for q, name in enumerate(self._outputs):
                hist[name] = _list(y[:, q])
                hist[f"{name}_hat"] = _list(y[:, q] - r[:, q])
                hist[f"r_{name}"] = _list(r[:, q])
            for q, name in enumerate(("confidence", "strength", "strength_low", "strength_high")):
                hist[name] = _list(s[:, q])
            labels = [*self.labels, _FAULT_FREE]
            hist["most_probable"] = [labels[b] for b in self._hbest[i][idx].tolist()]
            hist["quality"] = [_QUALITY_CODES[c] for c in self._hq[i][idx].tolist()]
            p = self._hp[i][idx].astype(np.float64)
            seen = np.flatnonzero(np.isfinite(p).any(axis=0)) if n else []
            hist["probabilities"] = {self.labels[j]: _list(p[:, j]) for j in seen}
            entry.update(
                labels=[lab for lab in self.labels if lab != _FAULT_FREE],
                # the monitor's own: they change when an age-aware NNFM(0) takes over
                thresholds={
                    o: float(v)
                    for o, v in zip(self._outputs, self._monitors[i].thresholds, strict=True)
                },  # fmt: skip
                history=hist,
                scenario=self._scenario(valve),
            )
            return entry

    def _scenario(self, valve):
        if self.demo is None or valve not in self.demo.injected:
            return None
        return self.demo.faults_of(valve)

    def alarms(self, valve):
        """list of dict: the valve's alarms not in NORMAL (``alarm``, ``state``, ``active``...)."""
        i = self._index(valve)
        with self._lock:
            return [_status_dict(s) for s in self._handlers[i].active()]

    def n_alarms_active(self):
        """int: alarms active and not shelved or out of service, over all valves."""
        with self._lock:
            return sum(
                s.active and str(s.state) not in ("SHELVED", "OUT_OF_SERVICE")
                for h in self._handlers
                for s in h.active()
            )

    def n_quality_problems(self):
        """int: valves whose last decision was suspended by data quality (or that have none)."""
        with self._lock:
            return sum(d is None or d.quality != "ok" for d in self._last)

    # ---- operator actions

    def _now(self):
        """The plant's current time [s]: the last step's (0 before any)."""
        return 0.0 if self.t is None else self.t

    def _operator(self, valve, action, alarm, **kwargs):
        i = self._index(valve)
        with self._lock:
            events = getattr(self._handlers[i], action)(alarm, self._now(), **kwargs)
            if events:
                self.store.append(events)
            return events

    def acknowledge(self, valve, alarm, user=None, comment=None):
        """Acknowledge an alarm at the plant's current time; the event goes to the store.

        Raises
        ------
        KeyError
            An unknown valve.
        AlarmError
            An unknown alarm, or one that cannot be acknowledged.
        """
        return self._operator(valve, "acknowledge", alarm, user=user, comment=comment)

    def shelve(self, valve, alarm, duration_s=None, user=None, reason=None):
        """Shelve an alarm (for ``duration_s`` [s], or until unshelved); see :meth:`acknowledge`."""
        with self._lock:
            until = None
            if duration_s is not None:
                if not float(duration_s) > 0:
                    raise AlarmError(f"duration_s must be > 0; got {duration_s!r}")
                until = self._now() + float(duration_s)
            return self._operator(valve, "shelve", alarm, until_t=until, user=user,
                                  reason=reason)  # fmt: skip

    def unshelve(self, valve, alarm, user=None):
        """Unshelve an alarm; see :meth:`acknowledge`."""
        return self._operator(valve, "unshelve", alarm, user=user)

    def rearm(self, valve, user=None, comment=None):
        """Re-arm a valve's decision at the plant's current time (after a repair).

        See :meth:`nnfdi.service.MonitoringSession.rearm`: the latched detection
        clears, the monitor starts afresh, the ``rearmed`` event goes to the store.

        Raises
        ------
        KeyError
            An unknown valve.
        """
        i = self._index(valve)
        with self._lock:
            events = self._sessions[i].rearm(self._now(), user=user, comment=comment)
            if events:
                self.store.append(events)
            return events

    # ---- events

    def events(self, valve=None, kind=None, alarm=None, since=None, until=None, limit=500):
        """Stored events, newest first, at most ``limit``: dicts of ``AlarmEvent.to_dict()``."""
        with EventStore(self.events_path, read_only=True) as store:
            rows = store.events(valve=valve, kind=kind, alarm=alarm, since=since, until=until,
                                newest_first=True, limit=limit)  # fmt: skip
        return [e.to_dict() for e in rows]

    # ---- life

    def checkpoint(self):
        """Write every valve's state file now (no-op without ``state_dir``)."""
        with self._lock:
            if self.state_dir is not None:
                for s in self._sessions:
                    if s.monitor.n_samples:
                        s.checkpoint()

    def close(self):
        """Checkpoint, close the event store (and remove a temporary one)."""
        with self._lock:
            self.checkpoint()
            self.store.close()
            if self._tmp is not None:
                self._tmp.cleanup()
                self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __repr__(self):
        return f"Plant({len(self.valves)} valves, cycle {self.cycle}, t={self.t})"


def _offer(queue, message):
    if queue.full():
        try:
            queue.get_nowait()
        except asyncio.QueueEmpty:
            pass
    queue.put_nowait(message)


def _float(x):
    return math.nan if x is None else float(x)


def _list(a):
    return [None if not math.isfinite(x) else x for x in np.asarray(a, np.float64).tolist()]


def _natural(name):
    import re

    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name)]


def _status_dict(s):
    return {"alarm": s.alarm, "state": str(s.state), "active": bool(s.active),
            "since": s.since, "until_t": s.until_t}  # fmt: skip


def demo_plant(bank, n_valves, duration_s=DEMO_DURATION_S, seed=0, faulty_share=DEMO_FAULTY_SHARE,
               events=None, state_dir=None, alarm_settings=None, jobs=1,
               **plant_options):  # fmt: skip
    """A plant of ``n_valves`` simulated valves on one bank, some of them faulty.

    Parameters
    ----------
    bank : ModelBank or ComposedBank
        A calibrated bank; the demo injects only faults it has a model of and
        can observe (:func:`~nnfdi.service.sources.demo_faults`), at strengths
        clear of the detection limit its calibration measured
        (:func:`~nnfdi.service.sources.demo_strength_ranges`).
    n_valves : int
    duration_s, seed, faulty_share :
        See :class:`~nnfdi.service.sources.SimulatorSource`.
    events, state_dir, alarm_settings, **plant_options :
        See :class:`Plant`.
    jobs : int
        Threads simulating the records.

    Returns
    -------
    plant : Plant
        With ``plant.demo`` the source (``plant.demo.inject(valve, fault, strength)``).
    source : SimulatorSource
        Not yet simulated: ``await source.start()`` or ``source.simulate()``.
    """
    n_valves = int(n_valves)
    if n_valves < 1:
        raise ValueError(f"n_valves must be >= 1; got {n_valves}")
    width = max(3, len(str(n_valves)))
    valves = [ValveConfig(f"V{j + 1:0{width}d}", "default", "demo") for j in range(n_valves)]
    plant = Plant(valves, {"default": bank}, alarm_settings=alarm_settings, events=events,
                  state_dir=state_dir, **plant_options)  # fmt: skip
    ranges = bank_demo_faults(bank)
    source = SimulatorSource("demo", valves, plant.signal_columns, duration_s=duration_s,
                             seed=seed, faulty_share=faulty_share, faults=list(ranges),
                             strength_ranges=ranges, jobs=jobs)  # fmt: skip
    plant.demo = source
    return plant, source
