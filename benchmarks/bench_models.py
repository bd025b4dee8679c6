"""Quality and training time of the models of behaviour (the defaults of nnfdi.workflows).

Prints:
- the error of the pressure predictors (20, 60, 100 taps) against the
  noise-free pressures on the test block, in sensor sigmas;
- NNFM(0) one-step (series-parallel) residual RMS of X and F on noise-free
  held-out data, and the residual std on noisy held-out data against the
  sensor noise sigma. Each seed sets the model's initialisation and its
  records' noise, as ``train_damadics_bank(random_state=...)`` does. Held out
  means the test block of the first of the model's own records (the last
  15 %, never used for training or early stopping): the DGen sinusoids are
  deterministic, so a noise-free DGen run over the training block's time
  range would repeat training samples exactly. On noisy data also the median
  over the test blocks of 4 records with other noise seeds (the same DGen
  inputs, new transducer and CV noise, "fresh noise"): one 1,800-sample
  block estimates a std only to about 2 %;
- for NNFM(0) as the default bank trains it (two noisy 12000 s DGen records,
  the mean of 3 restarts per output and pressure predictors of 60 taps; on
  noise-free records one record, one network per output and 20 taps, as the
  faulty models; the flow network taking X(t)) with three seeds and their median; on
  noisy records only, the same trained on one DGen record, with one network
  per output, with the best of the 3 restarts instead of their mean, with 20
  pressure taps, and as the ``accurate`` preset (the mean of 5); without
  pressure predictors; and with the flow network taking X(t-1) only;
- the seed-0 default model later in a DGen run, beyond the records' 12000 s:
  the plant drifts slowly (the mean of X - CV rises by about 2 sigma over
  30000 s), and the residuals grow with it;
- the noise budget of the noisy residual: its std when groups of regressors
  are replaced by their noise-free twin (the same record simulated without
  noise; CV noise moves the actuator, so the twin is close, not identical);
- the flow's noisy residual by band of the noise-free flow level (F' clips
  at 1, where the flow passes 40 t/h, and the valve's gain is steepest just
  below the clip);
- series-parallel against parallel residuals: mean |r| after the onset of
  big abrupt faults over the fault-free residual std (higher separates better),
  and the fault-free residual std of each mode;
- training time of one model;
- the pressure predictors on multisine and random-step records: the test
  blocks of the training records and records with other seeds.

Run: ``python benchmarks/bench_models.py`` (about 90 minutes on one core);
``--sections`` and ``--variants`` select parts, e.g. two processes with
``--sections noisy --variants default "best of 5 restarts"`` and
``--sections pressure noisy excitations --variants "one record" "one network
per output" "20 pressure taps" "no pressure predictors" "F from X(t-1)"``.
"""

from __future__ import annotations

import argparse
import functools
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
from nnfdi.nn._regressors import _predicted_pressures
from nnfdi.workflows import ModelSettings

SIGMA = 1.4142e-3


SEEDS = (0, 1, 2)
OTHER_NOISE_SEEDS = (11, 12, 13, 14)
LATER_WINDOWS_S = ((12500, 15500), (20000, 30000))
# label: (changes to ModelSettings, changes to RecordSettings, seeds, noise settings)
VARIANTS = {
    "default": ({}, {}, SEEDS, (False, True)),
    "one record": ({}, {"reference_records": 1}, SEEDS, (True,)),
    "one network per output": ({"reference_restarts": 1}, {}, SEEDS, (True,)),
    "best of 3 restarts": ({"reference_combine_restarts": "best"}, {}, SEEDS, (True,)),
    "20 pressure taps": ({"reference_pressure_taps": 20}, {}, SEEDS, (True,)),
    "mean of 5 (accurate preset)": (
        {"n_restarts": 5, "combine_restarts": "mean"},
        {},
        SEEDS,
        (True,),
    ),  # fmt: skip
    "no pressure predictors": ({"pressure_taps": 0}, {}, SEEDS[:1], (False, True)),
    "F from X(t-1)": ({"flow_from_position": False}, {}, SEEDS[:1], (False, True)),
    # NNFM(0) as the faulty models are trained: one network per output, one record
    "as the faulty models": (
        {"reference_restarts": 1, "reference_pressure_taps": 0},
        {"reference_records": 1},
        SEEDS,
        (False, True),
    ),  # fmt: skip
    "(6, 3), 20 taps, 1 network, 1 record": (
        {"hidden_layer_sizes": (6, 3), "reference_restarts": 1, "reference_pressure_taps": 0},
        {"reference_records": 1},
        SEEDS,
        (False, True),
    ),
}
SECTIONS = ("pressure", "noise-free", "noisy", "excitations")


def _fit(noise: bool, random_state=0, record_changes=None, **changes):
    """NNFM(0) as ``train_damadics_bank`` trains it: on noisy records its own records,
    restarts and pressure taps (``for_reference``, ``reference_params``); the seed sets the
    records' noise too.

    Returns the model, its training time [s] and the test blocks of its records.
    """
    m = ModelSettings(**changes)
    records = RecordSettings(noise=noise, random_state=random_state, **(record_changes or {}))
    train, val, test = split_records(fault_records(0, records.for_reference()), m.fractions)
    t0 = time.perf_counter()
    params = {**m.narx_params(), **(m.reference_params() if noise else {})}
    model = NARXModel(**params, random_state=random_state).fit(train, val)
    return model, time.perf_counter() - t0, test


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


