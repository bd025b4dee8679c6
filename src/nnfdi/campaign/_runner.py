"""Run a list of tasks in this process, on a local Dask cluster or on an existing one."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._cache import ResultCache, code_version
from ._plain import check_function, check_plain, describe, fingerprint, function_name

__all__ = [
    "BOOKKEEPING",
    "CampaignError",
    "CampaignResult",
    "LOCAL",
    "Task",
    "TaskFailure",
    "open_client",
    "run_tasks",
]

#: ``scheduler=LOCAL``: a ``distributed.LocalCluster`` of ``jobs`` worker processes.
LOCAL = "local"
#: ``scheduler=IN_PROCESS``: every task in this process, one after the other.
IN_PROCESS = "in-process"
_ADDRESS_PREFIXES = ("tcp://", "tls://", "ws://", "wss://", "inproc://", "ucx://")

Progress = Callable[[int, int], None]


class CampaignError(ValueError):
    """A campaign that cannot run (scheduler unreachable) or whose tasks failed."""


@dataclass(frozen=True)
class Task:
    """One unit of a campaign: a top-level function and its plain keyword arguments.

    Parameters
    ----------
    function : callable
        A function defined at the top level of an importable module (no
        lambda, closure or method), so that any worker imports it by name.
    kwargs : mapping
        Its keyword arguments: settings and seeds (numbers, strings, paths,
        dataclasses, lists, dicts, arrays), never live objects (a bank is the
        path of its folder).
    label : str
        What the reports call the task (default: the function's name).
    code : tuple of str
        Modules whose source is part of the task's cache key (default: the
        whole ``nnfdi`` package and the function's module).
    """

    function: Callable
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    label: str = ""
    code: tuple[str, ...] = ()

    def __post_init__(self):
        check_function(self.function, f"task {self.label or ''}".strip())
        check_plain(dict(self.kwargs), f"task {self.label or self.name} arguments")
        if not self.label:
            object.__setattr__(self, "label", self.function.__name__)
        if not self.code:
            object.__setattr__(self, "code", tuple(dict.fromkeys(("nnfdi", self.module))))

    @property
    def module(self) -> str:
        fn = self.function
        while hasattr(fn, "func"):
            fn = fn.func
        return fn.__module__

    @property
    def name(self) -> str:
        """``module:function`` of the task's function."""
        fn = self.function
        while hasattr(fn, "func"):
            fn = fn.func
        return function_name(fn)

    def key(self) -> str:
        """Fingerprint of the function, its arguments and the code version."""
        return fingerprint(self.name, self.function, dict(self.kwargs), code_version(self.code))

    def settings(self) -> str:
        """The arguments in a short readable form (for reports)."""
        return describe(dict(self.kwargs))


@dataclass(frozen=True)
class TaskFailure:
    """A task that failed on every attempt.

    Attributes
    ----------
    index : int
        Position of the task in the campaign.
    label : str
    function : str
        ``module:function``.
    settings : str
        Its arguments, readable.
    error : str
        ``ExceptionType: message`` of the last attempt (first line).
    attempts : int
    traceback : str
    """

    index: int
    label: str
    function: str
    settings: str
    error: str
    attempts: int
    traceback: str = ""

    def to_dict(self) -> dict:
        """Plain form (for ``failures.json``)."""
        return dataclasses.asdict(self)

    def __str__(self) -> str:
        return (
            f"{self.label} failed after {self.attempts} attempt(s): {self.error} "
            f"(settings: {self.settings})"
        )


@dataclass
class CampaignResult:
    """What :func:`run_tasks` did.

    Attributes
    ----------
    results : list
        One per task, in the order of the tasks; None for a failed task.
    failures : list of TaskFailure
    cached : list of int
        Tasks served from the cache.
    computed : list of int
        Tasks run by this call (and finished).
    backend : str
        ``"in-process"``, ``"LocalCluster (2 workers)"`` or the scheduler's address.
    dashboard : str or None
        The Dask dashboard's address.
    seconds : float
        Wall time of the call.
    """

    tasks: list
    results: list
    failures: list = field(default_factory=list)
    cached: list = field(default_factory=list)
    computed: list = field(default_factory=list)
    backend: str = IN_PROCESS
    dashboard: str | None = None
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        """Every task finished."""
        return not self.failures

    @property
    def missing(self) -> list[str]:
        """Labels of the failed tasks."""
        return [f.label for f in self.failures]

    def report(self) -> str:
        """Counts, then one line per failed task with its settings."""
        n = len(self.tasks)
        head = (
            f"{n - len(self.failures)}/{n} tasks finished ({len(self.cached)} from the cache) "
            f"on {self.backend} in {self.seconds:.1f} s"
        )
        if not self.failures:
            return head
        lines = [head, f"missing {len(self.failures)}: {', '.join(self.missing)}"]
        return "\n".join(lines + [f"- {f}" for f in self.failures])

    def raise_for_failures(self, what: str = "tasks") -> None:
        """Raise :class:`CampaignError` (one line) naming the failed tasks."""
        if not self.failures:
            return
        first = self.failures[0]
        more = f" and {len(self.failures) - 1} more" if len(self.failures) > 1 else ""
        raise CampaignError(
            f"{len(self.failures)} of {len(self.tasks)} {what} failed ({', '.join(self.missing)})"
            f": {first.label}: {first.error}{more}"
        )


# --------------------------------------------------------------------------- clients
def _is_client(obj) -> bool:
    try:
        from distributed import Client
    except ImportError:
        return False
    return isinstance(obj, Client)


def _address(scheduler: str) -> str:
    text = scheduler.strip()
    if text.startswith(_ADDRESS_PREFIXES):
        return text
    host, sep, port = text.rpartition(":")
    if sep and host and port.isdigit():
        return f"tcp://{text}"
    raise CampaignError(
        f"scheduler must be {LOCAL!r}, {IN_PROCESS!r}, an address such as tcp://HOST:8786 "
        f"or a distributed.Client, got {scheduler!r}"
    )


def _announce_default(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def dashboard_problem(bokeh_version: str | None) -> str | None:
    """Why a scheduler with this bokeh serves no dashboard, or None when it serves one.

    Parameters
    ----------
    bokeh_version : str or None
        The version of bokeh installed where the scheduler runs; None: none.

    Returns
    -------
    str or None
        One line naming what is missing (Dask's requirement, ``bokeh>=3.1.0``,
        and how to install it).
    """
    from distributed.versions import BOKEH_REQUIREMENT

    install = f'pip install "{BOKEH_REQUIREMENT}", or nnfdi[dashboard]'
    if bokeh_version is None:
        return f"bokeh is not installed where the scheduler runs ({install})"
    if not BOKEH_REQUIREMENT.specifier.contains(bokeh_version, prereleases=True):
        return (
            f"the scheduler has bokeh {bokeh_version}; the dashboard needs "
            f"{BOKEH_REQUIREMENT} ({install})"
        )
    return None


def _bokeh_version(client) -> str | None:
    """The version of bokeh where the client's scheduler runs (None: none; "" unknown)."""
    import importlib.metadata

    try:
        return str(client.run_on_scheduler(importlib.metadata.version, "bokeh"))
    except importlib.metadata.PackageNotFoundError:
        return None
    except Exception:  # noqa: BLE001 - a scheduler that cannot say: show its link
        return ""


def _dashboard_text(client) -> str:
    """``dashboard: LINK``, or ``dashboard unavailable: WHY``."""
    services = client.scheduler_info().get("services", {})
    if "dashboard" not in services:
        return "no dashboard (the scheduler serves none)"
    version = _bokeh_version(client)
    problem = None if version == "" else dashboard_problem(version)
    if problem is not None:
        return f"dashboard unavailable: {problem}"
    return f"dashboard: {client.dashboard_link}"


def uses_dask(jobs: int | None, scheduler) -> bool:
    """Whether :func:`open_client` would give a Dask client for these arguments."""
    if scheduler is None or scheduler == LOCAL:
        return int(jobs or 1) > 1
    return scheduler != IN_PROCESS


@contextlib.contextmanager
def open_client(
    jobs: int | None = 1,
    scheduler=None,
    announce: Callable[[str], None] | None = None,
    connect_timeout: float = 10.0,
    processes: bool = True,
) -> Iterator[Any]:
    """A Dask client for a campaign, or None for the in-process path.

    Parameters
    ----------
    jobs : int
        Worker processes of a local cluster (1 thread each), or its threads
        with ``processes=False``; ``jobs=1`` with ``scheduler`` None or
        ``"local"`` gives the in-process path (None).
    scheduler : None, "local", "in-process", str or distributed.Client
        None or ``"local"``: a ``LocalCluster`` of ``jobs`` processes, started
        here (forked on Linux, see Notes) and closed on exit; ``"in-process"``:
        None whatever ``jobs``; an address (``tcp://host:8786``, or
        ``host:8786``): that running scheduler; a ``Client``: used as it is
        (not closed).
    announce : callable, optional
        Called with one line naming the backend and the dashboard link
        (default: printed on stderr); ``lambda line: None`` for silence.
        When the scheduler's environment lacks ``bokeh>=3.1`` (the
        ``dashboard`` extra), the line says so instead of giving a link
        to a page without the dashboard.
    connect_timeout : float
        Seconds to wait for a remote scheduler.
    processes : bool, default True
        For a local cluster: worker processes, or (False) one worker in this
        process with ``jobs`` threads, for tasks whose compiled kernels
        release the GIL (the simulator's). Such a cluster starts no
        process and moves no result between processes. Ignored for an
        existing scheduler or client.

    Yields
    ------
    distributed.Client or None

    Notes
    -----
    The workers of a local cluster are forked on Linux, so that they start with this
    process's modules imported instead of importing them again; other platforms, and a start
    method set in Dask's configuration or in
    ``DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD``, keep Dask's own.

    A local cluster also runs its bookkeeping less often than Dask's defaults
    (:data:`BOOKKEEPING`: event-loop ticks every 1 s, the workers' profilers every
    100 ms, the memory monitors every 1 s, the system monitors every 2 s), since a
    campaign's tasks are seconds of compiled kernels; an interval set in Dask's
    configuration or environment is kept. A cluster of the user's own is used as
    it is configured.

    Raises
    ------
    CampaignError
        The scheduler is unreachable or the address is malformed (one line).
    """
    announce = _announce_default if announce is None else announce
    if _is_client(scheduler):
        yield scheduler
        return
    if not uses_dask(jobs, scheduler):
        yield None
        return
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        raise CampaignError(
            "running on Dask needs the distributed package: pip install 'dask[distributed]'"
        ) from None
    if scheduler is None or scheduler == LOCAL:
        n = int(jobs)
        # failures are reported with their settings, so the cluster's own logs stay silent
        common = {"dashboard_address": ":0", "silence_logs": logging.CRITICAL}
        # for this cluster only (its servers read the intervals as they start, and its workers
        # take this configuration, forked or spawned): the user's configuration is kept
        started = {**_bookkeeping(), "distributed.worker.multiprocessing-method": _start_method()}
        with dask.config.set(started):
            if processes:
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, **common)
                what = f"{n} workers"
            else:
                cluster = LocalCluster(n_workers=1, threads_per_worker=n, processes=False, **common)
                what = f"1 worker of {n} threads in this process"
        with cluster, Client(cluster) as client:
            announce(f"Dask LocalCluster of {what}; {_dashboard_text(client)}")
            yield client
        return
    address = _address(str(scheduler))
    try:
        client = Client(address, timeout=f"{float(connect_timeout)}s")
    except (OSError, TimeoutError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CampaignError(f"cannot reach the Dask scheduler at {address}: {reason}") from None
    try:
        n = len(client.scheduler_info().get("workers", {}))
        announce(f"Dask scheduler {address} ({n} workers); {_dashboard_text(client)}")
        yield client
    finally:
        client.close()


#: Dask's bookkeeping intervals on the LocalCluster that nnfdi starts: (Dask's default, ours).
#: Dask's defaults suit tasks of milliseconds. A campaign's tasks are seconds to minutes of
#: compiled kernels, and an idle LocalCluster of 2 workers with Dask's defaults takes about
#: 30 % of one core (its event loops' ticks every 20 ms, the workers' profilers sampling every
#: 10 ms, the memory monitors every 100 ms), which on 2 cores is taken from the workers.
#: The measurements are in docs/campaigns.md.
BOOKKEEPING = {
    "distributed.admin.tick.interval": ("20ms", "1s"),
    "distributed.worker.profile.interval": ("10ms", "100ms"),
    "distributed.worker.memory.monitor-interval": ("100ms", "1s"),
    "distributed.admin.system-monitor.interval": ("500ms", "2s"),
}


def _bookkeeping() -> dict[str, str]:
    """The intervals of :data:`BOOKKEEPING` that nnfdi sets on its own LocalCluster.

    An interval that the user has set (Dask's configuration holds another value than Dask's
    default, or its ``DASK_...`` environment variable is set) is left as it is.
    """
    import dask

    chosen = {}
    for key, (default, ours) in BOOKKEEPING.items():
        if dask_variable(key) not in os.environ and dask.config.get(key, default) == default:
            chosen[key] = ours
    return chosen


def dask_variable(key: str) -> str:
    """The environment variable of a Dask setting (``distributed.admin.tick.interval`` ->
    ``DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL``)."""
    return "DASK_" + key.upper().replace(".", "__").replace("-", "_")


def _start_method() -> str:
    """How a LocalCluster starts its workers: fork on Linux, Dask's own method elsewhere.

    A forked worker starts with this process's modules already imported, where a spawned one
    imports nnfdi and its dependencies anew (the start-up times are in docs/campaigns.md).
    macOS and Windows keep Dask's configured method (spawn by default).
    A method set by the user (``DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD=spawn``, or
    Dask's configuration set to anything but its default) is respected.
    """
    import dask

    configured = dask.config.get("distributed.worker.multiprocessing-method", "spawn")
    user_set = "DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD" in os.environ
    if user_set or configured != "spawn" or not sys.platform.startswith("linux"):
        return configured
    return "fork"


def _backend_name(client) -> str:
    if client is None:
        return IN_PROCESS
    cluster = getattr(client, "cluster", None)
    workers = client.scheduler_info().get("workers", {})
    n = len(workers)
    if cluster is not None and type(cluster).__name__ == "LocalCluster":
        threads = sum(int(w.get("nthreads", 1)) for w in workers.values())
        if threads > n:
            return f"LocalCluster ({n} worker{'s' if n > 1 else ''}, {threads} threads)"
        return f"LocalCluster ({n} workers)"
    return f"{client.scheduler.address} ({n} workers)"


# --------------------------------------------------------------------------- progress
@contextlib.contextmanager
def _progress(progress, description: str, total: int) -> Iterator[Callable[[int], None]]:
    if progress is None or progress is False:
        yield lambda done: None
        return
    if progress is True:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        with Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=Console(stderr=True),
        ) as bar:
            task = bar.add_task(description, total=max(total, 1))
            yield lambda done: bar.update(task, completed=done)
        return
    yield lambda done: progress(done, total)


# --------------------------------------------------------------------------- running
def _gather(client, futures: list) -> list[tuple[Any, Any, BaseException | None]]:
    """(future, value, None) for each finished future, or (future, None, error) for one whose
    result was lost between the worker and the client."""
    if not futures:
        return []
    try:
        return [(f, v, None) for f, v in zip(futures, client.gather(futures), strict=True)]
    except Exception:  # noqa: BLE001 - find which one, and keep the others
        pass
    out = []
    for fut in futures:
        try:
            out.append((fut, fut.result(), None))
        except Exception as exc:  # noqa: BLE001 - lost between worker and client
            out.append((fut, None, exc))
    return out


def _call(function, kwargs):
    """What a worker runs: ``function(**kwargs)``."""
    return function(**kwargs)


def _error_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def run_tasks(
    tasks: Iterable[Task],
    *,
    jobs: int | None = 1,
    scheduler=None,
    retries: int = 0,
    cache: str | Path | ResultCache | None = None,
    progress: bool | Progress | None = None,
    on_task: Callable[[int, Task, bool], None] | None = None,
    description: str = "tasks",
    announce: Callable[[str], None] | None = None,
    connect_timeout: float = 10.0,
    processes: bool = True,
) -> CampaignResult:
    """Run tasks and collect their results; failed tasks are reported, not raised.

    Parameters
    ----------
    tasks : iterable of Task
    jobs : int, default 1
        Worker processes of a local cluster; 1: the in-process path.
    scheduler : None, "local", "in-process", address or distributed.Client
        Where the tasks run (see :func:`open_client`).
    retries : int, default 0
        Further attempts of a task that raised (on Dask: of a task whose
        worker died, too).
    cache : path, fsspec URL or ResultCache, optional
        Where finished results are kept; a task whose key (function,
        arguments, code version) is there is not run again.
    progress : True, callable or None
        True: a Rich progress bar on stderr; a callable: ``progress(done,
        total)`` after each task; None: nothing.
    on_task : callable, optional
        ``on_task(index, task, ok)`` after each task (cached ones included).
    description : str
        Text of the progress bar.
    announce : callable, optional
        Receives the line with the dashboard link (default: stderr).
    connect_timeout : float
        Seconds to wait for a remote scheduler.
    processes : bool, default True
        A local cluster of worker processes, or (False) of ``jobs`` threads in
        this process (see :func:`open_client`).

    Returns
    -------
    CampaignResult
        Results in the order of ``tasks``. The same tasks give the same
        results on every backend: each is the same function of the same
        arguments.

    Raises
    ------
    CampaignError
        The scheduler is unreachable (one line). Task failures are in the
        result (:meth:`CampaignResult.raise_for_failures`).
    """
    t0 = time.perf_counter()
    tasks = list(tasks)
    for t in tasks:
        if not isinstance(t, Task):
            raise TypeError(f"expected Task, got {type(t).__name__}")
    if int(retries) < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    if jobs is not None and int(jobs) < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    store = None
    if cache is not None:
        store = cache if isinstance(cache, ResultCache) else ResultCache(cache)
    n = len(tasks)
    out = CampaignResult(tasks=tasks, results=[None] * n)
    keys = [t.key() for t in tasks] if store is not None else [None] * n
    todo = []
    for i, t in enumerate(tasks):
        found, value = store.get(t.name, keys[i]) if store is not None else (False, None)
        if found:
            out.results[i] = value
            out.cached.append(i)
        else:
            todo.append(i)
    done = len(out.cached)

    def finished(i: int, value=None, exc: BaseException | None = None, tb: str = "") -> None:
        nonlocal done
        t = tasks[i]
        if exc is None:
            out.results[i] = value
            out.computed.append(i)
            if store is not None:
                store.put(t.name, keys[i], value, t.settings())
        else:
            out.failures.append(
                TaskFailure(i, t.label, t.name, t.settings(), _error_line(exc), retries + 1, tb)
            )
        done += 1
        advance(done)
        if on_task is not None:
            on_task(i, t, exc is None)

    with contextlib.ExitStack() as stack:
        client = None
        if todo:
            # before the progress bar's thread starts: a local cluster forks its workers, and a
            # thread that holds a lock at the fork leaves it held in the child
            client = stack.enter_context(
                open_client(jobs, scheduler, announce, connect_timeout, processes)
            )
            out.backend = _backend_name(client)
        advance = stack.enter_context(_progress(progress, description, n))
        advance(done)
        if on_task is not None:
            for i in out.cached:
                on_task(i, tasks[i], True)
        if todo and client is None:
            _run_here(tasks, todo, retries, finished)
        elif todo:
            out.dashboard = client.dashboard_link
            _run_on_dask(client, tasks, todo, retries, finished)
    out.failures.sort(key=lambda f: f.index)
    out.seconds = time.perf_counter() - t0
    return out


def _run_here(tasks, todo, retries, finished) -> None:
    for i in todo:
        t = tasks[i]
        for attempt in range(retries + 1):
            try:
                value = _call(t.function, dict(t.kwargs))
            except Exception as exc:  # noqa: BLE001 - reported with the task's settings
                if attempt == retries:
                    finished(i, exc=exc, tb=traceback.format_exc())
            else:
                finished(i, value)
                break


def _run_on_dask(client, tasks, todo, retries, finished) -> None:
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    # One submission and one gather per batch of finished tasks: each call of the client is a
    # round trip to its event loop (about 9 ms here), which one call per task paid twice.
    keys = [f"{getattr(tasks[i].function, '__name__', 'task')}-{i}-{token}" for i in todo]
    futures = client.map(
        _call,
        [tasks[i].function for i in todo],
        [dict(tasks[i].kwargs) for i in todo],
        key=keys,
        retries=int(retries),
        pure=False,
    )
    index = dict(zip(keys, todo, strict=True))
    try:
        for batch in as_completed(futures).batches():
            ready = [fut for fut in batch if fut.status == "finished"]
            for fut, value, exc in _gather(client, ready):
                finished(index[fut.key], value, exc=exc)
            for fut in batch:
                if fut.status != "finished":
                    exc = fut.exception()
                    tb = "".join(traceback.format_tb(fut.traceback())) if fut.traceback() else ""
                    finished(index[fut.key], exc=exc, tb=tb)
                fut.release()
    except BaseException:
        client.cancel(futures)
        raise
