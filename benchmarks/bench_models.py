"""Quality and training time of the models of behaviour (the defaults of nnfdi.workflows).

Prints:
- NNFM(0) one-step (series-parallel) residual RMS of X and F on noise-free
  held-out data: the last 1000 s of a 7500 s DGen run (training uses the
  first 4000 s of another run; DGen never repeats exactly since P2's period
  is pi seconds);
- the residual std on noisy held-out data against the sensor noise sigma;
- for the default model (flow network taking X(t), pressure predictors of
  20 taps), without pressure predictors, and with the flow network taking
  X(t-1) only;
- the noise budget of the noisy residual: its std when groups of regressors
  are replaced by their noise-free twin (same run simulated without noise);
- series-parallel against parallel residuals: mean |r| after the onset of
  big abrupt faults over the fault-free residual std (higher separates better),
  and the fault-free residual std of each mode;
- training time of one model.

Run: ``python benchmarks/bench_models.py``.
"""

from __future__ import annotations

import time

import numpy as np

from nnfdi.damadics import profile_for_mode, simulate
from nnfdi.damadics.records import RecordSettings, fault_records
from nnfdi.nn import NARXModel, regressor_names, split_records
from nnfdi.workflows import ModelSettings

SIGMA = 1.4142e-3


VARIANTS = {
    "default": {},
    "no pressure predictors": {"pressure_taps": 0},
    "F from X(t-1)": {"flow_from_position": False},
}


def _fit(noise: bool, **changes):
    m = ModelSettings(**changes)
    train, val, _ = split_records(fault_records(0, RecordSettings(noise=noise)), m.fractions)
    t0 = time.perf_counter()
    model = NARXModel(
        hidden_layer_sizes=m.hidden_layer_sizes,
        input_lags=m.input_lags,
        output_lags=m.output_lags,
        separate_outputs=m.separate_outputs,
        flow_from_position=m.flow_from_position,
        pressure_taps=m.pressure_taps,
        max_fail=m.max_fail,
        random_state=0,
    ).fit(train, val)
    return model, time.perf_counter() - t0


def _held_out(noise: bool):
    df = simulate(7500, None, noise=noise, seed=987654)
    return df[df["t"] >= 6500].reset_index(drop=True)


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


def main() -> None:
    for noise in (False, True):
        for label, changes in VARIANTS.items():
            model, wall = _fit(noise, **changes)
            rec = _held_out(noise)
            r = rec[["X", "F"]].to_numpy() - model.predict(rec, mode="series-parallel")
            r = r[np.isfinite(r).all(axis=1)]
            if not noise:
                rms = np.sqrt(np.mean(r**2, axis=0))
                print(f"noise-free NNFM(0), {label}: residual RMS X {rms[0]:.2e}, "
                      f"F {rms[1]:.2e} (target 1e-3); training {wall:.1f} s")  # fmt: skip
                continue
            std = r.std(axis=0)
            print(f"noisy NNFM(0), {label}: residual std X {std[0]:.2e} "
                  f"({std[0] / SIGMA:.2f} sigma), F {std[1]:.2e} ({std[1] / SIGMA:.2f} sigma) "
                  f"(target 1.5 sigma); training {wall:.1f} s")  # fmt: skip
            if label != "default":
                continue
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


if __name__ == "__main__":
    main()
