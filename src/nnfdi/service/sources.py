"""Signal sources of the monitoring service: where each valve's samples come from.

A source feeds one or more valves. The service asks every source, once per
sample period, for the values of the sample at time ``t`` (:meth:`SignalSource.read`),
and gets one row per valve: the signals ``CV, P1, P2, T1`` and the bank's
outputs (``X, F``, ...), NaN where the source has no fresh value. A missing
value is a data-quality problem for the decision block (the sample's decision
is suspended), never a fault.

Sources
-------
CsvReplaySource
    Replays one record file per valve (CSV or Parquet, in the plant's own
    columns and units with a :class:`~nnfdi.plant_records.PlantMapping`), at
    real speed or faster: for demos, tests and historian exports.
SimulatorSource
    Simulated valves (the DABLib port), some with faults injected at random
    times and sizes, and more injected on request (:meth:`SimulatorSource.inject`):
    the ``--demo`` of ``nnfdi serve``.
OpcUaSource
    A subscription to an OPC UA server (:mod:`nnfdi.service.opcua`).

Replayable sources (``realtime`` False) carry the time of their data; the
service runs them at any speed. A real-time source (OPC UA) is read at the
wall clock.
"""

from __future__ import annotations

import math
import re
import threading
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from nnfdi.defaults import (
    DEMO_DURATION_S,
    DEMO_FAULTY_SHARE,
    DEMO_LIMIT_MARGIN,
    DEMO_STRENGTH_RANGE,
)

__all__ = [
    "SignalSource",
    "ValveConfig",
    "CsvReplaySource",
    "SimulatorSource",
    "SourceError",
    "bank_demo_faults",
    "demo_faults",
    "demo_strength_ranges",
]


class SourceError(ValueError):
    """A source cannot be built from its settings (one line naming the valve or file)."""


@dataclass
class ValveConfig:
    """One monitored valve, as the service's configuration names it.

    Attributes
    ----------
    name : str
        The valve's name (in the events and on the page).
    bank : str
        Key of its bank in the configuration's ``[banks]``.
    source : str
        Name of its signal source.
    signals : dict of str to str
        Per signal (``CV``, ..., ``X``, ``F``): the source's address of it (an
        OPC UA node id, a column of the replayed file). Empty: the source's
        default.
    alarms : dict
        Overrides of the alarm settings for this valve
        (:class:`~nnfdi.service.AlarmSettings` fields).
    options : dict
        Further source-specific keys (``file`` and ``mapping`` for a replay).
    """

    name: str
    bank: str = "default"
    source: str = "demo"
    signals: dict = field(default_factory=dict)
    alarms: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)


@runtime_checkable
class SignalSource(Protocol):
    """What the service needs of a signal source.

    Attributes
    ----------
    name : str
    valves : list of str
        The valves it feeds, in the order of the rows of :meth:`read`.
    realtime : bool
        Wall-clock data (True, e.g. OPC UA) or replayable data with their own
        time (False).
    """

    name: str
    valves: list
    realtime: bool

    async def start(self) -> None:
        """Connect or load; may return before a connection is made."""

    async def stop(self) -> None:
        """Disconnect, release files."""

    def read(self, t: float) -> np.ndarray:
        """Values of the sample at time ``t`` [s]: shape (n_valves, n_signals), NaN: none."""

    @property
    def exhausted(self) -> bool:
        """No more data will ever come (end of a replay)."""

    def status(self) -> dict:
        """JSON-able state: ``connected``, ``reconnects``, ``last_error``, ..."""


class _TimedRecords:
    """Per-valve arrays of samples on a common 1 s (``dt``) time grid; read by time."""

    def __init__(self, n_valves, n_signals, dt):
        self.dt = float(dt)
        self._t0 = [math.nan] * n_valves
        self._values = [np.empty((0, n_signals))] * n_valves
        self._n_signals = n_signals
        self._lock = threading.Lock()

    def set(self, i, t, values):
        t = np.asarray(t, dtype=np.float64)
        values = np.asarray(values, dtype=np.float64)
        if t.size == 0:
            grid = np.empty((0, self._n_signals))
            t0 = math.nan
        else:
            t0 = float(t[0])
            k = np.rint((t - t0) / self.dt).astype(np.int64)
            grid = np.full((int(k[-1]) + 1, self._n_signals), np.nan)
            grid[k] = values
        with self._lock:
            self._t0[i] = t0
            self._values[i] = grid

    def first_t(self):
        finite = [t for t in self._t0 if not math.isnan(t)]
        return min(finite) if finite else None

    def last_t(self):
        ends = [
            t0 + (len(v) - 1) * self.dt
            for t0, v in zip(self._t0, self._values, strict=True)
            if not math.isnan(t0)
        ]
        return max(ends) if ends else None

    def read(self, t):
        out = np.full((len(self._values), self._n_signals), np.nan)
        with self._lock:
            for i, (t0, v) in enumerate(zip(self._t0, self._values, strict=True)):
                if math.isnan(t0):
                    continue
                k = round((t - t0) / self.dt)
                if 0 <= k < len(v):
                    out[i] = v[k]
        return out


