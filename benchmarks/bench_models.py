"""Quality and training time of the models of behaviour (the defaults of nnfdi.workflows).

Prints:
- NNFM(0) one-step (series-parallel) residual RMS of X and F on noise-free
  held-out data: the last 1000 s of a 7500 s DGen run (training uses the
  first 4000 s of another run; DGen never repeats exactly since P2's period
  is pi seconds);
- the residual std on noisy held-out data against the sensor noise sigma;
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
from nnfdi.nn import NARXModel, split_records
from nnfdi.workflows import ModelSettings

SIGMA = 1.4142e-3


def _fit(noise: bool):
    m = ModelSettings()
    train, val, _ = split_records(fault_records(0, RecordSettings(noise=noise)), m.fractions)
    t0 = time.perf_counter()
    model = NARXModel(
        hidden_layer_sizes=m.hidden_layer_sizes,
        input_lags=m.input_lags,
        output_lags=m.output_lags,
        separate_outputs=m.separate_outputs,
        max_fail=m.max_fail,
        random_state=0,
    ).fit(train, val)
    return model, time.perf_counter() - t0


def _held_out(noise: bool):
    df = simulate(7500, None, noise=noise, seed=987654)
    return df[df["t"] >= 6500].reset_index(drop=True)


def main() -> None:
    for noise in (False, True):
        model, wall = _fit(noise)
        rec = _held_out(noise)
        r = rec[["X", "F"]].to_numpy() - model.predict(rec, mode="series-parallel")
        r = r[np.isfinite(r).all(axis=1)]
        if not noise:
            rms = np.sqrt(np.mean(r**2, axis=0))
            print(f"noise-free NNFM(0): residual RMS X {rms[0]:.2e}, F {rms[1]:.2e} "
                  f"(target 1e-3); training {wall:.1f} s")  # fmt: skip
            continue
        std = r.std(axis=0)
        print(f"noisy NNFM(0): residual std X {std[0]:.2e} ({std[0] / SIGMA:.2f} sigma), "
              f"F {std[1]:.2e} ({std[1] / SIGMA:.2f} sigma) (target 1.5 sigma); "
              f"training {wall:.1f} s")  # fmt: skip
        free = simulate(1500, None, seed=3)
        for mode in ("series-parallel", "parallel"):
            r0 = free[["X", "F"]].to_numpy() - model.predict(free, mode=mode)
            s0 = np.nanstd(r0[300:900], axis=0)
            ratios = []
            for fault in ("f1", "f2", "f7", "f15", "f18", "f19"):
                df = simulate(1500, profile_for_mode(fault, "abrupt-big"), seed=4)
                rf = df[["X", "F"]].to_numpy() - model.predict(df, mode=mode)
                ratios.append(f"{fault} {np.max(np.nanmean(np.abs(rf[905:]), axis=0) / s0):.0f}")
            print(f"  {mode:>15}: fault-free std X {s0[0]:.2e} F {s0[1]:.2e}; "
                  f"persistence ratios {', '.join(ratios)}")  # fmt: skip


if __name__ == "__main__":
    main()
