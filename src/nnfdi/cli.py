"""The ``nnfdi`` command line: thin wrappers over the library.

Every command parses its options, calls one documented library function and
prints or writes the result. Library errors (``ValueError`` and
``FileNotFoundError`` subclasses) and operating-system errors (a file that
cannot be read or written: ``cannot write /x/y.csv: permission denied``) become
a one-line message on stderr and exit code 2; Ctrl-C exits with code 130. No
error prints a traceback, and nothing is written when a command fails.
Warnings are one line each on stderr, ``warning: ...``.
"""

from __future__ import annotations

import functools
import sys
import warnings
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from nnfdi import defaults as D
from nnfdi.defaults import DEFAULT_SCHEME, DEFAULT_START_S, DEFAULT_WINDOW_S

app = typer.Typer(
    name="nnfdi",
    help="Fault detection and isolation with neural models; DAMADICS actuator simulator.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    # help texts are plain: units such as [s] must not be read as Rich markup
    rich_markup_mode=None,
)
# Piped output gets a wide console so that tables are not squeezed to 80 columns.
out = Console(width=None if sys.stdout.isatty() else 160)
err = Console(stderr=True, soft_wrap=True)

# Shared options, defined once.
SeedOpt = Annotated[int, typer.Option("--seed", help="Seed of every random stream.", min=0)]
NoiseOpt = Annotated[
    bool, typer.Option("--noise/--no-noise", help="Transducer noise on (DABLib default) or off.")
]


#: Global options of the invocation (set by ``_main``).
_OPTIONS = {"quiet": False}


def note(message: str) -> None:
    """An informational line on stderr (files written, stages), silenced by ``--quiet``."""
    if not _OPTIONS["quiet"]:
        err.print(message, highlight=False)


def _print_version(value: bool) -> None:
    if value:
        from nnfdi import __version__

        print(f"nnfdi {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_print_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
    quiet: Annotated[
        bool,
        typer.Option(
            "--quiet", "-q", help="No progress bars or notes on stderr; results and errors only."
        ),
    ] = False,
) -> None:
    """Fault detection and isolation with neural models; DAMADICS actuator simulator."""
    _OPTIONS["quiet"] = quiet


def _plain(message) -> str:
    """A message for the terminal: numbers plain, on one line, Rich markup escaped."""
    from nnfdi._io import plain_numbers

    return escape(" ".join(plain_numbers(str(message)).split()))


def _fail(message: str) -> None:
    err.print(f"[bold red]Error:[/] {_plain(message)}", highlight=False)
    raise typer.Exit(code=2)


def warn(message: str) -> None:
    """A warning line on stderr (shown also with ``--quiet``): ``warning: ...``."""
    err.print(f"warning: {_plain(message)}", highlight=False)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    warn(str(message))


def handle_errors(func: Callable) -> Callable:
    """Turn library and operating-system errors into a message and exit code 2.

    Ctrl-C ends the command with code 130; Python warnings are printed as one line.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from nnfdi._io import describe_os_error

        try:
            with warnings.catch_warnings():
                warnings.showwarning = _show_warning
                return func(*args, **kwargs)
        except KeyboardInterrupt:
            err.print("interrupted", highlight=False)
            raise typer.Exit(code=130) from None
        except KeyError as exc:
            # str(KeyError) quotes its argument; the message is the argument itself
            _fail(str(exc.args[0]) if exc.args else str(exc))
        except BrokenPipeError:
            _broken_pipe()
        except OSError as exc:
            _fail(describe_os_error(exc))
        except ValueError as exc:
            _fail(str(exc))

    return wrapper


def _broken_pipe() -> None:
    """The reader of stdout went away (``nnfdi ... | head``): stop quietly."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real stdout (tests)
        pass
    raise typer.Exit(code=1)


def _writable(path: Path | None, directory: bool = False) -> None:
    """Refuse an output that cannot be written before any work is done."""
    from nnfdi._io import check_writable

    if path is not None:
        check_writable(path, directory=directory)


def _save_bank(bank, path: Path) -> None:
    from nnfdi._io import file_operation
    from nnfdi.nn import ComposedBank

    with file_operation("write", path):
        bank.save(path)
        if not isinstance(bank, ComposedBank):
            # the folder holds one kind of bank: a composed bank's manifest would shadow it
            from nnfdi.nn._composed import COMPOSED_MANIFEST

            (path / COMPOSED_MANIFEST).unlink(missing_ok=True)


@contextmanager
def progress_bar(description: str, enabled: bool = True):
    """A Rich progress bar on stderr; yields ``update(done, total)``."""
    if not enabled or _OPTIONS["quiet"] or not err.is_terminal and not _force_progress():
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


# --------------------------------------------------------------------------- models
MappingOpt = Annotated[
    Path | None,
    typer.Option(
        "--mapping",
        help="TOML plant mapping (docs/plant-data.md): the --data files are the plant's own "
        "(its column names, units, ISO timestamps) and are converted to nnfdi records.",
    ),
]
JobsOpt = Annotated[int, typer.Option("--jobs", "-j", help="Worker processes.", min=1)]
SchedulerOpt = Annotated[
    str,
    typer.Option(
        "--scheduler",
        help="Where the tasks run: local (a Dask LocalCluster of --jobs processes; in this "
        "process for --jobs 1), pool (the former process pool and threads), or the address "
        "of a running Dask scheduler, tcp://HOST:8786 (docs/campaigns.md).",
    ),
]


