"""The decision over records and streams: diagnosis, monitoring, and their text.

Holds ``diagnose_record`` and ``diagnose`` (``nnfdi.diagnose``: a record or a file of it),
``monitor`` (``nnfdi.monitor``: the streaming decision block), ``monitor_stream`` (CSV
lines as they arrive, ``nnfdi monitor``) with its ``MonitorSummary``, and
``describe_decision`` (one line for a decision).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from nnfdi.damadics.records import record_columns
from nnfdi.defaults import DEFAULT_SCHEME, DEFAULT_START_S, DEFAULT_WINDOW_S
from nnfdi.fdi.base import bank_outputs


def _check_start(start_s):
    start = float(start_s)
    if not math.isfinite(start):
        raise ValueError(f"start time must be finite, got {start_s!r}")
    return start


def diagnose_record(bank, record: pd.DataFrame, window: float | None = DEFAULT_WINDOW_S,
                    scheme: str = DEFAULT_SCHEME, start_s: float | None = DEFAULT_START_S,
                    **options):  # fmt: skip
    """Run the decision block over a record (see :class:`nnfdi.fdi.Diagnoser`).

    ``window`` is T in s (None or inf: everything since tau). ``start_s``
    leaves out the samples before that time (None keeps all); records of
    the simulator need 20 s for their start-up transient (what
    ``RecordSettings.discard_s`` drops from training records). Returns the
    :class:`nnfdi.fdi.DiagnosisResult`.
    """
    from nnfdi.fdi import Diagnoser

    if window is not None and math.isinf(window):
        window = None
    if start_s is not None and "t" in record.columns:
        start = _check_start(start_s)
        record = record[record["t"].to_numpy(dtype=np.float64) >= start]
        if record.empty:
            raise ValueError(f"the record has no sample at or after t = {start:g} s")
    return Diagnoser(bank, window=window, scheme=scheme, **options).run(record)


def _decision_key(d) -> tuple:
    # before detection the single stage's leaning is not a decision; a size estimate
    # is worth a new line when it moves by a step of the reporting resolution
    strength = getattr(d, "strength", math.nan)
    size = round(strength * 10) if strength == strength else None
    return (d.detected, d.group, d.isolated, d.most_probable if d.detected else None, size)


def describe_decision(d, with_time: bool = True) -> str:
    """One line for a monitor decision (:class:`nnfdi.fdi.SampleDecision`).

    ``with_time``: begin with the sample's time, ``t=... s: ``.
    """
    head = f"t={d.t:g} s: " if with_time else ""
    if not d.detected:
        text = f"{head}no fault detected"
        if d.most_probable != "fault-free":
            text += f" (single stage leans to {d.most_probable})"
        return text
    parts = [f"{head}fault detected at {d.detection_time:g} s"]
    if d.group:
        parts.append(f"group {d.group} {{{', '.join(d.candidates)}}}")
    if d.isolated:
        parts.append(f"isolated by thresholds: {d.isolated}")
    probs = dict(zip(d.candidates, d.candidate_probabilities, strict=False))
    p = probs.get(d.most_probable)
    text = f"most probable {d.most_probable}"
    if p is not None and p == p:
        text += f" (P={p:.3f}, CF={d.confidence:.3f})"
        close = [f"{c} (P={q:.3f})" for c, q in probs.items() if c != d.most_probable
                 and q == q and q >= 0.5 * p]  # fmt: skip
        if close:
            text += f", cannot be told from {', '.join(close)}"
    strength = getattr(d, "strength", math.nan)
    if strength == strength:
        text += f", strength {strength:.2f} [{d.strength_low:.2f}, {d.strength_high:.2f}]"
        if d.growth_per_hour == d.growth_per_hour:
            text += f", growing {d.growth_per_hour:+.3f}/h"
    parts.append(text)
    return "; ".join(parts)


@dataclass
class MonitorSummary:
    """What a :func:`monitor_stream` run has done so far, updated after every line.

    Attributes
    ----------
    lines : int
        Lines read, the header included.
    samples : int
        Samples given to the decision engine (those before ``start_s`` are read,
        not diagnosed, and not counted).
    skipped : int
        Lines that are no sample: not parsable, refused by the engine, or an
        incomplete last line (blank lines are not counted).
    changes : int
        Decision lines yielded.
    alarms : int
        Alarms raised (ISA-18.2 ``raised`` events of the alarm layer, the
        detection alarm included).
    last_t : float or None
        Time of the last sample diagnosed [s].
    decision : str or None
        The last decision (:func:`describe_decision` without the time).
    replayed : int
        Samples at or before the time of a resumed state, skipped.
    events : int
        Alarm events (raised, returned, cleared, data-quality suspensions, ...).
    chamber_age : float or None
        For a bank with an age-aware NNFM(0): the estimated chamber age the next
        sample is decided at.
    undecided : int
        Samples of ``samples`` whose data quality suspended the decision (absent,
        invalid, frozen, refilling or outside the training envelope).
    """

    lines: int = 0
    samples: int = 0
    skipped: int = 0
    changes: int = 0
    alarms: int = 0
    last_t: float | None = None
    decision: str | None = None
    replayed: int = 0
    events: int = 0
    chamber_age: float | None = None
    undecided: int = 0

    def describe(self, ending: str = "end of input") -> str:
        """One line: ``monitor: <ending> after line N: ...; final decision: ...``."""
        upto = "" if self.last_t is None else f" up to t = {self.last_t:g} s"

        def count(n: int, word: str) -> str:
            return f"{n} {word}{'' if n == 1 else 's'}"

        replayed = f", {count(self.replayed, 'sample')} already done" if self.replayed else ""
        age = "" if self.chamber_age is None else f"; estimated chamber age {self.chamber_age:.3g}"
        return (
            f"monitor: {ending} after line {self.lines}: "
            f"{count(self.samples, 'sample')} diagnosed{upto}{replayed}"
            f"{f' ({self.undecided} not decided: data quality)' if self.undecided else ''}, "
            f"{count(self.skipped, 'line')} skipped, {count(self.changes, 'decision change')}, "
            f"{count(self.alarms, 'alarm')} raised; "
            f"final decision: {self.decision or 'none (no sample)'}{age}"
        )


def monitor_stream(bank, lines: Iterable[str], window: float | None = DEFAULT_WINDOW_S,
                   scheme: str = DEFAULT_SCHEME, start_s: float | None = DEFAULT_START_S, *,
                   on_problem: Callable[[str], None] | None = None,
                   summary: MonitorSummary | None = None, valve: str = "valve",
                   events: str | Path | None = None, state: str | Path | None = None,
                   checkpoint_every: int | None = None, alarm_settings=None,
                   **options):  # fmt: skip
    """Diagnose CSV lines as they arrive; yield a line whenever the decision or an alarm changes.

    Parameters
    ----------
    bank : ModelBank
        Calibrated bank.
    lines : iterable of str
        CSV text: a header naming at least ``t, CV, P1, P2, T1`` and the bank's
        outputs (a UTF-8 byte-order mark before it is dropped), then one sample per
        line (1 s sampling; empty fields are missing values). Lines read from a
        file or a pipe keep their line ends: a last line without one is
        incomplete (a file still being written) and ignored.
    window, scheme, **options
        As in :class:`nnfdi.fdi.Diagnoser`.
    start_s : float or None
        Samples before this time are read but not diagnosed (None: all).
    on_problem : callable, optional
        Called with a one-line message ("line N: ...; expected ...") for every
        line that is no sample: wrong number of fields, a value that is not a
        number, a time that is not a finite number, does not increase or is off
        the grid of the sampling period, a sample the decision engine refuses,
        an incomplete last line. The line is skipped and the run goes on; its time
        is an absent sample for the decision engine (a gap, filled with missing
        samples, never an alarm of its own). Default: a
        :class:`nnfdi._io.LineWarning` (:class:`~nnfdi._io.IncompleteLineWarning`
        for the last line).
    summary : MonitorSummary, optional
        Filled in as the lines go (also when the caller stops early, e.g. on
        Ctrl-C): samples, skipped lines, decision changes, alarms, last decision.
    valve : str, default "valve"
        Name of the valve in the alarm events.
    events : path, optional
        SQLite event store of the alarms (:class:`nnfdi.service.EventStore`).
    state : path, optional
        State file: resumed from when it exists (the samples at or before its
        time are skipped, so the same input can be given again after a crash),
        written every ``checkpoint_every`` samples and at the end
        (:class:`nnfdi.service.MonitoringSession`).
    checkpoint_every : int, optional
        Samples between checkpoints of ``state`` (default
        ``nnfdi.service.DEFAULT_CHECKPOINT_EVERY``).
    alarm_settings : AlarmSettings or dict, optional
        Delays, hysteresis and chattering rule of the alarms.

    Yields
    ------
    str
        A description of the decision (see :func:`describe_decision`) at the
        first sample and whenever detection, group, threshold isolation or the
        most probable fault changes; ``t=... s: alarm: <message>`` for each
        alarm event (ISA-18.2 state changes, data-quality suspensions); and, for
        a bank with an age-aware NNFM(0), a line when it takes over from NNFM(0).

    Raises
    ------
    nnfdi._io.CsvInputError
        The input holds no header, or the header lacks a column the bank needs.
    """
    from nnfdi.fdi import Diagnoser
    from nnfdi.service import DEFAULT_CHECKPOINT_EVERY, MonitoringSession

    if window is not None and math.isinf(window):
        window = None
    start = -math.inf if start_s is None else _check_start(start_s)
    diagnoser = Diagnoser(bank, window=window, scheme=scheme, **options)
    session = MonitoringSession(
        diagnoser, valve, alarm_settings, events=events, state=state,
        checkpoint_every=checkpoint_every or DEFAULT_CHECKPOINT_EVERY,
    )  # fmt: skip
    try:
        yield from _monitor_lines(session, bank, lines, start, on_problem, summary)
    finally:
        session.close()


def _monitor_lines(session, bank, lines, start, on_problem, summary):
    """The loop of :func:`monitor_stream` over an open session."""
    import warnings

    from nnfdi._io import CsvLineReader, IncompleteLineWarning, LineWarning
    from nnfdi.fdi import RecordError, read_calibration

    summary = MonitorSummary() if summary is None else summary
    columns = record_columns(bank_outputs(bank))
    reader = CsvLineReader(columns, dt=float(read_calibration(bank, require=False)[2]))

    def problem(message: str, last: bool = False) -> None:
        summary.skipped += 1
        if on_problem is not None:
            on_problem(message)
        else:
            warnings.warn(message, IncompleteLineWarning if last else LineWarning, stacklevel=3)

    iterator = iter(lines)
    reader.header(iterator)
    number = summary.lines = reader.header_line
    last = None
    monitor = session.monitor
    ageing = getattr(bank, "ageing_model", None) is not None and monitor.chamber_age is not None
    aged = ageing and bank.aged(monitor.chamber_age)
    for line in iterator:
        number += 1
        summary.lines = number
        previous_t = reader.last_t
        values, why = reader.parse(line, number)
        if values is None:
            if why is not None:
                problem(why, last=not line.endswith(("\n", "\r")))
            continue
        if values[0] < start:  # columns begin with t
            continue
        try:
            decisions, events = session.update(dict(zip(columns, values, strict=True)))
        except RecordError as exc:
            reader.last_t = previous_t
            problem(f"line {number}: {exc}")
            continue
        if not decisions:  # done before the state was saved
            summary.replayed += 1
            continue
        decision = decisions[-1]
        summary.samples += 1
        summary.undecided += decision.quality != "ok"
        summary.last_t = decision.t
        summary.decision = describe_decision(decision, with_time=False)
        key = _decision_key(decision)
        if key != last:
            last = key
            summary.changes += 1
            yield describe_decision(decision)
        if ageing:
            summary.chamber_age = monitor.chamber_age
            if not aged and bank.aged(summary.chamber_age):
                aged = True
                yield (
                    f"t={decision.t:g} s: the age-aware NNFM(0) decides from the next sample on, "
                    f"at an estimated chamber age of {summary.chamber_age:.3g}, with its "
                    "thresholds"
                )
        for event in events:
            summary.events += 1
            summary.alarms += event.kind == "raised"
            yield f"t={event.t:g} s: alarm: {event.message}"


def diagnose(bank, data, window: float | None = DEFAULT_WINDOW_S, scheme: str = DEFAULT_SCHEME,
             start_s: float | None = DEFAULT_START_S, **options):  # fmt: skip
    """Detect and isolate faults in a record (``nnfdi diagnose``).

    Parameters
    ----------
    bank : ModelBank
        A calibrated bank.
    data : DataFrame or path
        The record, or a ``.csv`` / ``.parquet`` file of it (columns ``t, CV,
        P1, P2, T1`` and the bank's outputs, 1 s samples).
    window, scheme, start_s, **options
        As in :func:`diagnose_record`.

    Returns
    -------
    DiagnosisResult
        ``.diagnosis`` the decision at the end, ``.table`` the per-sample table.
    """
    from nnfdi.damadics.inputs import read_table

    record = data if isinstance(data, pd.DataFrame) else read_table(data, record=True)
    return diagnose_record(bank, record, window=window, scheme=scheme, start_s=start_s, **options)


def monitor(bank, window: float | None = DEFAULT_WINDOW_S, scheme: str = DEFAULT_SCHEME,
            **options):  # fmt: skip
    """A streaming decision block over a bank (``nnfdi monitor``).

    Parameters
    ----------
    bank : ModelBank
        A calibrated bank.
    window, scheme, **options
        As in :class:`nnfdi.fdi.Diagnoser`.

    Returns
    -------
    Monitor
        ``update(sample)`` takes one sample (a mapping with ``t, CV, P1, P2,
        T1`` and the bank's outputs) and returns its ``SampleDecision``; the
        same decisions as :func:`diagnose` over the same samples.
    """
    from nnfdi.fdi import Diagnoser

    if window is not None and math.isinf(window):
        window = None
    return Diagnoser(bank, window=window, scheme=scheme, **options).monitor()
