"""One valve's monitoring session: decisions, alarms, events and checkpoints that survive restarts.

A :class:`MonitoringSession` chains the decision block's :class:`~nnfdi.fdi.Monitor`,
the ISA-18.2 :class:`~nnfdi.service.AlarmHandler` and, optionally, an SQLite
:class:`~nnfdi.service.EventStore` and a state file. What makes a restart lose
and duplicate nothing:

- the events of each sample are stored (one transaction) before the sample is
  counted as done;
- every ``checkpoint_every`` samples, and when the session closes, the whole
  state (the monitor's and the alarms') is written atomically to the state file;
- a session started on an existing state file resumes from it, and skips the
  samples at or before the saved time; the samples after it are processed again,
  which gives the same events again, and the store keeps each event once.

So a monitor killed at any moment and restarted on the same input (a file
re-read from its start, or a historian replayed from the checkpoint) ends with
the events of an uninterrupted run.
"""

from __future__ import annotations

import math
from pathlib import Path

from nnfdi.defaults import CHECKPOINT_EVERY as DEFAULT_CHECKPOINT_EVERY

from .alarms import AlarmHandler
from .events import EventStore

__all__ = ["MonitoringSession", "DEFAULT_CHECKPOINT_EVERY"]


def _sample_time(sample):
    try:
        t = sample["t"] if hasattr(sample, "keys") else sample[0]
        return float(t)
    except (KeyError, IndexError, TypeError, ValueError):
        return math.nan


class MonitoringSession:
    """A valve's monitor with its alarms, event store and restartable state.

    Parameters
    ----------
    diagnoser : nnfdi.fdi.Diagnoser
        The decision block's configuration and calibrated bank.
    valve : str, default "valve"
        Name of the valve in the events.
    alarm_settings : AlarmSettings, dict or None
        See :class:`~nnfdi.service.AlarmHandler`.
    events : str or Path, optional
        SQLite event store (created if absent).
    state : str or Path, optional
        State file; resumed from when it exists, written every
        ``checkpoint_every`` samples and by :meth:`close`.
    checkpoint_every : int, default ``nnfdi.defaults.CHECKPOINT_EVERY``
        Samples between two checkpoints.

    Attributes
    ----------
    monitor : nnfdi.fdi.Monitor
    alarms : AlarmHandler
    resumed : bool
        The session started from a saved state.
    n_skipped : int
        Samples skipped because they were at or before the resumed time.
    n_events : int
        Events raised since the session started (stored or not).
    """

    def __init__(
        self,
        diagnoser,
        valve="valve",
        alarm_settings=None,
        events=None,
        state=None,
        checkpoint_every=DEFAULT_CHECKPOINT_EVERY,
    ):
        if not isinstance(checkpoint_every, int) or checkpoint_every < 1:
            raise ValueError(f"checkpoint_every must be an int >= 1; got {checkpoint_every!r}")
        labels = [str(x) for x in diagnoser.bank.fault_labels][1:]
        self.monitor = diagnoser.monitor()
        self.alarms = AlarmHandler(alarm_settings, valve=valve, labels=labels)
        self.valve = valve
        self.state_path = None if state is None else Path(state)
        self.checkpoint_every = checkpoint_every
        self.resumed = False
        self.n_skipped = 0
        self.n_events = 0
        self._since_checkpoint = 0
        self._rearmed_at = None  # samples up to a re-arm are not decided again after a restart
        if self.state_path is not None and self.state_path.exists():
            extra = self.monitor.load_state(self.state_path) or {}
            if extra.get("valve") != valve or "alarms" not in extra:
                raise ValueError(
                    f"{self.state_path}: state of valve {extra.get('valve')!r}, not {valve!r}"
                )
            self.alarms = AlarmHandler.from_state_dict(extra["alarms"])
            self._rearmed_at = extra.get("rearmed_at")
            self.resumed = True
        self.store = None if events is None else EventStore(events)

    @property
    def last_t(self):
        """float or None: time of the last sample processed, or of the last re-arm (s)."""
        return self.monitor.last_t if self.monitor.last_t is not None else self._rearmed_at

    def update(self, sample):
        """Process one sample: decisions, alarm events, storage and checkpoint.

        Parameters
        ----------
        sample : mapping or sequence
            As :meth:`nnfdi.fdi.Monitor.update`.

        Returns
        -------
        decisions : list of SampleDecision
            The decisions of the absent samples filled before this one, then
            its own; empty for a sample at or before the resumed time.
        events : list of AlarmEvent
            The alarm events of those decisions.
        """
        last = self.last_t
        if last is not None and _sample_time(sample) <= last:
            self.n_skipped += 1
            return [], []
        decisions = self.monitor.update_all(sample)
        events = []
        for decision in decisions:
            events.extend(self.alarms.update(decision))
        if events:
            self.n_events += len(events)
            if self.store is not None:
                self.store.append(events)
        self._since_checkpoint += len(decisions)
        if self.state_path is not None and self._since_checkpoint >= self.checkpoint_every:
            self.checkpoint()
        return decisions, events

    def rearm(self, t, user=None, comment=None):
        """Re-arm the decision after the valve was repaired: the monitor starts afresh.

        A detection latches (the decision block's rule); re-arming clears it.
        The monitor is reset (its regressors refill from the next samples, as
        at a start), the alarms keep their states and follow the fresh
        decisions, and the state file is written at once, so that a restart
        does not bring the old detection back.

        Parameters
        ----------
        t : float
            Time [s] of the re-arm, not before the last sample's.
        user, comment : str, optional

        Returns
        -------
        list of AlarmEvent
            The ``rearmed`` event (stored when the session has a store).
        """
        events = self.alarms.rearmed(t, user=user, comment=comment)
        self.monitor.reset()
        self._rearmed_at = float(t)
        self.record(events)
        if self.state_path is not None:
            self.checkpoint()
        return events

    def record(self, events):
        """Store operator events (from ``alarms.acknowledge``, ``alarms.shelve``, ...)."""
        events = list(events)
        self.n_events += len(events)
        if self.store is not None and events:
            self.store.append(events)
        return events

    def checkpoint(self):
        """Write the state file now (atomically); no-op without one."""
        self._since_checkpoint = 0
        if self.state_path is None:
            return None
        extra = {"valve": self.valve, "alarms": self.alarms.state_dict(),
                 "rearmed_at": self._rearmed_at}  # fmt: skip
        return self.monitor.save_state(self.state_path, extra=extra)

    def summary(self):
        """dict: last time, samples, skipped samples, events, the alarms' summary."""
        return {
            "valve": self.valve,
            "last_t": self.last_t,
            "samples": self.monitor.n_samples,
            "skipped_at_resume": self.n_skipped,
            "resumed": self.resumed,
            "events": self.n_events,
            "alarms": self.alarms.summary(),
        }

    def close(self):
        """Checkpoint and close the event store."""
        if self.monitor.n_samples:
            self.checkpoint()
        if self.store is not None:
            self.store.close()
            self.store = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