class CsvReplaySource:
    """Replays one record file per valve.

    Parameters
    ----------
    name : str
        The source's name.
    valves : list of ValveConfig
        Each with ``options["file"]``: a CSV or Parquet record (``t`` in s or
        ISO timestamps); optionally ``options["mapping"]``: a plant mapping
        TOML (:class:`~nnfdi.plant_records.PlantMapping`) for the plant's own
        column names and units.
    columns : list of str
        The signals of a sample (``CV, P1, P2, T1`` and the bank's outputs).
    dt : float, default 1.0
        Sample period [s].

    Raises
    ------
    SourceError
        A valve without a file, or a file that cannot be read (the reader's
        one-line message, naming the file).
    """

    realtime = False

    def __init__(self, name, valves, columns, dt=1.0):
        self.name = str(name)
        self.valves = [v.name for v in valves]
        self.columns = list(columns)
        self._configs = list(valves)
        self._records = _TimedRecords(len(self.valves), len(self.columns), dt)
        self._loaded = False
        self._last_read_t = -math.inf
        for v in self._configs:
            if "file" not in v.options:
                raise SourceError(f"valve {v.name}: a replay source needs a 'file'")

    def load(self):
        """Read the files now (``start`` does it too)."""
        from nnfdi.plant_records import read_plant_record

        for i, v in enumerate(self._configs):
            path = Path(v.options["file"])
            try:
                record = read_plant_record(path, v.options.get("mapping"))
            except (OSError, ValueError) as e:
                raise SourceError(f"valve {v.name}: {e}") from e
            missing = [c for c in ("t", *self.columns) if c not in record.columns]
            if missing:
                raise SourceError(f"valve {v.name}: {path}: no column {', '.join(missing)}")
            self._records.set(i, record["t"], record[self.columns].to_numpy(dtype=np.float64))
        self._loaded = True

    async def start(self):
        if not self._loaded:
            self.load()

    async def stop(self):
        return None

    @property
    def first_t(self):
        """float or None: the earliest time of the records [s]."""
        return self._records.first_t()

    def read(self, t):
        self._last_read_t = max(self._last_read_t, float(t))
        return self._records.read(t)

    @property
    def exhausted(self):
        end = self._records.last_t()
        return self._loaded and (end is None or self._last_read_t >= end)

    def status(self):
        return {"connected": self._loaded, "reconnects": 0, "last_error": None}


def demo_faults(labels, outputs=("X", "F")):
    """The faults a demo may inject with a bank: those it has a model of and can observe.

    Parameters
    ----------
    labels : sequence of str
        The bank's model labels.
    outputs : sequence of str, default ("X", "F")
        The bank's outputs.

    Returns
    -------
    list of str
        The faults, less f8 (seen by no measurement of the benchmark) and,
        without the chamber pressure ``Ps`` among the outputs, f14 (a fault of
        that measurement alone): a demo valve with either would be faulty and
        rightly "normal".
    """
    hidden = {"f8"} | (set() if "Ps" in outputs else {"f14"})
    return [x for x in labels if re.fullmatch(r"f\d+", x) and x not in hidden]


def demo_strength_ranges(faults, detection_limits=None, strength_range=DEMO_STRENGTH_RANGE,
                         margin=DEMO_LIMIT_MARGIN):  # fmt: skip
    """The strength range a demo draws each fault from: clear of the bank's detection limit.

    Parameters
    ----------
    faults : sequence of str
        The demo's faults (:func:`demo_faults`).
    detection_limits : mapping of str to float or None, optional
        A calibrated bank's ``calibration["fdi"]["detection_limits"]["limits"]``
        (:func:`nnfdi.fdi.learn_detection_limits`): the smallest strength of its
        calibration runs from which it detects each fault. Without it, every
        fault takes ``strength_range``.
    strength_range : (float, float), default ``nnfdi.defaults.DEMO_STRENGTH_RANGE``
    margin : float, default ``nnfdi.defaults.DEMO_LIMIT_MARGIN``
        Factor (>= 1) over the limit. The limit is one detected run on a grid of
        strengths; a fault injected at it is found or missed by the operating
        point and the noise.

    Returns
    -------
    dict of str to (float, float)
        Per fault, ``(max(low, margin * limit), high)``. A fault the bank
        detects at no calibrated strength (limit None), or whose limit times
        the margin lies above ``high``, is left out: a demo valve with it would
        be faulty and shown normal, or found only some of the time, which is
        the bank's sensitivity, not the service's doing.
    """
    lo, hi = (float(x) for x in strength_range)
    margin = float(margin)
    if not margin >= 1.0:
        raise ValueError(f"margin must be >= 1; got {margin!r}")
    ranges = {}
    for fault in faults:
        if detection_limits is None or fault not in detection_limits:
            ranges[fault] = (lo, hi)
            continue
        limit = detection_limits[fault]
        if limit is not None and margin * float(limit) <= hi:
            ranges[fault] = (max(lo, margin * float(limit)), hi)
    return ranges


