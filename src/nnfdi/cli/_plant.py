"""Commands of the plant: ``simulate`` (the DAMADICS actuator) and ``scenarios``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from nnfdi.cli._app import _writable, app, handle_errors, note, out, progress_bar, warn
from nnfdi.cli._options import NoiseOpt, SeedOpt


def _parse_inputs(value: str):
    from nnfdi.damadics.simulator import resolve_inputs

    return resolve_inputs(value if value in ("dgen", "constant", "lublin") else Path(value))


@app.command()
@handle_errors
def simulate(
    fault: Annotated[str | None, typer.Option("--fault", help="Fault f1..f19.")] = None,
    mode: Annotated[
        str | None,
        typer.Option(
            "--mode", help="abrupt-small, abrupt-medium, abrupt-big or incipient (DGen rules)."
        ),
    ] = None,
    strength: Annotated[
        float | None,
        typer.Option(
            "--strength",
            help="Maximal fault strength in [0, 1], in the fault's direction; for f4, f12, f13, "
            "f14, f17 and f19 a negative value is the element itself (f12 -0.25, as `nnfdi "
            "scenarios` prints it).",
        ),
    ] = None,
    direction: Annotated[
        int | None,
        typer.Option(
            "--direction",
            help="The fault's direction, +1 or -1. [default: DGen's, -1 for f12, f14 and f19]",
        ),
    ] = None,
    onset: Annotated[
        float | None,
        typer.Option(
            "--onset",
            help="Fault onset [s]; it must lie within --duration. [default: 900; with a "
            "shorter --duration the fault never acts and a warning says so]",
        ),
    ] = None,
    ramp: Annotated[
        float | None, typer.Option("--ramp", help="Fault development time [s] (0: abrupt).")
    ] = None,
    end: Annotated[float | None, typer.Option("--end", help="Fault removal time [s].")] = None,
    duration: Annotated[
        float | None,
        typer.Option("--duration", help="Record length [s]: samples t = 0 .. duration-1."),
    ] = None,
    noise: NoiseOpt = True,
    seed: SeedOpt = 0,
    inputs: Annotated[
        str,
        typer.Option(
            "--inputs", help="dgen (default), constant, lublin (real actuator-3 hour) or a PATH."
        ),
    ] = "dgen",
    extended: Annotated[
        bool, typer.Option("--extended", help="Also output the internal signals.")
    ] = False,
    scenario: Annotated[
        str | None, typer.Option("--scenario", help="Benchmark scenario id or number.")
    ] = None,
    out_path: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Write the record to a .csv or .parquet file."),
    ] = None,
    outputs: Annotated[
        str,
        typer.Option(
            "--outputs",
            help="Measured outputs in the record: X,F or X,F,Ps (adds the chamber-pressure "
            "column Ps, for banks trained with --outputs X,F,Ps).",
        ),
    ] = "X,F",
) -> None:
    """Simulate the DAMADICS actuator and print a summary (or write the record)."""
    from nnfdi._io import TABLE_SUFFIXES, write_table
    from nnfdi.damadics.records import with_pressure
    from nnfdi.damadics.simulator import plan_simulation, run_config
    from nnfdi.workflows import parse_outputs

    pressure = "Ps" in parse_outputs(outputs)

    if out_path is not None and out_path.suffix.lower() not in TABLE_SUFFIXES:
        raise ValueError(f"--out must end in .csv or .parquet, got {out_path.name}")
    _writable(out_path)
    config = plan_simulation(
        fault=fault,
        mode=mode,
        strength=strength,
        onset_s=900.0 if onset is None else onset,
        ramp_s=ramp,
        end_s=end,
        duration_s=duration,
        scenario=scenario,
        direction=direction,
        inputs=_parse_inputs(inputs),
        noise=noise,
        seed=seed,
        extended=extended or pressure,
    )
    last_t = config.duration_s - 1.0  # samples t = 0 .. duration - 1
    if onset is not None and config.faults and onset > last_t:
        raise ValueError(
            f"--onset {onset:g} s lies beyond the record (its last sample is at "
            f"t = {last_t:g} s): the fault would never act; give an onset below "
            f"--duration {config.duration_s:g} s or a longer --duration"
        )
    with progress_bar(f"simulating {config.name}", enabled=config.duration_s > 20000) as update:
        df = run_config(config, progress=update)
    if pressure:
        df = with_pressure(df, extended)
    for p in config.faults:
        if p.fault in df.columns and not df[p.fault].to_numpy().any():
            warn(
                f"the fault {p.fault} starts at t = {p.onset_s:g} s, after the record's last "
                f"sample (t = {df.t.iloc[-1]:g} s): its column {p.fault} is zero throughout "
                "(a fault-free record); give --onset below --duration"
                if p.onset_s > df.t.iloc[-1]
                else f"the fault {p.fault} never acts within the record: its column "
                f"{p.fault} is zero throughout (a fault-free record)"
            )
    if out_path is not None:
        write_table(df, out_path)
        note(f"wrote {len(df)} samples x {df.shape[1]} columns to {escape(str(out_path))}")
    _print_summary(df, config)


def _print_summary(df, config) -> None:
    from nnfdi.damadics.simulator import summarize

    faults = ", ".join(
        f"{p.fault} strength {p.direction * p.strength:g} from {p.onset_s:g} s"
        + (f" ramp {p.ramp_s:g} s" if p.ramp_s else "")
        for p in config.faults
    )
    out.print(
        f"[bold]{escape(config.name)}[/]: {len(df)} samples "
        f"(t = {df.t.iloc[0]:g}..{df.t.iloc[-1]:g} s), "
        f"inputs: {escape(str(df.attrs.get('inputs')))}, noise {'on' if config.noise else 'off'}, "
        f"seed {config.seed}; faults: {escape(faults or 'none')}",
        highlight=False,
    )
    table = Table("column", "min", "mean", "max", "std")
    for row in summarize(df).itertuples(index=False):
        table.add_row(
            escape(str(row.column)), *(f"{v:.4g}" for v in (row.min, row.mean, row.max, row.std))
        )
    out.print(table)


@app.command()
@handle_errors
def scenarios(
    csv: Annotated[
        Path | None, typer.Option("--csv", help="Also write the catalogue to a CSV file.")
    ] = None,
) -> None:
    """List the 44 Step-I benchmark scenarios with their time zones."""
    from nnfdi._io import write_table
    from nnfdi.damadics.scenarios import scenario_table

    _writable(csv)
    df = scenario_table()
    table = Table("#")
    table.add_column("id", no_wrap=True)
    for name in ("strength", "ramp [s]", "t_on [s]", "t_from [s]", "t_hor [s]"):
        table.add_column(escape(name), justify="right")
    table.add_column("fault")
    for r in df.itertuples(index=False):
        table.add_row(
            str(r.number),
            r.id,
            f"{r.strength:g}",
            f"{r.ramp_s:g}",
            f"{r.t_on_s:g}",
            f"{r.t_from_s:g}",
            f"{r.t_hor_s:g}",
            escape(r.description),
        )
    out.print(table)
    if csv is not None:
        write_table(df, csv)