def _campaign(jobs: int | None, scheduler: str):
    """The Dask client of a command, or None for the pool and the in-process path.

    The dashboard's link goes to stderr (silenced by --quiet); an unreachable address is
    one line.
    """
    from nnfdi.campaign import IN_PROCESS, open_client

    where = IN_PROCESS if scheduler.strip().lower() == "pool" else scheduler
    return open_client(jobs, where, announce=note)


FaultModelsOpt = Annotated[
    str | None,
    typer.Option(
        "--fault-models",
        help="strength: each faulty model covers its fault's whole range and the diagnosis "
        "estimates the size; fixed: the paper's models at one strength. Default: the "
        "library's (strength).",
    ),
]


def _listed(text: str, kind, option: str, what: str) -> tuple:
    """The values of a comma-separated option (``6,3``; ``0.25,0.5``)."""
    try:
        return tuple(kind(x) for x in text.replace(" ", "").split(",") if x)
    except ValueError:
        raise ValueError(f"{option} must be {what} separated by commas, got {text!r}") from None


def _structure(text: str) -> tuple[int, ...]:
    sizes = _listed(text, int, "--structure", "integers")
    if not sizes or min(sizes) < 1:
        raise ValueError(f"--structure needs at least one positive layer size, got {text!r}")
    return sizes


def load_bank(path: Path):
    """The bank in folder ``path`` (``nnfdi.nn.load_bank``, imported when first needed)."""
    from nnfdi.nn import load_bank as load

    return load(path)


@app.command()
@handle_errors
def train(
    out_path: Annotated[Path, typer.Option("--out", "-o", help="Directory to write the bank to.")],
    faults: Annotated[
        str, typer.Option("--faults", help="Faulty models: all, none or a list f1,f3,...")
    ] = "all",
    structure: Annotated[
        str | None,
        typer.Option(
            "--structure",
            help="Hidden units per layer (the paper's 6,3,2 is 6,3). "
            f"[default: {','.join(map(str, D.HIDDEN_LAYER_SIZES))}]",
        ),
    ] = None,
    noise: NoiseOpt = True,
    seed: SeedOpt = 0,
    jobs: JobsOpt = 1,
    scheduler: SchedulerOpt = "local",
    data: Annotated[
        Path | None,
        typer.Option("--data", "-d", help="Folder of records to train on instead of simulating."),
    ] = None,
    preset: Annotated[
        str,
        typer.Option(
            "--preset",
            help="fast (the defaults) or accurate (mean of 5 networks per output, 60 taps, "
            "two records per model; about ten times slower). The options below override it.",
        ),
    ] = "fast",
    duration: Annotated[
        float | None,
        typer.Option(
            "--duration",
            help=f"Length of each simulated record [s]. [default: {D.RECORD_DURATION_S:g}]",
        ),
    ] = None,
    excitations: Annotated[
        str | None,
        typer.Option(
            "--excitations",
            help="Records per model: dgen, multisine, steps (a list). "
            f"[default: {','.join(D.EXCITATIONS)}]",
        ),
    ] = None,
    mode: Annotated[
        str | None, typer.Option("--mode", help="Residual mode: series-parallel or parallel.")
    ] = None,
    flow_from_position: Annotated[
        bool | None,
        typer.Option(
            "--flow-from-position/--no-flow-from-position",
            help="The flow network also takes the position X(t).",
        ),
    ] = None,
    pressure_taps: Annotated[
        int | None,
        typer.Option(
            "--pressure-taps",
            min=0,
            help="Past samples of the one-step predictors of P1, P2 (0: no predictors). "
            f"[default: {D.PRESSURE_TAPS}]",
        ),
    ] = None,
    restarts: Annotated[
        int | None,
        typer.Option(
            "--restarts",
            min=1,
            help=f"Networks trained per output (see --combine-restarts). [default: {D.N_RESTARTS}]",
        ),
    ] = None,
    combine_restarts: Annotated[
        str | None,
        typer.Option(
            "--combine-restarts",
            help="best: keep the lowest validation MSE; mean: average all restarts. "
            f"[default: {D.COMBINE_RESTARTS}]",
        ),
    ] = None,
    fault_models: FaultModelsOpt = None,
    outputs: Annotated[
        str | None,
        typer.Option(
            "--outputs",
            help="Outputs the models estimate: X,F (the benchmark's) or X,F,Ps "
            "(adds the chamber-pressure transducer Ps', which f14 acts on).",
        ),
    ] = None,
    fault_effects: Annotated[
        Path | None,
        typer.Option(
            "--fault-effects",
            help="With --data (a plant's records, fault-free ones enough): a bank trained on "
            "the simulator whose fault effects the plant's own NNFM(0) takes on, "
            "r_i = r_0,plant + (r_i,sim - r_0,sim); faults with faulty records in --data get "
            "their own models. Writes a composed bank.",
        ),
    ] = None,
    mapping: MappingOpt = None,
    effect_reference: Annotated[
        str,
        typer.Option(
            "--effect-reference",
            help="With --fault-effects: what a fault's effect is taken against: zero-strength "
            "(the simulator's strength-aware faulty model at strength 0) or fault-free (the "
            "simulator's NNFM(0)).",
        ),
    ] = "zero-strength",
    holdout: Annotated[
        float | None,
        typer.Option(
            "--holdout",
            help="With --fault-effects: share of each fault-free record, at its end, that "
            "NNFM(0) is not trained on; its residuals there are reported. [default: "
            f"{D.PLANT_HOLDOUT:g}]",
        ),
    ] = None,
) -> None:
    """Train the model bank NNFM(0) and NNFM(i) (records simulated unless --data).

    The defaults are those of the library (nnfdi.defaults); --preset accurate is slower and
    more accurate on noisy records. With --data FOLDER --fault-effects SIMBANK, NNFM(0) is
    trained on the plant's fault-free records and the faulty models are composed with the
    simulator bank's fault effects (docs/plant-data-models.md).
    """
    from nnfdi.plant_bank import describe_held_out
    from nnfdi.workflows import (
        bank_summary,
        parse_faults,
        parse_outputs,
        train_damadics_bank,
        training_settings,
    )

    _writable(out_path, directory=True)
    if fault_effects is not None and data is None:
        raise ValueError("--fault-effects needs --data: the plant's records to train NNFM(0) on")
    if fault_effects is not None and out_path.resolve() == fault_effects.resolve():
        raise ValueError(
            f"--out {out_path} is the --fault-effects bank: write the plant's bank elsewhere"
        )
    if holdout is not None and fault_effects is None:
        raise ValueError("--holdout applies with --fault-effects (a plant's bank)")
    if mapping is not None and data is None:
        raise ValueError("--mapping applies to the files of --data")
    n_models = 1 + len(parse_faults(faults))
    model, records = training_settings(
        preset,
        noise=noise,
        random_state=seed,
        outputs=None if outputs is None else parse_outputs(outputs),
        hidden_layer_sizes=None if structure is None else _structure(structure),
        residual_mode=mode,
        flow_from_position=flow_from_position,
        pressure_taps=pressure_taps,
        n_restarts=restarts,
        combine_restarts=combine_restarts,
        fault_models=fault_models,
        duration_s=duration,
        excitations=None
        if excitations is None
        else tuple(e for e in excitations.replace(" ", "").split(",") if e),
    )
    if fault_effects is not None:
        n_models = 1  # at most: NNFM(0) and the faults of --data are trained, the rest composed
    with (
        _campaign(jobs, scheduler) as client,
        progress_bar(f"training {n_models} models") as update,
    ):
        bank = train_damadics_bank(
            faults, model, records, data=data, jobs=jobs, random_state=seed,
            progress=lambda done, total, label: update(done, total),
            fault_effects=fault_effects, mapping=mapping, effect_reference=effect_reference,
            scheduler=client, **({} if holdout is None else {"holdout": holdout}),
        )  # fmt: skip
    _save_bank(bank, out_path)
    if fault_effects is None:
        note(f"wrote a bank of {len(bank)} models to {escape(str(out_path))}")
        _print_frame(bank_summary(bank), "model bank")
        return
    note(
        f"wrote a composed bank of {len(bank)} models to {escape(str(out_path))}: "
        f"{len(bank.plant_bank)} trained on {escape(str(data))}, "
        f"{len(bank.composed_faults)} composed with the fault effects of "
        f"{escape(str(fault_effects))}"
    )
    figures = bank.settings["plant"]["held_out_residuals"]
    if figures is not None:
        note(escape(describe_held_out(figures)))
    _print_composed(bank, str(out_path))


