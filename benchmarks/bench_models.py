"""Quality and training time of the models of behaviour (the defaults of nnfdi.workflows).

Prints:
- the error of the pressure predictors (20, 60, 100 taps) against the
  noise-free pressures on the test block, in sensor sigmas;
- NNFM(0) one-step (series-parallel) residual RMS of X and F on noise-free
  held-out data, and the residual std on noisy held-out data against the
  sensor noise sigma. Held out means the test block of NNFM(0)'s own records
  (the last 15 %, never used for training or early stopping): the DGen
  sinusoids are deterministic, so a noise-free DGen run over the training
  block's time range would repeat training samples exactly;
- for the default model (flow network taking X(t), pressure predictors of
  60 taps, the mean of 5 restarts per output) with three seeds and their
  median; on noisy records only, the same with one network per output, with
  the best of the 5 restarts instead of their mean, and with 20 pressure
  taps; without pressure predictors; and with the flow network taking X(t-1)
  only;
- the seed-0 default model on the test blocks of records with other noise
  seeds (the same DGen inputs, new transducer and CV noise);
- the same default model later in a DGen run, beyond the records' 12000 s:
  the plant drifts slowly (the mean of X - CV rises by about 2 sigma over
  30000 s), and the residuals grow with it;
- the noise budget of the noisy residual: its std when groups of regressors
  are replaced by their noise-free twin (the same record simulated without
  noise; CV noise moves the actuator, so the twin is close, not identical);
- series-parallel against parallel residuals: mean |r| after the onset of
  big abrupt faults over the fault-free residual std (higher separates better),
  and the fault-free residual std of each mode;
- training time of one model;
- the default model trained on two noisy DGen records with different noise
  seeds (``excitations=("dgen", "dgen")``, twice the data over the same
  time span): the test blocks of its records and of the other-noise-seed
  records;
- the pressure predictors on multisine and random-step records: the test
  blocks of the training records and records with other seeds.

Run: ``python benchmarks/bench_models.py``.
"""

from __future__ import annotations

import time

import numpy as np

from nnfdi.damadics import profile_for_mode, simulate
from nnfdi.damadics.records import RecordSettings, fault_records
from nnfdi.nn import (
    NARXModel,
    fit_pressure_predictor,
    record_arrays,
    regressor_names,
    split_records,
)
from nnfdi.nn._narx import _predicted_pressures
from nnfdi.workflows import ModelSettings

SIGMA = 1.4142e-3


SEEDS = (0, 1, 2)
LATER_WINDOWS_S = ((12500, 15500), (20000, 30000))
# label: (changes to ModelSettings, seeds, noise settings)
VARIANTS = {
    "default": ({}, SEEDS, (False, True)),
    "one network per output": ({"n_restarts": 1}, SEEDS, (True,)),
    "best of 5 restarts": ({"combine_restarts": "best"}, SEEDS, (True,)),
    "20 pressure taps": ({"pressure_taps": 20}, SEEDS, (True,)),
    "no pressure predictors": ({"pressure_taps": 0}, SEEDS[:1], (False, True)),
    "F from X(t-1)": ({"flow_from_position": False}, SEEDS[:1], (False, True)),
}


def _fit(noise: bool, random_state=0, **changes):
    m = ModelSettings(**changes)
    train, val, _ = split_records(fault_records(0, RecordSettings(noise=noise)), m.fractions)
    t0 = time.perf_counter()
    model = NARXModel(**m.narx_params(), random_state=random_state).fit(train, val)
    return model, time.perf_counter() - t0


def _held_out(noise: bool):
    """The test block of NNFM(0)'s records; noise-free: the same block without noise."""
    m = ModelSettings()
    return split_records(fault_records(0, RecordSettings(noise=noise)), m.fractions)[2][0]


def _later(noise: bool, start_s: float, stop_s: float):
    df = simulate(stop_s, None, noise=noise, seed=987654)
    return df[df["t"] >= start_s].reset_index(drop=True)


def _residual_figures(model, rec, noise: bool) -> np.ndarray:
    """RMS of X, F (noise-free) or std in sensor sigmas (noisy) of the one-step residual."""
    r = rec[["X", "F"]].to_numpy() - model.predict(rec, mode="series-parallel")
    r = r[np.isfinite(r).all(axis=1)]
    return r.std(axis=0) / SIGMA if noise else np.sqrt(np.mean(r**2, axis=0))


