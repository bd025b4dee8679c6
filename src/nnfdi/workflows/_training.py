"""Training of a DAMADICS bank and what a bank is: records, models, structures, residuals.

Holds ``read_records`` (a folder of records sorted by fault), ``train_damadics_bank`` (and
its alias ``train``) with the ``records_for`` functions its tasks call,
``structure_selection_table`` (the candidate structures of NNFM(0), the paper's Table 3),
``bank_summary`` and ``residual_table``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from nnfdi.damadics.faults import FAULTS, STRENGTH_GRID, FaultProfile, fault_info, fault_number
from nnfdi.damadics.inputs import read_table
from nnfdi.damadics.records import (
    STRENGTH_COLUMN,
    RecordSettings,
    ageing_records,
    fault_records,
    graded_fault_records,
    record_columns,
)
from nnfdi.fdi.base import bank_outputs
from nnfdi.schema import OUTPUT_COLUMNS
from nnfdi.workflows._settings import PLANT_HOLDOUT, ModelSettings, parse_faults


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
        named = ((file.name, read_table(file, record=True)) for file in files)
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


def _reference_records(settings: RecordSettings, ageing: bool) -> list:
    """NNFM(0)'s records: of the plant at many chamber ages for an age-aware NNFM(0)."""
    if ageing:
        return _ageing_records(settings)
    return fault_records(0, settings.for_reference())


def _ageing_records(settings: RecordSettings) -> list:
    """The age-aware NNFM(0)'s records (a top-level function, so it pickles)."""
    return ageing_records(settings.for_ageing())


def _fault_ageing_records(
    fault_number: int, settings: RecordSettings, *, ramp_share: float
) -> list:
    """An age-aware faulty model's records (a top-level function, so it pickles)."""
    return graded_fault_records(fault_number, settings, STRENGTH_GRID, aged=True,
                                ramp_share=ramp_share)  # fmt: skip


def _simulated_records(
    fault_number: int, settings: RecordSettings, strengths: dict, ageing: bool = False
) -> list:
    """``records_for`` that simulates (a top-level function, so it pickles)."""
    if fault_number == 0:
        return _reference_records(settings, ageing)
    return fault_records(fault_number, settings, strength=strengths.get(fault_number))


def _simulated_graded_records(
    fault_number: int,
    settings: RecordSettings,
    ageing: bool = False,
    *,
    ramp_share: float,
) -> list:
    """``records_for`` of strength-aware models: every strength of the grid and a ramp (rising
    within the training block of each record, ``ramp_share``)."""
    if fault_number == 0:
        return _reference_records(settings, ageing)
    return graded_fault_records(fault_number, settings, STRENGTH_GRID, ramp_share=ramp_share)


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


#: ``nnfdi.train``: the bank's training (``nnfdi train``), returning a bank to calibrate.
train = train_damadics_bank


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
        # with a handover NNFM(0) is trained on the young plant, the ageing model on its own
        ageing = bool(model.reference_ageing and model.age_handover == 0)
        if graded:
            records_for = functools.partial(
                _simulated_graded_records, settings=records, ageing=ageing,
                ramp_share=model.fractions[0],
            )  # fmt: skip
        else:
            records_for = functools.partial(
                _simulated_records, settings=records, strengths=strengths, ageing=ageing
            )
        data_settings = {"source": "simulator", **records.to_dict()}
    if graded:
        used = {}
    else:
        used = {f: strengths.get(f, FAULTS[f"f{f}"].training_strength) for f in numbers if f}
    # NNFM(0)'s restarts lower the noise in its residual: on noise-free records they bring
    # nothing (docs/models.md), and a plant's records always have noise
    noisy = data is not None or records.noise
    arguments = _bank_arguments(records_for, numbers, model, used, data_settings, random_state,
                                noisy)  # fmt: skip
    if arguments["reference_ageing"] and model.age_handover > 0:
        arguments["ageing_records"] = functools.partial(_ageing_records, records)
        arguments["age_handover"] = model.age_handover
        if model.fault_ageing and graded:
            arguments["fault_ageing_records"] = functools.partial(
                _fault_ageing_records, settings=records, ramp_share=model.fractions[0]
            )
    return arguments


