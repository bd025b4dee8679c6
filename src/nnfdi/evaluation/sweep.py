"""``nnfdi sweep``: a grid of faults x strengths x onsets x seeds x noise with one calibrated bank.

Every run of the grid is one task of :mod:`nnfdi.campaign` (in this process, on a
local Dask cluster or on an existing one): it simulates an abrupt fault of one
strength from one onset with one noise seed, diagnoses the record with the bank
(read from its folder on the worker), and returns one row. The record never
leaves the worker. The rows are scored by the reproduction's own code
(:func:`nnfdi.evaluation._runs.evaluate_run`: detection, isolation, delays and
the DAMADICS indices of both methods) and the strength sweep's
(:func:`nnfdi.evaluation._strength_sweep.strength_sweep`'s size estimate and
isolation rate).

:func:`run_sweep` writes ``runs.parquet`` (one row per run), ``summary.csv`` and
``summary.parquet`` (rates and means over seeds with confidence intervals), the
figures ``rates.png`` and ``size-<noise>.png``, and ``failures.json`` when runs
failed; finished runs are kept in a cache so that a rerun only runs what is
missing.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from nnfdi._io import write_table
from nnfdi.damadics import FaultProfile, SimulationConfig
from nnfdi.damadics.faults import fault_info
from nnfdi.fdi._quality import Q_OK

from ._decisions import INDEX_COLUMNS, METHODS
from ._strength_sweep import SWEEP_STRENGTHS

__all__ = [
    "KEY_COLUMNS",
    "SWEEP_COLUMNS",
    "SweepResult",
    "parse_noise",
    "parse_values",
    "run_seed",
    "run_sweep",
    "sweep_figures",
    "sweep_overview",
    "sweep_run",
    "sweep_summary_table",
    "sweep_tasks",
]

#: The grid's columns: what identifies a run (``run_seed`` is derived from them).
KEY_COLUMNS = ("fault", "strength", "onset_s", "seed", "noise")
_ROW_COLUMNS = (
    "run_seed",
    "duration_s",
    "t_end",
    # the share of the run's samples that data quality kept from the decision
    "undecided_share",
    # detection
    "detected",
    "detection_time",
    "detection_delay",
    "detection_method",
    "false_detection",
    "detected_threshold",
    "detection_delay_threshold",
    # isolation: thresholds, then probabilities
    "group",
    "isolated_threshold",
    "isolated_threshold_correct",
    "isolation_time",
    "isolation_delay",
    "most_probable",
    "right",
    "probability",
    "confidence",
    "isolated_probability",
    "isolation_delay_probability",
    "isolation_rate",
    "ambiguous",
    "right_in_ambiguous",
    # size
    "strength_estimate",
    "strength_low",
    "strength_high",
    "size_error",
    "in_interval",
    "growth_reported",
)
_INDEX_COLUMNS = tuple(f"{m}_{k}" for m in METHODS for k in INDEX_COLUMNS)
#: Columns of ``runs.parquet``, in order: the grid's keys, the decision, then the DAMADICS
#: indices of the threshold and the probability method (``threshold_t_dt``, ...,
#: ``probability_dacc``; docs of :mod:`nnfdi.damadics.indices`).
SWEEP_COLUMNS = (*KEY_COLUMNS, *_ROW_COLUMNS, *_INDEX_COLUMNS)
#: Modules whose source is part of a sweep run's cache key.
SWEEP_CODE = (
    "nnfdi.damadics",
    "nnfdi.nn",
    "nnfdi.fdi",
    "nnfdi.workflows",
    "nnfdi._io",
    "nnfdi.evaluation._runs",
    "nnfdi.evaluation._decisions",
    "nnfdi.evaluation._strength_sweep",
    "nnfdi.evaluation.sweep",
)
_SEED_SALT = 0x5EE9  # the sweep's own seeds, apart from the reproduction's record seeds


def run_seed(random_state: int, fault: str, strength: float, onset_s: float, seed: int) -> int:
    """Noise seed of one run: the same for the same run whatever else the grid holds.

    The noise setting is not part of it: with noise on and off a run has the
    same fault and the same seed (as in the reproduction).
    """
    parts = [
        _SEED_SALT,
        int(random_state),
        fault_info(fault).number,
        int(round(float(strength) * 1e6)),
        int(round(float(onset_s) * 1e3)),
        int(seed),
    ]
    return int(np.random.SeedSequence(parts).generate_state(1)[0])


def sweep_run(
    bank: str,
    fault: str,
    strength: float,
    onset_s: float,
    seed: int,
    noise: bool,
    duration_s: float,
    window_s: float = 50.0,
    start_s: float = 20.0,
    scheme: str = "hierarchical",
    random_state: int = 0,
    vote_window: float | None = None,
) -> dict:
    """Simulate and diagnose one run of a sweep: the task of :func:`run_sweep`.

    Parameters
    ----------
    bank : str
        Folder of a calibrated bank (read once per worker process).
    fault : str
        ``"f1"`` .. ``"f19"``, a faulty model of the bank.
    strength : float
        Constant fault strength in [0, 1] (the fault's DGen direction).
    onset_s : float
        Abrupt onset [s].
    seed : int
        Seed index of the run (its noise seed is :func:`run_seed`).
    noise : bool
        Transducer noise.
    duration_s : float
        Record length [s].
    window_s : float
        Window T of the decision [s].
    start_s : float
        Start-up transient left out [s].
    scheme : str
        Decision scheme of :class:`nnfdi.fdi.Diagnoser`.
    random_state : int
        Base seed of the sweep.
    vote_window : float or None
        Isolation vote of the decision [s] (:class:`nnfdi.fdi.Diagnoser`;
        None: ``window_s``; 0: the paper's rule).

    Returns
    -------
    dict
        One row with the columns :data:`SWEEP_COLUMNS`.
    """
    from nnfdi.damadics.records import with_pressure
    from nnfdi.damadics.simulator import run_config

    from ._runs import RunSpec, cached_bank, evaluate_run
    from ._settings import ReproductionSettings
    from ._strength_sweep import _run_row

    label = fault_info(fault).label
    strength, onset_s, duration_s = float(strength), float(onset_s), float(duration_s)
    number_seed = run_seed(random_state, label, strength, onset_s, seed)
    profile = FaultProfile(label, strength, onset_s=onset_s)
    name = f"{label}@{strength:g}+{onset_s:g}#{seed}{'' if noise else '-noise-off'}"
    config = SimulationConfig(duration_s, (profile,), None, bool(noise), number_seed,
                              extended=True, name=name)  # fmt: skip
    record = with_pressure(run_config(config))
    record = record[record["t"] >= start_s].reset_index(drop=True)
    spec = RunSpec(name, "sweep", label, "constant", profile, duration_s, float(start_s),
                   onset_s, duration_s, number_seed)  # fmt: skip
    settings = ReproductionSettings(window_s=float(window_s), vote_window_s=vote_window,
                                    scheme=scheme, compare_scheme=None,
                                    discard_s=float(start_s))  # fmt: skip
    noise_name = "noise-on" if noise else "noise-off"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        row, result, _ = evaluate_run(cached_bank(bank), record, spec, settings, noise_name)
    size = _run_row(result, label, strength, int(seed))
    out = {"fault": label, "strength": strength, "onset_s": onset_s, "seed": int(seed),
           "noise": bool(noise), "run_seed": number_seed, "duration_s": duration_s}  # fmt: skip
    for key in _ROW_COLUMNS[2:]:
        out[key] = size[key] if key in size and key not in row else row.get(key)
    out["undecided_share"] = float(np.mean(result.quality != Q_OK)) if result.n_samples else 0.0
    for method in METHODS:
        for k in INDEX_COLUMNS:
            out[f"{method}_{k}"] = row["indices"][method][k]
    return out


def sweep_tasks(
    bank: str | Path,
    faults: Iterable[str],
    strengths: Iterable[float],
    onsets: Iterable[float],
    seeds: Iterable[int],
    noise: Iterable[bool],
    after_s: float = 600.0,
    window_s: float = 50.0,
    start_s: float = 20.0,
    scheme: str = "hierarchical",
    random_state: int = 0,
    vote_window: float | None = None,
):
    """The tasks of a sweep (:class:`nnfdi.campaign.Task` of :func:`sweep_run`), in grid order.

    Each run lasts ``onset + after_s`` seconds.
    """
    from nnfdi.campaign import Task

    tasks = []
    for label in faults:
        for s in strengths:
            for onset in onsets:
                for seed in seeds:
                    for on in noise:
                        kwargs = {
                            "bank": str(bank), "fault": label, "strength": float(s),
                            "onset_s": float(onset), "seed": int(seed), "noise": bool(on),
                            "duration_s": float(onset) + float(after_s),
                            "window_s": float(window_s), "start_s": float(start_s),
                            "scheme": scheme, "random_state": int(random_state),
                            "vote_window": None if vote_window is None else float(vote_window),
                        }  # fmt: skip
                        text = f"{label}@{float(s):g}+{float(onset):g}#{int(seed)}"
                        text += "" if on else " noise-off"
                        tasks.append(Task(sweep_run, kwargs, label=text, code=SWEEP_CODE))
    return tasks


# --------------------------------------------------------------------------- summary
def _wilson(k: float, n: int, z: float) -> tuple[float, float]:
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _mean_ci(values: pd.Series, confidence: float) -> tuple[float, float, float, int]:
    from scipy import stats

    v = pd.to_numeric(values, errors="coerce").dropna().to_numpy(dtype=float)
    if not len(v):
        return math.nan, math.nan, math.nan, 0
    mean = float(v.mean())
    if len(v) < 2:
        return mean, math.nan, math.nan, len(v)
    half = float(stats.t.ppf(0.5 + confidence / 2, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))
    return mean, mean - half, mean + half, len(v)


#: Shares of runs in the summary (Wilson intervals) and means (Student t intervals).
_RATES = {
    "detected": "detected",
    "isolated_threshold": "isolated_threshold_correct",
    "isolated_probability": "isolated_probability",
    "right": "right",
    "in_interval": "in_interval",
    "false_detection": "false_detection",
}
_MEANS = (
    "detection_delay",
    "isolation_delay",
    "isolation_delay_probability",
    "probability",
    "confidence",
    "strength_estimate",
    "size_error",
)


def sweep_summary_table(table: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Rates and means of a sweep over its seeds, with confidence intervals.

    Parameters
    ----------
    table : DataFrame
        ``runs.parquet`` of :func:`run_sweep` (columns :data:`SWEEP_COLUMNS`).
    confidence : float
        Level of the intervals.

    Returns
    -------
    DataFrame
        One row per (fault, strength, onset_s, noise): ``runs``; for each rate
        (``detected``, ``isolated_threshold`` (the true fault named by the
        thresholds), ``isolated_probability`` (the most probable fault is the
        true one after detection), ``right`` (the most probable fault at the end
        is the true one), ``in_interval`` (the true strength inside the size
        interval), ``false_detection``) the share and its Wilson interval
        ``<rate>_low``, ``<rate>_high``; for each mean (delays [s], probability,
        CF, size estimate and error) the mean over the runs where it is
        defined, its Student t interval and the count ``<mean>_n``.
    """
    from scipy import stats

    z = float(stats.norm.ppf(0.5 + confidence / 2))
    groups = ["fault", "strength", "onset_s", "noise"]
    rows = []
    for key, part in table.groupby(groups, sort=False):
        row = dict(zip(groups, key, strict=True))
        row["runs"] = int(len(part))
        for name, col in _RATES.items():
            v = part[col].dropna().astype(bool)
            k, n = int(v.sum()), int(len(v))
            row[name] = k / n if n else math.nan
            row[f"{name}_low"], row[f"{name}_high"] = _wilson(k, n, z)
        for col in _MEANS:
            mean, low, high, n = _mean_ci(part[col], confidence)
            row[col], row[f"{col}_low"], row[f"{col}_high"], row[f"{col}_n"] = mean, low, high, n
        rows.append(row)
    return pd.DataFrame(rows)


def _flag(column: pd.Series) -> pd.Series:
    """A column of booleans where undefined (None, NaN) is False, not True as astype(bool)
    would have it."""
    return column.map(lambda v: bool(v) if isinstance(v, bool | np.bool_) else False)


def sweep_overview(table: pd.DataFrame) -> pd.DataFrame:
    """What a sweep found, fault by fault: the few figures to read first.

    Parameters
    ----------
    table : DataFrame
        ``runs.parquet`` of :func:`run_sweep`.

    Returns
    -------
    DataFrame
        One row per fault (per fault and noise setting when the sweep has both),
        then a row ``all``: ``runs``; ``detected``, ``right`` (the most probable
        fault at the end is the true one) and ``named`` (the true fault is the most
        probable or in the ambiguous set), shares of the runs; ``size error``, the
        median absolute error of the size estimate over the right runs;
        ``in interval``, the share of those whose interval holds the true
        strength; ``false detections``, runs detected before the onset;
        ``not decided``, the share of the samples that data quality kept from the
        decision (a noise-free run given to a bank calibrated with noise is
        frozen throughout: its constant temperature reads as a stuck sensor).
    """
    if not len(table):
        return pd.DataFrame()
    both = table["noise"].nunique() > 1
    keys = ["fault", "noise"] if both else ["fault"]

    def figures(part: pd.DataFrame) -> dict:
        right = part[part["right"].astype(bool)]
        return {
            "runs": int(len(part)),
            "detected": float(part["detected"].astype(bool).mean()),
            "right": float(part["right"].astype(bool).mean()),
            "named": float((part["right"].astype(bool) | _flag(part["right_in_ambiguous"])).mean()),
            "size error": float(right["size_error"].median()) if len(right) else math.nan,
            "in interval": float(_flag(right["in_interval"]).mean()) if len(right) else math.nan,
            "false detections": int(part["false_detection"].astype(bool).sum()),
            "not decided": float(part["undecided_share"].mean()),
        }

    order = {f: i for i, f in enumerate(dict.fromkeys(table["fault"]))}
    rows = []
    for key, part in sorted(table.groupby(keys, sort=False),
                            key=lambda item: order[item[0][0]]):  # fmt: skip
        label = dict(zip(keys, key, strict=True))
        if both:
            label["noise"] = "on" if label["noise"] else "off"
        rows.append({**label, **figures(part)})
    rows.append({**{k: "all" if k == "fault" else "" for k in keys}, **figures(table)})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- figures
def sweep_figures(table: pd.DataFrame, summary: pd.DataFrame, out: str | Path) -> list[Path]:
    """``rates.png`` (detection and isolation against strength, per fault, with their
    intervals) and ``size-<noise>.png`` (estimated against true strength) in ``out``."""
    from . import _figures as F

    out = Path(out)
    plt = F._plt()
    faults = list(dict.fromkeys(summary["fault"]))
    cols = min(5, len(faults))
    nrows = -(-len(faults) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(max(2.8 * cols, 7.0), 2.4 * nrows + 1.2),
                             sharex=True, sharey=True, squeeze=False)  # fmt: skip
    curves = list(dict.fromkeys(zip(summary["noise"], summary["onset_s"], strict=True)))
    for ax, label in zip(axes.ravel(), faults, strict=False):
        part = summary[summary["fault"] == label]
        for c, (noise, onset) in enumerate(curves):
            sel = part[(part["noise"] == noise) & (part["onset_s"] == onset)].sort_values(
                "strength"
            )
            if sel.empty:
                continue
            x = sel["strength"].to_numpy(dtype=float)
            tag = f"noise {'on' if noise else 'off'}, onset {onset:g} s"
            ax.plot(x, sel["right"], "o-", ms=3, color=f"C{c}", label=f"isolated ({tag})")
            ax.fill_between(x, sel["right_low"], sel["right_high"], color=f"C{c}", alpha=0.15)
            ax.plot(x, sel["detected"], "--", color=f"C{c}", lw=1, label=f"detected ({tag})")
        ax.set_title(label, fontsize=9)
        ax.set_ylim(-0.05, 1.05)
    for ax in axes.ravel()[len(faults) :]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("strength")
    for ax in axes[:, 0]:
        ax.set_ylabel("share of runs")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=7, frameon=False)
    fig.suptitle("Detected (dashed) and most probable fault right at the end\n"
                 "(shares of the seeds, with their intervals)", fontsize=10)  # fmt: skip
    fig.tight_layout(rect=(0, 0.1, 1, 0.93))
    paths = [F._save(fig, out / "rates.png")]
    for noise in dict.fromkeys(table["noise"]):
        part = table[table["noise"] == noise]
        name = "noise-on" if noise else "noise-off"
        paths.append(F.strength_sweep_figure(part, out / f"size-{name}.png"))
    return paths


# --------------------------------------------------------------------------- the sweep
def parse_values(text: str | Iterable[float]) -> list[float]:
    """Grid values from the command line: ``"0.2,0.5,0.9"``, or ``"0.1:1:0.1"`` (start, stop
    and step, stop included); a sequence of numbers passes through.

    Examples
    --------
    >>> parse_values("0.1:0.5:0.2"), parse_values("900, 1800")
    ([0.1, 0.3, 0.5], [900.0, 1800.0])
    """
    if not isinstance(text, str):
        return [float(v) for v in text]
    values: list[float] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        if ":" not in part:
            values.append(float(part))
            continue
        try:
            start, stop, step = (float(v) for v in part.split(":"))
        except ValueError:
            raise ValueError(f"a range is start:stop:step, got {part!r}") from None
        if not step > 0 or stop < start:
            raise ValueError(f"a range needs step > 0 and stop >= start, got {part!r}")
        n = int(math.floor((stop - start) / step + 1e-9))
        values += [round(start + k * step, 10) for k in range(n + 1)]
    return values


def parse_noise(text: str | bool | Iterable[bool]) -> list[bool]:
    """Noise settings from the command line: ``on``, ``off`` or ``both`` (on, then off)."""
    if isinstance(text, bool):
        return [text]
    if not isinstance(text, str):
        return [bool(v) for v in text]
    table = {"on": [True], "off": [False], "both": [True, False], "on,off": [True, False],
             "off,on": [False, True]}  # fmt: skip
    key = text.strip().lower().replace(" ", "")
    if key not in table:
        raise ValueError(f"noise must be on, off or both, got {text!r}")
    return table[key]


@dataclass
class SweepResult:
    """What :func:`run_sweep` wrote.

    Attributes
    ----------
    table : DataFrame
        One row per finished run (:data:`SWEEP_COLUMNS`).
    summary : DataFrame
        :func:`sweep_summary_table` of it.
    paths : dict of str to Path
        ``runs``, ``summary_csv``, ``summary_parquet``, ``failures`` (if any).
    figures : list of Path
    failures : list of TaskFailure
        Runs that failed on every attempt, with their settings.
    campaign : CampaignResult
        Counts, cached runs, backend and dashboard link.
    """

    table: pd.DataFrame
    summary: pd.DataFrame
    paths: dict = field(default_factory=dict)
    figures: list = field(default_factory=list)
    failures: list = field(default_factory=list)
    campaign: object = None


def _faults_of(bank, faults) -> list[str]:
    labels = [lab for lab in bank.fault_labels if lab != "fault-free"]
    if faults is None or faults == "all":
        return labels
    if isinstance(faults, str):
        faults = [f for f in faults.replace(" ", "").split(",") if f]
    chosen = [fault_info(f).label for f in faults]
    absent = [f for f in chosen if f not in labels]
    if absent:
        raise ValueError(
            f"the bank has no model of {', '.join(absent)} (its faults: {', '.join(labels)})"
        )
    return chosen


def _grid(values, name: str, cast) -> list:
    out = [cast(v) for v in ([values] if np.isscalar(values) else values)]
    if not out:
        raise ValueError(f"{name} must not be empty")
    return list(dict.fromkeys(out))


def run_sweep(
    bank_path: str | Path,
    faults: str | Iterable[str] | None = "all",
    strengths: Iterable[float] = SWEEP_STRENGTHS,
    onsets: Iterable[float] = (900.0,),
    seeds: int | Iterable[int] = 3,
    noise: bool | Iterable[bool] = (True,),
    out: str | Path = "sweep",
    jobs: int = 1,
    scheduler=None,
    cache: str | Path | bool | None = None,
    after_s: float = 600.0,
    window_s: float = 50.0,
    start_s: float = 20.0,
    scheme: str = "hierarchical",
    retries: int = 1,
    random_state: int = 0,
    confidence: float = 0.95,
    vote_window: float | None = None,
    figures: bool = True,
    progress: bool | Callable[[int, int], None] | None = None,
    announce: Callable[[str], None] | None = None,
) -> SweepResult:
    """Evaluate a calibrated bank on a grid of faults x strengths x onsets x seeds x noise.

    Parameters
    ----------
    bank_path : str or Path
        Folder of a calibrated bank (``nnfdi calibrate``); workers read it
        there, so on a remote cluster it must be on a path they share.
    faults : "all", "f1,f7", list of str or None
        Faults to run; default every faulty model of the bank.
    strengths : iterable of float or str
        Constant fault strengths in [0, 1] (default 0.1 .. 1.0; a string is
        read by :func:`parse_values`, e.g. ``"0.1:1:0.1"``).
    onsets : iterable of float or str
        Abrupt onsets [s]; each run lasts ``onset + after_s``.
    seeds : int or iterable of int
        Seed indices (an int n: ``range(n)``); the intervals are over them.
    noise : bool, iterable of bool or {"on", "off", "both"}
        Transducer noise settings.
    out : str or Path
        Output folder (created): ``runs.parquet``, ``summary.csv``,
        ``summary.parquet``, ``rates.png``, ``size-<noise>.png`` and, when runs
        failed, ``failures.json``.
    jobs : int
        Worker processes of a local Dask cluster; 1: in this process.
    scheduler : None, "local", address or distributed.Client
        An existing cluster (``tcp://host:8786``) instead of a local one
        (:func:`nnfdi.campaign.open_client`).
    cache : path, fsspec URL, False or None
        Finished runs (None: ``<out>/cache``; False: none). A rerun with the
        same settings and code runs only the missing runs.
    after_s, window_s, start_s : float
        Run length after the onset, window T of the decision, and the
        start-up transient left out [s].
    scheme : str
        Decision scheme (:class:`nnfdi.fdi.Diagnoser`).
    vote_window : float or None
        Isolation vote of the decision [s] (None: ``window_s``; 0: the
        paper's rule, the largest probability of each sample).
    retries : int
        Further attempts of a failed run.
    random_state : int
        Base seed of the runs' noise (:func:`run_seed`).
    confidence : float
        Level of the summary's intervals.
    figures : bool
        Write the figures.
    progress : True, callable or None
        True: a Rich progress bar; a callable: ``progress(done, total)``.
    announce : callable, optional
        Receives the line with the Dask dashboard link (default: stderr).

    Returns
    -------
    SweepResult

    Raises
    ------
    ValueError
        An uncalibrated bank, a fault the bank has no model of, an empty grid;
        :class:`nnfdi.campaign.CampaignError` (a ValueError) when the scheduler
        cannot be reached. Failed runs are not raised: they are in
        ``failures`` and ``failures.json``, and the table holds the others.

    Examples
    --------
    >>> from nnfdi.evaluation.sweep import run_sweep
    >>> res = run_sweep("bank", faults="f1,f7", strengths=[0.3, 0.6], seeds=3,
    ...                 noise=[True, False], out="sweep", jobs=2)  # doctest: +SKIP
    >>> res.summary[["fault", "strength", "noise", "right", "right_low", "right_high"]]
    ... # doctest: +SKIP
    """
    from nnfdi.campaign import run_tasks
    from nnfdi.fdi import read_calibration
    from nnfdi.nn import load_bank

    bank_path = Path(bank_path)
    bank = load_bank(bank_path)
    read_calibration(bank)  # a one-line NotCalibratedError before any work
    labels = _faults_of(bank, faults)
    seeds = range(int(seeds)) if isinstance(seeds, int | np.integer) else seeds
    grid = {
        "faults": labels,
        "strengths": _grid(parse_values(strengths), "strengths", float),
        "onsets": _grid(parse_values(onsets), "onsets", float),
        "seeds": _grid(seeds, "seeds", int),
        "noise": _grid(parse_noise(noise), "noise", bool),
    }
    for onset in grid["onsets"]:
        if not math.isfinite(onset) or onset < 0:
            raise ValueError(f"onsets must be finite and >= 0 s, got {onset:g}")
    for s in grid["strengths"]:
        FaultProfile(labels[0], s)  # validates the range
    if not float(after_s) > 0:
        raise ValueError(f"after_s must be > 0 s, got {after_s!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = None if cache is False else (out / "cache" if cache is None else cache)
    tasks = sweep_tasks(bank_path.resolve(), labels, grid["strengths"], grid["onsets"],
                        grid["seeds"], grid["noise"], after_s, window_s, start_s, scheme,
                        random_state, vote_window)  # fmt: skip
    campaign = run_tasks(tasks, jobs=jobs, scheduler=scheduler, retries=retries, cache=cache,
                         progress=progress, description="sweep", announce=announce)  # fmt: skip
    rows = [r for r in campaign.results if r is not None]
    table = pd.DataFrame(rows, columns=list(SWEEP_COLUMNS))
    paths = {"runs": write_table(table, out / "runs.parquet")}
    summary = sweep_summary_table(table, confidence) if len(table) else pd.DataFrame()
    paths["summary_csv"] = write_table(summary, out / "summary.csv")
    paths["summary_parquet"] = write_table(summary, out / "summary.parquet")
    failures_path = out / "failures.json"
    if campaign.failures:
        doc = {"missing": campaign.missing, "failures": [f.to_dict() for f in campaign.failures]}
        failures_path.write_text(json.dumps(doc, indent=1))
        paths["failures"] = failures_path
    else:
        failures_path.unlink(missing_ok=True)
    written = sweep_figures(table, summary, out) if figures and len(table) else []
    return SweepResult(table=table, summary=summary, paths=paths, figures=written,
                       failures=list(campaign.failures), campaign=campaign)  # fmt: skip