def _print_frame(df, title: str | None = None) -> None:
    table = Table(
        *[escape(str(c)) for c in df.columns], title=None if title is None else escape(title)
    )
    for row in df.itertuples(index=False):
        table.add_row(*(escape(_fmt(v)) for v in row))
    out.print(table)


def _fmt(v) -> str:
    if isinstance(v, float):
        return "" if v != v else f"{v:.4g}"
    return str(v)


@app.command("bank-info")
@handle_errors
def bank_info(
    bank: Annotated[Path, typer.Argument(help="Bank directory.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Describe a bank: per model fault, strength, structure, epochs, stop reason, MSEs."""
    import json

    from nnfdi.nn import ComposedBank
    from nnfdi.workflows import bank_summary

    b = load_bank(bank)
    if isinstance(b, ComposedBank):
        if as_json:
            print(json.dumps(_composed_info(b), indent=2, default=_json_default))
            return
        _print_composed(b, str(bank))
        return
    df = bank_summary(b)
    if as_json:
        rows = json.loads(df.to_json(orient="records"))
        calibrated = "fdi" in b.calibration
        print(json.dumps({"residual_mode": b.residual_mode, "calibrated": calibrated,
                          "models": rows}, indent=2))  # fmt: skip
        return
    _print_frame(df, f"{bank} ({b.residual_mode}, "
                 f"{'calibrated' if 'fdi' in b.calibration else 'not calibrated'})")  # fmt: skip


def _composed_info(bank) -> dict:
    """``bank-info --json`` of a ComposedBank: the composition and both sub-banks."""
    import json

    from nnfdi.workflows import bank_summary

    def rows(frame):
        return json.loads(frame.to_json(orient="records"))

    plant = bank.settings.get("plant", {})
    effects = bank.settings.get("fault_effects", {})
    return {
        "kind": "composed",
        "residual_mode": bank.residual_mode,
        "calibrated": "fdi" in bank.calibration,
        "models": rows(bank_summary(bank)),
        "clip_inputs": bank.clip_inputs,
        "effect_input_range": {
            name: [float(lo), float(hi)]
            for name, lo, hi in zip(("CV", "P1", "P2", "T1"), *bank.effect_input_range, strict=True)
        },
        "plant": {"source": plant.get("source"), "models": rows(bank_summary(bank.plant_bank))},
        "fault_effects": {
            "source": effects.get("source"),
            "models": rows(bank_summary(bank.effect_bank)),
        },
        "held_out_residuals": plant.get("held_out_residuals"),
        "held_out_check": bank.calibration.get("held_out_check"),
    }


def _print_composed(bank, name: str) -> None:
    """The composition of a ComposedBank, its two banks and its held-out figures."""
    import numpy as np

    from nnfdi.plant_bank import describe_held_out, describe_held_out_check
    from nnfdi.workflows import bank_summary

    calibrated = "calibrated" if "fdi" in bank.calibration else "not calibrated"
    plant = bank.settings.get("plant", {})
    effects = bank.settings.get("fault_effects", {})
    _print_frame(bank_summary(bank), f"{name}: composed bank ({bank.residual_mode}, {calibrated})")
    _print_frame(
        bank_summary(bank.plant_bank), f"plant bank, trained on {plant.get('source', '?')}"
    )
    _print_frame(
        bank_summary(bank.effect_bank),
        f"fault-effect bank, from {effects.get('source', '?')}",
    )
    lo, hi = bank.effect_input_range
    clipped = [
        f"{n} [{a:.4g}, {b:.4g}]"
        for n, a, b in zip(("CV", "P1", "P2", "T1"), lo, hi, strict=True)
        if np.isfinite(a) or np.isfinite(b)
    ]
    if clipped:
        out.print(
            escape("the simulator's models see the inputs clipped to " + ", ".join(clipped)),
            highlight=False,
            soft_wrap=True,
        )
    if plant.get("held_out_residuals"):
        out.print(
            escape(describe_held_out(plant["held_out_residuals"])), highlight=False, soft_wrap=True
        )
    if bank.calibration.get("held_out_check"):
        out.print(escape(describe_held_out_check(bank.calibration["held_out_check"])),
                  highlight=False, soft_wrap=True)  # fmt: skip


@app.command("select-structure")
@handle_errors
def select_structure(
    structures: Annotated[
        list[str] | None,
        typer.Option("--structures", help="Candidates, e.g. --structures 6,3 --structures 10,8."),
    ] = None,
    extra: Annotated[
        list[str] | None, typer.Argument(help="More candidates (6,3 10,8 ...).")
    ] = None,
    out_path: Annotated[
        Path | None, typer.Option("--out", "-o", help="Write the table (CSV).")
    ] = None,
    noise: NoiseOpt = False,
    seed: SeedOpt = 0,
    duration: Annotated[float, typer.Option("--duration", help="Record length [s].")] = 2000.0,
) -> None:
    """Train candidate structures of NNFM(0) and print our Table 3.

    One network per output, 20 pressure taps and one DGen record, as `nnfdi train` trains.
    """
    from nnfdi._io import write_table
    from nnfdi.damadics.records import RecordSettings
    from nnfdi.workflows import ModelSettings, structure_selection_table

    _writable(out_path)
    texts = [*(structures or []), *(extra or [])] or ["6,3", "10,8", "21,12", "26,26"]
    cands = [_structure(t) for t in texts]
    records = RecordSettings(
        duration_s=duration, excitations=("dgen",), noise=noise, random_state=seed
    )
    model = ModelSettings()  # as `nnfdi train` trains
    with progress_bar("training structures", enabled=False):
        result = structure_selection_table(cands, model, records, random_state=seed)
    table = result.table.drop(columns=["hidden_layer_sizes"], errors="ignore")
    if out_path is not None:
        write_table(table, out_path)
    _print_frame(table, f"structure selection (selected: {(*map(int, result.selected), 2)})")


@app.command()
@handle_errors
def residuals(
    bank: Annotated[Path, typer.Option("--bank", "-b", help="Bank directory.")],
    data: Annotated[Path, typer.Option("--data", "-d", help="Record (.csv or .parquet).")],
    out_path: Annotated[Path, typer.Option("--out", "-o", help="Output table (.csv or .parquet).")],
    mode: Annotated[
        str | None, typer.Option("--mode", help="series-parallel or parallel (default: bank's).")
    ] = None,
) -> None:
    """Estimates X_hat_i, F_hat_i and residuals rX_i, rF_i of every model over a record."""
    from nnfdi._io import write_table
    from nnfdi.damadics.inputs import read_table
    from nnfdi.damadics.records import record_columns
    from nnfdi.workflows import residual_table

    if mode is not None and mode not in ("series-parallel", "parallel"):
        raise ValueError(f"--mode must be series-parallel or parallel, got {mode!r}")
    _writable(out_path)
    b = load_bank(bank)
    record = read_table(data)
    missing = [c for c in record_columns(b.outputs) if c not in record.columns]
    if missing:
        raise ValueError(f"{data}: missing column(s) {', '.join(missing)}")
    table = residual_table(b, record, mode)
    write_table(table, out_path)
    note(f"wrote residuals of {len(b)} models over {len(table)} samples to {escape(str(out_path))}")


# --------------------------------------------------------------------------- decision
@app.command()
@handle_errors
def calibrate(
    bank: Annotated[Path, typer.Option("--bank", "-b", help="Bank directory (updated in place).")],
    kappa: Annotated[float, typer.Option("--kappa", help="Thresholds S = kappa * sigma.")] = 10.0,
    data: Annotated[
        Path | None,
        typer.Option("--data", "-d", help="Folder of records instead of simulating (fN columns)."),
    ] = None,
    seed: SeedOpt = 0,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", help="Simulation threads.", min=1)
    ] = None,
    mapping: MappingOpt = None,
    holdout: Annotated[
        float | None,
        typer.Option(
            "--holdout",
            help="Composed bank: share of each fault-free record, at its end, kept out of the "
            "calibration for a false-alarm check. [default: "
            f"{D.PLANT_HOLDOUT:g}]",
        ),
    ] = None,
    synthetic_strengths: Annotated[
        str | None,
        typer.Option(
            "--synthetic-strengths",
            help="Composed bank: strengths of the synthetic faulty runs (fault-free records "
            "shifted by the simulator's fault effects), e.g. 0.25,0.5,0.75,1. [default: "
            f"{','.join(f'{v:g}' for v in D.SYNTHETIC_STRENGTHS)}]",
        ),
    ] = None,
) -> None:
    """Learn thresholds and the signature table (Table 4) and store them in the bank.

    A composed bank (nnfdi train --fault-effects) is calibrated on --data alone, whose
    fault-free records are enough: thresholds from their first part, signatures and
    tolerances from synthetic faulty runs, and a false-alarm check on their held-out end.
    """
    from nnfdi.nn import ComposedBank
    from nnfdi.plant_bank import describe_held_out_check
    from nnfdi.workflows import CalibrationSettings, calibrate_damadics_bank

    if not kappa > 0:
        raise ValueError(f"--kappa must be positive, got {kappa:g}")
    b = load_bank(bank)
    composed = isinstance(b, ComposedBank)
    if not composed and (holdout is not None or synthetic_strengths is not None):
        raise ValueError("--holdout and --synthetic-strengths apply to a composed bank")
    if mapping is not None and data is None:
        raise ValueError("--mapping applies to the files of --data")
    _writable(bank, directory=True)
    settings = CalibrationSettings(kappa=kappa, random_state=seed)
    options = {} if mapping is None else {"mapping": mapping}
    if holdout is not None:
        options["holdout"] = holdout
    if synthetic_strengths is not None:
        options["synthetic_strengths"] = _strengths(synthetic_strengths)
    with progress_bar("simulating calibration runs", enabled=not composed) as update:
        summary = calibrate_damadics_bank(b, settings, data=data, jobs=jobs, progress=update,
                                          **options)  # fmt: skip
    _save_bank(b, bank)
    out.print(escape(str(summary)), highlight=False)
    check = b.calibration.get("held_out_check") if composed else None
    if check:
        out.print(escape(describe_held_out_check(check)), highlight=False, soft_wrap=True)


def _strengths(text: str) -> tuple[float, ...]:
    return _listed(text, float, "--synthetic-strengths", "numbers")


@app.command()
@handle_errors
def signatures(
    bank: Annotated[Path, typer.Argument(help="Calibrated bank directory.")],
    csv: Annotated[Path | None, typer.Option("--csv", help="Also write Table 4 as CSV.")] = None,
) -> None:
    """Print the signature table (Table 4) and the groups of faults."""
    from nnfdi._io import write_table
    from nnfdi.fdi import read_calibration

    _writable(csv)
    detector, table, _ = read_calibration(load_bank(bank))
    if table is None:
        raise ValueError(f"{bank} has no signature table: run `nnfdi calibrate --bank {bank}`")
    out.print(
        f"thresholds (kappa {detector.kappa:g}): "
        + ", ".join(f"S_{k}0 = {s:.4g}" for k, s in zip(detector.outputs, detector.thresholds_,
                                                         strict=True)),
        highlight=False,
    )  # fmt: skip
    out.print(escape(table.to_text()), highlight=False)
    if csv is not None:
        write_table(table.to_frame().reset_index(), csv)


#: Shortest decision window the CLI takes [s]. Shorter windows sum too few residuals for
#: the single-stage test (whose detection ratio the calibration learns over 50 s windows):
#: on fault-free records of the default bank, windows of 10 s and less raised alarms.
MIN_WINDOW_S = 20.0
WindowOpt = Annotated[
    float,
    typer.Option(
        "--window",
        help=f"Window T [s] of the cumulative residuals, at least {MIN_WINDOW_S:g} s "
        "(shorter windows hold too few samples for the decision and raise false alarms on "
        "fault-free data); inf: everything since the detection.",
    ),
]


def _check_window(window: float) -> None:
    if not window >= MIN_WINDOW_S:  # NaN too
        raise ValueError(
            f"--window must be at least {MIN_WINDOW_S:g} s (inf for no limit), got {window:g}: "
            "a shorter window holds too few samples for a meaningful decision"
        )


StartOpt = Annotated[
    float,
    typer.Option(
        "--start",
        help="Diagnose from this time [s] on; the simulator's records begin with a start-up "
        "transient of 20 s. 0 keeps every sample.",
    ),
]


@app.command()
@handle_errors
def diagnose(
    bank: Annotated[Path, typer.Option("--bank", "-b", help="Calibrated bank directory.")],
    data: Annotated[
        Path, typer.Option("--data", "-d", help="Record (.csv or .parquet), 1 s samples.")
    ],
    window: WindowOpt = DEFAULT_WINDOW_S,
    scheme: Annotated[
        str, typer.Option("--scheme", help="hierarchical, single-stage or combined.")
    ] = DEFAULT_SCHEME,
    out_path: Annotated[
        Path | None, typer.Option("--out", "-o", help="Write the per-sample table (.csv/.parquet).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    start: StartOpt = DEFAULT_START_S,
    mapping: Annotated[
        Path | None,
        typer.Option(
            "--mapping",
            help="TOML plant mapping (docs/plant-data.md): --data is the plant's own table.",
        ),
    ] = None,
) -> None:
    """Detect and isolate faults in a record; print the diagnosis."""
    import json
    import warnings

    from nnfdi._io import write_table
    from nnfdi.damadics.inputs import read_table
    from nnfdi.workflows import diagnose_record

    if scheme not in ("hierarchical", "single-stage", "combined"):
        raise ValueError(f"--scheme must be hierarchical, single-stage or combined, not {scheme!r}")
    _check_window(window)
    _writable(out_path)
    b = load_bank(bank)
    if mapping is None:
        record = read_table(data)
    else:
        from nnfdi.plant_records import read_plant_record

        record = read_plant_record(data, mapping)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = diagnose_record(b, record, window=window, scheme=scheme, start_s=start)
    for w in caught:
        warn(str(w.message))
    if out_path is not None:
        write_table(result.table, out_path)
    d = result.diagnosis.to_dict()
    if as_json:
        print(json.dumps(d, default=_json_default))
        return
    if d["detected"]:
        out.print(
            escape(
                f"fault detected at t = {d['detection_time']:g} s ({d['detection_method']}); "
                f"group {d.get('group_name') or ''} {{{', '.join(d['group'])}}}; "
                f"candidates {{{', '.join(d['candidates'])}}}"
            ),
            highlight=False,
        )
        iso = d["isolated_threshold"]
        since = f" (since {d['isolation_time']:g} s)" if iso else ""
        out.print(escape(f"isolated by thresholds: {iso or 'no'}{since}"), highlight=False)
        prob = d["probability"]
        conf = d["confidence"]
        out.print(
            escape(
                f"most probable fault: {d['most_probable']}"
                + (f", P = {prob:.3f}" if prob is not None else "")
                + (f", CF = {conf:.3f}" if conf is not None else "")
            ),
            highlight=False,
        )
        if d["strength"] is not None:
            growth = d["growth_per_hour"]
            out.print(
                escape(
                    f"estimated strength: {d['strength']:.2f} "
                    f"[{d['strength_low']:.2f}, {d['strength_high']:.2f}]"
                    + (f", growing {growth:+.3f} per hour" if growth is not None else "")
                ),
                highlight=False,
            )
        if len(d["ambiguous"]) > 1:
            named = ", ".join(
                f"{f} (P = {q:.3f})"
                for f, q in zip(d["ambiguous"], d["ambiguous_probabilities"], strict=True)
            )
            out.print(escape(f"cannot be told apart: {named}; CF below 0.5"), highlight=False)
    else:
        out.print("no fault detected (most probable: fault-free)")


def _json_default(v):
    import numpy as np

    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, tuple | set):
        return list(v)
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


@app.command()
@handle_errors
def monitor(
    bank: Annotated[Path, typer.Option("--bank", "-b", help="Calibrated bank directory.")],
    input_path: Annotated[
        str, typer.Option("--input", help="CSV with a header (t,CV,P1,P2,T1,X,F); - for stdin.")
    ] = "-",
    window: WindowOpt = DEFAULT_WINDOW_S,
    scheme: Annotated[str, typer.Option("--scheme", help="Decision scheme.")] = DEFAULT_SCHEME,
    start: StartOpt = DEFAULT_START_S,
    valve: Annotated[str, typer.Option("--valve", help="Name of the valve in the events.")] = (
        "valve"
    ),
    events: Annotated[
        Path | None, typer.Option("--events", help="SQLite file of the alarm events (ISA-18.2).")
    ] = None,
    state: Annotated[
        Path | None,
        typer.Option(
            "--state",
            help="State file: resumed from when it exists (samples already done are skipped, "
            "so give the same input again after a crash), saved every --checkpoint-every "
            "samples and at the end.",
        ),
    ] = None,
    checkpoint_every: Annotated[
        int, typer.Option("--checkpoint-every", min=1, help="Samples between saves of --state.")
    ] = D.CHECKPOINT_EVERY,
    on_delay: Annotated[
        float | None, typer.Option("--on-delay", help="Seconds a condition holds before its alarm.")
    ] = None,
    off_delay: Annotated[
        float | None, typer.Option("--off-delay", help="Seconds clear before an alarm returns.")
    ] = None,
) -> None:
    """Diagnose CSV rows as they arrive; print a line whenever the decision or an alarm changes.

    stdout has the decision lines and the alarm events (``t=... s: alarm: ...``) only;
    with --events the events also go to an SQLite file, with --state the monitor can be
    killed and restarted without losing or repeating an event. A line that cannot be a
    sample (wrong number of fields, not a number, a time that is not finite, does not
    increase or is off the 1 s grid) is skipped with a warning on stderr naming it, and
    the run goes on; the decision engine takes its time as an absent sample. A last line
    without a newline at its end is incomplete and ignored. At the end of the input, on
    Ctrl-C or SIGTERM the state is saved and a summary line goes to stderr; the exit code
    is 0 at the end of the input, 130 on Ctrl-C or SIGTERM.
    """
    import signal

    from nnfdi.workflows import MonitorSummary, monitor_stream

    _check_window(window)
    alarm_settings = {
        name: value
        for name, value in (("on_delay_s", on_delay), ("off_delay_s", off_delay))
        if value is not None
    }
    stream, close = _open_input(input_path)
    summary = MonitorSummary()

    def stop(signum, frame):  # a service manager's SIGTERM: save the state, then exit
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        lines = monitor_stream(
            load_bank(bank), stream, window=window, scheme=scheme, start_s=start,
            on_problem=warn, summary=summary, valve=valve, events=events, state=state,
            checkpoint_every=checkpoint_every, alarm_settings=alarm_settings or None,
        )  # fmt: skip
        for line in lines:
            print(line, flush=True)
    except KeyboardInterrupt:
        err.print(_plain(summary.describe("interrupted")), highlight=False)
        raise typer.Exit(code=130) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
        close()
    err.print(_plain(summary.describe("end of input")), highlight=False)


def _open_input(path: str):
    """The monitor's input as text (UTF-8, a byte-order mark dropped, bad bytes replaced).

    Returns the stream and a function that closes it (stdin is left open).
    """
    import io

    from nnfdi._io import file_operation

    if path == "-":
        buffer = getattr(sys.stdin, "buffer", None)
        if buffer is None:  # a text-only stdin (an embedding program)
            return sys.stdin, lambda: None
        stream = io.TextIOWrapper(buffer, encoding="utf-8-sig", errors="replace")
        return stream, stream.detach
    with file_operation("read", path):
        if Path(path).is_dir():
            raise IsADirectoryError(21, "Is a directory", path)
        stream = open(path, encoding="utf-8-sig", errors="replace")  # noqa: SIM115
    return stream, stream.close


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
    from nnfdi.service.sources import demo_faults

    columns, faults, bank_name = ("CV", "P1", "P2", "T1", "X", "F"), DEMO_FAULTS, "bank"
    if bank is not None:
        b = load_bank(bank)
        columns = ("CV", "P1", "P2", "T1", *b.outputs)
        faults = demo_faults([str(x) for x in b.fault_labels])
        bank_name = str(bank.resolve())
    run_demo_server(demo, columns, port=port, speed=speed, duration_s=duration, seed=seed,
                    host=host, faults=faults, config_path=write_config, bank=bank_name,
                    announce=lambda line: print(line, flush=True))  # fmt: skip


@app.command()
@handle_errors
def sweep(
    bank: Annotated[Path, typer.Option("--bank", "-b", help="Calibrated bank directory.")],
    out_dir: Annotated[
        Path, typer.Option("--out", "-o", help="Output folder (runs.parquet, summary, figures).")
    ],
    faults: Annotated[
        str, typer.Option("--faults", help="Faults to run: all (the bank's) or a list f1,f7,...")
    ] = "all",
    strengths: Annotated[
        str,
        typer.Option("--strengths", help="Fault strengths: a list 0.2,0.5 or start:stop:step."),
    ] = "0.1:1:0.1",
    onsets: Annotated[
        str, typer.Option("--onsets", help="Abrupt fault onsets (s): a list or start:stop:step.")
    ] = "900",
    seeds: Annotated[
        int, typer.Option("--seeds", min=1, help="Noise seeds per grid point (the intervals).")
    ] = 3,
    noise: Annotated[str, typer.Option("--noise", help="Transducer noise: on, off or both.")] = (
        "on"
    ),
    after: Annotated[
        float, typer.Option("--after", help="Length of each run after its onset (s).")
    ] = 600.0,
    window: WindowOpt = DEFAULT_WINDOW_S,
    start: StartOpt = DEFAULT_START_S,
    jobs: JobsOpt = 1,
    scheduler: SchedulerOpt = "local",
    cache: Annotated[
        str | None,
        typer.Option(
            "--cache", help="Finished runs: a folder or an fsspec URL (default OUT/cache)."
        ),
    ] = None,
    no_cache: Annotated[bool, typer.Option("--no-cache", help="Run every run again.")] = False,
    retries: Annotated[
        int, typer.Option("--retries", min=0, help="Further attempts of a failed run.")
    ] = 1,
    seed: SeedOpt = 0,
) -> None:
    """Evaluate a calibrated bank on a grid of faults x strengths x onsets x seeds x noise.

    Writes OUT/runs.parquet (one row per run: detection, isolation, delays, the size
    estimate, the DAMADICS indices), a summary with confidence intervals over seeds, and
    figures. A rerun reuses the finished runs; a failed run is retried, then reported.
    """
    from nnfdi.evaluation.sweep import run_sweep

    _check_window(window)
    _writable(out_dir, directory=True)
    with _campaign(jobs, scheduler) as client, progress_bar("sweep") as update:
        res = run_sweep(
            bank, faults, strengths, onsets, seeds, noise, out_dir, jobs=1, scheduler=client,
            cache=False if no_cache else cache, after_s=after, window_s=window, start_s=start,
            retries=retries, random_state=seed, progress=update,
        )  # fmt: skip
    note(escape(res.campaign.report()))
    figures = ", ".join(p.name for p in res.figures)
    out.print(escape(f"runs: {res.paths['runs']}; summary: {res.paths['summary_csv']}; "
                     f"figures: {figures}"), highlight=False)  # fmt: skip
    if res.failures:
        raise typer.Exit(code=1)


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


# --------------------------------------------------------------------------- reproduction
@contextmanager
def stage_progress(enabled: bool = True):
    """Rich progress with one bar per stage; yields ``progress(stage, done, total)``."""
    if not enabled or _OPTIONS["quiet"] or not err.is_terminal and not _force_progress():

        def log(stage: str, done: int, total: int) -> None:
            if done == 0:
                note(f"- {escape(stage)}")

        yield log
        return
    with Progress(
        TextColumn("{task.description:<28}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
        console=err,
    ) as bar:
        tasks: dict[str, int] = {}

        def update(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=max(total, 1))
            bar.update(tasks[stage], completed=done, total=max(total, 1))

        yield update


@app.command()
@handle_errors
def reproduce(
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="Output folder (cache and report).")],
    quick: Annotated[
        bool, typer.Option("--quick", help="Smaller records, fewer epochs, same code path.")
    ] = False,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", help="Worker processes.", min=1)
    ] = None,
    bank: Annotated[
        Path | None, typer.Option("--bank", "-b", help="Use this trained bank instead of training.")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Recompute every cached stage.")] = False,
    scheduler: SchedulerOpt = "local",
) -> None:
    """Reproduce the seed paper on our simulator and models; score the 44 scenarios."""
    from nnfdi.evaluation import full_settings, quick_settings
    from nnfdi.evaluation import reproduce as run_reproduction

    _writable(out_dir, directory=True)
    jobs = jobs or (quick_settings() if quick else full_settings()).jobs
    with _campaign(jobs, scheduler) as client, stage_progress() as update:
        result = run_reproduction(out_dir, quick=quick, jobs=jobs, bank=bank, force=force,
                                  progress=update, scheduler=client)  # fmt: skip
    out.print(escape(f"report: {result.report_html} (and {result.report_md.name}, "
                     f"{result.summary_json.name})"), highlight=False)  # fmt: skip
    table = Table("noise", "detected (thresholds)", "isolated (thresholds)",
                  "found (probabilities)", title="Table 7 counts: ours (paper)")  # fmt: skip

    def cell(c: dict) -> str:
        return f"{c['count']}/{n} ({c['percent']:.0f} %) ({c['paper_percent']:.0f} %)"

    for noise, counts in result.counts.items():
        n = counts["n_faults"]
        table.add_row(
            escape(str(noise)),
            cell(counts["detection_threshold"]),
            cell(counts["isolation_threshold"]),
            cell(counts["fdi_probability"]),
        )
    out.print(table)
    stages = ", ".join(f"{k} {v:.0f} s" for k, v in result.timings.items())
    note(f"stages: {escape(stages)}")


@app.command("real-data")
@handle_errors
def real_data(
    data: Annotated[Path, typer.Option("--data", "-d", help="The DAMADICS reference data folder.")],
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="Output folder (report).")],
    fault_effects: Annotated[
        Path | None, typer.Option("--fault-effects", help="Simulator bank (nnfdi train).")
    ] = None,
    train_effects: Annotated[
        bool, typer.Option("--train-effects", help="Train one with the defaults into OUT/effects.")
    ] = False,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Workers to train.", min=1)] = 2,
    seed: SeedOpt = 0,
) -> None:
    """Evaluate on the real Lublin data of actuator 3 (report in OUT/real_data.md)."""
    from nnfdi.evaluation.real_data import evaluate_lublin, summary_table

    if fault_effects is None and not train_effects:
        _fail("no simulator bank: give --fault-effects BANK (nnfdi train) or --train-effects")
    _writable(out_dir, directory=True)
    if fault_effects is None:
        import nnfdi

        fault_effects = out_dir / "effects"
        _save_bank(nnfdi.train("all", jobs=jobs), fault_effects)
    with stage_progress() as update:
        result = evaluate_lublin(data, fault_effects, out=out_dir, random_state=seed,
                                 progress=update)  # fmt: skip
    _print_frame(summary_table(result), title="Lublin actuator 3: ours (published)")
    for t in result["targets"]:
        note(escape(f"{'met' if t['met'] else 'NOT met'}: {t['target']} ({t['figure']})"))
    note(escape(f"report: {out_dir / 'real_data.md'}"))


def main() -> None:
    """Entry point of the ``nnfdi`` console script."""
    app(prog_name="nnfdi")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