def _bank_arguments(records_for, numbers, model, used, data_settings, random_state,
                    noisy=True) -> dict:  # fmt: skip
    """``nnfdi.nn.train_bank``'s settings for the structure and training of ``model``.

    With ``noisy`` records, NNFM(0) gets ``model.reference_params()``. A plant's
    records train no age-aware NNFM(0): ``reference_ageing`` is for DABLib's ageing
    chamber, and a plant's own NNFM(0) is trained on its own history.
    """
    graded = model.fault_models == "strength"
    simulated = data_settings.get("source") == "simulator"
    if graded:
        data_settings["strengths"] = list(STRENGTH_GRID)
        if simulated:
            data_settings["ramp_share"] = float(model.fractions[0])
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
        overrides={0: model.reference_params() if noisy else {}},
        strength_input=graded,
        strength_grid=STRENGTH_GRID if graded else None,
        strength_split=model.strength_split,
        reference_ageing=bool(model.reference_ageing and simulated),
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
    from nnfdi.nn import NARXModel
    from nnfdi.nn._selection import choose_structure

    fitted = {tuple(r["hidden_layer_sizes"]): NARXModel.from_dict(m)
              for r, m in zip(rows, models, strict=True)}  # fmt: skip
    return choose_structure(pd.DataFrame(rows), fitted, tol)


def bank_summary(bank) -> pd.DataFrame:
    """One row per model: fault, strength (the training strength of a
    fixed-strength model; ``"0.1-1"``, the range of the bank's strength grid,
    for a strength-aware one; ``"age-aware"`` for an age-aware NNFM(0)), its outputs,
    structure of each network (and
    whether the flow network takes X(t)), pressure taps, restarts and how
    they are combined (``"mean"``: the networks are that many of this
    structure, averaged), the strengths where a split model changes piece
    (``strength_breaks``, ``"0.5"``; empty for one piece), epochs, stop reason,
    MSEs. A ComposedBank gives :func:`composition_summary` (its sub-banks have
    their own)."""
    from nnfdi.nn import ComposedBank

    if isinstance(bank, ComposedBank):
        from nnfdi.plant_bank import composition_summary

        return composition_summary(bank)
    rows = []
    grid = getattr(bank, "strength_grid", None)
    entries = []
    for m in bank.models:
        narx, strength, data = m.model, m.strength, m.data_settings
        if getattr(narx, "strength_input", False) and grid is not None:
            strength = f"{grid[0]:g}-{grid[-1]:g}"
        if m.fault_number == 0 and getattr(bank, "ageing_model", None) is not None:
            if bank.age_handover == 0:
                narx = bank.ageing_model  # what was trained, the chamber age its last input
                strength = "age-aware"
            else:
                entries.append((m, narx, strength, data))
                narx, strength = bank.ageing_model, f"age-aware, from age {bank.age_handover:g}"
                data = bank.settings.get("ageing_model") or {}
        entries.append((m, narx, strength, data))
        twin = getattr(bank, "fault_ageing_models", {}).get(m.fault_number)
        if twin is not None:
            data = (bank.settings.get("fault_ageing_models") or {}).get(str(m.fault_number))
            entries.append((m, twin, f"{strength}, age-aware from age {bank.age_handover:g}",
                            data or {}))  # fmt: skip
    for m, narx, strength, data in entries:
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
                "strength_breaks": ",".join(f"{b:g}" for b in narx.strength_breaks_),
                "epochs": max(narx.n_epochs_),
                "stop_reason": ",".join(narx.stop_reasons_),
                "train_mse": data.get("train_mse"),
                "val_mse": data.get("val_mse"),
                "test_mse": data.get("test_mse"),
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
