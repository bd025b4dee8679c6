"""Alarms after ISA-18.2 on the decisions of the monitor.

An :class:`AlarmHandler` reads the :class:`~nnfdi.fdi.SampleDecision` of each
sample of one valve and keeps one alarm per fault label (``"f1"`` ... ``"f19"``)
and one detection alarm (``"fault"``). Each alarm has an *alarm condition*
(with hysteresis on the probability P and the confidence factor CF), an
*activity* (the condition after the on- and off-delays) and an ISA-18.2
*state* (:class:`AlarmState`); every state change is an :class:`AlarmEvent`.
Time comes only from the decisions (``decision.t``) and from the times given to
the operator actions, never from the clock, so a replay gives the same events.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, fields
from enum import StrEnum
from types import SimpleNamespace

__all__ = [
    "AlarmBoard",
    "AlarmError",
    "AlarmEvent",
    "AlarmHandler",
    "AlarmSettings",
    "AlarmState",
    "AlarmStatus",
    "EVENT_KINDS",
    "QUALITY_EVENT",
    "DIAGNOSIS_EVENT",
]

#: Label of the decision before any fault (``nnfdi.fdi.base.FAULT_FREE``, written again here
#: so that the alarm layer imports nothing of the decision block).
FAULT_FREE = "fault-free"
#: ``alarm`` field of the events that mark a suspended decision (data quality not ok).
QUALITY_EVENT = "data-quality"
#: ``alarm`` field of the events of the decision itself (an operator's re-arm).
DIAGNOSIS_EVENT = "diagnosis"
#: Kinds of :class:`AlarmEvent`.
EVENT_KINDS = (
    "raised",
    "acknowledged",
    "returned",
    "cleared",
    "shelved",
    "unshelved",
    "removed-from-service",
    "returned-to-service",
    "chattering",
    "suspended",
    "resumed",
    "rearmed",
)
#: Tolerance [s] of the delays, the chatter window and the shelve expiry: times that are sums
#: of sampling periods are not exact, so a delay of 10 s is met 10 s - 1 us after its start.
TIME_TOLERANCE_S = 1e-6

_HANDLER_FORMAT = "nnfdi-alarm-handler"
_BOARD_FORMAT = "nnfdi-alarm-board"
_STATE_VERSION = 1
_NAN = math.nan
_EXPIRED = "shelve expired"


class AlarmError(ValueError):
    """An alarm operation, setting or saved state that cannot be honoured."""


class AlarmState(StrEnum):
    """ISA-18.2 state of one alarm (the value is the member's name).

    NORMAL
        Condition clear, nothing to acknowledge.
    UNACKNOWLEDGED
        Active, not yet acknowledged: the operator must respond.
    ACKNOWLEDGED
        Active and acknowledged.
    RTN_UNACK
        Returned to normal while unacknowledged.
    SHELVED
        Suppressed by the operator, for a time or until unshelved: the
        condition is still followed but raises nothing.
    OUT_OF_SERVICE
        Suppressed for maintenance until returned to service; as shelved,
        without expiry.
    """

    NORMAL = "NORMAL"
    UNACKNOWLEDGED = "UNACKNOWLEDGED"
    ACKNOWLEDGED = "ACKNOWLEDGED"
    RTN_UNACK = "RTN_UNACK"
    SHELVED = "SHELVED"
    OUT_OF_SERVICE = "OUT_OF_SERVICE"


def _real(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise AlarmError(f"{name} must be a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class AlarmSettings:
    """How decisions become alarms.

    Parameters
    ----------
    on_delay_s : float, default 10.0
        The condition must hold this long [s] before the alarm activates. The
        decision already sums the residuals over a window (50 s by default),
        so a real fault holds its condition for many windows; 10 s (10
        samples of the plant) removes the blips of a few samples that the
        window's edges and the isolation's hand-overs leave.
    off_delay_s : float, default 30.0
        The condition must be clear this long [s] before the alarm returns to
        normal. Longer than the on-delay: an alarm that has been raised is
        worth keeping a little longer rather than returning and coming back.
    p_on, p_off : float, default 0.5 and 0.4
        Hysteresis on the probability P_i of the fault (0 <= p_off < p_on
        <= 1). P_i >= 0.5 says that the fault outweighs all other candidates
        together, which no fault reaches while the probabilities are spread
        evenly over two or more candidates (1/n <= 0.5); between 0.4 and 0.5
        the condition holds once it was met, so a P wandering around 0.5 does
        not switch it on and off.
    cf_on, cf_off : float, default 0.3 and 0.2
        Hysteresis on the confidence factor CF = (P_max - P_second) / P_max
        (0 <= cf_off < cf_on <= 1). CF >= 0.3 asks the runner-up to be below
        70 % of the most probable fault: a clear winner, not a tie; the
        condition holds down to 0.2.
    detection_alarm : str or None, default "fault"
        Name of the alarm whose condition is the latched detection, so that a
        detection is seen even when no fault passes the P and CF test; None
        for none.
    chatter_window_s : float, default 60.0
        Window [s] of the chattering count.
    chatter_count : int, default 3
        Activations of one alarm within the window that make it chattering
        (ISA-18.2's rule of thumb: 3 in 60 s). With the default delays an
        alarm cannot chatter: it activates at most every on_delay_s +
        off_delay_s = 40 s.

    Notes
    -----
    The condition of fault i becomes true when the decision is detected,
    names i as most probable, P_i >= p_on and CF >= cf_on; it stays true
    until P_i < p_off, CF < cf_off, another label is most probable or the
    detection is off. A NaN P or CF fails both tests.
    """

    on_delay_s: float = 10.0
    off_delay_s: float = 30.0
    p_on: float = 0.5
    p_off: float = 0.4
    cf_on: float = 0.3
    cf_off: float = 0.2
    detection_alarm: str | None = "fault"
    chatter_window_s: float = 60.0
    chatter_count: int = 3

    def __post_init__(self):
        for f in fields(self):
            if f.name not in ("detection_alarm", "chatter_count"):
                object.__setattr__(self, f.name, _real(getattr(self, f.name), f.name))
        if self.on_delay_s < 0 or self.off_delay_s < 0:
            raise AlarmError(
                f"delays must be >= 0, got on_delay_s={self.on_delay_s}, "
                f"off_delay_s={self.off_delay_s}"
            )
        for low, high in (("p_off", "p_on"), ("cf_off", "cf_on")):
            lo, hi = getattr(self, low), getattr(self, high)
            if not 0 <= lo < hi <= 1:
                raise AlarmError(f"need 0 <= {low} < {high} <= 1, got {low}={lo}, {high}={hi}")
        if self.chatter_window_s <= 0:
            raise AlarmError(f"chatter_window_s must be > 0, got {self.chatter_window_s}")
        count = self.chatter_count
        if isinstance(count, bool) or not isinstance(count, numbers.Integral) or count < 2:
            raise AlarmError(f"chatter_count must be an integer >= 2, got {count!r}")
        object.__setattr__(self, "chatter_count", int(count))
        name = self.detection_alarm
        if name is not None and (
            not isinstance(name, str)
            or not name
            or name in (FAULT_FREE, QUALITY_EVENT, DIAGNOSIS_EVENT)
        ):
            raise AlarmError(
                f"detection_alarm must be None or a name other than {FAULT_FREE!r}, "
                f"{QUALITY_EVENT!r} and {DIAGNOSIS_EVENT!r}, got {name!r}"
            )

    def to_dict(self) -> dict:
        """Plain-data form."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, d) -> AlarmSettings:
        """Settings from :meth:`to_dict` (unknown keys are an error)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise AlarmError(f"unknown alarm settings {unknown}; known: {sorted(known)}")
        return cls(**d)


def _settings(settings) -> AlarmSettings:
    if settings is None:
        return AlarmSettings()
    if isinstance(settings, AlarmSettings):
        return settings
    if isinstance(settings, dict):
        return AlarmSettings.from_dict(settings)
    raise AlarmError(f"settings must be AlarmSettings, a dict or None, got {type(settings)}")


def _float(x):
    return _NAN if x is None else float(x)


def _none_if_nan(x):
    return None if x is None or math.isnan(x) else float(x)


_FLOAT_FIELDS = ("probability", "confidence", "strength", "strength_low", "strength_high")


@dataclass(frozen=True, eq=False)
class AlarmEvent:
    """A change of an alarm at one time.

    Attributes
    ----------
    t : float
        Time [s]: of the decision, or given to the operator action.
    valve : str
    alarm : str
        Fault label, the detection alarm's name, or ``QUALITY_EVENT``.
    kind : str
        One of ``EVENT_KINDS``: ``raised`` (to UNACKNOWLEDGED),
        ``acknowledged``, ``returned`` (to RTN_UNACK), ``cleared`` (from
        ACKNOWLEDGED to NORMAL), ``shelved``, ``unshelved``,
        ``removed-from-service``, ``returned-to-service``, ``chattering``
        (state unchanged), ``suspended`` / ``resumed`` for the decision
        (``alarm`` is ``QUALITY_EVENT``, the states are data-quality states),
        and ``rearmed`` when an operator re-arms the decision (``alarm`` is
        ``DIAGNOSIS_EVENT``, the states ``detected`` or ``not detected`` and
        ``armed``).
    state_from, state_to : str
        ISA-18.2 states (:class:`AlarmState` values).
    probability, confidence : float
        P of the alarm's fault (of the most probable one for the detection
        alarm) and CF, at the decision (at the last decision with good data
        for an operator action); NaN when not known.
    strength, strength_low, strength_high : float
        Its estimated size and interval (NaN when not estimated).
    message : str
        One line for the operator.
    user, comment : str or None
        Who acted and why (operator actions).
    until_t : float or None
        End of a shelve [s].

    Two events are equal when their fields are, NaN equal to NaN.
    """

    t: float
    valve: str
    alarm: str
    kind: str
    state_from: str
    state_to: str
    probability: float = _NAN
    confidence: float = _NAN
    strength: float = _NAN
    strength_low: float = _NAN
    strength_high: float = _NAN
    message: str = ""
    user: str | None = None
    comment: str | None = None
    until_t: float | None = None

    def to_dict(self) -> dict:
        """JSON-able dict of the fields (NaN as None)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in _FLOAT_FIELDS:
            d[name] = _none_if_nan(d[name])
        d["state_from"], d["state_to"] = str(self.state_from), str(self.state_to)
        return d

    @classmethod
    def from_dict(cls, d) -> AlarmEvent:
        """Event from :meth:`to_dict` (None as NaN)."""
        d = dict(d)
        for name in _FLOAT_FIELDS:
            d[name] = _float(d.get(name))
        return cls(**d)

    def __eq__(self, other):
        if not isinstance(other, AlarmEvent):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self):
        return hash((self.t, self.valve, self.alarm, self.kind))


