"""Isolation at every fault size: strength-aware against fixed-strength fault models.

Sections (``--sections``, default all):

- ``train``: trains (or reuses, from ``--out``) two 20-model banks of the
  CLI's former defaults ((6, 3) networks per output, 20 pressure taps, one
  noisy 12000 s DGen record per model): ``strength`` (each
  NNFM(i) takes the fault strength as an input, records at every strength of
  ``STRENGTH_GRID`` and a ramp) and ``fixed`` (the paper's models at 0.75,
  or 1.0); calibrates both; prints the training times.
- ``models``: the two ways of covering a fault's range on the same records:
  one model with the strength as an input, against a family of ordinary
  models, one per strength of the grid (each trained on its strength's
  segment). One-step residual RMS in sensor sigmas on fresh noisy records at
  strengths on and between the grid's points, per fault, and the training
  times.
- ``sweep``: every fault at strengths 0.1 to 1.0 (abrupt from 900 s, 1500 s
  runs, noise on, ``--seeds`` seeds), diagnosed with both banks; the rates of
  right isolation over all pairs, the visible and the separable ones (the
  separability analysis of ``shared/spec/observability-dgen.md`` rerun with
  this simulator), the size error and the interval's coverage; the tables
  and a figure are written to ``--out``.
- ``speed``: one stream through ``Diagnoser.monitor().update`` with the
  strength-aware bank (size estimation included), and ``Diagnoser.run``;
  ``--bank FOLDER`` times a calibrated bank of one's own instead (for
  example the default bank of ``nnfdi train`` and ``nnfdi calibrate``).

``--outputs X,F,Ps`` trains the banks with the chamber-pressure output Ps'
(use another ``--out``); the sweep then also covers f14. ``--fault-models
strength`` trains only the strength-aware bank.

Run::

    python benchmarks/bench_strength.py [--out runs/bench_strength] [--seeds 3]
        [--sections train,models,sweep,speed] [--jobs 2] [--outputs X,F]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from nnfdi.damadics import FaultProfile, simulate
from nnfdi.damadics.faults import FAULTS, STRENGTH_GRID
from nnfdi.damadics.records import RecordSettings, graded_fault_records, record_frame
from nnfdi.evaluation._figures import strength_sweep_figure
from nnfdi.evaluation._strength_sweep import (
    SENSOR_SIGMA,
    separability_table,
    strength_sweep,
    sweep_confusion,
    sweep_summary,
)
from nnfdi.fdi import Diagnoser
from nnfdi.nn import ModelBank, NARXModel, split_records
from nnfdi.workflows import (
    CalibrationSettings,
    ModelSettings,
    calibrate_damadics_bank,
    train_damadics_bank,
)

SECTIONS = ("train", "models", "sweep", "speed")
#: The bank of this benchmark: (6, 3) networks, the CLI's defaults before ``nnfdi.defaults``
#: (kept so that its figures compare with the earlier runs; the defaults are (10, 8)), NNFM(0)
#: trained as the faulty models.
CLI_MODEL = {"hidden_layer_sizes": (6, 3), "pressure_taps": 20, "n_restarts": 1,
             "combine_restarts": "best", "reference_restarts": 1,
             "reference_pressure_taps": 0}  # fmt: skip
CLI_RECORDS = RecordSettings(duration_s=12000.0, excitations=("dgen",), noise=True,
                             reference_records=1)  # fmt: skip


def _banks(out: Path, jobs: int, outputs: str, kinds: list[str]) -> dict:
    banks = {}
    for kind in kinds:
        path = out / kind
        if (path / "bank.json").exists():
            banks[kind] = ModelBank.load(path)
            print(f"{kind}: reusing {path}")
            continue
        t0 = time.perf_counter()
        model = ModelSettings(**CLI_MODEL, fault_models=kind, outputs=outputs)
        bank = train_damadics_bank("all", model, CLI_RECORDS, jobs=jobs)
        t1 = time.perf_counter()
        calibrate_damadics_bank(bank, CalibrationSettings(), jobs=jobs)
        t2 = time.perf_counter()
        bank.save(path)
        banks[kind] = bank
        print(f"{kind}: trained 20 models in {t1 - t0:.0f} s, calibrated in {t2 - t1:.0f} s")
    return banks


def _rms_sigma(model, record):
    e = record[["X", "F"]].to_numpy() - model.predict(record)
    return np.sqrt(np.nanmean(e**2, axis=0)) / SENSOR_SIGMA


def section_models(seeds: int) -> None:
    print("\n== one strength-aware model against a family of models per strength ==")
    params = {**ModelSettings(**CLI_MODEL).narx_params(), "random_state": 0}
    test_levels = (0.15, 0.2, 0.35, 0.5, 0.55, 0.75, 0.8, 0.95)
    rows = []
    t_graded = t_family = 0.0
    for label, info in FAULTS.items():
        records = graded_fault_records(info.number, CLI_RECORDS, STRENGTH_GRID)
        train, val, _ = split_records(records)
        t0 = time.perf_counter()
        graded = NARXModel(**{**params, "strength_input": True}).fit(train, val)
        t1 = time.perf_counter()
        family = {}
        for s in STRENGTH_GRID:
            tr, va, _ = split_records([r for r in records if r.attrs.get("strength") == s])
            family[s] = NARXModel(**params).fit(tr, va)
        t2 = time.perf_counter()
        t_graded += t1 - t0
        t_family += t2 - t1
        for s in test_levels:
            for seed in range(seeds):
                rec = simulate(1500.0, FaultProfile(label, s, onset_s=0.0), "dgen", noise=True,
                               seed=90000 + 100 * info.number + seed)  # fmt: skip
                rec = rec.iloc[20:].reset_index(drop=True)[["t", "CV", "P1", "P2", "T1", "X", "F"]]
                rec["strength"] = s
                nearest = min(STRENGTH_GRID, key=lambda g, s=s: abs(g - s))
                rg = _rms_sigma(graded, rec)
                rf = _rms_sigma(family[nearest], rec)
                rows.append({"fault": label, "strength": s, "seed": seed,
                             "on_grid": any(abs(g - s) < 1e-9 for g in STRENGTH_GRID),
                             "graded_X": rg[0], "graded_F": rg[1],
                             "family_X": rf[0], "family_F": rf[1]})  # fmt: skip
    df = pd.DataFrame(rows)
    df["graded"] = df[["graded_X", "graded_F"]].max(axis=1)
    df["family"] = df[["family_X", "family_F"]].max(axis=1)
    for name, sel in (("on the grid", df["on_grid"]), ("between grid points", ~df["on_grid"])):
        part = df[sel]
        ratio = (part["family"] / part["graded"]).median()
        print(
            f"{name}: larger of X/F one-step RMS, median over runs: strength input "
            f"{part['graded'].median():.2f} sigma, family {part['family'].median():.2f} sigma "
            f"(family / strength input {ratio:.2f}); strength input better in "
            f"{(part['graded'] < part['family']).mean():.0%} of runs"
        )
    per_fault = df.groupby("fault")[["graded", "family"]].median()
    print(per_fault.round(2).to_string())
    print(f"training time, 19 faults on one core: strength input {t_graded:.0f} s, "
          f"family of {len(STRENGTH_GRID)} {t_family:.0f} s")  # fmt: skip


def section_sweep(banks: dict, out: Path, seeds: int, jobs: int) -> None:
    print("\n== strength sweep: isolation and size by strength, noise on ==")
    sep_path = out / "separability.csv"
    if sep_path.exists():
        sep = pd.read_csv(sep_path)
    else:
        sep = separability_table(jobs=jobs)
        sep.to_csv(sep_path, index=False)
    print(f"visible pairs (of {len(sep)} on the 0.05 grid): {int(sep['visible'].sum())}, "
          f"separable by > 2 sigma: {int(sep['separable'].sum())}")  # fmt: skip
    sweeps, summaries = {}, {}
    for kind, bank in banks.items():
        t0 = time.perf_counter()
        df = strength_sweep(bank, seeds=range(seeds), jobs=jobs)
        sweeps[kind] = df
        df.to_parquet(out / f"sweep_{kind}.parquet")
        summaries[kind] = sweep_summary(df, sep)
        print(f"{kind}: {len(df)} runs in {time.perf_counter() - t0:.0f} s")
        print(json.dumps(summaries[kind], indent=1))
        sweep_confusion(df).to_csv(out / f"confusion_{kind}.csv")
    if "strength" in sweeps:
        df = sweeps["strength"]
        by = df.groupby("strength").agg(right=("right", "mean"),
                                        size_error=("size_error", "median"),
                                        coverage=("in_interval", "mean"))  # fmt: skip
        print("strength-aware bank by strength:\n" + by.round(3).to_string())
        byf = df.groupby("fault").agg(right=("right", "mean"), size_error=("size_error", "median"))
        print("by fault:\n" + byf.round(3).to_string())
        strength_sweep_figure(df, out / "strength_sweep.png")
    (out / "sweep_summary.json").write_text(json.dumps(summaries, indent=1))


def section_speed(bank, samples: int, vote_window: float | None = None) -> None:
    print("\n== speed with size estimation (strength-aware bank, one core) ==")
    rec = simulate(float(samples), FaultProfile("f1", 0.4, onset_s=samples / 2), "dgen", seed=7,
                   extended=True)  # fmt: skip
    rec = record_frame(rec.iloc[20:], bank.outputs).reset_index(drop=True)
    print(f"outputs {','.join(bank.outputs)}")
    rows = rec.to_numpy()
    diagnoser = Diagnoser(bank, window=50.0, vote_window=vote_window)
    print("isolation vote over " + ("the window" if vote_window is None else f"{vote_window:g} s"))
    monitor = diagnoser.monitor()
    for row in rows[:200]:
        monitor.update(row)
    rates = []
    for _ in range(3):
        monitor.reset()
        t0 = time.perf_counter()
        for row in rows:
            monitor.update(row)
        rates.append(len(rows) / (time.perf_counter() - t0))
    print(f"one stream, Monitor.update: {statistics.median(rates):,.0f} samples/s "
          f"(median of 3 runs of {len(rows)} samples)")  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        diagnoser.run(rec)
        t0 = time.perf_counter()
        diagnoser.run(rec)
    print(f"Diagnoser.run: {len(rec) / (time.perf_counter() - t0):,.0f} samples/s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/bench_strength")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--sections", default=",".join(SECTIONS))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--samples", type=int, default=20000)
    parser.add_argument("--outputs", default="X,F", help="X,F or X,F,Ps")
    parser.add_argument("--fault-models", default="strength,fixed", help="banks to train")
    parser.add_argument("--bank", help="speed: time this calibrated bank instead")
    parser.add_argument(
        "--vote-window",
        type=float,
        default=None,
        help="speed: the isolation vote [s] (default the window; 0: none)",
    )
    args = parser.parse_args()
    sections = [s for s in args.sections.split(",") if s]
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        parser.error(f"unknown sections {sorted(unknown)}; choose from {SECTIONS}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    own = args.bank is not None and "speed" in sections
    banks = (
        _banks(out, args.jobs, args.outputs, args.fault_models.split(","))
        if {"train", "sweep"} & set(sections) or ("speed" in sections and not own)
        else {}
    )
    if own:
        from nnfdi.nn import load_bank

        banks = {**banks, "strength": load_bank(args.bank)}
    if "models" in sections:
        section_models(args.seeds)
    if "sweep" in sections:
        section_sweep(banks, out, args.seeds, args.jobs)
    if "speed" in sections:
        section_speed(banks["strength"], args.samples, args.vote_window)


if __name__ == "__main__":
    main()
