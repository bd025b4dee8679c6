"""Options that several commands share, and the parsers of their values."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from nnfdi import defaults as D
from nnfdi.cli._app import note

CalibratedBankOpt = Annotated[Path, typer.Option("--bank", "-b", help="Calibrated bank directory.")]
SeedOpt = Annotated[int, typer.Option("--seed", help="Seed of every random stream.", min=0)]
NoiseOpt = Annotated[
    bool, typer.Option("--noise/--no-noise", help="Transducer noise on (DABLib default) or off.")
]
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


RecordsOpt = Annotated[
    str | None,
    typer.Option(
        "--records",
        help="Folder or fsspec URL (s3://bucket/prefix) where the calibration runs' tasks "
        "write their records as Parquet, read back from there (docs/campaigns.md).",
    ),
]


def _campaign(jobs: int | None, scheduler: str):
    """The Dask client of a command, or None for the pool and the in-process path.

    The dashboard's link goes to stderr (silenced by --quiet); an unreachable address is
    one line.
    """
    from rich.markup import escape

    from nnfdi.campaign import IN_PROCESS, open_client

    where = IN_PROCESS if scheduler.strip().lower() == "pool" else scheduler
    # the line is text, not markup: "nnfdi[dashboard]" in it is the extra's name
    return open_client(jobs, where, announce=lambda line: note(escape(line)))


def _listed(text: str, kind, option: str, what: str) -> tuple:
    """The values of a comma-separated option (``6,3``; ``0.25,0.5``)."""
    try:
        return tuple(kind(x) for x in text.replace(" ", "").split(",") if x)
    except ValueError:
        raise ValueError(f"{option} must be {what} separated by commas, got {text!r}") from None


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


VoteWindowOpt = Annotated[
    float | None,
    typer.Option(
        "--vote-window",
        min=0.0,
        help="Isolation vote [s]: once detected, the most probable fault is the one that had "
        "the largest probability most often over this window. 0: the paper's rule, the "
        "largest probability of each sample. Default: the --window.",
    ),
]

ConfirmationOpt = Annotated[
    int,
    typer.Option(
        "--confirmation",
        min=1,
        help="Consecutive samples beyond a threshold that detect a fault; 1 is the paper's "
        "rule, which single samples at the rod's stick-slip jumps can trip on healthy valves.",
    ),
]

ChamberAgeOpt = Annotated[
    float,
    typer.Option(
        "--chamber-age",
        min=0.0,
        max=1.0,
        help="For a bank with an age-aware NNFM(0): the chamber age its estimate starts at, "
        "for a plant known to be older than new (it grows from there by at most "
        f"{D.AGE_MAX_STEP:g} per {D.AGE_UPDATE_S:g} s).",
    ),
]

StartOpt = Annotated[
    float,
    typer.Option(
        "--start",
        help="Diagnose from this time [s] on; the simulator's records begin with a start-up "
        "transient of 20 s. 0 keeps every sample.",
    ),
]
