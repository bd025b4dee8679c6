"""End-to-end tasks on the DAMADICS benchmark: the library twins of the CLI commands.

Each function here joins the plant (``nnfdi.damadics``), the models (``nnfdi.nn``) and
the decision engine (``nnfdi.fdi``):

- ``train_damadics_bank`` (``nnfdi.train``): generate records with the simulator (or read
  them) and train NNFM(0..p);
- ``calibrate`` and ``calibrate_damadics_bank``: thresholds, the signature table and the
  decision's tolerances from simulated (or given) records;
- ``diagnose`` and ``diagnose_record``: the decision block over a record;
- ``monitor`` and ``monitor_stream``: the streaming decision (``nnfdi monitor``);
- ``structure_selection_table``: the candidate structures of NNFM(0), the paper's Table 3;
- ``bank_summary``, ``residual_table``: what a bank is, and its residuals over a record;
- ``read_records``: a folder of records, the fault of each taken from its ``fN`` column;
- ``train_plant_bank``, ``calibrate_plant_bank``: a plant's bank from its fault-free history
  alone, NNFM(0) its own and the faulty models composed with a simulator bank's fault
  effects (``nnfdi.nn.ComposedBank``; docs/plant-data-models.md).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from nnfdi import defaults as D
from nnfdi.damadics.faults import (
    FAULTS,
    STRENGTH_GRID,
    FaultProfile,
    fault_info,
    fault_number,
    profile_for_mode,
)
from nnfdi.damadics.inputs import read_table
from nnfdi.damadics.records import (
    OUTPUTS,
    STRENGTH_COLUMN,
    RecordSettings,
    fault_records,
    graded_fault_records,
    record_columns,
    record_frame,
    record_seed,
)
from nnfdi.damadics.simulator import SimulationConfig, simulate_many
from nnfdi.defaults import DEFAULT_SCHEME, DEFAULT_START_S, DEFAULT_WINDOW_S
from nnfdi.fdi.base import bank_outputs
from nnfdi.schema import OUTPUT_COLUMNS

__all__ = [
    "PLANT_HOLDOUT",
    "PRESETS",
    "SYNTHETIC_STRENGTHS",
    "CalibrationSettings",
    "ModelSettings",
    "MonitorSummary",
    "bank_summary",
    "calibrate",
    "calibrate_damadics_bank",
    "calibration_runs",
    "describe_decision",
    "diagnose",
    "diagnose_record",
    "monitor",
    "monitor_stream",
    "parse_faults",
    "parse_outputs",
    "training_settings",
    "read_records",
    "residual_table",
    "structure_selection_table",
    "train",
    "train_damadics_bank",
    "training_records",
]

ALL_FAULT_NUMBERS = tuple(range(1, 20))
#: Kinds of faulty models: one model over each fault's whole range of strengths, or the
#: paper's models trained at one strength.
FAULT_MODELS = ("strength", "fixed")
#: Outputs whose past values the models take. Ps' is estimated from the inputs and the
#: position, never from its own past: a model that fed back the faulty measurement would
#: follow f14 (a gain on Ps') instead of seeing it.
FED_BACK_OUTPUTS = OUTPUT_COLUMNS
PLANT_HOLDOUT = D.PLANT_HOLDOUT
SYNTHETIC_STRENGTHS = D.SYNTHETIC_STRENGTHS


@dataclass(frozen=True)
class ModelSettings:
    """Structure and training of every model of the bank.

    The defaults are the project's fast settings (``nnfdi.defaults``), the
    same as ``NARXModel``'s, ``nnfdi train``'s and the reproduction's; the
    ``accurate`` preset (``PRESETS``) trades ten times the training time for
    a lower noisy residual (figures in docs/models.md).

    Parameters
    ----------
    hidden_layer_sizes : tuple of int
        Hidden units per tanh layer (the paper's (6, 3, 2) is ``(6, 3)``). The
        default (10, 8) with one network per output is what our structure
        selection found adequate (Table 3 of the ``nnfdi reproduce``
        report); (6, 3) misses the 1e-3 accuracy of NNFM(0) on noise-free
        data.
    input_lags : tuple of int
        Lags of CV, P1, P2, T1 in the regressor (0 = the current sample).
    output_lags : tuple of int
        Lags of X, F in the regressor (empty: no output feedback).
    separate_outputs : bool
        One network per output instead of one with two outputs.
    flow_from_position : bool
        The flow network also takes the position X(t) (needs
        ``separate_outputs``). The valve's flow is a static function of the
        plug position and the pressures: given X(t), NNFM(0) estimates F
        almost exactly on noise-free data instead of inheriting the error of
        the one-step X estimate (see docs/models.md).
    pressure_taps : int
        Past samples of the linear one-step predictors of P1 and P2 whose
        predictions join the regressors (0: none). The transducer noise on
        the measured pressures passes into the X estimate through the plug
        force; the predictions carry a fraction of it, the smaller the more
        taps (see docs/models.md).
    n_restarts : int
        Networks trained per output of each model, from different
        initialisations, at ``n_restarts`` times the training time; with
        ``combine_restarts="mean"`` their mean cancels much of the
        initialisation-dependent error on noisy records (the ``accurate``
        preset; see docs/models.md).
    combine_restarts : {"best", "mean"}
        ``"best"`` keeps the restart with the lowest validation MSE (it guards
        against runs that early stopping ended too soon); ``"mean"`` keeps the
        mean of all restarts as one wider network, which cancels much of the
        initialisation-dependent error on noisy records (see docs/models.md).
    residual_mode : {"series-parallel", "parallel"}
        How the bank computes residuals.
    epochs, max_fail : int
        trainlm's epoch limit and early-stopping patience.
    fractions : tuple of float
        Contiguous train / validation / test blocks of each record.
    fault_models : {"strength", "fixed"}
        ``"strength"``: each NNFM(i) takes the fault strength as an input and
        is trained on records at every strength of ``STRENGTH_GRID`` and on
        a ramp across the range, so the decision block can estimate the
        size of each candidate; ``"fixed"``: the paper's models, trained at
        one strength per fault (0.75, or 1.0 for the incipient-only faults).
    outputs : tuple of str
        The measured outputs the models estimate, from ``("X", "F", "Ps")``,
        X first: the benchmark's X and F by default; ``("X", "F", "Ps")`` adds
        DABLib's chamber-pressure transducer Ps', the only output f14 acts on.
        X and F are fed back (``FED_BACK_OUTPUTS``), Ps' never.
    """

    hidden_layer_sizes: tuple[int, ...] = D.HIDDEN_LAYER_SIZES
    input_lags: tuple[int, ...] = D.INPUT_LAGS
    output_lags: tuple[int, ...] = D.OUTPUT_LAGS
    separate_outputs: bool = D.SEPARATE_OUTPUTS
    flow_from_position: bool = D.FLOW_FROM_POSITION
    pressure_taps: int = D.PRESSURE_TAPS
    n_restarts: int = D.N_RESTARTS
    combine_restarts: str = D.COMBINE_RESTARTS
    residual_mode: str = "series-parallel"
    epochs: int = 1000
    max_fail: int = 6
    fractions: tuple[float, float, float] = (0.7, 0.15, 0.15)
    fault_models: str = "strength"
    outputs: tuple[str, ...] = OUTPUT_COLUMNS

    def __post_init__(self):
        from nnfdi.nn import COMBINE_RESTARTS
        from nnfdi.nn._regressors import check_outputs

        outputs = parse_outputs(self.outputs)
        object.__setattr__(self, "outputs", outputs)
        check_outputs(outputs, self.feedback_outputs)

        if self.fault_models not in FAULT_MODELS:
            raise ValueError(
                f"fault_models must be one of {FAULT_MODELS}, got {self.fault_models!r}"
            )
        if self.combine_restarts not in COMBINE_RESTARTS:
            raise ValueError(
                f"combine_restarts must be one of {COMBINE_RESTARTS}, got {self.combine_restarts!r}"
            )
        if self.flow_from_position and not self.separate_outputs:
            raise ValueError(
                "flow_from_position=True needs separate_outputs=True "
                "(or set flow_from_position=False for one network with two outputs)"
            )

    def to_dict(self) -> dict:
        """Plain-data form."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @property
    def feedback_outputs(self) -> tuple[str, ...]:
        """The outputs fed back: those of ``FED_BACK_OUTPUTS`` among ``outputs``."""
        return tuple(o for o in self.outputs if o in FED_BACK_OUTPUTS)

    def narx_params(self) -> dict:
        """``NARXModel`` parameters of these settings (all but ``random_state``):
        every field that is also a ``NARXModel`` parameter."""
        from nnfdi.nn import NARXModel

        return {k: getattr(self, k) for k in NARXModel().get_params() if hasattr(self, k)}


#: Named settings of the models and of their training records, as changes to the defaults:
#: ``fast`` is the defaults themselves; ``accurate`` the mean of 5 networks per output, 60
#: pressure taps and two noisy DGen records per model, at about ten times the training time
#: (docs/models.md).
PRESETS = {
    "fast": {},
    "accurate": {
        "pressure_taps": 60,
        "n_restarts": 5,
        "combine_restarts": "mean",
        "excitations": ("dgen", "dgen"),
    },
}


def training_settings(
    preset: str = "fast", noise: bool = True, random_state: int = 0, **changes
) -> tuple[ModelSettings, RecordSettings]:
    """The settings of the models and of their records for a preset, with changes.

    Parameters
    ----------
    preset : {"fast", "accurate"}
        A name of ``PRESETS``.
    noise : bool
        Transducer noise of the training records.
    random_state : int
        Seed of the records.
    **changes
        Fields of ``ModelSettings`` or ``RecordSettings`` (``duration_s``,
        ``excitations``) that override the preset; None leaves a field as the
        preset has it.

    Returns
    -------
    (ModelSettings, RecordSettings)
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {', '.join(PRESETS)}")
    values = {**PRESETS[preset], **{k: v for k, v in changes.items() if v is not None}}
    record_fields = {"duration_s", "excitations", "discard_s"}
    unknown = set(values) - record_fields - set(ModelSettings.__dataclass_fields__)
    if unknown:
        raise ValueError(f"unknown settings {sorted(unknown)}")
    model = ModelSettings(**{k: v for k, v in values.items() if k not in record_fields})
    records = RecordSettings(
        **{k: v for k, v in values.items() if k in record_fields},
        noise=noise,
        random_state=random_state,
    )
    return model, records


def parse_outputs(outputs: str | Iterable[str]) -> tuple[str, ...]:
    """Outputs from ``"X,F,Ps"`` or a sequence of names; X and F must be among them."""
    items = outputs.replace(" ", "").split(",") if isinstance(outputs, str) else list(outputs)
    items = [str(x) for x in items if str(x)]
    unknown = [x for x in items if x not in OUTPUTS]
    if unknown:
        raise ValueError(f"unknown output(s) {', '.join(unknown)}; expected some of X, F, Ps")
    if len(set(items)) != len(items):
        raise ValueError(f"an output is listed twice in {','.join(items)}")
    if items[:2] != ["X", "F"]:
        raise ValueError(
            f"outputs must start with X,F (the benchmark's measured signals); got {','.join(items)}"
        )
    return tuple(items)


def parse_faults(faults: str | Iterable[str | int] | None) -> list[int]:
    """Fault numbers from ``"all"``, ``"f1,f3"``, ``["f1", 3]`` or None (all)."""
    if faults is None or (isinstance(faults, str) and faults.strip().lower() == "all"):
        return list(ALL_FAULT_NUMBERS)
    if isinstance(faults, str):
        items = [x for x in faults.replace(" ", "").split(",") if x]
        if not items:
            return []
        if items == ["none"]:
            return []
    else:
        items = list(faults)
    numbers = [fault_number(x) for x in items]
    if len(set(numbers)) != len(numbers):
        raise ValueError(f"a fault is listed twice in {faults!r}")
    return sorted(numbers)


# --------------------------------------------------------------------------- records on disk
def read_records(
    path: str | Path, outputs: Iterable[str] = OUTPUT_COLUMNS, mapping=None
) -> dict[int, list[tuple[pd.DataFrame, float | None]]]:
    """Read a folder (or one file) of records and sort them by fault.

    Every ``.csv`` / ``.parquet`` file holds one record with the columns
    ``t, CV, P1, P2, T1`` and the ``outputs`` (normalised, 1 s; by default
    ``X, F``, with ``Ps`` for models of Ps') and at most one fault column
    ``f1`` .. ``f19`` (as written by ``nnfdi simulate``); a record without a
    fault column, or whose fault column is zero throughout, is fault-free.

    Parameters
    ----------
    path : path
        A folder of records or one record file.
    outputs : sequence of str
        The outputs the records must hold.
    mapping : path or PlantMapping, optional
        The files are the plant's own (its column names, units and time
        stamps): ``nnfdi.plant_records.read_plant_records`` converts them with
        this mapping (a TOML file, or a ``PlantMapping``) first.

    Returns
    -------
    dict
        Fault number (0 = fault-free) -> list of ``(record, onset_s)``, the
        onset being the first time the fault column is non-zero (None for
        fault-free records). Each record's ``attrs["source"]`` names its file.
    """
    path = Path(path)
    if mapping is not None:
        named = _mapped_records(path, mapping)
    else:
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".csv", ".parquet"))
        elif path.is_file():
            files = [path]
        else:
            raise FileNotFoundError(f"records not found: {path}")
        if not files:
            raise FileNotFoundError(f"no .csv or .parquet records in {path}")
        named = ((file.name, read_table(file)) for file in files)
    columns = record_columns(tuple(outputs))
    out: dict[int, list[tuple[pd.DataFrame, float | None]]] = {}
    for name, df in named:
        missing = [c for c in columns if c not in df.columns]
        if missing:
            raise ValueError(f"{name}: missing column(s) {', '.join(missing)}")
        fault_cols = [c for c in df.columns if c in FAULTS]
        if len(fault_cols) > 1:
            raise ValueError(f"{name}: more than one fault column ({', '.join(fault_cols)})")
        number, onset = 0, None
        if fault_cols:
            active = df[fault_cols[0]].to_numpy() != 0
            if active.any():
                number = fault_number(fault_cols[0])
                onset = float(df["t"].to_numpy()[np.argmax(active)])
        record = df[columns + fault_cols].reset_index(drop=True)
        record.attrs["source"] = name
        out.setdefault(number, []).append((record, onset))
    return out


def _mapped_records(path: Path, mapping) -> list:
    """(name, record) pairs of a plant's own files converted with a mapping."""
    from nnfdi.plant_records import read_plant_record, read_plant_records

    if path.is_dir():
        return read_plant_records(path, mapping)
    if path.is_file():
        return [(path.name, read_plant_record(path, mapping))]
    raise FileNotFoundError(f"records not found: {path}")


def _records_from_table(
    fault_number: int, table: dict, graded: bool = False, outputs=OUTPUT_COLUMNS
) -> list:
    """``records_for`` over records read from disk: the faulty part of each record.

    With ``graded``, a faulty record also gets the ``strength`` column: the
    magnitude of its fault column.
    """
    runs = table.get(fault_number, [])
    out = []
    for record, onset in runs:
        part = record if onset is None else record[record["t"] >= onset]
        frame = part[record_columns(outputs)].reset_index(drop=True)
        if graded and fault_number:
            frame[STRENGTH_COLUMN] = np.abs(part[f"f{fault_number}"].to_numpy(dtype=float))
        out.append(frame)
    return out


_records_from_table.reads_own_entry = True  # a model's task carries table[its fault] only


def _simulated_records(fault_number: int, settings: RecordSettings, strengths: dict) -> list:
    """``records_for`` that simulates (a top-level function, so it pickles)."""
    return fault_records(fault_number, settings, strength=strengths.get(fault_number))


def _simulated_graded_records(fault_number: int, settings: RecordSettings) -> list:
    """``records_for`` of strength-aware models: every strength of the grid and a ramp."""
    if fault_number == 0:
        return fault_records(0, settings)
    return graded_fault_records(fault_number, settings, STRENGTH_GRID)


# --------------------------------------------------------------------------- training
def train_damadics_bank(
    faults: str | Iterable[str | int] | None = "all",
    model: ModelSettings | None = None,
    records: RecordSettings | None = None,
    strengths: dict[int, float] | None = None,
    data: str | Path | None = None,
    jobs: int = 1,
    random_state: int = 0,
    progress: Callable[[int, int, str], None] | None = None,
    fault_effects=None,
    holdout: float = PLANT_HOLDOUT,
    mapping=None,
    effect_reference: str = "zero-strength",
    scheduler=None,
    cache=None,
):
    """Train the bank NNFM(0), NNFM(i) for the chosen faults.

    Parameters
    ----------
    faults : "all", "f1,f3,...", list or None
        Faulty models to train; NNFM(0) is always trained.
    model : ModelSettings, optional
        Structure and training settings.
    records : RecordSettings, optional
        How the simulator generates each model's records (ignored with ``data``).
    strengths : dict, optional
        Fault number -> training strength (default each fault's 0.75 or 1.0)
        of fixed-strength models (``model.fault_models == "fixed"``).
    data : path, optional
        A folder of records (see :func:`read_records`) instead of simulating.
    jobs : int
        Worker processes.
    random_state : int
        Seed of the records and of every model.
    progress : callable, optional
        ``progress(done, total, label)`` after each model.
    fault_effects : ModelBank or path, optional
        With ``data``: a bank trained on the simulator whose fault effects the
        plant's own NNFM(0) takes on (:func:`train_plant_bank`); the result is
        then a :class:`~nnfdi.nn.ComposedBank`. Needed when ``data`` holds
        fault-free records only and faulty models are asked for.
    holdout : float
        With ``fault_effects``: the share of each fault-free record, at its
        end, that NNFM(0) is not trained on (its held-out residual figures).
    mapping : path or PlantMapping, optional
        How the plant's own files map to nnfdi records (:func:`read_records`).
    effect_reference : {"zero-strength", "fault-free"}
        With ``fault_effects``: what the fault effects are taken against
        (:class:`~nnfdi.nn.ComposedBank`'s ``reference``).
    scheduler : None, "local", address or distributed.Client, optional
        Train the models as Dask tasks (``nnfdi.nn.train_bank``'s
        ``scheduler``): ``"local"`` a LocalCluster of ``jobs`` processes, an
        address an existing cluster. None: the process pool.
    cache : path or fsspec URL, optional
        Keep each finished model there (``nnfdi.nn.train_bank``'s ``cache``):
        a rerun trains only the missing ones.

    Returns
    -------
    ModelBank or ComposedBank

    See Also
    --------
    nnfdi.campaign.train_banks : several banks as one campaign.
    """
    from nnfdi.nn import train_bank

    running = {"jobs": jobs, "progress": progress, "scheduler": scheduler, "cache": cache}
    if fault_effects is not None:
        from nnfdi.plant_bank import train_plant_bank

        if data is None:
            raise ValueError(
                "fault effects compose the plant's own NNFM(0): give the plant's records (data)"
            )
        return train_plant_bank(data, fault_effects, faults, model, holdout=holdout,
                                random_state=random_state, mapping=mapping,
                                reference=effect_reference, **running)  # fmt: skip
    arguments = _damadics_arguments(faults, model, records, strengths, data, random_state, mapping)
    return train_bank(**arguments, **running)


def _damadics_arguments(faults, model, records, strengths, data, random_state, mapping) -> dict:
    """``nnfdi.nn.train_bank``'s settings of a bank of :func:`train_damadics_bank`."""
    model = model or ModelSettings()
    numbers = [0, *parse_faults(faults)]
    graded = model.fault_models == "strength"
    strengths = dict(strengths or {})
    if graded and strengths:
        raise ValueError("strengths apply to fixed-strength models (fault_models='fixed')")
    for f, s in strengths.items():
        FaultProfile(fault_info(f).label, s)  # validates the range
    if data is not None:
        table = read_records(data, model.outputs, mapping=mapping)
        absent = [f for f in numbers if f not in table]
        if absent:
            labels = ", ".join("fault-free" if f == 0 else f"f{f}" for f in absent)
            hint = ""
            if set(table) == {0}:
                hint = (
                    "; a folder of fault-free records trains NNFM(0) alone (faults 'none') or "
                    "takes the fault effects of a bank trained on the simulator "
                    "(fault_effects; nnfdi train --fault-effects SIMBANK)"
                )
            raise ValueError(f"{data}: no records for {labels}{hint}")
        records_for = functools.partial(
            _records_from_table, table=table, graded=graded, outputs=model.outputs
        )
        data_settings = {"source": str(data)}
    else:
        records = records or RecordSettings(random_state=random_state)
        if graded:
            records_for = functools.partial(_simulated_graded_records, settings=records)
        else:
            records_for = functools.partial(
                _simulated_records, settings=records, strengths=strengths
            )
        data_settings = {"source": "simulator", **records.to_dict()}
    if graded:
        used = {}
    else:
        used = {f: strengths.get(f, FAULTS[f"f{f}"].training_strength) for f in numbers if f}
    return _bank_arguments(records_for, numbers, model, used, data_settings, random_state)


def _bank_arguments(records_for, numbers, model, used, data_settings, random_state) -> dict:
    """``nnfdi.nn.train_bank``'s settings for the structure and training of ``model``."""
    graded = model.fault_models == "strength"
    if graded:
        data_settings["strengths"] = list(STRENGTH_GRID)
    return dict(
        records_for=records_for,
        fault_numbers=numbers,
        strengths=[used.get(f) for f in numbers],
        hidden_layer_sizes=model.hidden_layer_sizes,
        outputs=model.outputs,
        feedback_outputs=model.feedback_outputs,
        input_lags=model.input_lags,
        output_lags=model.output_lags,
        separate_outputs=model.separate_outputs,
        flow_from_position=model.flow_from_position,
        pressure_taps=model.pressure_taps,
        n_restarts=model.n_restarts,
        combine_restarts=model.combine_restarts,
        strength_input=graded,
        strength_grid=STRENGTH_GRID if graded else None,
        fractions=model.fractions,
        lm_params={"epochs": model.epochs, "max_fail": model.max_fail},
        residual_mode=model.residual_mode,
        settings={"model": model.to_dict(), "data": data_settings},
        random_state=random_state,
    )


def structure_selection_table(
    structures: Iterable[tuple[int, ...]] = ((6, 3), (10, 8), (21, 12), (26, 26)),
    model: ModelSettings | None = None,
    records: RecordSettings | None = None,
    tol: float = 0.05,
    random_state: int = 0,
    jobs: int = 1,
    scheduler=None,
    cache=None,
    progress: Callable[[int, int], None] | None = None,
):
    """Train the candidate structures of NNFM(0) on simulated records: Table 3.

    Parameters
    ----------
    structures : iterable of tuple of int
        Candidate hidden layer sizes (repeats are tried once).
    model : ModelSettings, optional
        The rest of the models' structure and training (its
        ``hidden_layer_sizes`` is not used).
    records : RecordSettings, optional
        The fault-free records (default: the simulator's, seeded with
        ``random_state``), split by ``model.fractions``.
    tol : float
        ``nnfdi.nn.select_structure``'s rule: the structure with the fewest
        weights whose validation MSE is within ``(1 + tol)`` of the best.
    random_state : int
        Seed of every candidate's training.
    jobs : int
        Worker processes of a local Dask cluster when the candidates are
        tasks; with ``scheduler`` None, ``jobs=1`` and no ``cache``, the
        candidates are trained here one after the other.
    scheduler : None, "local", "in-process", address or distributed.Client
        Train each candidate as a task of :func:`nnfdi.campaign.run_tasks`:
        the task simulates the records from their settings on the worker,
        trains one structure and returns its row of the table and its model
        as plain arrays. The table and the models are the same on every path.
    cache : path or fsspec URL, optional
        Keep each finished candidate there (implies tasks): a rerun trains
        only the candidates that are not there.
    progress : callable, optional
        ``progress(done, total)`` after each candidate trained as a task.

    Returns
    -------
    StructureSelection
        ``.table`` has train / validation / test MSE (scaled targets) per
        structure; ``.selected`` the smallest structure within ``tol`` of the
        best validation MSE.
    """
    from nnfdi.nn import select_structure, split_records

    model = model or ModelSettings()
    records = records or RecordSettings(random_state=random_state)
    candidates = list(dict.fromkeys(tuple(int(h) for h in s) for s in structures))
    params = {k: v for k, v in model.narx_params().items() if k != "hidden_layer_sizes"}
    params["random_state"] = random_state
    if scheduler is None and cache is None and int(jobs) == 1:
        train, val, test = split_records(fault_records(0, records), model.fractions)
        return select_structure(train, val, test, candidates=candidates, tol=tol, **params)
    if not candidates:
        raise ValueError("no candidate structures given")
    if not float(tol) >= 0:
        raise ValueError(f"parameter 'tol' must be a real >= 0, got {tol!r}")
    from nnfdi.campaign import Task, run_tasks

    tasks = [
        Task(_fit_structure, {"records": records, "fractions": tuple(model.fractions),
                              "hidden_layer_sizes": c, "narx_params": params},
             label=str((*c, 2)))
        for c in candidates
    ]  # fmt: skip
    done = run_tasks(tasks, jobs=jobs, scheduler=scheduler, cache=cache, progress=progress,
                     description="structures")  # fmt: skip
    done.raise_for_failures("structures")
    return _chosen_structure([r["row"] for r in done.results],
                             [r["model"] for r in done.results], float(tol))  # fmt: skip


def _fit_structure(records: RecordSettings, fractions, hidden_layer_sizes, narx_params) -> dict:
    """Train one candidate structure on NNFM(0)'s records: a task of
    :func:`structure_selection_table` (``select_structure`` of that one candidate).

    Returns ``{"row": its row of the table, "model": NARXModel.to_dict()}``.
    """
    from nnfdi.nn import select_structure, split_records

    train, val, test = split_records(fault_records(0, records), fractions)
    one = select_structure(train, val, test, candidates=[tuple(hidden_layer_sizes)],
                           **narx_params)  # fmt: skip
    row = one.table.drop(columns=["selected"]).to_dict("records")[0]
    return {"row": row, "model": one.model.to_dict()}


def _chosen_structure(rows: list, models: list, tol: float):
    """The StructureSelection of candidates trained one by one: the rule of
    ``nnfdi.nn.select_structure`` over their rows."""
    from nnfdi.nn import NARXModel, StructureSelection

    table = pd.DataFrame(rows)
    fitted = {tuple(r["hidden_layer_sizes"]): NARXModel.from_dict(m)
              for r, m in zip(rows, models, strict=True)}  # fmt: skip
    ok = table[table["val_mse"] <= (1.0 + tol) * table["val_mse"].min()]
    chosen = ok.sort_values(["n_weights", "val_mse"], kind="stable").iloc[0]
    selected = tuple(chosen["hidden_layer_sizes"])
    table["selected"] = [tuple(h) == selected for h in table["hidden_layer_sizes"]]
    return StructureSelection(table=table, selected=selected, model=fitted[selected],
                              models=fitted)  # fmt: skip


def bank_summary(bank) -> pd.DataFrame:
    """One row per model: fault, strength (the training strength of a
    fixed-strength model; ``"0.1-1"``, the range of the bank's strength grid,
    for a strength-aware one), its outputs, structure of each network (and
    whether the flow network takes X(t)), pressure taps, restarts and how
    they are combined (``"mean"``: the networks are that many of this
    structure, averaged), epochs, stop reason, MSEs. A ComposedBank gives
    :func:`composition_summary` (its sub-banks have their own)."""
    from nnfdi.nn import ComposedBank

    if isinstance(bank, ComposedBank):
        from nnfdi.plant_bank import composition_summary

        return composition_summary(bank)
    rows = []
    grid = getattr(bank, "strength_grid", None)
    for m in bank.models:
        narx = m.model
        strength = m.strength
        if getattr(narx, "strength_input", False) and grid is not None:
            strength = f"{grid[0]:g}-{grid[-1]:g}"
        rows.append(
            {
                "model": f"NNFM({m.fault_number})",
                "fault": m.fault_label,
                "strength": strength,
                "outputs": ",".join(narx.outputs_),
                "structure": str((*narx.hidden_layer_sizes, len(narx.outputs_))),
                "flow_from_position": bool(getattr(narx, "flow_from_position", False)),
                "pressure_taps": narx.pressure_taps_,
                "restarts": int(narx.n_restarts),
                "combine_restarts": narx.combine_restarts,
                "epochs": max(narx.n_epochs_),
                "stop_reason": ",".join(narx.stop_reasons_),
                "train_mse": m.data_settings.get("train_mse"),
                "val_mse": m.data_settings.get("val_mse"),
                "test_mse": m.data_settings.get("test_mse"),
            }
        )
    return pd.DataFrame(rows)


def residual_table(bank, record: pd.DataFrame, mode: str | None = None) -> pd.DataFrame:
    """Estimates and residuals of every model of the bank over a record.

    Returns
    -------
    DataFrame
        ``t``, then for each model i (its fault number) and output Y of the
        bank (X, F, Ps): ``Y_hat_i``, then ``rY_i`` (residual = measured -
        estimate).
    """
    est = bank.estimates(record, mode=mode)
    outputs = bank_outputs(bank)
    y = record[list(outputs)].to_numpy(dtype=float)
    cols: dict[str, np.ndarray] = {"t": record["t"].to_numpy(dtype=float)}
    for j, number in enumerate(bank.fault_numbers):
        for k, name in enumerate(outputs):
            cols[f"{name}_hat_{number}"] = est[:, j, k]
    for j, number in enumerate(bank.fault_numbers):
        for k, name in enumerate(outputs):
            cols[f"r{name}_{number}"] = y[:, k] - est[:, j, k]
    return pd.DataFrame(cols)


# --------------------------------------------------------------------------- calibration
@dataclass(frozen=True)
class CalibrationSettings:
    """Records simulated for thresholds and signatures (never the training seeds).

    Parameters
    ----------
    kappa : float
        Thresholds S_k0 = kappa * sigma_k.
    confirmation : int
        Detection confirmation of the diagnoses that learn the decision's tolerances (the
        one the bank will be diagnosed with; ``nnfdi.fdi.Diagnoser``).
    fault_free : RecordSettings
        Fault-free records for sigma_k (purpose "calibrate").
    run_duration_s, onset_s : float
        Length of each faulty run and its fault onset [s], DGen inputs.
    modes : bool
        Besides the training strength, also run the fault's benchmark modes
        (abrupt small/medium/big, incipient).
    strengths : tuple of float
        For a bank of strength-aware models, the constant strengths of the
        faulty runs (instead of the training strength): a fault's signature
        is learnt over its whole range, so that threshold isolation never
        drops it because its size differs.
    incipient_ramp_s : float
        Development time used for incipient runs: DGen's 86400 s ramps are
        compressed so that the run sees the fault grow to full strength.
    noise : bool or None
        Noise of the faulty runs; None takes the bank's training setting.
    min_count : int
        Exceeding samples needed for a signature entry.
    single_stage_window_s, single_stage_margin : float
        Window and margin of :func:`learn_single_stage_ratio`.
    random_state : int
    """

    kappa: float = D.THRESHOLD_KAPPA
    confirmation: int = D.DETECTION_CONFIRMATION
    fault_free: RecordSettings = field(
        default_factory=lambda: RecordSettings(duration_s=1500.0, excitations=("dgen", "dgen"))
    )
    run_duration_s: float = 900.0
    onset_s: float = 300.0
    modes: bool = True
    strengths: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    incipient_ramp_s: float = 500.0
    noise: bool | None = None
    min_count: int = 1
    single_stage_window_s: float = 50.0
    single_stage_margin: float = 1.5
    random_state: int = 0


def calibration_runs(
    fault_numbers: Iterable[int], strengths: dict[int, float], settings: CalibrationSettings,
    noise: bool, graded: bool = False,
) -> list[tuple[str, SimulationConfig]]:  # fmt: skip
    """The faulty runs of :func:`calibrate_damadics_bank`: (fault label, config) pairs.

    Each fault runs at its training strength (``strengths``, default 0.75 or
    1.0), or with ``graded`` at every strength of ``settings.strengths``;
    then, with ``settings.modes``, in each of its benchmark modes.
    """
    runs = []
    for number in fault_numbers:
        info = fault_info(number)
        if graded:
            levels = [float(v) for v in settings.strengths]
        else:
            levels = [strengths.get(number) or info.training_strength]
        profiles = [FaultProfile(info.label, v, onset_s=settings.onset_s) for v in levels]
        if settings.modes:
            for mode in info.modes:
                ramp = settings.incipient_ramp_s if mode == "incipient" else None
                profiles.append(profile_for_mode(info.label, mode, settings.onset_s, ramp))
        for index, profile in enumerate(profiles):
            seed = record_seed(settings.random_state, number, "calibrate", 10 + index)
            runs.append(
                (info.label, SimulationConfig(settings.run_duration_s, (profile,), None, noise,
                                              seed, extended=True, name=f"{info.label}-run{index}"))
            )  # fmt: skip
    return runs


def calibrate_damadics_bank(
    bank,
    settings: CalibrationSettings | None = None,
    data: str | Path | None = None,
    jobs: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    holdout: float = PLANT_HOLDOUT,
    synthetic_strengths: Iterable[float] = SYNTHETIC_STRENGTHS,
    mapping=None,
    scheduler=None,
    records: str | Path | None = None,
):
    """Learn thresholds and the signature table of a bank and store them in it.

    Parameters
    ----------
    bank : ModelBank or ComposedBank
        Trained bank; ``bank.calibration`` is updated in place.
    settings : CalibrationSettings, optional
        kappa and the records to simulate.
    data : path, optional
        A folder of records (see :func:`read_records`) instead of simulating:
        fault-free ones for the thresholds, faulty ones (with their ``fN``
        column) for the signatures. A :class:`~nnfdi.nn.ComposedBank` needs it
        and takes fault-free records only (:func:`calibrate_plant_bank`).
    jobs : int, optional
        Simulation threads (default all cores).
    progress : callable, optional
        ``progress(done, total)`` while simulating.
    holdout, synthetic_strengths
        For a ComposedBank, see :func:`calibrate_plant_bank`.
    mapping : path or PlantMapping, optional
        The files of ``data`` are the plant's own (see :func:`read_records`).
    scheduler : None, "local", address or distributed.Client, optional
        Simulate the faulty runs as Dask tasks (``simulate_many``'s
        ``scheduler``; ``jobs`` then counts worker processes). None: threads.
    records : folder or fsspec URL, optional
        The tasks write the faulty runs' records there as Parquet
        (:func:`nnfdi.campaign.simulate_records`) and return their
        addresses; they are read back from there. A folder the workers share,
        or an object store (``s3://bucket/prefix``). The runs are then tasks
        (``scheduler``; None: in this process, or a local cluster of ``jobs``
        processes). None: the records come back from the simulations.
        The calibration is the same either way.

    Returns
    -------
    CalibrationSummary

    Notes
    -----
    The training envelope (``nnfdi.fdi.TrainingEnvelope``) is fitted on the
    NNFM(0) training records (simulated again from the bank's settings, or read
    again from the folder it was trained on when that is still there) and the
    fault-free calibration records.
    """
    from nnfdi.nn import ComposedBank

    settings = settings or CalibrationSettings()
    if isinstance(bank, ComposedBank):
        if data is None:
            raise ValueError(
                "a composed plant bank is calibrated on the plant's fault-free records, not on "
                "the simulator's: give them (data; nnfdi calibrate --data FOLDER)"
            )
        from nnfdi.plant_bank import calibrate_plant_bank

        return calibrate_plant_bank(bank, data, settings, holdout=holdout,
                                    strengths=synthetic_strengths, mapping=mapping)  # fmt: skip
    faulty_numbers = [f for f in bank.fault_numbers if f != 0]
    columns = record_columns(bank_outputs(bank))
    if data is not None:
        table = read_records(data, bank_outputs(bank), mapping=mapping)
        free = [r[columns] for r, _ in table.get(0, [])]
        if not free:
            raise ValueError(f"{data}: no fault-free record for the thresholds")
        faulty = {
            f"f{f}": [(r[columns], onset) for r, onset in table[f]]
            for f in faulty_numbers
            if f in table
        }
        if faulty_numbers and not faulty:
            raise ValueError(
                f"{data}: fault-free records only; the signature table needs faulty runs. "
                "A bank whose NNFM(0) comes from these plant records and whose faulty models "
                "take a simulator bank's fault effects (nnfdi train --data FOLDER "
                "--fault-effects SIMBANK) calibrates on them"
            )
    else:
        trained_noise = bank.settings.get("data", {}).get("noise", True)
        noise = trained_noise if settings.noise is None else settings.noise
        free_settings = RecordSettings(**{**settings.fault_free.to_dict(), "noise": noise,
                                          "excitations": tuple(settings.fault_free.excitations),
                                          "random_state": settings.random_state})  # fmt: skip
        free = fault_records(0, free_settings, purpose="calibrate")
        strengths = {m.fault_number: m.strength for m in bank.models if m.fault_number}
        graded = getattr(bank, "strength_grid", None) is not None
        runs = calibration_runs(faulty_numbers, strengths, settings, noise, graded)
        configs = [cfg for _, cfg in runs]
        if records is None:
            frames = simulate_many(configs, n_jobs=jobs, progress=progress, scheduler=scheduler)
        else:
            from nnfdi.campaign import read_record, simulate_records

            urls = simulate_records(configs, records, jobs=jobs, scheduler=scheduler,
                                    progress=progress)  # fmt: skip
            frames = [read_record(url) for url in urls]
        faulty: dict[str, list] = {}
        constant = []  # runs at one known strength, for the size intervals
        for (label, cfg), rec in zip(runs, frames, strict=True):
            rec = record_frame(rec, bank_outputs(bank))
            faulty.setdefault(label, []).append((rec, cfg.faults[0].onset_s))
            if cfg.faults[0].ramp_s == 0:
                constant.append((label, rec, cfg.faults[0].strength))
    training = training_records(bank)
    summary = _calibrate_with(
        bank, free, faulty, settings, training,
        strength_runs=constant if data is None else None,
        # a noise-free simulation holds a blocked rod's X exactly: no signal is frozen there
        frozen_signals=noise if data is None else True,
    )  # fmt: skip
    bank.calibration["settings"] = {
        "kappa": settings.kappa,
        "source": str(data) if data is not None else "simulator",
        "run_duration_s": settings.run_duration_s,
        "onset_s": settings.onset_s,
        "modes": settings.modes,
        "strengths": list(settings.strengths),
        "incipient_ramp_s": settings.incipient_ramp_s,
        "random_state": settings.random_state,
        "envelope_training_records": len(training),
    }
    return summary


def _calibrate_with(bank, free, faulty, settings, training, strength_runs, frozen_signals):
    """``nnfdi.fdi.calibrate`` with the settings' kappa, counts and single stage; the
    envelope over the NNFM(0) training records and the fault-free ones."""
    from nnfdi.fdi import calibrate

    columns = record_columns(bank_outputs(bank))
    return calibrate(
        bank,
        free,
        faulty,
        kappa=settings.kappa,
        min_count=settings.min_count,
        confirmation=settings.confirmation,
        write=True,
        window=settings.single_stage_window_s,
        single_stage_margin=settings.single_stage_margin,
        strength_runs=strength_runs,
        frozen_signals=frozen_signals,
        envelope_records=[r[columns] for r in training] + list(free),
    )


def training_records(bank) -> list:
    """The records NNFM(0) of a bank was trained on, as far as they can be had again.

    Simulated records are simulated again from the bank's settings (the same seeds give
    the same records); records read from a folder are read again when the folder is
    still there, cut at the holdout of a plant bank. A ComposedBank gives its plant
    bank's. Returns an empty list when they cannot be had (unknown settings, a folder
    gone).
    """
    from nnfdi.nn import ComposedBank

    if isinstance(bank, ComposedBank):
        bank = bank.plant_bank
    data = (getattr(bank, "settings", None) or {}).get("data") or {}
    outputs = bank_outputs(bank)
    source = data.get("source")
    if source == "simulator":
        names = set(RecordSettings.__dataclass_fields__)
        try:
            settings = RecordSettings(**{k: v for k, v in data.items() if k in names})
            return fault_records(0, settings)
        except (TypeError, ValueError):
            return []
    if source is None or not Path(source).exists():
        return []
    try:
        mapping = None
        if data.get("mapping") is not None:
            import tempfile

            from nnfdi.plant_records import PlantMapping

            with tempfile.TemporaryDirectory() as folder:
                toml = Path(folder) / "mapping.toml"
                toml.write_text(data["mapping"], encoding="utf-8")
                mapping = PlantMapping.from_toml(toml)
        table = read_records(source, outputs, mapping=mapping)
    except (OSError, ValueError):
        return []
    records = _records_from_table(0, table, outputs=outputs)
    holdout = float(data.get("holdout") or 0.0)
    if not holdout:
        return records
    from nnfdi.plant_bank import split_holdout

    return [split_holdout(r, holdout)[0] for r in records]


def _check_start(start_s):
    start = float(start_s)
    if not math.isfinite(start):
        raise ValueError(f"start time must be finite, got {start_s!r}")
    return start


def diagnose_record(bank, record: pd.DataFrame, window: float | None = DEFAULT_WINDOW_S,
                    scheme: str = DEFAULT_SCHEME, start_s: float | None = DEFAULT_START_S,
                    **options):  # fmt: skip
    """Run the decision block over a record (see :class:`nnfdi.fdi.Diagnoser`).

    ``window`` is T in s (None or inf: everything since tau). ``start_s``
    leaves out the samples before that time (None keeps all); records of
    the simulator need 20 s for their start-up transient (what
    ``RecordSettings.discard_s`` drops from training records). Returns the
    :class:`nnfdi.fdi.DiagnosisResult`.
    """
    from nnfdi.fdi import Diagnoser

    if window is not None and math.isinf(window):
        window = None
    if start_s is not None and "t" in record.columns:
        start = _check_start(start_s)
        record = record[record["t"].to_numpy(dtype=np.float64) >= start]
        if record.empty:
            raise ValueError(f"the record has no sample at or after t = {start:g} s")
    return Diagnoser(bank, window=window, scheme=scheme, **options).run(record)


def _decision_key(d) -> tuple:
    # before detection the single stage's leaning is not a decision; a size estimate
    # is worth a new line when it moves by a step of the reporting resolution
    strength = getattr(d, "strength", math.nan)
    size = round(strength * 10) if strength == strength else None
    return (d.detected, d.group, d.isolated, d.most_probable if d.detected else None, size)


def describe_decision(d, with_time: bool = True) -> str:
    """One line for a monitor decision (:class:`nnfdi.fdi.SampleDecision`).

    ``with_time``: begin with the sample's time, ``t=... s: ``.
    """
    head = f"t={d.t:g} s: " if with_time else ""
    if not d.detected:
        text = f"{head}no fault detected"
        if d.most_probable != "fault-free":
            text += f" (single stage leans to {d.most_probable})"
        return text
    parts = [f"{head}fault detected at {d.detection_time:g} s"]
    if d.group:
        parts.append(f"group {d.group} {{{', '.join(d.candidates)}}}")
    if d.isolated:
        parts.append(f"isolated by thresholds: {d.isolated}")
    probs = dict(zip(d.candidates, d.candidate_probabilities, strict=False))
    p = probs.get(d.most_probable)
    text = f"most probable {d.most_probable}"
    if p is not None and p == p:
        text += f" (P={p:.3f}, CF={d.confidence:.3f})"
        close = [f"{c} (P={q:.3f})" for c, q in probs.items() if c != d.most_probable
                 and q == q and q >= 0.5 * p]  # fmt: skip
        if close:
            text += f", cannot be told from {', '.join(close)}"
    strength = getattr(d, "strength", math.nan)
    if strength == strength:
        text += f", strength {strength:.2f} [{d.strength_low:.2f}, {d.strength_high:.2f}]"
        if d.growth_per_hour == d.growth_per_hour:
            text += f", growing {d.growth_per_hour:+.3f}/h"
    parts.append(text)
    return "; ".join(parts)


@dataclass
class MonitorSummary:
    """What a :func:`monitor_stream` run has done so far, updated after every line.

    Attributes
    ----------
    lines : int
        Lines read, the header included.
    samples : int
        Samples given to the decision engine (those before ``start_s`` are read,
        not diagnosed, and not counted).
    skipped : int
        Lines that are no sample: not parsable, refused by the engine, or an
        incomplete last line (blank lines are not counted).
    changes : int
        Decision lines yielded.
    alarms : int
        Alarms raised (ISA-18.2 ``raised`` events of the alarm layer, the
        detection alarm included).
    last_t : float or None
        Time of the last sample diagnosed [s].
    decision : str or None
        The last decision (:func:`describe_decision` without the time).
    replayed : int
        Samples at or before the time of a resumed state, skipped.
    events : int
        Alarm events (raised, returned, cleared, data-quality suspensions, ...).
    """

    lines: int = 0
    samples: int = 0
    skipped: int = 0
    changes: int = 0
    alarms: int = 0
    last_t: float | None = None
    decision: str | None = None
    replayed: int = 0
    events: int = 0

    def describe(self, ending: str = "end of input") -> str:
        """One line: ``monitor: <ending> after line N: ...; final decision: ...``."""
        upto = "" if self.last_t is None else f" up to t = {self.last_t:g} s"

        def count(n: int, word: str) -> str:
            return f"{n} {word}{'' if n == 1 else 's'}"

        replayed = f", {count(self.replayed, 'sample')} already done" if self.replayed else ""
        return (
            f"monitor: {ending} after line {self.lines}: "
            f"{count(self.samples, 'sample')} diagnosed{upto}{replayed}, "
            f"{count(self.skipped, 'line')} skipped, {count(self.changes, 'decision change')}, "
            f"{count(self.alarms, 'alarm')} raised; "
            f"final decision: {self.decision or 'none (no sample)'}"
        )


def monitor_stream(bank, lines: Iterable[str], window: float | None = DEFAULT_WINDOW_S,
                   scheme: str = DEFAULT_SCHEME, start_s: float | None = DEFAULT_START_S, *,
                   on_problem: Callable[[str], None] | None = None,
                   summary: MonitorSummary | None = None, valve: str = "valve",
                   events: str | Path | None = None, state: str | Path | None = None,
                   checkpoint_every: int | None = None, alarm_settings=None,
                   **options):  # fmt: skip
    """Diagnose CSV lines as they arrive; yield a line whenever the decision or an alarm changes.

    Parameters
    ----------
    bank : ModelBank
        Calibrated bank.
    lines : iterable of str
        CSV text: a header naming at least ``t, CV, P1, P2, T1`` and the bank's
        outputs (a UTF-8 byte-order mark before it is dropped), then one sample per
        line (1 s sampling; empty fields are missing values). Lines read from a
        file or a pipe keep their line ends: a last line without one is
        incomplete (a file still being written) and ignored.
    window, scheme, **options
        As in :class:`nnfdi.fdi.Diagnoser`.
    start_s : float or None
        Samples before this time are read but not diagnosed (None: all).
    on_problem : callable, optional
        Called with a one-line message ("line N: ...; expected ...") for every
        line that is no sample: wrong number of fields, a value that is not a
        number, a time that is not a finite number, does not increase or is off
        the grid of the sampling period, a sample the decision engine refuses,
        an incomplete last line. The line is skipped and the run goes on; its time
        is an absent sample for the decision engine (a gap, filled with missing
        samples, never an alarm of its own). Default: a
        :class:`nnfdi._io.LineWarning` (:class:`~nnfdi._io.IncompleteLineWarning`
        for the last line).
    summary : MonitorSummary, optional
        Filled in as the lines go (also when the caller stops early, e.g. on
        Ctrl-C): samples, skipped lines, decision changes, alarms, last decision.
    valve : str, default "valve"
        Name of the valve in the alarm events.
    events : path, optional
        SQLite event store of the alarms (:class:`nnfdi.service.EventStore`).
    state : path, optional
        State file: resumed from when it exists (the samples at or before its
        time are skipped, so the same input can be given again after a crash),
        written every ``checkpoint_every`` samples and at the end
        (:class:`nnfdi.service.MonitoringSession`).
    checkpoint_every : int, optional
        Samples between checkpoints of ``state`` (default
        ``nnfdi.service.DEFAULT_CHECKPOINT_EVERY``).
    alarm_settings : AlarmSettings or dict, optional
        Delays, hysteresis and chattering rule of the alarms.

    Yields
    ------
    str
        A description of the decision (see :func:`describe_decision`) at the
        first sample and whenever detection, group, threshold isolation or the
        most probable fault changes; and ``t=... s: alarm: <message>`` for each
        alarm event (ISA-18.2 state changes, data-quality suspensions).

    Raises
    ------
    nnfdi._io.CsvInputError
        The input holds no header, or the header lacks a column the bank needs.
    """
    from nnfdi.fdi import Diagnoser
    from nnfdi.service import DEFAULT_CHECKPOINT_EVERY, MonitoringSession

    if window is not None and math.isinf(window):
        window = None
    start = -math.inf if start_s is None else _check_start(start_s)
    diagnoser = Diagnoser(bank, window=window, scheme=scheme, **options)
    session = MonitoringSession(
        diagnoser, valve, alarm_settings, events=events, state=state,
        checkpoint_every=checkpoint_every or DEFAULT_CHECKPOINT_EVERY,
    )  # fmt: skip
    try:
        yield from _monitor_lines(session, bank, lines, start, on_problem, summary)
    finally:
        session.close()


def _monitor_lines(session, bank, lines, start, on_problem, summary):
    """The loop of :func:`monitor_stream` over an open session."""
    import warnings

    from nnfdi._io import CsvLineReader, IncompleteLineWarning, LineWarning
    from nnfdi.fdi import RecordError, read_calibration

    summary = MonitorSummary() if summary is None else summary
    columns = record_columns(bank_outputs(bank))
    reader = CsvLineReader(columns, dt=float(read_calibration(bank, require=False)[2]))

    def problem(message: str, last: bool = False) -> None:
        summary.skipped += 1
        if on_problem is not None:
            on_problem(message)
        else:
            warnings.warn(message, IncompleteLineWarning if last else LineWarning, stacklevel=3)

    iterator = iter(lines)
    reader.header(iterator)
    number = summary.lines = reader.header_line
    last = None
    for line in iterator:
        number += 1
        summary.lines = number
        previous_t = reader.last_t
        values, why = reader.parse(line, number)
        if values is None:
            if why is not None:
                problem(why, last=not line.endswith(("\n", "\r")))
            continue
        if values[0] < start:  # columns begin with t
            continue
        try:
            decisions, events = session.update(dict(zip(columns, values, strict=True)))
        except RecordError as exc:
            reader.last_t = previous_t
            problem(f"line {number}: {exc}")
            continue
        if not decisions:  # done before the state was saved
            summary.replayed += 1
            continue
        decision = decisions[-1]
        summary.samples += 1
        summary.last_t = decision.t
        summary.decision = describe_decision(decision, with_time=False)
        key = _decision_key(decision)
        if key != last:
            last = key
            summary.changes += 1
            yield describe_decision(decision)
        for event in events:
            summary.events += 1
            summary.alarms += event.kind == "raised"
            yield f"t={event.t:g} s: alarm: {event.message}"


# --------------------------------------------------------------------------- the main chain
#: ``nnfdi.train``: the bank's training (``nnfdi train``), returning a bank to calibrate.
train = train_damadics_bank


def calibrate(bank, settings: CalibrationSettings | None = None, data: str | Path | None = None,
              jobs: int | None = None, mapping=None, scheduler=None,
              records: str | Path | None = None):  # fmt: skip
    """A calibrated copy of a bank: thresholds, signatures and tolerances (``nnfdi calibrate``).

    Parameters
    ----------
    bank : ModelBank or ComposedBank
        A trained bank; it is not changed.
    settings : CalibrationSettings, optional
        The simulated calibration records (ignored with ``data``).
    data : path, optional
        A folder of records to calibrate on instead of simulating (needed by a
        ComposedBank, whose fault-free plant records are enough:
        :func:`calibrate_plant_bank`).
    jobs : int, optional
        Simulation threads (default all cores).
    mapping : path or PlantMapping, optional
        The files of ``data`` are the plant's own (see :func:`read_records`).
    scheduler : None, "local", address or distributed.Client, optional
        Where the calibration runs are simulated (:func:`calibrate_damadics_bank`).
    records : folder or fsspec URL, optional
        Where those runs' tasks write their records (:func:`calibrate_damadics_bank`).

    Returns
    -------
    ModelBank
        The calibrated copy; ``bank.calibration["fdi"]`` holds what was learnt
        (:func:`nnfdi.fdi.read_calibration` reads it back). Use
        :func:`calibrate_damadics_bank` to calibrate in place and get the
        summary.
    """
    import copy

    from nnfdi.nn import ComposedBank, ModelBank

    if not isinstance(bank, ModelBank | ComposedBank):
        raise TypeError(f"calibrate needs a ModelBank or ComposedBank, got {type(bank).__name__}")
    calibrated = copy.deepcopy(bank)
    calibrate_damadics_bank(calibrated, settings, data=data, jobs=jobs, mapping=mapping,
                            scheduler=scheduler, records=records)  # fmt: skip
    return calibrated


def diagnose(bank, data, window: float | None = DEFAULT_WINDOW_S, scheme: str = DEFAULT_SCHEME,
             start_s: float | None = DEFAULT_START_S, **options):  # fmt: skip
    """Detect and isolate faults in a record (``nnfdi diagnose``).

    Parameters
    ----------
    bank : ModelBank
        A calibrated bank.
    data : DataFrame or path
        The record, or a ``.csv`` / ``.parquet`` file of it (columns ``t, CV,
        P1, P2, T1`` and the bank's outputs, 1 s samples).
    window, scheme, start_s, **options
        As in :func:`diagnose_record`.

    Returns
    -------
    DiagnosisResult
        ``.diagnosis`` the decision at the end, ``.table`` the per-sample table.
    """
    from nnfdi.damadics.inputs import read_table

    record = data if isinstance(data, pd.DataFrame) else read_table(data)
    return diagnose_record(bank, record, window=window, scheme=scheme, start_s=start_s, **options)


def monitor(bank, window: float | None = DEFAULT_WINDOW_S, scheme: str = DEFAULT_SCHEME,
            **options):  # fmt: skip
    """A streaming decision block over a bank (``nnfdi monitor``).

    Parameters
    ----------
    bank : ModelBank
        A calibrated bank.
    window, scheme, **options
        As in :class:`nnfdi.fdi.Diagnoser`.

    Returns
    -------
    Monitor
        ``update(sample)`` takes one sample (a mapping with ``t, CV, P1, P2,
        T1`` and the bank's outputs) and returns its ``SampleDecision``; the
        same decisions as :func:`diagnose` over the same samples.
    """
    from nnfdi.fdi import Diagnoser

    if window is not None and math.isinf(window):
        window = None
    return Diagnoser(bank, window=window, scheme=scheme, **options).monitor()


def __getattr__(name):
    # the plant-data functions live in nnfdi.plant_bank (which imports this module); they are
    # also reachable from here, loaded on first use
    from nnfdi import plant_bank

    if name in getattr(plant_bank, "__all__", ()):
        return getattr(plant_bank, name)
    raise AttributeError(f"module 'nnfdi.workflows' has no attribute {name!r}")