def bank_demo_faults(bank, strength_range=DEMO_STRENGTH_RANGE):
    """The faults a demo of ``bank`` injects, each with its strength range.

    :func:`demo_faults` of the bank's models and outputs, with the ranges of
    :func:`demo_strength_ranges` from the detection limits of its calibration
    (``strength_range`` for each fault when it has none).

    Returns
    -------
    dict of str to (float, float)
    """
    from nnfdi.fdi.base import bank_outputs

    faults = demo_faults([str(x) for x in bank.fault_labels], bank_outputs(bank))
    section = (getattr(bank, "calibration", None) or {}).get("fdi") or {}
    limits = (section.get("detection_limits") or {}).get("limits")
    return demo_strength_ranges(faults, limits, strength_range)


@dataclass(frozen=True)
class _Injected:
    fault: str
    strength: float
    onset_s: float
    ramp_s: float


class SimulatorSource:
    """Simulated valves: DGen inputs, sensor noise, faults at random times and sizes.

    Each valve is one record of the DABLib port with its own noise seed. A
    share of them (``faulty_share``) get one fault, drawn from ``faults``, with
    a strength uniform in ``strength_range``, an onset uniform in the middle of
    the record, abrupt or incipient (a ramp of 5 to 30 minutes) at random; all
    of it from ``seed``. :meth:`inject` adds a fault to a valve at run time: the
    valve's record is simulated again with it, identical before its onset.

    Parameters
    ----------
    name : str
    valves : list of ValveConfig
    columns : list of str
        ``CV, P1, P2, T1, X, F`` (a bank with ``Ps`` needs another source).
    duration_s : float, default ``nnfdi.defaults.DEMO_DURATION_S``
        Length of the records [s].
    seed : int, default 0
    faulty_share : float, default ``nnfdi.defaults.DEMO_FAULTY_SHARE``
        Share of the valves with a fault drawn at start.
    faults : sequence of str, optional
        Faults to draw from (default: f1 ... f19 but f8 and f14, which X and F
        do not show, see :func:`demo_faults`).
    strength_range : (float, float), default ``nnfdi.defaults.DEMO_STRENGTH_RANGE``
    strength_ranges : mapping of str to (float, float), optional
        A range per fault instead of ``strength_range`` (a demo of a calibrated
        bank draws from its detection limits on, :func:`demo_strength_ranges`).
    start_s : float, default ``nnfdi.defaults.DEFAULT_START_S``
        First time served: the simulator's start-up transient is left out.
    jobs : int, default 1
        Threads simulating the records at start.

    Attributes
    ----------
    injected : dict of str to list
        Per valve, the faults in its record (``fault``, ``strength``,
        ``onset_s``, ``ramp_s``).
    """

    realtime = False

    def __init__(self, name, valves, columns, duration_s=DEMO_DURATION_S, seed=0,
                 faulty_share=DEMO_FAULTY_SHARE, faults=None, strength_range=DEMO_STRENGTH_RANGE,
                 strength_ranges=None, start_s=None,
                 jobs=1):  # fmt: skip
        from nnfdi.defaults import DEFAULT_START_S

        self.name = str(name)
        self.valves = [v.name for v in valves]
        self.columns = list(columns)
        unknown = [c for c in self.columns if c not in ("CV", "P1", "P2", "T1", "X", "F")]
        if unknown:
            raise SourceError(f"the simulator has no signal {', '.join(unknown)}")
        if not duration_s > 0:
            raise SourceError(f"duration_s must be > 0; got {duration_s!r}")
        if not 0.0 <= faulty_share <= 1.0:
            raise SourceError(f"faulty_share must be in [0, 1]; got {faulty_share!r}")
        ranges = {} if strength_ranges is None else dict(strength_ranges)
        for what, bounds in [("strength_range", strength_range)] + [
            (f"strength_ranges[{f!r}]", r) for f, r in ranges.items()
        ]:
            lo, hi = (float(x) for x in bounds)
            if not 0.0 < lo <= hi <= 1.0:
                raise SourceError(f"{what} must be within (0, 1]; got {bounds!r}")
        lo, hi = (float(x) for x in strength_range)
        self.duration_s = float(duration_s)
        self.seed = int(seed)
        self.start_s = DEFAULT_START_S if start_s is None else float(start_s)
        self.jobs = int(jobs)
        self.faults = (
            list(faults)
            if faults is not None
            else demo_faults([f"f{i}" for i in range(1, 20)], self.columns)
        )
        self._records = _TimedRecords(len(self.valves), len(self.columns), 1.0)
        self._lock = threading.Lock()
        self._last_read_t = -math.inf
        self._simulated = False
        rng = np.random.default_rng(self.seed)
        self.injected = {v: [] for v in self.valves}
        n_faulty = int(round(faulty_share * len(self.valves)))
        for i in rng.permutation(len(self.valves))[:n_faulty]:
            fault = str(rng.choice(self.faults))
            strength = float(rng.uniform(*ranges.get(fault, (lo, hi))))
            onset = float(np.floor(rng.uniform(0.25, 0.6) * self.duration_s))
            ramp = float(np.floor(rng.uniform(300.0, 1800.0))) if rng.random() < 0.5 else 0.0
            self.injected[self.valves[i]].append(_Injected(fault, strength, onset, ramp))

    def _config(self, i):
        from nnfdi.damadics import FaultProfile
        from nnfdi.damadics.simulator import SimulationConfig

        profiles = [
            FaultProfile(f.fault, f.strength, onset_s=f.onset_s, ramp_s=f.ramp_s)
            for f in self.injected[self.valves[i]]
        ]
        return SimulationConfig(
            duration_s=self.duration_s, faults=tuple(profiles), noise=True,
            seed=self.seed * 100_003 + i, name=self.valves[i],
        )  # fmt: skip

    def _store(self, i, record):
        keep = record["t"].to_numpy() >= self.start_s
        t = record["t"].to_numpy()[keep]
        self._records.set(i, t, record[self.columns].to_numpy(dtype=np.float64)[keep])

    def simulate(self, progress=None):
        """Simulate every valve's record now (``start`` does it too)."""
        from nnfdi.damadics.simulator import simulate_many

        configs = [self._config(i) for i in range(len(self.valves))]
        for i, record in enumerate(simulate_many(configs, n_jobs=self.jobs, progress=progress)):
            self._store(i, record)
        self._simulated = True

    async def start(self):
        import asyncio

        if not self._simulated:
            await asyncio.to_thread(self.simulate)

    async def stop(self):
        return None

    def inject(self, valve, fault, strength, onset_s=None, ramp_s=0.0):
        """Inject a fault into a valve's record from ``onset_s`` on (default: just after now).

        The default onset is 1 s after the last time read. The record is
        simulated again with the fault (the same noise, so the
        same samples before the onset); it takes a fraction of a second.

        Raises
        ------
        KeyError
            An unknown valve.
        SourceError
            A fault the demo does not know, a strength outside (0, 1], an onset
            outside the record.
        """
        from nnfdi.damadics.simulator import run_config

        if valve not in self.injected:
            raise KeyError(f"no valve {valve!r} in the demo")
        if fault not in self.faults:
            raise SourceError(
                f"{fault!r} is not one of the demo's faults ({', '.join(self.faults)})"
            )
        strength = float(strength)
        if not 0.0 < strength <= 1.0:
            raise SourceError(f"strength must be in (0, 1]; got {strength!r}")
        if onset_s is None:
            last = self._last_read_t if math.isfinite(self._last_read_t) else self.start_s
            onset_s = float(math.floor(last)) + 1.0
        if not self.start_s <= onset_s < self.duration_s:
            raise SourceError(f"onset {onset_s} s is outside the record [{self.start_s}, "
                              f"{self.duration_s}) s")  # fmt: skip
        with self._lock:
            faults = [f for f in self.injected[valve] if f.fault != fault]
            faults.append(_Injected(fault, strength, float(onset_s), float(ramp_s)))
            self.injected[valve] = faults
            i = self.valves.index(valve)
            self._store(i, run_config(self._config(i)))
        return {"valve": valve, "fault": fault, "strength": strength, "onset_s": float(onset_s)}

    @property
    def first_t(self):
        """float: the first time served [s]."""
        return self.start_s

    def read(self, t):
        self._last_read_t = max(self._last_read_t, float(t))
        return self._records.read(t)

    @property
    def exhausted(self):
        return self._simulated and self._last_read_t >= self.duration_s - 1.0

    def status(self):
        return {"connected": self._simulated, "reconnects": 0, "last_error": None}

    def faults_of(self, valve):
        """list of dict: a valve's faults (``fault``, ``strength``, ``onset_s``, ``ramp_s``)."""
        return [asdict(f) for f in self.injected[valve]]

    def scenario(self):
        """list of dict: every valve's injected faults (for the page and the soak's scoring)."""
        return [{"valve": v, "faults": self.faults_of(v)} for v in self.valves]
