"""The monitoring service: a clock, the signal sources, the plant and the web page in one loop.

:class:`PlantService` runs in one asyncio event loop:

- **the clock**: one cycle per sample period. With a real-time source (OPC UA)
  a cycle's time is the wall clock's whole sample period; with replayed or
  simulated sources only, the records' own time, run at ``speed`` times real
  time (``speed=0``: as fast as the computer goes);
- **the cycle**: every source's values of that time, then one decision step of
  the plant over all valves (:meth:`Plant.step <nnfdi.service.plant.Plant.step>`);
- **late cycles**: a cycle that ends after the next one is due is counted
  (``nnfdi_late_cycles_total``), and how far the service lags is a gauge
  (``nnfdi_behind_seconds``); with a real-time source, a service that has
  fallen a whole period behind goes on at the current time, and the periods
  it skipped reach the decision block as absent samples (a data-quality
  state, counted, never a fault) — nothing is dropped silently;
- **the web server** (uvicorn, :func:`nnfdi.service.web.create_app`): the
  operator page, ``/healthz`` and ``/metrics``.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time

import numpy as np

__all__ = ["PlantService", "ServiceError"]


class ServiceError(ValueError):
    """The service cannot run with these settings (one line)."""


def _quiet_server(config):
    """A uvicorn server that leaves SIGINT and SIGTERM to the service (``PlantService.stop``)."""
    import uvicorn

    class QuietServer(uvicorn.Server):
        @contextlib.contextmanager
        def capture_signals(self):
            yield

    return QuietServer(config)


class PlantService:
    """Run a plant on its sources, with the operator page.

    Parameters
    ----------
    plant : Plant
    sources : list of SignalSource
        Together they feed every valve of the plant (each valve once).
    host : str, default "127.0.0.1"
    port : int, default 8050
        0: a free port (see :attr:`port` once :attr:`started` is set).
    speed : float, default 1.0
        Replayed and simulated time per wall time; 0 for as fast as possible.
        A real-time source needs 1.
    duration_s : float, optional
        Stop after this much of the plant's time [s].
    web : bool, default True
        Serve the page, health and metrics.
    on_cycle : callable, optional
        Called as ``on_cycle(plant, events)`` after each cycle.

    Attributes
    ----------
    started : asyncio.Event
        Set once the sources are started and the web server listens (made by :meth:`run`).
    port : int
        The port listened on.
    """

    def __init__(self, plant, sources, host="127.0.0.1", port=8050, speed=1.0, duration_s=None,
                 web=True, on_cycle=None):  # fmt: skip
        self.plant = plant
        self.sources = list(sources)
        self.host = str(host)
        self.port = int(port)
        self.speed = float(speed)
        self.duration_s = None if duration_s is None else float(duration_s)
        self.web = bool(web)
        self.on_cycle = on_cycle
        self.started = None
        self._stop = None
        self._loop = None
        self._server = None
        if not (self.speed >= 0 and math.isfinite(self.speed)):
            raise ServiceError(f"speed must be >= 0; got {speed!r}")
        self.realtime = any(s.realtime for s in self.sources)
        if self.realtime and self.speed != 1.0:
            raise ServiceError("a real-time source (OPC UA) runs at speed 1 only")
        self._rows = []
        fed = {}
        for s in self.sources:
            rows = []
            for v in s.valves:
                if v in fed:
                    raise ServiceError(f"valve {v} is fed by two sources ({fed[v]}, {s.name})")
                if v not in plant.valves:
                    raise ServiceError(f"source {s.name} feeds valve {v}, not in the plant")
                fed[v] = s.name
                rows.append(plant.valves.index(v))
            self._rows.append(np.array(rows, dtype=np.int64))
        unfed = [v for v in plant.valves if v not in fed]
        if unfed:
            raise ServiceError(f"no source feeds valve {', '.join(unfed[:5])}")

    # ---- control

    def stop(self):
        """Ask the service to stop after the current cycle (thread-safe)."""
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)

    @property
    def url(self):
        """str: the page's address."""
        return f"http://{self.host}:{self.port}/"

    def read(self, t):
        """Every valve's values at time ``t`` from its source: shape (n_valves, n_signals)."""
        plant = self.plant
        values = np.full((len(plant.valves), len(plant.signal_columns)), np.nan)
        for source, rows in zip(self.sources, self._rows, strict=True):
            values[rows] = source.read(t)
        return values

    # ---- the loop

    async def _start_web(self):
        import socket

        import uvicorn

        from .web import create_app

        if self.port == 0:
            with socket.socket() as s:
                s.bind((self.host, 0))
                self.port = s.getsockname()[1]
        period = self.plant.dt / self.speed if self.speed else None
        app = create_app(self.plant, demo=self.plant.demo, sample_period_s=period)
        self._app = app
        config = uvicorn.Config(app, host=self.host, port=self.port, log_level="warning",
                                lifespan="off", access_log=False)  # fmt: skip
        self._server = _quiet_server(config)
        task = asyncio.create_task(self._server.serve())
        while not self._server.started:
            if task.done():
                task.result()
                raise ServiceError(f"the web server did not start on {self.host}:{self.port}")
            await asyncio.sleep(0.02)
        return task

    async def run(self):
        """Start the sources and the page, run the cycles until stopped or done, stop all.

        Returns
        -------
        dict
            ``cycles``, ``late_cycles``, ``t_first``, ``t_last``, ``wall_s``.
        """
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        self.started = self.started or asyncio.Event()
        web_task = None
        try:
            for s in self.sources:
                await s.start()
            if self.web:
                web_task = await self._start_web()
            self.started.set()
            return await self._cycles()
        finally:
            for s in self.sources:
                await s.stop()
            if web_task is not None:
                # open event streams would hold the server's shutdown until the pages close
                await self._app.state.close_streams()
                self._server.should_exit = True
                await web_task

    def _first_t(self):
        dt = self.plant.dt
        if self.plant.t is not None:
            return self.plant.t + dt
        if self.realtime:
            return math.floor(time.time() / dt) * dt + dt
        firsts = [getattr(s, "first_t", None) for s in self.sources]
        firsts = [f for f in firsts if f is not None]
        return min(firsts) if firsts else 0.0

    async def _cycles(self):
        plant, dt = self.plant, self.plant.dt
        t = t_first = self._first_t()
        wall_start = time.monotonic()
        period = 0.0 if self.speed == 0 else dt / self.speed
        t_end = None if self.duration_s is None else t_first + self.duration_s
        cycles = 0
        while not self._stop.is_set():
            if t_end is not None and t >= t_end:
                break
            if not self.realtime and all(s.exhausted for s in self.sources):
                break
            # wait for the cycle's time: the wall clock for real-time data, else the replay clock
            if self.realtime:
                delay = t + 0.25 * dt - time.time()  # a quarter period for the last values to come
            else:
                delay = wall_start + (t - t_first) * (period / dt if dt else 0) - time.monotonic()
            if delay > 0:
                try:
                    await asyncio.wait_for(self._stop.wait(), timeout=delay)
                    break
                except TimeoutError:
                    pass
            events = plant.step(t, self.read(t))
            cycles += 1
            for s in self.sources:
                plant.metrics.source_connected.labels(source=s.name).set(
                    1.0 if s.status().get("connected") else 0.0
                )
            if self.on_cycle is not None:
                self.on_cycle(plant, events)
            t_next = t + dt
            if self.realtime:
                behind = time.time() - (t_next + 0.25 * dt)
                late = behind > 0
                if behind >= dt:  # skip to now: the periods missed become absent samples
                    t_next = math.floor(time.time() / dt) * dt
            else:
                due = wall_start + (t_next - t_first) * (period / dt if dt else 0)
                behind = time.monotonic() - due
                late = period > 0 and behind > 0
            plant.record_lateness(behind if late else 0.0, late)
            t = t_next
            await asyncio.sleep(0)  # let the web server answer between cycles
        return {
            "cycles": cycles,
            "late_cycles": plant.late_cycles,
            "t_first": t_first,
            "t_last": plant.t,
            "wall_s": time.monotonic() - wall_start,
        }