def _report(noise: bool, label: str, figures: np.ndarray, wall: float | None = None) -> None:
    timing = "" if wall is None else f"; training {wall:.1f} s"
    if noise:
        print(f"noisy NNFM(0), {label}: residual std X {figures[0]:.2f} sigma, "
              f"F {figures[1]:.2f} sigma (target 1.5 sigma){timing}")  # fmt: skip
    else:
        print(f"noise-free NNFM(0), {label}: residual RMS X {figures[0]:.2e}, "
              f"F {figures[1]:.2e} (target 1e-3){timing}")  # fmt: skip


def _other_noise(model, label="seed 0", seeds=(11, 12, 13, 14)) -> None:
    """Residual std on the test blocks of records with other noise seeds."""
    m = ModelSettings()
    f = np.array(
        [
            _residual_figures(model, split_records(records, m.fractions)[2][0], True)
            for s in seeds
            for records in [fault_records(0, RecordSettings(noise=True, random_state=s))]
        ]
    )
    print(f"noisy NNFM(0), {label}, test blocks of {len(seeds)} records with other noise seeds: "
          f"residual std X {np.median(f[:, 0]):.2f} ({f[:, 0].min():.2f}-{f[:, 0].max():.2f}), "
          f"F {np.median(f[:, 1]):.2f} ({f[:, 1].min():.2f}-{f[:, 1].max():.2f}) sigma "
          f"(median, range)")  # fmt: skip


def _two_records(seeds=SEEDS[:2]) -> None:
    """The default model trained on two noisy DGen records (other noise seeds)."""
    m = ModelSettings()
    records = fault_records(0, RecordSettings(noise=True, excitations=("dgen", "dgen")))
    train, val, test = split_records(records, m.fractions)
    for seed in seeds:
        t0 = time.perf_counter()
        model = NARXModel(**m.narx_params(), random_state=seed).fit(train, val)
        wall = time.perf_counter() - t0
        own = ", ".join(
            f"{f[0]:.2f} / {f[1]:.2f}" for f in (_residual_figures(model, r, True) for r in test)
        )
        print(f"noisy NNFM(0) trained on two DGen records, seed {seed}: test blocks X / F "
              f"{own} sigma; training {wall:.1f} s")  # fmt: skip
        _other_noise(model, f"two DGen records, seed {seed}")


def _noise_budget(model) -> None:
    """Residual std when groups of regressors are replaced by their noise-free twin.

    The same DGen run is simulated with and without noise; only the
    regressors are swapped, the target keeps its noise. This shows where the
    noisy residual comes from.
    """
    names = regressor_names(model.input_lags_, model.output_lags_, model.pressure_taps_)
    Pn, Tn, _ = model.regressors(_held_out(True))
    Pc, Tc, _ = model.regressors(_held_out(False))
    # (regressor columns made noise-free, whether the flow network's X(t) is too)
    groups = {
        "no regressor": ([], False),
        "X, F at t-k": ([i for i, n in enumerate(names) if n[0] in "XF"], False),
        "P1, P2": ([i for i, n in enumerate(names) if n.startswith(("P1", "P2"))], False),
        "X(t)": ([], True),
        "every regressor": (list(range(len(names))), True),
    }
    for label, (cols, clean_position) in groups.items():
        P = Pn.copy()
        P[:, cols] = Pc[:, cols]
        position = Tc[:, 0] if clean_position else Tn[:, 0]
        r = (Tn - model.predict_regressors(P, position=position)).std(axis=0) / SIGMA
        print(f"    noise-free {label:>15}: residual std X {r[0]:.2f} sigma, F {r[1]:.2f} sigma")


def _pressure_predictor_errors(taps=(20, 60, 100)) -> None:
    """Predicted against noise-free pressures on the test block (predictors
    fitted on the noisy training block)."""
    m = ModelSettings()
    train = split_records(fault_records(0, RecordSettings(noise=True)), m.fractions)[0]
    noisy, clean = record_arrays(_held_out(True))[0], record_arrays(_held_out(False))[0]
    for n in taps:
        err = (_predicted_pressures(noisy, fit_pressure_predictor(train, n)) - clean[:, 1:3])[n:]
        e = err.std(axis=0) / SIGMA
        print(f"pressure predictors, {n} taps: error P1 {e[0]:.2f} sigma, P2 {e[1]:.2f} sigma "
              f"(measured P1', P2': 1 sigma)")  # fmt: skip