@functools.cache
def _fresh_noise_blocks() -> tuple:
    """Test blocks of noisy records with other noise seeds (same DGen inputs, new noise).

    No model here trains on them: the first record of each of
    ``OTHER_NOISE_SEEDS``.
    """
    fractions = ModelSettings().fractions
    records = [
        fault_records(0, RecordSettings(noise=True, random_state=s)) for s in OTHER_NOISE_SEEDS
    ]
    return tuple(split_records(r, fractions)[2][0] for r in records)


def _fresh_noise_figures(model) -> np.ndarray:
    """Residual std of X, F [sigma] on each fresh-noise block, shape (n_blocks, 2)."""
    return np.array([_residual_figures(model, r, True) for r in _fresh_noise_blocks()])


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


FLOW_BANDS = ((0.0, 0.3), (0.3, 0.6), (0.6, 0.8), (0.8, 0.9), (0.9, 0.999), (0.999, 1.01))


def _flow_bands(model) -> None:
    """The flow's noisy residual by level of the noise-free flow F (F' units).

    F' = sat01(F / 40 t/h + noise) clips at 1 while the valve passes more than
    40 t/h, which halves the noise there; towards the clip the valve's gain
    dF/dX is steepest, so the position's noise weighs most.
    """
    Pn, Tn, _ = model.regressors(_held_out(True))
    Pc, Tc, _ = model.regressors(_held_out(False))
    level = Tc[:, 1]
    for label, position in (("measured X'(t)", Tn[:, 0]), ("noise-free X(t)", Tc[:, 0])):
        r = (Tn[:, 1] - model.predict_regressors(Pn, position=position)[:, 1]) / SIGMA
        cells = []
        for lo, hi in FLOW_BANDS:
            band = (level >= lo) & (level < hi)
            cells.append(f"[{lo:g}, {hi:g}) {band.mean():.0%} {r[band].std():.2f}")
        print(f"    flow residual std by noise-free F, {label} (band, share, sigma): "
              f"{'; '.join(cells)}")  # fmt: skip
    noise = (Tn[:, 1] - Tc[:, 1]) / SIGMA
    print(f"    F' noise itself: {noise[level < 0.999].std():.2f} sigma below F = 0.999, "
          f"{noise[level >= 0.999].std():.2f} sigma at the clip")  # fmt: skip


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


def _noisy_report(label: str, own: np.ndarray, fresh: np.ndarray, wall=None) -> None:
    timing = "" if wall is None else f"; training {wall:.1f} s"
    print(f"noisy NNFM(0), {label}: residual std X / F, own test block {own[0]:.2f} / "
          f"{own[1]:.2f} sigma; fresh noise (median of {len(fresh)}) {np.median(fresh[:, 0]):.2f}"
          f" / {np.median(fresh[:, 1]):.2f} sigma (F {fresh[:, 1].min():.2f}-"
          f"{fresh[:, 1].max():.2f}; target 1.5){timing}")  # fmt: skip


def _variant(label: str, noise: bool):
    """Train a variant for its seeds, print its figures; the seed-0 model."""
    model_changes, record_changes, seeds, _ = VARIANTS[label]
    runs = [_fit(noise, seed, record_changes, **model_changes) for seed in seeds]
    if not noise:
        figures = [_residual_figures(model, test[0], False) for model, _, test in runs]
        for seed, f, (_, wall, _) in zip(seeds, figures, runs, strict=True):
            _report(False, f"{label}, seed {seed}", f, wall)
        if len(seeds) > 1:
            _report(False, f"{label}, median of {len(seeds)} seeds", np.median(figures, axis=0))
        return runs[0][0]
    own = [_residual_figures(model, test[0], True) for model, _, test in runs]
    fresh = [_fresh_noise_figures(model) for model, _, _ in runs]
    for seed, o, f, (_, wall, _) in zip(seeds, own, fresh, runs, strict=True):
        _noisy_report(f"{label}, seed {seed}", o, f, wall)
    if len(seeds) > 1:
        medians = np.median([np.median(f, axis=0) for f in fresh], axis=0)
        print(f"noisy NNFM(0), {label}, median of {len(seeds)} seeds: own test block X / F "
              f"{np.median([o[0] for o in own]):.2f} / {np.median([o[1] for o in own]):.2f} "
              f"sigma; fresh noise {medians[0]:.2f} / {medians[1]:.2f} sigma")  # fmt: skip
    return runs[0][0]


def _default_model_studies(model, noise: bool) -> None:
    """The seed-0 default model later in the run, its noise budget and residual modes."""
    for start_s, stop_s in LATER_WINDOWS_S:
        f = _residual_figures(model, _later(noise, start_s, stop_s), noise)
        _report(noise, f"seed 0, later in the run, t in [{start_s}, {stop_s}) s", f)
    if not noise:
        return
    _noise_budget(model)
    _flow_bands(model)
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


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sections", nargs="+", choices=SECTIONS, default=list(SECTIONS),
                        help="Parts to run (default: all).")  # fmt: skip
    parser.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS),
                        metavar="NAME", help=f"Model variants to train (default: all): "
                        f"{', '.join(repr(v) for v in VARIANTS)}.")  # fmt: skip
    args = parser.parse_args(argv)
    if "pressure" in args.sections:
        _pressure_predictor_errors()
    for noise, section in ((False, "noise-free"), (True, "noisy")):
        if section not in args.sections:
            continue
        for label in args.variants:
            if noise in VARIANTS[label][3]:
                model = _variant(label, noise)
                if label == "default":
                    _default_model_studies(model, noise)
    if "excitations" in args.sections:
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
    for taps in (m.reference_pressure_taps, 0):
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