@dataclass(frozen=True)
class AlarmStatus:
    """Current state of one alarm.

    Attributes
    ----------
    valve, alarm : str
    state : AlarmState
    active : bool
        The condition after the delays (followed while shelved too).
    since : float
        Time [s] of the last change of state.
    until_t : float or None
        End of the shelve.
    """

    valve: str
    alarm: str
    state: AlarmState
    active: bool
    since: float
    until_t: float | None = None


def _natural_key(name):
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name)]


def _fmt(x):
    return f"{x:.2f}"


class _Alarm:
    """Bookkeeping of one alarm (plain data, see ``AlarmHandler.state_dict``)."""

    __slots__ = (
        "name",
        "condition",
        "active",
        "acked",
        "suppression",
        "until_t",
        "pending_since",
        "active_since",
        "active_time_s",
        "activations",
        "acknowledgements",
        "activation_times",
        "chattering",
        "chattering_episodes",
        "max_in_window",
        "since",
    )

    def __init__(self, name, since):
        self.name = name
        self.condition = False  # the condition after hysteresis
        self.active = False  # the condition after the delays
        self.acked = True  # nothing (left) to acknowledge
        self.suppression = None  # None, SHELVED or OUT_OF_SERVICE
        self.until_t = None
        self.pending_since = None  # start of a pending on- or off-delay
        self.active_since = None
        self.active_time_s = 0.0
        self.activations = 0
        self.acknowledgements = 0
        self.activation_times = []  # within the chatter window
        self.chattering = False
        self.chattering_episodes = 0
        self.max_in_window = 0
        self.since = since

    @property
    def state(self):
        if self.suppression is not None:
            return self.suppression
        if self.active:
            return AlarmState.ACKNOWLEDGED if self.acked else AlarmState.UNACKNOWLEDGED
        return AlarmState.NORMAL if self.acked else AlarmState.RTN_UNACK

    def to_dict(self):
        d = {k: getattr(self, k) for k in self.__slots__}
        d["activation_times"] = list(self.activation_times)
        d["suppression"] = None if self.suppression is None else str(self.suppression)
        return d

    @classmethod
    def from_dict(cls, d):
        a = cls(d["name"], d["since"])
        for k in cls.__slots__:
            setattr(a, k, d[k])
        a.activation_times = [float(x) for x in d["activation_times"]]
        a.suppression = None if d["suppression"] is None else AlarmState(d["suppression"])
        return a


