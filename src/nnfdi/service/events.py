"""SQLite event store of the alarms.

One file holds the :class:`~nnfdi.service.AlarmEvent` of any number of valves,
over the standard library's :mod:`sqlite3` in WAL mode (readers see the events
while the monitor writes). Schema version 1:

- ``meta`` (key, value): ``format`` = ``"nnfdi-events"``, ``schema_version``,
  ``created_by``;
- ``events``: t, valve, alarm, kind, state_from, state_to, probability,
  confidence, strength, strength_low, strength_high, message; unique per
  (valve, t, alarm, kind);
- ``acknowledgements``: t, valve, alarm, user, comment; unique per (valve, t,
  alarm);
- ``shelving``: t, valve, alarm, action (``shelved``, ``unshelved``,
  ``removed-from-service``, ``returned-to-service``, and ``rearmed``, an
  operator's re-arm of the decision), until_t, user, reason; unique per
  (valve, t, alarm, action).

Each :meth:`EventStore.append` is one transaction, and an event already stored
(the same valve, time, alarm and kind) is left as it is, so a restarted
monitor that replays samples does not store their events twice. NaN is stored
as NULL.
"""

from __future__ import annotations

import math
import sqlite3
import threading
from pathlib import Path

from .alarms import AlarmEvent

__all__ = ["EventStore", "EventStoreError", "SCHEMA_VERSION", "STORE_FORMAT"]

#: ``meta.format`` of an nnfdi event store.
STORE_FORMAT = "nnfdi-events"
#: Version of the schema this nnfdi writes and reads.
SCHEMA_VERSION = 1

_TABLES = ("events", "acknowledgements", "shelving")
# operator actions whose user and reason go to the ``shelving`` table
_SHELVING_KINDS = ("shelved", "unshelved", "removed-from-service", "returned-to-service", "rearmed")
_FLOATS = ("probability", "confidence", "strength", "strength_low", "strength_high")
_EVENT_COLUMNS = ("t", "valve", "alarm", "kind", "state_from", "state_to", *_FLOATS, "message")
_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY,
    t REAL NOT NULL,
    valve TEXT NOT NULL,
    alarm TEXT NOT NULL,
    kind TEXT NOT NULL,
    state_from TEXT NOT NULL,
    state_to TEXT NOT NULL,
    probability REAL,
    confidence REAL,
    strength REAL,
    strength_low REAL,
    strength_high REAL,
    message TEXT NOT NULL,
    UNIQUE (valve, t, alarm, kind)
);
CREATE INDEX IF NOT EXISTS events_t ON events (t);
CREATE TABLE IF NOT EXISTS acknowledgements (
    id INTEGER PRIMARY KEY,
    t REAL NOT NULL,
    valve TEXT NOT NULL,
    alarm TEXT NOT NULL,
    user TEXT,
    comment TEXT,
    UNIQUE (valve, t, alarm)
);
CREATE TABLE IF NOT EXISTS shelving (
    id INTEGER PRIMARY KEY,
    t REAL NOT NULL,
    valve TEXT NOT NULL,
    alarm TEXT NOT NULL,
    action TEXT NOT NULL,
    until_t REAL,
    user TEXT,
    reason TEXT,
    UNIQUE (valve, t, alarm, action)
);
"""
_SELECT_EVENTS = f"""
SELECT {", ".join("e." + c for c in _EVENT_COLUMNS)},
       COALESCE(a.user, s.user), COALESCE(a.comment, s.reason), s.until_t
FROM events e
LEFT JOIN acknowledgements a
       ON e.kind = 'acknowledged' AND a.valve = e.valve AND a.t = e.t AND a.alarm = e.alarm
LEFT JOIN shelving s
       ON s.action = e.kind AND s.valve = e.valve AND s.t = e.t AND s.alarm = e.alarm