def demo_bank_key(model=None, records=None, calibration=None):
    """A short fingerprint of the settings the demo bank is trained and calibrated with.

    The defaults of ``ModelSettings``, ``RecordSettings`` and
    ``CalibrationSettings`` unless given: a cached demo bank of other defaults
    (an earlier nnfdi's, or a source tree's being changed) is not reused.
    """
    import hashlib
    import json
    from dataclasses import asdict

    from nnfdi.damadics.records import RecordSettings
    from nnfdi.workflows import CalibrationSettings, ModelSettings

    parts = [asdict(x) for x in (model or ModelSettings(), records or RecordSettings(),
                                 calibration or CalibrationSettings())]  # fmt: skip
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:10]


def demo_bank(folder=None, jobs=None, progress=None):
    """The calibrated bank of the demo: loaded from ``folder``, or trained there once.

    Parameters
    ----------
    folder : str or Path, optional
        Default: ``$NNFDI_CACHE/demo-bank-<version>-<key>`` (``NNFDI_CACHE``
        defaults to ``~/.cache/nnfdi``; the key is :func:`demo_bank_key` of
        the defaults, so that a change of them trains a new bank).
    jobs : int, optional
        Worker processes of the training.
    progress : callable, optional
        ``progress(stage, done, total)`` while training and calibrating.

    Returns
    -------
    bank : ModelBank
    folder : Path
    trained : bool
        The bank was trained now (the defaults of ``nnfdi train`` and
        ``nnfdi calibrate``, a few minutes on 2 cores). A cached bank whose
        calibration lacks the detection limits (an earlier nnfdi's) is
        calibrated again, not trained.
    """
    import os
    from pathlib import Path

    import nnfdi
    from nnfdi.nn import load_bank

    if folder is None:
        cache = Path(os.environ.get("NNFDI_CACHE", Path.home() / ".cache" / "nnfdi"))
        folder = cache / f"demo-bank-{nnfdi.__version__}-{demo_bank_key()}"
    folder = Path(folder)
    if (folder / "bank.json").is_file():
        bank = load_bank(folder)
        section = (getattr(bank, "calibration", None) or {}).get("fdi") or {}
        if section.get("detection_limits"):
            return bank, folder, False
        if section:
            # calibrated by an nnfdi that kept no detection limits, from which the demo draws
            # its faults' sizes: calibrated again (under a minute), not trained again
            if progress is not None:
                progress("calibrating the demo bank", 0, 1)
            bank = nnfdi.calibrate(bank, jobs=jobs)
            if progress is not None:
                progress("calibrating the demo bank", 1, 1)
            bank.save(folder)
            return bank, folder, False

    def trained(done, total, what=""):
        if progress is not None:
            progress("training the demo bank", done, total)

    bank = nnfdi.train("all", jobs=jobs or 1, progress=trained)
    if progress is not None:
        progress("calibrating the demo bank", 0, 1)
    bank = nnfdi.calibrate(bank, jobs=jobs)
    if progress is not None:
        progress("calibrating the demo bank", 1, 1)
    folder.mkdir(parents=True, exist_ok=True)
    bank.save(folder)
    return bank, folder, True