def _decision_quality(decision):
    quality = getattr(decision, "quality", None)
    if quality is None:
        return "missing" if getattr(decision, "missing", False) else "ok"
    return str(quality)


_SNAPSHOT_FIELDS = ("most_probable", "confidence", "strength", "strength_low", "strength_high")


class AlarmHandler:
    """ISA-18.2 alarms of one valve, fed with the monitor's decisions.

    Parameters
    ----------
    settings : AlarmSettings, dict or None
        Delays, hysteresis and chattering rule; None for the defaults.
    valve : str, default "valve"
        Name of the valve in the events.
    labels : iterable of str, optional
        Fault labels the operator actions may name (a bank's faulty models);
        others raise :class:`AlarmError`. None accepts any name.

    Notes
    -----
    ``update(decision)`` per sample returns the events of that sample. A
    decision whose data quality is not ``"ok"`` (``decision.quality``; a
    decision without that attribute is ``"missing"`` when
    ``decision.missing``) suspends the alarms: their conditions are held,
    nothing is raised nor cleared, and a pending delay starts again at the
    next good sample (a delay is a time the condition was seen). The
    suspension and its end are events ``suspended`` and ``resumed``.

    The transitions (ISA-18.2): NORMAL to UNACKNOWLEDGED when the condition
    has held for the on-delay (``raised``); UNACKNOWLEDGED to ACKNOWLEDGED by
    :meth:`acknowledge`; UNACKNOWLEDGED to RTN_UNACK when it has been clear
    for the off-delay (``returned``); ACKNOWLEDGED to NORMAL likewise
    (``cleared``); RTN_UNACK to NORMAL by :meth:`acknowledge`; RTN_UNACK to
    UNACKNOWLEDGED when active again (``raised``). Any state to SHELVED by
    :meth:`shelve` and back by :meth:`unshelve` or the shelve's expiry, to
    UNACKNOWLEDGED if the alarm is active then, else NORMAL; the same for
    OUT_OF_SERVICE (:meth:`remove_from_service`,
    :meth:`return_to_service`). Decisions and operator actions must come in
    time order; at a time past a shelve's end, the alarm is unshelved before
    anything else.

    Examples
    --------
    >>> handler = AlarmHandler(valve="V1")
    >>> for sample in stream:                      # doctest: +SKIP
    ...     events = handler.update(monitor.update(sample))
    ...     store.append(events)
    >>> store.append(handler.acknowledge("f7", t, user="op"))  # doctest: +SKIP
    """

    def __init__(self, settings=None, valve="valve", labels=None):
        self.settings = _settings(settings)
        if not isinstance(valve, str) or not valve:
            raise AlarmError(f"valve must be a non-empty string, got {valve!r}")
        self.valve = valve
        self.labels = None if labels is None else tuple(str(x) for x in labels)
        det = self.settings.detection_alarm
        if self.labels is not None and det in self.labels:
            raise AlarmError(f"detection_alarm {det!r} is also a fault label")
        self._alarms = {}  # name -> _Alarm
        self._live = set()  # fault alarms whose condition, activity or delay needs a look
        self._timed = set()  # shelved alarms with an end
        self._t = None
        self._last = None  # last decision with good data
        self._quality = "ok"
        self._suspended_since = None
        self._suspended_time_s = 0.0
        self._suspensions = 0

    # ---- the decisions

    def update(self, decision) -> list[AlarmEvent]:
        """Process the decision of one sample.

        Parameters
        ----------
        decision : SampleDecision
            Or any object with its attributes ``t``, ``detected``,
            ``most_probable``, ``candidates``, ``candidate_probabilities``,
            ``confidence`` (and, optional, ``strength``, ``strength_low``,
            ``strength_high``, ``candidate_strengths``, ``quality``,
            ``missing``).

        Returns
        -------
        list of AlarmEvent
            The changes at this sample, in order (often none).
        """
        events = []
        t = self._advance(getattr(decision, "t", None), "decision", events)
        quality = _decision_quality(decision)
        if quality != "ok":
            if self._suspended_since is None:
                self._suspended_since = t
                self._suspensions += 1
                text = f"decision suspended: data quality {quality}; alarms held"
                events.append(self._quality_event(t, "suspended", "ok", quality, text))
            self._quality = quality
            for name in self._live:
                self._alarms[name].pending_since = None
            det = self._alarms.get(self.settings.detection_alarm)
            if det is not None:
                det.pending_since = None
            return events
        if self._suspended_since is not None:
            held = t - self._suspended_since
            self._suspended_time_s += held
            self._suspended_since = None
            text = f"decision resumed: data quality ok after {held:g} s of {self._quality}"
            events.append(self._quality_event(t, "resumed", self._quality, "ok", text))
            self._quality = "ok"
        self._last = decision
        self._evaluate(decision, t, events)
        return events

    def rearmed(self, t, user=None, comment=None) -> list[AlarmEvent]:
        """The event of an operator's re-arm of the decision (the monitor restarts then).

        The alarms keep their states: the detection alarm's condition clears at
        the next decision that detects nothing, and it then returns to normal
        as any alarm does (after its off-delay).

        Parameters
        ----------
        t : float
            Time [s] of the re-arm.
        user, comment : str, optional

        Returns
        -------
        list of AlarmEvent
            One ``rearmed`` event.
        """
        events = []
        t = self._advance(t, "re-arm", events)
        before = "detected" if self._last is not None and self._last.detected else "not detected"
        text = "diagnosis re-armed" + (f" by {user}" if user else "")
        text += f": {comment}" if comment else ""
        events.append(
            AlarmEvent(t, self.valve, DIAGNOSIS_EVENT, "rearmed", before, "armed",
                       message=f"{self.valve}: {text}", user=user, comment=comment)
        )  # fmt: skip
        return events

    def _quality_event(self, t, kind, before, after, text):
        return AlarmEvent(
            t, self.valve, QUALITY_EVENT, kind, before, after, message=f"{self.valve}: {text}"
        )

    def _evaluate(self, d, t, events):
        s = self.settings
        detected = bool(d.detected)
        mp = d.most_probable
        if s.detection_alarm is not None:
            a = self._alarms.get(s.detection_alarm)
            if a is None and detected:
                a = self._alarm(s.detection_alarm)
            if a is not None:
                self._step(a, detected, t, d, events)
        names = self._live
        if detected and mp != FAULT_FREE and mp != s.detection_alarm and mp not in names:
            names = names | {mp}
        if not names:
            return
        for name in sorted(names, key=_natural_key) if len(names) > 1 else list(names):
            a = self._alarms.get(name)
            condition = False
            if detected and name == mp:
                p, cf = self._probability(d, name), _float(d.confidence)
                if a is not None and a.condition:
                    condition = p >= s.p_off and cf >= s.cf_off
                else:
                    condition = p >= s.p_on and cf >= s.cf_on
            if a is None:
                if not condition:
                    continue
                a = self._alarm(name)
            a.condition = condition
            self._step(a, condition, t, d, events)
            if condition or a.active or a.pending_since is not None:
                self._live.add(name)
            else:
                self._live.discard(name)

    def _step(self, a, condition, t, d, events):
        if condition == a.active:
            a.pending_since = None
            return
        if a.pending_since is None:
            a.pending_since = t
        delay = self.settings.on_delay_s if condition else self.settings.off_delay_s
        if t - a.pending_since < delay - TIME_TOLERANCE_S:
            return
        a.pending_since = None
        if condition:
            self._activate(a, t, d, events)
        else:
            self._deactivate(a, t, d, events)

    def _activate(self, a, t, d, events):
        s = self.settings
        before = a.state
        a.active = True
        a.activations += 1
        a.active_since = t
        times = a.activation_times
        times.append(t)
        start = t - s.chatter_window_s - TIME_TOLERANCE_S
        while times[0] < start:
            times.pop(0)
        n = len(times)
        a.max_in_window = max(a.max_in_window, n)
        episode = False
        if n >= s.chatter_count:
            if not a.chattering:
                a.chattering = episode = True
                a.chattering_episodes += 1
        else:
            a.chattering = False
        if a.suppression is not None:
            return
        a.acked = False
        a.since = t
        events.append(self._event(a, t, "raised", before, d))
        if episode:
            msg = f"chattering: {n} activations in {s.chatter_window_s:g} s"
            events.append(self._event(a, t, "chattering", a.state, d, msg))

    def _deactivate(self, a, t, d, events):
        before = a.state
        a.active = False
        a.active_time_s += t - a.active_since
        a.active_since = None
        if a.suppression is not None:
            return
        a.since = t
        events.append(self._event(a, t, "cleared" if a.acked else "returned", before, d))

    # ---- the operator

    def acknowledge(self, alarm, t, user=None, comment=None) -> list[AlarmEvent]:
        """Acknowledge an alarm (UNACKNOWLEDGED to ACKNOWLEDGED, RTN_UNACK to NORMAL).

        Parameters
        ----------
        alarm : str or None
            The alarm; None acknowledges every alarm awaiting it.
        t : float
            Time [s] of the acknowledgement.
        user, comment : str, optional

        Returns
        -------
        list of AlarmEvent
            One ``acknowledged`` event per alarm acknowledged; empty when
            there was nothing to acknowledge (or the alarm is shelved or out
            of service).
        """
        if alarm is not None:
            self._check_name(alarm)
        events = []
        t = self._advance(t, "acknowledgement", events)
        names = [alarm] if alarm is not None else self._sorted_names()
        for name in names:
            a = self._alarms.get(name)
            if a is None or a.suppression is not None or a.acked:
                continue
            before = a.state
            a.acked = True
            a.acknowledgements += 1
            a.since = t
            events.append(
                self._operator_event(a, t, "acknowledged", before, "acknowledged", user, comment)
            )
        return events

    def shelve(self, alarm, t, until_t=None, user=None, reason=None) -> list[AlarmEvent]:
        """Shelve an alarm: its condition is still followed but raises nothing.

        Parameters
        ----------
        alarm : str
        t : float
            Time [s] of the shelve.
        until_t : float, optional
            End of the shelve [s] (> t): at the first time at or after it the
            alarm is unshelved. None: until :meth:`unshelve`.
        user, reason : str, optional

        Returns
        -------
        list of AlarmEvent
            The ``shelved`` event (after any expiry due at ``t``). Shelving a
            shelved alarm again sets its new end.
        """
        self._check_name(alarm)
        events = []
        t = self._advance(t, "shelve", events)
        if until_t is not None:
            until_t = _real(until_t, "until_t")
            if until_t <= t:
                raise AlarmError(f"{self.valve}: until_t={until_t} must be after t={t}")
        a = self._alarm(alarm)
        if a.suppression is AlarmState.OUT_OF_SERVICE:
            raise AlarmError(f"{self.valve}: {alarm} is out of service; return it to service first")
        text = "shelved" + (f" until t={until_t:g} s" if until_t is not None else "")
        self._suppress(a, t, AlarmState.SHELVED, until_t, "shelved", text, user, reason, events)
        return events

    def unshelve(self, alarm, t, user=None) -> list[AlarmEvent]:
        """Unshelve an alarm: UNACKNOWLEDGED if it is active, else NORMAL.

        Returns
        -------
        list of AlarmEvent
            The ``unshelved`` event; empty when the alarm was not shelved.
        """
        return self._release(alarm, t, user, AlarmState.SHELVED, "unshelved")

    def remove_from_service(self, alarm, t, user=None, reason=None) -> list[AlarmEvent]:
        """Take an alarm out of service (maintenance): as shelved, without end.

        Returns
        -------
        list of AlarmEvent
            The ``removed-from-service`` event; empty when it already was.
        """
        self._check_name(alarm)
        events = []
        t = self._advance(t, "removal from service", events)
        a = self._alarm(alarm)
        if a.suppression is not AlarmState.OUT_OF_SERVICE:
            kind, text = "removed-from-service", "removed from service"
            self._suppress(a, t, AlarmState.OUT_OF_SERVICE, None, kind, text, user, reason, events)
        return events

    def return_to_service(self, alarm, t, user=None) -> list[AlarmEvent]:
        """Return an alarm to service: UNACKNOWLEDGED if it is active, else NORMAL.

        Returns
        -------
        list of AlarmEvent
            The ``returned-to-service`` event; empty when it was in service.
        """
        return self._release(alarm, t, user, AlarmState.OUT_OF_SERVICE, "returned-to-service")

    def _release(self, alarm, t, user, suppression, kind, events=None, comment=None):
        if events is None:
            self._check_name(alarm)
            events = []
            t = self._advance(t, kind.replace("-", " "), events)
        a = self._alarms.get(alarm)
        if a is None or a.suppression is not suppression:
            return events
        before = a.state
        a.suppression, a.until_t, a.acked, a.since = None, None, not a.active, t
        self._timed.discard(alarm)
        text, after = kind.replace("-", " "), f"; now {a.state}"
        events.append(self._operator_event(a, t, kind, before, text, user, comment, after=after))
        return events

    def _suppress(self, a, t, suppression, until_t, kind, text, user, reason, events):
        before = a.state
        a.suppression, a.until_t, a.acked, a.since = suppression, until_t, True, t
        (self._timed.add if until_t is not None else self._timed.discard)(a.name)
        events.append(self._operator_event(a, t, kind, before, text, user, reason, until_t))

    def _operator_event(self, a, t, kind, before, text, user, comment, until_t=None, after=""):
        text += (f" by {user}" if user else "") + (f": {comment}" if comment else "") + after
        extra = {"user": user, "comment": comment, "until_t": until_t}
        return self._event(a, t, kind, before, self._last, text, **extra)

    # ---- time, names, events

    def _advance(self, t, what, events):
        if isinstance(t, bool) or not isinstance(t, numbers.Real) or not math.isfinite(t):
            raise AlarmError(
                f"{self.valve}: the time of the {what} must be a finite number, got {t!r}"
            )
        t = float(t)
        if self._t is not None and t < self._t:
            raise AlarmError(
                f"{self.valve}: the {what} at t={t:g} s comes before t={self._t:g} s; decisions "
                "and operator actions must come in time order"
            )
        self._t = t
        if self._timed:
            for name in sorted(self._timed, key=_natural_key):
                if t >= self._alarms[name].until_t - TIME_TOLERANCE_S:
                    self._release(name, t, None, AlarmState.SHELVED, "unshelved", events, _EXPIRED)
        return t

    def _check_name(self, name):
        if (
            not isinstance(name, str)
            or not name
            or name in (FAULT_FREE, QUALITY_EVENT, DIAGNOSIS_EVENT)
        ):
            raise AlarmError(f"{self.valve}: no alarm {name!r}")
        if self.labels is not None and name not in self.labels:
            if name != self.settings.detection_alarm:
                det = self.settings.detection_alarm
                known = ", ".join(([det] if det else []) + list(self.labels))
                raise AlarmError(f"{self.valve}: no alarm {name!r}; known: {known}")

    def _alarm(self, name):
        a = self._alarms.get(name)
        if a is None:
            a = self._alarms[name] = _Alarm(name, self._t)
        return a

    def _sorted_names(self):
        det = self.settings.detection_alarm
        return sorted(self._alarms, key=lambda n: (n != det, _natural_key(n)))

    @staticmethod
    def _probability(d, name):
        try:
            return float(d.candidate_probabilities[d.candidates.index(name)])
        except (ValueError, IndexError):
            return _NAN

    def _values(self, name, d):
        """P, CF, strength, low, high of alarm ``name`` at decision ``d``."""
        if d is None:
            return (_NAN,) * 5
        mp = d.most_probable
        target = mp if name == self.settings.detection_alarm else name
        cf = _float(getattr(d, "confidence", None))
        if target == mp:
            size = tuple(_float(getattr(d, k, None)) for k in _SNAPSHOT_FIELDS[2:])
            return (self._probability(d, target), cf, *size)
        try:
            i = d.candidates.index(target)
            size = _float(getattr(d, "candidate_strengths", ())[i])
        except (ValueError, IndexError):
            size = _NAN
        return (self._probability(d, target), cf, size, _NAN, _NAN)

    def _event(self, a, t, kind, before, d, text=None, **extra):
        p, cf, size, low, high = self._values(a.name, d)
        det = a.name == self.settings.detection_alarm
        if text is None:
            text = {
                "raised": "fault detected" if det else "alarm raised",
                "returned": "returned to normal, unacknowledged",
                "cleared": "cleared",
            }[kind]
        details = []
        if det and d is not None and d.most_probable != FAULT_FREE:
            details.append(f"most probable {d.most_probable}")
        if not math.isnan(p):
            details.append(f"P={_fmt(p)}")
        if not math.isnan(cf):
            details.append(f"CF={_fmt(cf)}")
        if not math.isnan(size):
            interval = "" if math.isnan(low) else f" [{_fmt(low)}, {_fmt(high)}]"
            details.append(f"strength {_fmt(size)}{interval}")
        label = "" if det and kind == "raised" else f"{a.name} "
        message = f"{self.valve}: {label}{text}" + (f" ({', '.join(details)})" if details else "")
        return AlarmEvent(
            t, self.valve, a.name, kind, str(before), str(a.state), p, cf, size, low, high,
            message, **extra,
        )  # fmt: skip

    # ---- what the alarms are

    def state(self, alarm) -> AlarmState:
        """ISA-18.2 state of an alarm (NORMAL for one never seen)."""
        a = self._alarms.get(alarm)
        return AlarmState.NORMAL if a is None else a.state

    def active(self) -> list[AlarmStatus]:
        """The alarms not in NORMAL (active, unacknowledged, shelved, out of service).

        Returns
        -------
        list of AlarmStatus
            The detection alarm first, then the faults in label order.
        """
        out = []
        for name in self._sorted_names():
            a = self._alarms[name]
            if a.state is not AlarmState.NORMAL:
                out.append(AlarmStatus(self.valve, name, a.state, a.active, a.since, a.until_t))
        return out

    def summary(self) -> dict:
        """Alarm performance of this valve so far.

        Returns
        -------
        dict
            ``valve``, ``t`` (last time), ``alarms``: per alarm ``state``,
            ``activations`` (shelved ones included), ``active_time_s``,
            ``acknowledged`` (count), ``chattering_episodes``,
            ``max_activations_in_window`` (most activations in any chatter
            window); ``totals``: ``alarms``, ``activations``,
            ``active_time_s``, ``acknowledged``, ``chattering_episodes``,
            ``chattering_alarms``, ``suspensions``, ``suspended_time_s``.
            JSON-able.
        """
        alarms = {}
        for name in self._sorted_names():
            a = self._alarms[name]
            open_time = 0.0 if a.active_since is None else self._t - a.active_since
            alarms[name] = {
                "state": str(a.state),
                "activations": a.activations,
                "active_time_s": a.active_time_s + open_time,
                "acknowledged": a.acknowledgements,
                "chattering_episodes": a.chattering_episodes,
                "max_activations_in_window": a.max_in_window,
            }
        suspended = self._suspended_time_s
        if self._suspended_since is not None:
            suspended += self._t - self._suspended_since
        totals = {
            "alarms": len(alarms),
            "activations": sum(a["activations"] for a in alarms.values()),
            "active_time_s": sum(a["active_time_s"] for a in alarms.values()),
            "acknowledged": sum(a["acknowledged"] for a in alarms.values()),
            "chattering_episodes": sum(a["chattering_episodes"] for a in alarms.values()),
            "chattering_alarms": sum(a["chattering_episodes"] > 0 for a in alarms.values()),
            "suspensions": self._suspensions,
            "suspended_time_s": suspended,
        }
        return {"valve": self.valve, "t": self._t, "alarms": alarms, "totals": totals}

    # ---- saved state

    def state_dict(self) -> dict:
        """Everything the handler holds, as plain JSON-able data.

        A handler rebuilt by :meth:`from_state_dict` continues exactly (the
        pending delays, the chatter windows, the suspension and the last
        decision's values included).
        """
        last = None
        if self._last is not None:
            d = self._last
            last = {
                "most_probable": d.most_probable,
                "candidates": list(d.candidates),
                "candidate_probabilities": [_none_if_nan(p) for p in d.candidate_probabilities],
                "candidate_strengths": [
                    _none_if_nan(p) for p in getattr(d, "candidate_strengths", ())
                ],
                **{k: _none_if_nan(getattr(d, k, None)) for k in _SNAPSHOT_FIELDS[1:]},
            }
        return {
            "format": _HANDLER_FORMAT,
            "format_version": _STATE_VERSION,
            "settings": self.settings.to_dict(),
            "valve": self.valve,
            "labels": None if self.labels is None else list(self.labels),
            "t": self._t,
            "quality": self._quality,
            "suspended_since": self._suspended_since,
            "suspended_time_s": self._suspended_time_s,
            "suspensions": self._suspensions,
            "last_decision": last,
            "alarms": [self._alarms[n].to_dict() for n in self._sorted_names()],
        }

    @classmethod
    def from_state_dict(cls, state) -> AlarmHandler:
        """Handler from :meth:`state_dict` (raises :class:`AlarmError` on another format)."""
        _check_format(state, _HANDLER_FORMAT, "alarm handler")
        try:
            h = cls(AlarmSettings.from_dict(state["settings"]), state["valve"], state["labels"])
            h._t = state["t"]
            h._quality = state["quality"]
            h._suspended_since = state["suspended_since"]
            h._suspended_time_s = float(state["suspended_time_s"])
            h._suspensions = int(state["suspensions"])
            last = state["last_decision"]
            if last is not None:
                last = SimpleNamespace(**last)
                last.candidates = tuple(last.candidates)
                last.candidate_probabilities = tuple(
                    _float(p) for p in last.candidate_probabilities
                )
                last.candidate_strengths = tuple(_float(p) for p in last.candidate_strengths)
                for k in _SNAPSHOT_FIELDS[1:]:
                    setattr(last, k, _float(getattr(last, k)))
            h._last = last
            for ad in state["alarms"]:
                a = _Alarm.from_dict(ad)
                h._alarms[a.name] = a
                if a.name != h.settings.detection_alarm and (
                    a.condition or a.active or a.pending_since is not None
                ):
                    h._live.add(a.name)
                if a.suppression is AlarmState.SHELVED and a.until_t is not None:
                    h._timed.add(a.name)
        except AlarmError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise AlarmError(f"invalid alarm handler state ({type(e).__name__}: {e})") from e
        return h


