"""Models of a plant from its own fault-free history, with the simulator's fault effects.

The plant's NNFM(0) is trained on the first part of its fault-free records and the
faulty models are composed with a simulator bank's fault effects
(:class:`nnfdi.nn.ComposedBank`); calibration takes the thresholds from the same
fault-free records, checks the false alarms on their held-out end, and learns the
signatures from synthetic faulty records (the fault-free records shifted by the
simulated effects). ``nnfdi train --data FOLDER --fault-effects SIMBANK`` and
``nnfdi calibrate --data FOLDER`` on such a bank come here through
:func:`nnfdi.workflows.train_damadics_bank` and
:func:`nnfdi.workflows.calibrate_damadics_bank`; the names are also reachable as
``nnfdi.workflows.<name>``. See docs/plant-data-models.md.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from nnfdi.damadics.records import record_columns
from nnfdi.defaults import DEFAULT_WINDOW_S, PLANT_HOLDOUT, SYNTHETIC_STRENGTHS
from nnfdi.fdi.base import bank_outputs
from nnfdi.schema import OUTPUT_COLUMNS
from nnfdi.workflows import (
    CalibrationSettings,
    ModelSettings,
    diagnose_record,
    parse_faults,
    read_records,
    training_records,
)
from nnfdi.workflows._calibration import _calibrate_with, calibration_threads
from nnfdi.workflows._training import _bank_arguments, _records_from_table

__all__ = [
    "calibrate_plant_bank",
    "composition_summary",
    "describe_held_out",
    "describe_held_out_check",
    "held_out_check",
    "held_out_residuals",
    "split_holdout",
    "synthetic_fault_runs",
    "train_plant_bank",
]


# --------------------------------------------------------------------------- plant data
def _check_holdout(holdout) -> float:
    h = float(holdout)
    if not 0.0 <= h < 1.0:
        raise ValueError(f"holdout must be in [0, 1), got {holdout!r}")
    return h


def _holdout_cut(n: int, holdout: float) -> int:
    """Number of samples of a record of ``n`` that come before its held-out part."""
    return n - int(round(n * holdout))


def split_holdout(record: pd.DataFrame, holdout: float = PLANT_HOLDOUT):
    """The first part of a record and its held-out last part (``holdout`` of its samples).

    Returns
    -------
    (DataFrame, DataFrame)
        Both re-indexed from 0; the second is empty for ``holdout = 0``.
    """
    cut = _holdout_cut(len(record), _check_holdout(holdout))
    return record.iloc[:cut].reset_index(drop=True), record.iloc[cut:].reset_index(drop=True)


def _free_records(table: dict, outputs=OUTPUT_COLUMNS) -> list:
    """The fault-free records of a :func:`read_records` table, with their columns only."""
    out = []
    for record, _ in table.get(0, []):
        frame = record[record_columns(outputs)].reset_index(drop=True)
        frame.attrs["source"] = record.attrs.get("source")
        out.append(frame)
    return out


def _plant_records(fault_number: int, table: dict, holdout: float, graded: bool,
                   outputs=OUTPUT_COLUMNS) -> list:  # fmt: skip
    """``records_for`` of a plant bank: the first part of each fault-free record for
    NNFM(0); the faulty part of each faulty record, whole, for NNFM(i)."""
    records = _records_from_table(fault_number, table, graded and fault_number != 0, outputs)
    if fault_number:
        return records
    return [split_holdout(r, holdout)[0] for r in records]


_plant_records.reads_own_entry = True  # a model's task carries table[its fault] only


def _residual_stats(blocks: list) -> dict:
    r = np.concatenate(blocks) if blocks else np.zeros((0, 0))
    r = r[np.isfinite(r).all(axis=1)] if r.size else r
    if len(r) < 2:
        nan = [math.nan] * (r.shape[1] if r.ndim == 2 else 0)
        return {"samples": int(len(r)), "mean": nan, "std": nan, "rms": nan}
    return {
        "samples": int(len(r)),
        "mean": [float(v) for v in r.mean(axis=0)],
        "std": [float(v) for v in r.std(axis=0, ddof=1)],
        "rms": [float(v) for v in np.sqrt(np.mean(r**2, axis=0))],
    }


def _ratio(a: list, b: list) -> list:
    return [float(x / y) if y and math.isfinite(x) and math.isfinite(y) else math.nan
            for x, y in zip(a, b, strict=True)]  # fmt: skip


def held_out_residuals(bank, records: list, holdout: float = PLANT_HOLDOUT,
                       fault_number: int = 0) -> dict:  # fmt: skip
    """Residual figures of one model on the first part of records and on their held-out end.

    Each record's residuals are computed over the whole record (the held-out part keeps
    the regressors of the samples before it) and split at :func:`split_holdout`'s cut.

    Parameters
    ----------
    bank : ModelBank or ComposedBank
    records : list of DataFrame
        Fault-free records (the model's training records before their cut).
    holdout : float
        Share of each record at its end.
    fault_number : int
        The model (NNFM(0) by default).

    Returns
    -------
    dict
        JSON-able: ``holdout``, ``outputs``, ``training`` and ``held_out`` (each
        ``samples``, ``mean``, ``std``, ``rms`` per output, normalised units),
        ``std_ratio`` and ``rms_ratio`` (held out over training), and
        ``records`` (the held-out figures of each record).
    """
    holdout = _check_holdout(holdout)
    outputs = list(bank_outputs(bank))
    j = bank.index_of(fault_number)
    first, last, rows = [], [], []
    for record in records:
        r = np.asarray(bank.residuals(record)[:, j, :], dtype=np.float64)
        cut = _holdout_cut(len(r), holdout)
        first.append(r[:cut])
        last.append(r[cut:])
        own = _residual_stats([r[cut:]])
        rows.append({"source": str(record.attrs.get("source", f"record {len(rows)}")),
                     "samples": own["samples"], "std": own["std"], "rms": own["rms"]})  # fmt: skip
    training, held = _residual_stats(first), _residual_stats(last)
    return {
        "model": f"NNFM({fault_number})",
        "holdout": holdout,
        "outputs": outputs,
        "training": training,
        "held_out": held,
        "std_ratio": _ratio(held["std"], training["std"]),
        "rms_ratio": _ratio(held["rms"], training["rms"]),
        "records": rows,
    }


def describe_held_out(figures: dict) -> str:
    """One line of :func:`held_out_residuals`' figures."""
    held, n = figures["held_out"], len(figures["records"])
    parts = []
    for k, name in enumerate(figures["outputs"]):
        parts.append(
            f"r{name} std {held['std'][k]:.3g} ({figures['std_ratio'][k]:.2f} x training), "
            f"RMS {held['rms'][k]:.3g} ({figures['rms_ratio'][k]:.2f} x)"
        )
    return (
        f"{figures['model']} on the held-out last {figures['holdout']:.0%} of "
        f"{n} record{'s' if n != 1 else ''} ({held['samples']} samples): " + "; ".join(parts)
    )


def _load_effect_bank(fault_effects):
    from nnfdi.nn import ComposedBank, ModelBank

    if isinstance(fault_effects, ModelBank):
        return fault_effects
    if isinstance(fault_effects, ComposedBank) or ComposedBank.is_composed(fault_effects):
        raise ValueError(
            f"{fault_effects}: a composed plant bank; the fault effects come from a bank "
            "trained on the simulator (nnfdi train)"
        )
    return ModelBank.load(fault_effects)


def train_plant_bank(
    data: str | Path,
    fault_effects,
    faults: str | Iterable[str | int] | None = "all",
    model: ModelSettings | None = None,
    holdout: float = PLANT_HOLDOUT,
    jobs: int = 1,
    random_state: int = 0,
    progress: Callable[[int, int, str], None] | None = None,
    mapping=None,
    reference: str = "zero-strength",
    scheduler=None,
    cache=None,
):
    """A plant's bank: NNFM(0) from its fault-free history, faulty models composed.

    NNFM(0) is trained (``model``, the project's defaults) on the first part of each
    fault-free record of ``data``; the last ``holdout`` of each is held out, and the
    residual figures there (:func:`held_out_residuals`) go into the settings of both
    banks. Faults with faulty records in ``data`` (an ``fN`` column) get their
    NNFM(i) trained on them, as :func:`train_damadics_bank` does; every other fault
    takes the simulator's fault effect on the plant's NNFM(0)
    (:class:`~nnfdi.nn.ComposedBank`): ``r_i = r_0,plant + (r_i,sim - r_0,sim)``.

    Parameters
    ----------
    data : path
        The plant's records (see :func:`read_records`).
    fault_effects : ModelBank or path
        A bank trained on the simulator (``nnfdi train``).
    faults : "all", "f1,f3,..." or list
        Faulty models: ``"all"`` takes every fault of ``data`` and of
        ``fault_effects``; a list needs each fault in one of them.
    model : ModelSettings, optional
        Structure and training of the plant's models.
    holdout : float
        Share of each fault-free record held out, in [0, 1).
    jobs, random_state, progress
        As in :func:`train_damadics_bank`.
    mapping : path or PlantMapping, optional
        See :func:`read_records`.
    reference : {"zero-strength", "fault-free"}
        What the simulator's fault effects are taken against
        (:class:`~nnfdi.nn.ComposedBank`).
    scheduler : None, "local", address or distributed.Client, optional
        Train the plant's models as tasks of :func:`nnfdi.campaign.run_tasks`
        (``nnfdi.nn.train_bank``'s ``scheduler``): each task carries the
        records of its own model only. None: the process pool of ``jobs``
        processes. The bank is the same on every path.
    cache : path or fsspec URL, optional
        Keep each finished model there: a rerun trains only the missing ones.

    Returns
    -------
    ComposedBank
    """
    from nnfdi.nn import train_bank

    arguments, finish = _plant_plan(data, fault_effects, faults, model, holdout, random_state,
                                    mapping, reference)  # fmt: skip
    plant = train_bank(**arguments, jobs=jobs, progress=progress, scheduler=scheduler,
                       cache=cache)  # fmt: skip
    return finish(plant)


def _plant_plan(data, fault_effects, faults, model, holdout, random_state, mapping, reference):
    """The plant bank's ``nnfdi.nn.train_bank`` settings, and what makes the ComposedBank of it.

    Returns
    -------
    (dict, callable)
        The settings, and ``finish(plant_bank) -> ComposedBank`` (run where
        the bank is assembled, never a task).
    """
    model = model or ModelSettings()
    holdout = _check_holdout(holdout)
    effects = _load_effect_bank(fault_effects)
    table = read_records(data, model.outputs, mapping=mapping)
    if 0 not in table:
        raise ValueError(f"{data}: no fault-free record to train the plant's NNFM(0) on")
    offered = [f for f in effects.fault_numbers if f]
    everything = faults is None or (isinstance(faults, str) and faults.strip().lower() == "all")
    if everything:
        own = sorted(f for f in table if f)
        composed = [f for f in offered if f not in own]
    else:
        wanted = parse_faults(faults)
        own = [f for f in wanted if f in table]
        composed = [f for f in wanted if f not in table]
        absent = [f"f{f}" for f in composed if f not in offered]
        if absent:
            raise ValueError(
                f"no model of {', '.join(absent)}: {data} has no faulty record of it and the "
                f"fault-effect bank ({fault_effects}) no model"
            )
    graded = model.fault_models == "strength"
    records_for = functools.partial(_plant_records, table=table, holdout=holdout, graded=graded,
                                    outputs=model.outputs)  # fmt: skip
    data_settings = {"source": str(data), "holdout": holdout}
    if mapping is not None:
        from nnfdi.plant_records import PlantMapping

        if not isinstance(mapping, PlantMapping):
            mapping = PlantMapping.from_toml(mapping)
        data_settings["mapping"] = mapping.to_toml()  # the bank knows how its data were read
    numbers = [0, *own]
    used = {} if graded else {f: None for f in own}
    arguments = _bank_arguments(records_for, numbers, model, used, data_settings, random_state)
    finish = functools.partial(_compose, free=_free_records(table, model.outputs),
                               holdout=holdout, effects=effects, data=data, own=own,
                               composed=composed, fault_effects=fault_effects,
                               reference=reference)  # fmt: skip
    return arguments, finish


def _compose(plant, free, holdout, effects, data, own, composed, fault_effects, reference):
    """The ComposedBank of a trained plant bank, with its held-out residual figures."""
    from nnfdi.nn import ComposedBank

    figures = held_out_residuals(plant, free, holdout) if holdout > 0 else None
    plant.settings["held_out_residuals"] = figures
    source = fault_effects if isinstance(fault_effects, str | Path) else "given"
    settings = {
        "kind": "composed",
        "plant": {"source": str(data), "holdout": holdout, "faults": [f"f{f}" for f in own],
                  "held_out_residuals": figures},
        "fault_effects": {"source": str(source), "faults": [f"f{f}" for f in composed],
                          "data": effects.settings.get("data")},
    }  # fmt: skip
    return ComposedBank(plant, effects, faults=composed, settings=settings, reference=reference)


def composition_summary(bank) -> pd.DataFrame:
    """One row per model of a :class:`~nnfdi.nn.ComposedBank`: how it is made.

    Columns ``model``, ``fault``, ``source`` (``plant``: a model of the plant
    bank; ``composed``: the plant's NNFM(0) with the simulator's fault effect),
    ``residual`` (the formula) and ``strength`` (the grid's range for a
    strength-aware model, the training strength of a fixed-strength one).
    """
    grid = bank.strength_grid
    rows = []
    for row, graded in zip(bank.composition(), bank.graded, strict=True):
        number = row["fault_number"]
        if graded:
            strength = f"{grid[0]:g}-{grid[-1]:g}"
        else:
            sub = bank.effect_bank if row["source"] == "composed" else bank.plant_bank
            strength = sub.models[sub.index_of(number)].strength
        rows.append({"model": f"NNFM({number})", "fault": row["fault"], "source": row["source"],
                     "residual": row["formula"], "strength": strength})  # fmt: skip
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- plant calibration
def synthetic_fault_runs(bank, records: list, faults: Iterable[int] | None = None,
                         strengths: Iterable[float] = SYNTHETIC_STRENGTHS,
                         run_duration_s: float = 900.0, onset_s: float = 300.0):  # fmt: skip
    """Synthetic faulty plant records: fault-free records shifted by simulated fault effects.

    From its onset on, each run's outputs are ``y + (est_i,sim(s) - est_0,sim)``, the
    fault effect of the ComposedBank's simulator models at strength ``s`` evaluated on
    the fault-free record (``bank.fault_effects``: on its inputs as the simulator's models
    see them, series-parallel or parallel as the bank, against the bank's ``reference``),
    clipped to [0, 1]. Runs are
    segments of ``run_duration_s`` samples (1 s) of the records (a shorter record is one
    segment) with the fault from ``onset_s`` into the segment (at most a third of it);
    run k takes segment k modulo their number, so the faults and strengths see the
    records' operating points in turn. The effect is computed over the whole record, so
    each segment keeps the regressors of the samples before it.

    Parameters
    ----------
    bank : ComposedBank
    records : list of DataFrame
        Fault-free plant records (columns ``t, CV, P1, P2, T1`` and the outputs).
    faults : iterable of int, optional
        Composed faults (default all of ``bank.composed_faults``).
    strengths : iterable of float
        Constant strengths of each strength-aware fault model; a fixed-strength
        model runs at its own training strength.
    run_duration_s, onset_s : float
        Length of each run and the onset in it [s].

    Returns
    -------
    runs : dict
        Fault label -> list of (record, onset time [s]), for ``nnfdi.fdi.calibrate``.
    constant : list of (str, DataFrame, float)
        The runs of strength-aware models with their strength (``strength_runs``).
    """
    effect = bank.effect_bank
    outputs = list(bank_outputs(bank))
    if faults is None:
        faults = [f for f in bank.composed_faults]
    faults = [int(f) for f in faults]
    levels = [float(s) for s in strengths]
    graded = [f for f in faults if effect.graded[effect.index_of(f)]]
    fixed = [f for f in faults if not effect.graded[effect.index_of(f)]]
    tasks = [(s, graded) for s in levels if graded]  # (strength or None, faults)
    if fixed:
        tasks.append((None, fixed))
    pairs = [(f, s, k) for k, (s, numbers) in enumerate(tasks) for f in numbers]
    pairs.sort(key=lambda p: (p[0], -1.0 if p[1] is None else p[1]))
    segments = []
    for index, record in enumerate(records):
        n = len(record)
        length = max(int(round(run_duration_s)), 1)
        if n <= length:
            segments.append((index, 0, n))
        else:
            segments.extend((index, a * length, length) for a in range(n // length))
    effects_cache: dict = {}
    runs: dict[str, list] = {}
    constant = []
    for k, (f, s, task) in enumerate(pairs):
        index, first, length = segments[k % len(segments)]
        record = records[index]
        if (index, task) not in effects_cache:
            strength, numbers = tasks[task]
            effects_cache[(index, task)] = bank.fault_effects(record, strength, numbers)
        delta = effects_cache[(index, task)][first : first + length, tasks[task][1].index(f)]
        run = record.iloc[first : first + length].reset_index(drop=True).copy()
        t = run["t"].to_numpy(dtype=np.float64)
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        onset = float(t[min(int(round(onset_s / dt)), len(t) // 3)])
        after = t >= onset
        for j, name in enumerate(outputs):
            y = run[name].to_numpy(dtype=np.float64)
            shifted = np.clip(y + delta[:, j], 0.0, 1.0)
            use = after & np.isfinite(shifted)
            run[name] = np.where(use, shifted, y)
        label = f"f{f}"
        strength = effect.models[effect.index_of(f)].strength if s is None else s
        run.attrs["source"] = f"{record.attrs.get('source', index)} + {label} at {strength}"
        runs.setdefault(label, []).append((run, onset))
        if s is not None:
            constant.append((label, run, s))
    return runs, constant


def held_out_check(bank, records: list, holdout: float = PLANT_HOLDOUT,
                   window: float | None = DEFAULT_WINDOW_S) -> dict:  # fmt: skip
    """False alarms of a calibrated bank on the held-out end of fault-free records.

    Thresholds: the samples of the held-out part where some ``|r_k0| > S_k0``
    (residuals computed over the whole record, so the part keeps its regressors).
    Decision: the full decision block (:func:`diagnose_record`, from the part's first
    sample) over the held-out part alone, and what it decided.

    Returns
    -------
    dict
        JSON-able: ``holdout``, ``samples``, ``threshold_alarms``, ``peak``
        (the largest ``|r_k0| / S_k0``), ``decision_detected`` (records with a
        detection), ``decision_samples`` (samples decided as faulty), and per
        record ``records`` (``source``, ``samples``, ``threshold_alarms``,
        ``peak``, ``detected``, ``detection_time``,
        ``detected_samples``, ``most_probable``, ``suspended`` samples by
        data-quality state).
    """
    import warnings

    from nnfdi.fdi import read_calibration

    holdout = _check_holdout(holdout)
    detector = read_calibration(bank)[0]
    limits = np.asarray(detector.thresholds_, dtype=np.float64)
    rows = []
    for record in records:
        cut = _holdout_cut(len(record), holdout)
        r0 = np.asarray(bank.residuals(record)[cut:, 0, :], dtype=np.float64)
        ratio = np.abs(np.nan_to_num(r0)) / limits
        alarms = int((ratio > 1).any(axis=1).sum())
        part = record.iloc[cut:].reset_index(drop=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = diagnose_record(bank, part, window=window, start_s=None)
        table = result.table
        quality = table["quality"].astype(str)
        d = result.diagnosis
        rows.append({
            "source": str(record.attrs.get("source", f"record {len(rows)}")),
            "samples": int(len(part)),
            "threshold_alarms": alarms,
            "peak": float(ratio.max()) if ratio.size else math.nan,
            "detected": bool(d.detected),
            "detection_time": None if d.detection_time is None else float(d.detection_time),
            "detected_samples": int(table["detected"].astype(bool).sum()),
            "most_probable": str(d.most_probable),
            "suspended": {str(k): int(v) for k, v in quality[quality != "ok"]
                          .value_counts().items()},
        })  # fmt: skip
    return {
        "holdout": holdout,
        "samples": sum(r["samples"] for r in rows),
        "threshold_alarms": sum(r["threshold_alarms"] for r in rows),
        "peak": max((r["peak"] for r in rows), default=math.nan),
        "decision_detected": sum(r["detected"] for r in rows),
        "decision_samples": sum(r["detected_samples"] for r in rows),
        "records": rows,
    }


def describe_held_out_check(check: dict) -> str:
    """One line of :func:`held_out_check`'s result."""
    n = len(check["records"])
    head = (
        f"false-alarm check on the held-out last {check['holdout']:.0%} of {n} "
        f"record{'s' if n != 1 else ''} ({check['samples']} samples): thresholds exceeded at "
        f"{check['threshold_alarms']} sample{'s' if check['threshold_alarms'] != 1 else ''} "
        f"(largest |r_0| {check['peak']:.2f} of its threshold)"
    )
    detected = [r for r in check["records"] if r["detected"]]
    if not detected:
        decision = "decision: no fault detected"
    else:
        first = ", ".join(f"{r['source']} at t = {r['detection_time']:g} s ({r['most_probable']})"
                          for r in detected)  # fmt: skip
        decision = (
            f"decision: a fault detected in {len(detected)} of {n} ({first}), "
            f"{check['decision_samples']} samples decided faulty"
        )
    suspended: dict = {}
    for r in check["records"]:
        for k, v in r["suspended"].items():
            suspended[k] = suspended.get(k, 0) + v
    tail = ""
    if suspended:
        tail = "; suspended: " + ", ".join(f"{v} {k}" for k, v in sorted(suspended.items()))
    return f"{head}; {decision}{tail}"


def calibrate_plant_bank(
    bank,
    data: str | Path,
    settings: CalibrationSettings | None = None,
    holdout: float = PLANT_HOLDOUT,
    strengths: Iterable[float] = SYNTHETIC_STRENGTHS,
    mapping=None,
    jobs: int | None = None,
):
    """Calibrate a ComposedBank on a plant's fault-free records.

    Thresholds, frozen limits and the single stage's ratio come from the first part of
    each fault-free record of ``data`` (the last ``holdout`` is held out); the
    signatures and the tolerances the decision learns from faulty runs come from the
    faulty records of ``data`` where it has some (an ``fN`` column) and otherwise from
    :func:`synthetic_fault_runs` over the first parts; the training envelope from the
    NNFM(0) training records (:func:`training_records`) and the first parts. Then
    :func:`held_out_check` counts the alarms of the thresholds and of the decision on
    the held-out parts, stored as ``bank.calibration["held_out_check"]``.

    Parameters
    ----------
    bank : ComposedBank
        Updated in place.
    data : path
        The plant's records (see :func:`read_records`).
    settings : CalibrationSettings, optional
        kappa, ``min_count``, the single stage's window and margin, and
        ``run_duration_s`` / ``onset_s`` of the synthetic runs.
    holdout : float
        Share of each fault-free record held out, in [0, 1).
    strengths : iterable of float
        Strengths of the synthetic runs (:func:`synthetic_fault_runs`).
    mapping : path or PlantMapping, optional
        See :func:`read_records`.
    jobs : int, optional
        Threads of this process that diagnose the records side by side
        (``nnfdi.fdi.calibrate``'s ``n_jobs``; default all cores). The
        calibration is the same.

    Returns
    -------
    CalibrationSummary
    """

    settings = settings or CalibrationSettings()
    holdout = _check_holdout(holdout)
    levels = tuple(float(s) for s in strengths)
    if not levels or not all(0.0 < s <= 1.0 for s in levels):
        raise ValueError(f"synthetic strengths must lie in (0, 1], got {list(levels)}")
    outputs = bank_outputs(bank)
    columns = record_columns(outputs)
    table = read_records(data, outputs, mapping=mapping)
    whole = _free_records(table, outputs)
    if not whole:
        raise ValueError(f"{data}: no fault-free record for the thresholds")
    free = []
    for record in whole:
        part = split_holdout(record, holdout)[0]
        part.attrs["source"] = record.attrs.get("source")
        free.append(part)
    real = {
        f"f{f}": [(r[columns], onset) for r, onset in table[f]]
        for f in bank.fault_numbers
        if f and f in table
    }
    missing = [f for f in bank.composed_faults if f"f{f}" not in real]
    synthetic, constant = synthetic_fault_runs(
        bank, free, missing, levels, settings.run_duration_s, settings.onset_s
    )
    faulty = {lab: real.get(lab) or synthetic[lab] for lab in bank.fault_labels[1:]
              if lab in real or lab in synthetic}  # fmt: skip
    training = training_records(bank)
    summary = _calibrate_with(
        bank, free, faulty, settings, training,
        strength_runs=constant if bank.strength_grid is not None else None, frozen_signals=True,
        n_jobs=calibration_threads(jobs),
    )  # fmt: skip
    bank.calibration["settings"] = {
        "kappa": settings.kappa,
        "source": str(data),
        "holdout": holdout,
        "faulty_runs": {lab: "plant" if lab in real else "synthetic" for lab in faulty},
        "synthetic_strengths": list(levels),
        "run_duration_s": settings.run_duration_s,
        "onset_s": settings.onset_s,
        "envelope_training_records": len(training),
    }
    if holdout > 0:
        bank.calibration["held_out_check"] = held_out_check(
            bank, whole, holdout, window=settings.single_stage_window_s
        )
    return summary
