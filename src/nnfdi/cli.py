"""The ``nnfdi`` command line: thin wrappers over the library.

Every command parses its options, calls one documented library function and
prints or writes the result. Library errors (``ValueError`` and
``FileNotFoundError`` subclasses) become a one-line message on stderr and
exit code 2; nothing is written when a command fails.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

app = typer.Typer(
    name="nnfdi",
    help="Fault detection and isolation with neural models; DAMADICS actuator simulator.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out = Console()
err = Console(stderr=True, soft_wrap=True)

# Shared options, defined once.
SeedOpt = Annotated[int, typer.Option("--seed", help="Seed of every random stream.", min=0)]
NoiseOpt = Annotated[
    bool, typer.Option("--noise/--no-noise", help="Transducer noise on (DABLib default) or off.")
]


def _fail(message: str) -> None:
    err.print(f"[bold red]Error:[/] {message}", highlight=False)
    raise typer.Exit(code=2)


def handle_errors(func: Callable) -> Callable:
    """Turn library errors into a message and exit code 2."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except (ValueError, FileNotFoundError, KeyError) as exc:
            _fail(str(exc).strip("'\""))

    return wrapper


@contextmanager
def progress_bar(description: str, enabled: bool = True):
    """A Rich progress bar on stderr; yields ``update(done, total)``."""
    if not enabled or not err.is_terminal and not _force_progress():
        yield lambda done, total: None
        return
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err,
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=None)

        def update(done: float, total: float) -> None:
            bar.update(task, completed=done, total=total)

        yield update


def _force_progress() -> bool:
    import os

    return os.environ.get("NNFDI_PROGRESS", "") == "1"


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
        float | None, typer.Option("--strength", help="Maximal fault strength in [0, 1].")
    ] = None,
    onset: Annotated[float, typer.Option("--onset", help="Fault onset [s].")] = 900.0,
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
        Path | None, typer.Option("--out", help="Write the record to a .csv or .parquet file.")
    ] = None,
) -> None:
    """Simulate the DAMADICS actuator and print a summary (or write the record)."""
    from nnfdi._io import TABLE_SUFFIXES, write_table
    from nnfdi.damadics.simulator import plan_simulation, run_config

    if out_path is not None and out_path.suffix.lower() not in TABLE_SUFFIXES:
        raise ValueError(f"--out must end in .csv or .parquet, got {out_path.name}")
    config = plan_simulation(
        fault=fault,
        mode=mode,
        strength=strength,
        onset_s=onset,
        ramp_s=ramp,
        end_s=end,
        duration_s=duration,
        scenario=scenario,
        inputs=_parse_inputs(inputs),
        noise=noise,
        seed=seed,
        extended=extended,
    )
    with progress_bar(f"simulating {config.name}", enabled=config.duration_s > 20000) as update:
        df = run_config(config, progress=update)
    if out_path is not None:
        write_table(df, out_path)
        err.print(f"wrote {len(df)} samples x {df.shape[1]} columns to {out_path}")
    _print_summary(df, config)


def _print_summary(df, config) -> None:
    from nnfdi.damadics.simulator import summarize

    faults = ", ".join(
        f"{p.fault} strength {p.direction * p.strength:g} from {p.onset_s:g} s"
        + (f" ramp {p.ramp_s:g} s" if p.ramp_s else "")
        for p in config.faults
    )
    out.print(
        f"[bold]{config.name}[/]: {len(df)} samples (t = {df.t.iloc[0]:g}..{df.t.iloc[-1]:g} s), "
        f"inputs: {df.attrs.get('inputs')}, noise {'on' if config.noise else 'off'}, "
        f"seed {config.seed}; faults: {faults or 'none'}",
        highlight=False,
    )
    table = Table("column", "min", "mean", "max", "std")
    for row in summarize(df).itertuples(index=False):
        table.add_row(row.column, *(f"{v:.4g}" for v in (row.min, row.mean, row.max, row.std)))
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

    df = scenario_table()
    table = Table("#")
    table.add_column("id", no_wrap=True)
    for name in ("strength", "ramp [s]", "t_on", "t_from", "t_hor"):
        table.add_column(name, justify="right")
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
            r.description,
        )
    out.print(table)
    if csv is not None:
        write_table(df, csv)


def main() -> None:
    """Entry point of the ``nnfdi`` console script."""
    app(prog_name="nnfdi")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