def serve(config=None, demo=None, bank=None, host="127.0.0.1", port=None, speed=None,
          duration_s=None, events=None, state=None, seed=0, faulty_share=None,
          demo_duration_s=None, jobs=None, on_event=None, on_start=None,
          progress=None):  # fmt: skip
    """Run the monitoring service until stopped (``nnfdi serve``): a config's plant or a demo.

    Parameters
    ----------
    config : str or Path, optional
        A plant configuration (:class:`~nnfdi.service.plant.PlantConfig`).
    demo : int, optional
        Instead: this many simulated valves (:func:`~nnfdi.service.plant.demo_plant`).
    bank : str or Path, optional
        The demo's calibrated bank (default: :func:`demo_bank`, trained once).
    host, port :
        Where the page listens (default port ``nnfdi.defaults.SERVICE_PORT``;
        a config's ``[service]`` may set both).
    speed : float, optional
        Simulated time per wall time: ``nnfdi.defaults.DEMO_SPEED`` for a demo,
        a config's ``service.speed`` or 1 otherwise; 0 for as fast as possible.
    duration_s : float, optional
        Stop after this much plant time [s] (a demo stops at the end of its
        records anyway).
    events, state : path, optional
        Event store and state folder (override the config's).
    seed, faulty_share, demo_duration_s :
        The demo's (defaults ``nnfdi.defaults.DEMO_FAULTY_SHARE`` and
        ``DEMO_DURATION_S``).
    jobs : int, optional
        Threads simulating the demo, processes training its bank.
    on_event : callable, optional
        ``on_event(event)`` for every alarm event.
    on_start : callable, optional
        ``on_start(service)`` once the page listens.
    progress : callable, optional
        ``progress(stage, done, total)`` while the demo's bank is trained.

    Returns
    -------
    dict
        The run's summary: ``valves``, ``cycles``, ``late_cycles``,
        ``t_first``, ``t_last``, ``wall_s``, ``events`` (the store's path),
        ``alarms_active``.
    """
    import signal

    from nnfdi import defaults as D

    from .plant import PlantConfig, demo_plant

    if (config is None) == (demo is None):
        raise ServiceError("give a plant configuration (--config) or a demo size (--demo)")
    if config is not None:
        cfg = PlantConfig.from_toml(config)
        plant, sources = cfg.build(events=events, state=state)
        host = cfg.service.get("host", host)
        port = cfg.service.get("port", D.SERVICE_PORT) if port is None else port
        speed = float(cfg.service.get("speed", 1.0)) if speed is None else speed
    else:
        if int(demo) < 1:
            raise ServiceError(f"--demo needs at least 1 valve; got {demo}")
        if bank is None:
            b, _, _ = demo_bank(jobs=jobs, progress=progress)
        else:
            from nnfdi.nn import load_bank

            b = load_bank(bank)
        plant, source = demo_plant(
            b, int(demo), seed=seed, events=events, state_dir=state, jobs=jobs or 1,
            duration_s=D.DEMO_DURATION_S if demo_duration_s is None else demo_duration_s,
            faulty_share=D.DEMO_FAULTY_SHARE if faulty_share is None else faulty_share,
        )  # fmt: skip
        sources = [source]
        port = D.SERVICE_PORT if port is None else port
        speed = D.DEMO_SPEED if speed is None else speed

    def cycle(p, evs):
        if on_event is not None:
            for e in evs:
                on_event(e)

    service = PlantService(plant, sources, host=host, port=port, speed=speed,
                           duration_s=duration_s, on_cycle=cycle)  # fmt: skip

    async def main():
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, service.stop)
            except (NotImplementedError, RuntimeError, ValueError):  # not the main thread
                pass
        service.started = asyncio.Event()
        waiter = asyncio.create_task(service.started.wait())
        runner = asyncio.create_task(service.run())
        done, _ = await asyncio.wait({waiter, runner}, return_when=asyncio.FIRST_COMPLETED)
        if waiter in done and on_start is not None:
            on_start(service)
        return await runner

    try:
        summary = asyncio.run(main())
        summary.update(valves=len(plant.valves), events=str(plant.events_path),
                       alarms_active=plant.n_alarms_active())  # fmt: skip
        return summary
    finally:
        plant.close()