def _check_format(state, fmt, what):
    if not isinstance(state, dict) or state.get("format") != fmt:
        got = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise AlarmError(f"not a saved {what} (format={got!r}, expected {fmt!r})")
    if state.get("format_version") != _STATE_VERSION:
        raise AlarmError(
            f"unsupported {what} format_version {state.get('format_version')!r} "
            f"(this nnfdi reads {_STATE_VERSION})"
        )


class AlarmBoard:
    """The alarms of many valves: one :class:`AlarmHandler` per valve, made on first use.

    Parameters
    ----------
    settings : AlarmSettings, dict or None
        Shared by every valve.
    labels : iterable of str, optional
        As for :class:`AlarmHandler`.

    Examples
    --------
    >>> board = AlarmBoard()
    >>> events = board.update("V1", decision)          # doctest: +SKIP
    >>> events = board["V1"].acknowledge("f7", t=930)  # doctest: +SKIP
    """

    def __init__(self, settings=None, labels=None):
        self.settings = _settings(settings)
        self.labels = None if labels is None else tuple(labels)
        self._handlers = {}

    def __getitem__(self, valve) -> AlarmHandler:
        h = self._handlers.get(valve)
        if h is None:
            h = self._handlers[valve] = AlarmHandler(self.settings, valve, self.labels)
        return h

    def __contains__(self, valve):
        return valve in self._handlers

    def __iter__(self):
        return iter(self._handlers)

    def __len__(self):
        return len(self._handlers)

    def update(self, valve, decision) -> list[AlarmEvent]:
        """Process one decision of ``valve``; see :meth:`AlarmHandler.update`."""
        return self[valve].update(decision)

    def active(self) -> list[AlarmStatus]:
        """The alarms not in NORMAL, valve by valve."""
        return [s for h in self._handlers.values() for s in h.active()]

    def summary(self) -> dict:
        """Per valve :meth:`AlarmHandler.summary`, and the totals over the valves."""
        valves = {v: h.summary() for v, h in self._handlers.items()}
        totals = {}
        for s in valves.values():
            for k, x in s["totals"].items():
                totals[k] = totals.get(k, 0) + x
        return {"valves": valves, "totals": totals}

    def state_dict(self) -> dict:
        """Plain JSON-able data of every valve's handler."""
        return {
            "format": _BOARD_FORMAT,
            "format_version": _STATE_VERSION,
            "settings": self.settings.to_dict(),
            "labels": None if self.labels is None else list(self.labels),
            "valves": [h.state_dict() for h in self._handlers.values()],
        }

    @classmethod
    def from_state_dict(cls, state) -> AlarmBoard:
        """Board from :meth:`state_dict`."""
        _check_format(state, _BOARD_FORMAT, "alarm board")
        try:
            board = cls(AlarmSettings.from_dict(state["settings"]), state["labels"])
            for hs in state["valves"]:
                h = AlarmHandler.from_state_dict(hs)
                board._handlers[h.valve] = h
        except AlarmError:
            raise
        except (KeyError, TypeError, ValueError) as e:
            raise AlarmError(f"invalid alarm board state ({type(e).__name__}: {e})") from e
        return board
