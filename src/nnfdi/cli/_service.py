"""Commands of the service at a plant: ``serve``, ``opcua-server`` and ``events`` (the
alarm events that ``serve`` and ``monitor --events`` store).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from nnfdi import defaults as D
from nnfdi.cli._app import (
    _json_default,
    _print_frame,
    app,
    err,
    handle_errors,
    load_bank,
    note,
    stage_progress,
)
from nnfdi.cli._options import SeedOpt


@app.command()
@handle_errors
def serve(
    config: Annotated[
        Path | None,
        typer.Option("--config", "-c", help="Plant configuration (TOML): valves, banks, sources."),
    ] = None,
    demo: Annotated[
        int | None,
        typer.Option("--demo", min=1, help="Instead: this many simulated valves, some faulty."),
    ] = None,
    bank: Annotated[
        Path | None,
        typer.Option(
            "--bank",
            "-b",
            help="The demo's calibrated bank [default: trained once, cached in ~/.cache/nnfdi].",
        ),
    ] = None,
    host: Annotated[str, typer.Option("--host", help="Address of the page.")] = "127.0.0.1",
    port: Annotated[
        int | None,
        typer.Option("--port", help=f"Port of the page [default: {D.SERVICE_PORT}].", min=0),
    ] = None,
    speed: Annotated[
        float | None,
        typer.Option(
            "--speed",
            min=0,
            help="Simulated or replayed time per wall time; 0: as "
            f"fast as possible [default: {D.DEMO_SPEED:g} for a demo, else 1].",
        ),
    ] = None,
    duration: Annotated[
        float | None, typer.Option("--duration", help="Stop after this much plant time [s].")
    ] = None,
    events: Annotated[
        Path | None, typer.Option("--events", help="SQLite event store (overrides the config).")
    ] = None,
    state: Annotated[
        Path | None,
        typer.Option("--state", help="Folder of restartable valve states (overrides the config)."),
    ] = None,
    seed: SeedOpt = 0,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", min=1, help="Demo: simulation threads.")
    ] = None,
) -> None:
    """Monitor many valves with a live operator page, health and Prometheus metrics.

    With --config the plant's valves, banks, signal sources (OPC UA, CSV replay, the
    simulator) and alarm settings come from a TOML file; with --demo N, N simulated
    valves, some with faults at random times and sizes. The page is at
    http://HOST:PORT/, health at /healthz, metrics at /metrics. Alarm events are
    printed as they happen. Ctrl-C or SIGTERM stops the service and saves the states.
    """
    from nnfdi.service.runner import demo_bank
    from nnfdi.service.runner import serve as run

    if demo is not None and config is None and bank is None:
        with stage_progress() as progress:
            _, bank, trained = demo_bank(jobs=jobs, progress=progress)
        if trained:
            note(f"the demo's bank is trained and cached in {escape(str(bank))}")

    def started(service):
        err.print(f"serving {len(service.plant.valves)} valves at {service.url} "
                  "(/healthz, /metrics); Ctrl-C stops", highlight=False, markup=False)  # fmt: skip

    summary = run(config=config, demo=demo, bank=bank, host=host, port=port, speed=speed,
                  duration_s=duration, events=events, state=state, seed=seed, jobs=jobs,
                  on_event=lambda e: print(f"t={e.t:g} s: {e.message}", flush=True),
                  on_start=started)  # fmt: skip
    line = (f"stopped: {summary['cycles']} cycles, {summary['late_cycles']} late, "
            f"{summary['alarms_active']} alarms active")  # fmt: skip
    err.print(line, highlight=False, markup=False)


@app.command("opcua-server")
@handle_errors
def opcua_server(
    demo: Annotated[int, typer.Option("--demo", min=1, help="Simulated valves to publish.")],
    port: Annotated[int, typer.Option("--port", min=0, help="TCP port (0: a free one).")] = 4840,
    host: Annotated[str, typer.Option("--host", help="Address (no security: keep local).")] = (
        "127.0.0.1"
    ),
    speed: Annotated[float, typer.Option("--speed", min=0.01, help="Simulated s per s.")] = 1.0,
    duration: Annotated[
        float, typer.Option("--duration", min=1, help="Simulated duration [s].")
    ] = D.DEMO_DURATION_S,
    seed: SeedOpt = 0,
    bank: Annotated[
        Path | None,
        typer.Option("--bank", "-b", help="Publish this bank's signals and draw its faults."),
    ] = None,
    write_config: Annotated[
        Path | None,
        typer.Option("--write-config", help="Write a plant.toml that monitors these valves."),
    ] = None,
) -> None:
    """An OPC UA server of simulated valves, to try `nnfdi serve` on OPC UA without a plant.

    Valve V001's signal X is the node ns=2;s=V001.X, and so on; some valves get a fault at a
    random time and size (listed at the start). With --write-config, `nnfdi serve --config
    FILE` then monitors them.
    """
    from nnfdi.service.opcua import DEMO_FAULTS, run_demo_server
    from nnfdi.service.sources import bank_demo_faults

    columns, faults, bank_name = ("CV", "P1", "P2", "T1", "X", "F"), DEMO_FAULTS, "bank"
    if bank is not None:
        b = load_bank(bank)
        columns = ("CV", "P1", "P2", "T1", *b.outputs)
        faults = bank_demo_faults(b, (0.5, 1.0))
        bank_name = str(bank.resolve())
    run_demo_server(demo, columns, port=port, speed=speed, duration_s=duration, seed=seed,
                    host=host, faults=faults, config_path=write_config, bank=bank_name,
                    announce=lambda line: print(line, flush=True))  # fmt: skip


@app.command()
@handle_errors
def events(
    store: Annotated[
        Path, typer.Argument(help="SQLite event store (written by `nnfdi monitor --events`).")
    ],
    valve: Annotated[str | None, typer.Option("--valve", help="Only this valve.")] = None,
    alarm: Annotated[
        str | None, typer.Option("--alarm", help="Only this alarm (f7, fault, ...).")
    ] = None,
    since: Annotated[float | None, typer.Option("--since", help="From this time [s].")] = None,
    until: Annotated[float | None, typer.Option("--until", help="Up to this time [s].")] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="JSON: the events and the counts.")
    ] = False,
) -> None:
    """List the alarm events of a store, then their counts per valve, alarm and kind."""
    from nnfdi.service import EventStore

    if not store.is_file():
        raise FileNotFoundError(2, "No such file", str(store))
    with EventStore(store, read_only=True) as db:
        frame = db.events(valve=valve, alarm=alarm, since=since, until=until, frame=True)
        summary = db.summary()
    if as_json:
        import json

        records = frame.astype(object).where(frame.notna(), None).to_dict(orient="records")
        print(json.dumps({"events": records, "summary": summary}, default=_json_default))
        return
    shown = ["t", "valve", "alarm", "kind", "state_to", "message"]
    _print_frame(frame[shown] if len(frame) else frame.reindex(columns=shown), title="events")
    counts = [
        {"valve": v, "alarm": a, **kinds}
        for v, info in summary["valves"].items()
        for a, kinds in info["alarms"].items()
    ]
    if counts:
        import pandas as pd

        _print_frame(pd.DataFrame(counts).fillna(0), title="events per valve, alarm and kind")