def main() -> None:
    _pressure_predictor_errors()
    for noise in (False, True):
        rec = _held_out(noise)
        for label, (changes, seeds, noises) in VARIANTS.items():
            if noise not in noises:
                continue
            runs = [_fit(noise, random_state=seed, **changes) for seed in seeds]
            figures = [_residual_figures(model, rec, noise) for model, _ in runs]
            for seed, f, (_, wall) in zip(seeds, figures, runs, strict=True):
                _report(noise, f"{label}, seed {seed}", f, wall)
            if len(seeds) > 1:
                median = np.median(figures, axis=0)
                _report(noise, f"{label}, median of {len(seeds)} seeds", median)
            if label != "default":
                continue
            model = runs[0][0]
            for start_s, stop_s in LATER_WINDOWS_S:
                f = _residual_figures(model, _later(noise, start_s, stop_s), noise)
                _report(noise, f"seed 0, later in the run, t in [{start_s}, {stop_s}) s", f)
            if not noise:
                continue
            _other_noise(model)
            _noise_budget(model)
            free = simulate(1500, None, seed=3)
            for mode in ("series-parallel", "parallel"):
                r0 = free[["X", "F"]].to_numpy() - model.predict(free, mode=mode)
                s0 = np.nanstd(r0[300:900], axis=0)
                ratios = []
                for fault in ("f1", "f2", "f7", "f15", "f18", "f19"):
                    df = simulate(1500, profile_for_mode(fault, "abrupt-big"), seed=4)
                    rf = df[["X", "F"]].to_numpy() - model.predict(df, mode=mode)
                    ratio = np.max(np.nanmean(np.abs(rf[905:]), axis=0) / s0)
                    ratios.append(f"{fault} {ratio:.0f}")
                print(f"  {mode:>15}: fault-free std X {s0[0]:.2e} F {s0[1]:.2e}; "
                      f"persistence ratios {', '.join(ratios)}")  # fmt: skip
    _two_records()
    _other_excitations()


def _other_excitations(n_other: int = 4) -> None:
    """Pressure predictors on records that are not the DGen sinusoids.

    NNFM(0) is trained on noisy 6000 s records of each excitation, then tested
    on the test blocks of those records and on ``n_other`` 3000 s records of
    each of multisine and random steps with other seeds (new multisine phases
    and step sequences; the median over them, which vary a lot).
    """
    m = ModelSettings()
    kinds = ("dgen", "multisine", "steps")
    train, val, test = split_records(
        fault_records(0, RecordSettings(duration_s=6000, excitations=kinds)), m.fractions
    )
    other = fault_records(
        0, RecordSettings(duration_s=3000, excitations=kinds[1:] * n_other), purpose="test"
    )
    for taps in (m.pressure_taps, 0):
        params = {**m.narx_params(), "pressure_taps": taps}
        model = NARXModel(**params, random_state=0).fit(train, val)
        own = ", ".join(
            f"{r.attrs['excitation']} {f[0]:.2f} / {f[1]:.2f}"
            for r in test
            for f in [_residual_figures(model, r, True)]
        )
        print(f"noisy NNFM(0) on dgen+multisine+steps, {taps} pressure taps, test blocks: "
              f"residual std X / F in sigma: {own}")  # fmt: skip
        for kind in kinds[1:]:
            f = np.array(
                [_residual_figures(model, r, True) for r in other if r.attrs["excitation"] == kind]
            )
            print(f"    {kind}, {len(f)} records with other seeds: X {np.median(f[:, 0]):.2f} "
                  f"({f[:, 0].min():.2f}-{f[:, 0].max():.2f}), F {np.median(f[:, 1]):.2f} "
                  f"({f[:, 1].min():.2f}-{f[:, 1].max():.2f}) sigma")  # fmt: skip


if __name__ == "__main__":
    main()
