"""Alarm handling after ISA-18.2 on the decisions of the monitor, and an SQLite event store.

The alarm layer sits after the decision block: it reads each
:class:`~nnfdi.fdi.SampleDecision` of a valve and tells the operator what
needs a response, without the flicker of the per-sample decision.

Alarms
------
Each valve has one alarm per fault label (``"f1"`` ... ``"f19"``, made when the
decision first names the fault) and one detection alarm (``"fault"``).

- **Condition, with hysteresis.** The condition of fault i becomes true when
  the decision is detected, names i as most probable, P_i >= ``p_on`` and
  CF >= ``cf_on``; it stays true until P_i < ``p_off``, CF < ``cf_off``,
  another label is most probable or the detection is off. The detection
  alarm's condition is the (latched) detection itself, so a detection is seen
  even when no single fault passes the test.
- **On- and off-delays.** The alarm activates once its condition has held
  for ``on_delay_s`` and returns once it has been clear for ``off_delay_s``;
  a shorter blip changes nothing.
- **ISA-18.2 states** (:class:`AlarmState`): NORMAL; UNACKNOWLEDGED (active,
  the operator must respond); ACKNOWLEDGED (active, acknowledged); RTN_UNACK
  (returned to normal before being acknowledged); SHELVED (suppressed by the
  operator, with an optional end: the condition is followed but raises
  nothing; unshelving goes to UNACKNOWLEDGED if the alarm is active, else to
  NORMAL); OUT_OF_SERVICE (as shelved, for maintenance, without end).
- **Chattering.** ``chatter_count`` activations of one alarm within
  ``chatter_window_s`` (3 in 60 s, ISA-18.2's rule of thumb) make a
  chattering episode, an event and a count of :meth:`AlarmHandler.summary`.
- **Data quality.** A decision whose quality is not ``"ok"`` suspends the
  alarms: the conditions are held, nothing is raised nor cleared.
- **Time** comes only from the decisions and the times given to the operator
  actions, so a replay gives the same events; :meth:`AlarmHandler.state_dict`
  saves everything (pending delays included) for a restarted monitor.

Event store
-----------
:class:`EventStore` keeps the events in an SQLite file (WAL mode, a versioned
schema): the events, the acknowledgements and the shelving, each appended
once however often a restarted monitor replays them.

Classes
-------
AlarmSettings
    Delays, hysteresis, detection alarm, chattering rule.
AlarmHandler
    The alarms of one valve: ``update(decision)``, ``acknowledge``,
    ``shelve``, ``unshelve``, ``active``, ``summary``, ``state_dict``.
AlarmBoard
    One handler per valve, for many valves.
AlarmEvent, AlarmStatus, AlarmState
    A change of an alarm; the current state of one; the ISA-18.2 states.
EventStore, EventStoreError
    The SQLite event store; its error for a file it cannot use.
MonitoringSession
    A valve's monitor, alarms, event store and state file, chained so that a
    killed and restarted monitor ends with the events of an uninterrupted run.
Plant, PlantConfig, demo_plant
    Many valves monitored together, one decision step per sample period; a
    TOML configuration of valves, banks, sources and alarms; a demo plant of
    simulated valves.
PlantService
    The service ``nnfdi serve`` runs: a clock, the signal sources, the plant
    and the operator page (:mod:`nnfdi.service.web`) in one asyncio loop.
CsvReplaySource, SimulatorSource, OpcUaSource
    Where the samples come from: replayed files, simulated valves, an OPC UA
    server (:mod:`nnfdi.service.opcua`).

Example::

    from nnfdi.service import AlarmHandler, EventStore

    handler = AlarmHandler(valve="V1")
    with EventStore("events.sqlite") as store:
        for sample in samples:
            store.append(handler.update(monitor.update(sample)))
"""

from .alarms import (
    EVENT_KINDS,
    QUALITY_EVENT,
    AlarmBoard,
    AlarmError,
    AlarmEvent,
    AlarmHandler,
    AlarmSettings,
    AlarmState,
    AlarmStatus,
)
from .events import SCHEMA_VERSION, EventStore, EventStoreError
from .monitoring import DEFAULT_CHECKPOINT_EVERY, MonitoringSession
from .opcua import OpcUaSource, ValveServer
from .plant import VALVE_STATES, Plant, PlantConfig, PlantConfigError, demo_plant
from .runner import PlantService, ServiceError
from .sources import CsvReplaySource, SignalSource, SimulatorSource, SourceError, ValveConfig

__all__ = [
    "Plant",
    "PlantConfig",
    "PlantConfigError",
    "PlantService",
    "ServiceError",
    "VALVE_STATES",
    "demo_plant",
    "SignalSource",
    "CsvReplaySource",
    "OpcUaSource",
    "ValveServer",
    "SimulatorSource",
    "SourceError",
    "ValveConfig",
    "MonitoringSession",
    "DEFAULT_CHECKPOINT_EVERY",
    "AlarmBoard",
    "AlarmError",
    "AlarmEvent",
    "AlarmHandler",
    "AlarmSettings",
    "AlarmState",
    "AlarmStatus",
    "EVENT_KINDS",
    "EventStore",
    "EventStoreError",
    "QUALITY_EVENT",
    "SCHEMA_VERSION",
]