"""


class EventStoreError(ValueError):
    """A file that is not an nnfdi event store of this schema, or an SQLite error on it."""


def _creator():
    from nnfdi import __version__

    return f"nnfdi {__version__}"


def _null(x):
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else x


def _nan(x):
    return math.nan if x is None else x


class EventStore:
    """Alarm events in an SQLite file.

    Parameters
    ----------
    path : str or Path
        The file; created with the schema when it does not exist (or is an
        empty file).
    read_only : bool, default False
        Open an existing store for reading only.
    timeout : float, default 5.0
        Seconds to wait for another process's write to end.
    check_same_thread : bool, default True
        As :func:`sqlite3.connect`: False lets other threads use the store,
        which then serialises its calls with a lock.

    Raises
    ------
    EventStoreError
        The file is not an SQLite database (or is damaged), is an SQLite file
        of something else, or has another schema version.

    Examples
    --------
    >>> with EventStore("events.sqlite") as store:        # doctest: +SKIP
    ...     store.append(handler.update(decision))
    ...     store.events(valve="V1", since=900.0, frame=True)
    """

    def __init__(self, path, read_only=False, timeout=5.0, check_same_thread=True):
        self.path = Path(path)
        self.read_only = bool(read_only)
        self._conn = None
        self._lock = threading.Lock()
        if self.path.is_dir():
            raise EventStoreError(f"{self.path}: is a folder, not an nnfdi event store")
        if self.read_only and not self.path.is_file():
            raise EventStoreError(f"{self.path}: no such event store")
        try:
            if self.read_only:
                target, uri = self.path.resolve().as_uri() + "?mode=ro", True
            else:
                target, uri = str(self.path), False
            conn = sqlite3.connect(
                target, timeout=timeout, isolation_level=None, uri=uri,
                check_same_thread=bool(check_same_thread),
            )  # fmt: skip
        except sqlite3.Error as e:
            raise EventStoreError(f"{self.path}: cannot open ({e})") from e
        try:
            self._open(conn)
        except BaseException:
            conn.close()
            raise
        self._conn = conn

    def _open(self, conn):
        where = f"{self.path}: not an nnfdi event store"
        try:
            tables = self._tables(conn)
        except sqlite3.DatabaseError as e:
            raise EventStoreError(f"{where}: not an SQLite database, or damaged ({e})") from e
        if not tables:
            if self.read_only:
                raise EventStoreError(f"{where}: an empty SQLite database")
            self._create(conn)
            tables = self._tables(conn)
        if "meta" not in tables:
            names = ", ".join(sorted(tables))
            raise EventStoreError(f"{where}: an SQLite database with no 'meta' table ({names})")
        try:
            meta = dict(conn.execute("SELECT key, value FROM meta"))
        except sqlite3.DatabaseError as e:
            raise EventStoreError(f"{where}: its 'meta' table is not one ({e})") from e
        if meta.get("format") != STORE_FORMAT:
            raise EventStoreError(
                f"{where}: meta format={meta.get('format')!r}, expected {STORE_FORMAT!r}"
            )
        version = meta.get("schema_version")
        if version != str(SCHEMA_VERSION):
            raise EventStoreError(
                f"{self.path}: unsupported event store schema_version {version!r} "
                f"(this nnfdi reads {SCHEMA_VERSION})"
            )
        missing = [t for t in _TABLES if t not in tables]
        if missing:
            raise EventStoreError(
                f"{self.path}: damaged event store, no table {', '.join(missing)}"
            )
        if not self.read_only:
            conn.execute("PRAGMA journal_mode=WAL")

    @staticmethod
    def _tables(conn):
        return {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}

    @staticmethod
    def _create(conn):
        meta = {"format": STORE_FORMAT, "schema_version": str(SCHEMA_VERSION)}
        meta["created_by"] = _creator()
        conn.execute("BEGIN IMMEDIATE")
        try:
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    conn.execute(statement)
            conn.executemany("INSERT OR IGNORE INTO meta VALUES (?, ?)", meta.items())
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise

    # ---- writing

    def append(self, events) -> int:
        """Store events, in one transaction.

        Parameters
        ----------
        events : iterable of AlarmEvent or of dict
            Events (or their ``to_dict()``). The acknowledgements and the
            shelving actions among them also go to their tables.

        Returns
        -------
        int
            Events stored; those already in the store are left out.
        """
        rows, acks, shelving = [], [], []
        for e in events:
            if not isinstance(e, AlarmEvent):
                e = AlarmEvent.from_dict(e)
            rows.append(tuple(_null(getattr(e, c)) for c in _EVENT_COLUMNS))
            if e.kind == "acknowledged":
                acks.append((e.t, e.valve, e.alarm, e.user, e.comment))
            elif e.kind in _SHELVING_KINDS:
                shelving.append((e.t, e.valve, e.alarm, e.kind, e.until_t, e.user, e.comment))
        conn = self._connection()
        if self.read_only:
            raise EventStoreError(f"{self.path}: opened read-only")
        if not rows:
            return 0
        with self._lock:
            return self._insert(conn, rows, acks, shelving)

    def _insert(self, conn, rows, acks, shelving):
        columns = ", ".join(_EVENT_COLUMNS)
        marks = ", ".join("?" * len(_EVENT_COLUMNS))
        try:
            conn.execute("BEGIN IMMEDIATE")
            before = conn.total_changes
            conn.executemany(f"INSERT OR IGNORE INTO events ({columns}) VALUES ({marks})", rows)
            stored = conn.total_changes - before
            conn.executemany(
                "INSERT OR IGNORE INTO acknowledgements (t, valve, alarm, user, comment) "
                "VALUES (?, ?, ?, ?, ?)",
                acks,
            )
            conn.executemany(
                "INSERT OR IGNORE INTO shelving (t, valve, alarm, action, until_t, user, reason) "
                "VALUES (?, ?, ?, ?, ?, ?, ?)",
                shelving,
            )
            conn.execute("COMMIT")
        except BaseException as e:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            if isinstance(e, sqlite3.Error):
                raise EventStoreError(f"{self.path}: cannot append events ({e})") from e
            raise
        return stored

    # ---- reading

    def events(
        self, valve=None, since=None, until=None, alarm=None, kind=None, frame=False,
        newest_first=False, limit=None,
    ) -> list[AlarmEvent]:  # fmt: skip
        """Stored events in time order (then in the order stored).

        Parameters
        ----------
        valve, alarm, kind : str, optional
            Only those of this valve, alarm, kind.
        since, until : float, optional
            Only those with ``since <= t <= until`` [s].
        frame : bool, default False
            A pandas DataFrame (one column per :class:`AlarmEvent` field)
            rather than a list.
        newest_first : bool, default False
            The reverse order: the latest event first.
        limit : int, optional
            At most this many (the first of the order).

        Returns
        -------
        list of AlarmEvent or pandas.DataFrame
        """
        where, params = [], []
        for column, value in (("valve", valve), ("alarm", alarm), ("kind", kind)):
            if value is not None:
                where.append(f"e.{column} = ?")
                params.append(str(value))
        for op, value in ((">=", since), ("<=", until)):
            if value is not None:
                where.append(f"e.t {op} ?")
                params.append(float(value))
        sql = _SELECT_EVENTS + (" WHERE " + " AND ".join(where) if where else "")
        order = " ORDER BY e.t DESC, e.id DESC" if newest_first else " ORDER BY e.t, e.id"
        if limit is not None:
            order += f" LIMIT {max(0, int(limit))}"
        rows = self._query(sql + order, params)
        names = (*_EVENT_COLUMNS, "user", "comment", "until_t")
        dicts = [dict(zip(names, r, strict=True)) for r in rows]
        if frame:
            import pandas as pd

            df = pd.DataFrame(dicts, columns=list(names))
            df[list(_FLOATS)] = df[list(_FLOATS)].astype(float)
            return df
        return [AlarmEvent.from_dict(d) for d in dicts]

    def acknowledgements(self, valve=None, frame=False):
        """Rows of the ``acknowledgements`` table (dicts, or a DataFrame), in time order."""
        return self._table(
            "acknowledgements", ("t", "valve", "alarm", "user", "comment"), valve, frame
        )

    def shelving(self, valve=None, frame=False):
        """Rows of the ``shelving`` table (dicts, or a DataFrame), in time order."""
        columns = ("t", "valve", "alarm", "action", "until_t", "user", "reason")
        return self._table("shelving", columns, valve, frame)

    def _table(self, table, columns, valve, frame):
        sql = f"SELECT {', '.join(columns)} FROM {table}"
        params = []
        if valve is not None:
            sql += " WHERE valve = ?"
            params.append(str(valve))
        rows = [
            dict(zip(columns, r, strict=True)) for r in self._query(sql + " ORDER BY t, id", params)
        ]
        if frame:
            import pandas as pd

            return pd.DataFrame(rows, columns=list(columns))
        return rows

    def summary(self) -> dict:
        """What the store holds.

        Returns
        -------
        dict
            ``path``, ``schema_version``, counts of ``events``,
            ``acknowledgements`` and ``shelving``, ``first_t``, ``last_t``,
            and ``valves``: per valve ``events``, ``first_t``, ``last_t`` and
            ``alarms``: per alarm the count of each event kind. JSON-able.
        """
        rows = self._query(
            "SELECT valve, alarm, kind, COUNT(*), MIN(t), MAX(t) FROM events "
            "GROUP BY valve, alarm, kind ORDER BY valve, alarm, kind"
        )
        valves = {}
        for valve, alarm, kind, n, first, last in rows:
            v = valves.setdefault(valve, {"events": 0, "first_t": first, "last_t": last})
            v["events"] += n
            v["first_t"], v["last_t"] = min(v["first_t"], first), max(v["last_t"], last)
            v.setdefault("alarms", {}).setdefault(alarm, {})[kind] = n
        counts = {t: self._query(f"SELECT COUNT(*) FROM {t}")[0][0] for t in _TABLES}
        return {
            "path": str(self.path),
            "schema_version": SCHEMA_VERSION,
            **counts,
            "first_t": min((v["first_t"] for v in valves.values()), default=None),
            "last_t": max((v["last_t"] for v in valves.values()), default=None),
            "valves": valves,
        }

    def _query(self, sql, params=()):
        conn = self._connection()
        try:
            with self._lock:
                return conn.execute(sql, params).fetchall()
        except sqlite3.Error as e:
            raise EventStoreError(f"{self.path}: cannot read events ({e})") from e

    def _connection(self):
        if self._conn is None:
            raise EventStoreError(f"{self.path}: the event store is closed")
        return self._conn

    # ---- life

    def close(self):
        """Close the file (again: nothing)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        state = "closed" if self._conn is None else ("read-only" if self.read_only else "open")
        return f"EventStore({str(self.path)!r}, {state})"
