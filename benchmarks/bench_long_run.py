"""Drift of the simulated actuator over long fault-free records (issue 16, "Long runs").

Prints, per block of ``--block`` s (default 20,000 s) of a ``--duration`` s (default
200,000 s) fault-free, noise-free DGen record:

- the inputs CV, P1, P2, T1 (block mean, min, max): DGen's sources are periodic, so a
  drift of the operating point would show here;
- the chamber states at the end of each block: absolute pressure p, air mass m, p/m and
  the gas-law ratio p V / (m R T0) (1 when pressure and air mass agree);
- the plant's response to one and the same input pattern: max |X' - X'_ref| and
  max |F' - F'_ref| over the 100 s window of the block whose DGen phase (P2's period is
  pi s, so most windows differ) best matches the reference window [1000, 1100) s;
- the same for a counterfactual run whose air mass is put back on the gas law
  (m = p V / (R T0)) every 200 s: what remains once the chamber's drift is removed;
- the positioner's recovery after a +175 kPa step of P1 (CV 0.5), started from the
  plant's state at several ages of the run: the time until X' is back within 0.002;
- with ``--bank``: NNFM(0)'s max |residual| of X' and F' per block for both runs (at age
  0), and the default decision over ``--noisy-hours`` (48) h noisy fault-free records, one
  per seed of ``--seeds``, with the decision's own NNFM(0) residuals per block (a bank
  without calibration is calibrated in memory first, which takes minutes).

Run: ``python benchmarks/bench_long_run.py [--duration 200000] [--block 20000]
[--bank PATH] [--noisy-hours 48] [--seeds 0,1] [--jobs N]``. With a bank that has an
age-aware NNFM(0) (``nnfdi train``'s default), the decision follows the chamber's age: the
estimate is printed against the true age, with the time from which the age-aware NNFM(0)
decides (``DiagnosisResult.age_aware_since``).
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
import pandas as pd

from nnfdi.damadics import series_inputs, simulate
from nnfdi.damadics._params import GAS_R, GAS_T0_K
from nnfdi.damadics.inputs import dgen_inputs
from nnfdi.damadics.simulator import BASE_COLUMNS, _run, chamber_age, chamber_volume, gas_ratio

REF_WINDOW = (1000, 1100)  # reference 100 s window of the input pattern
P2_PERIOD_S = math.pi  # DGen's P2 = 2.6e6 + 2.6e4 sin(2 t)
AGES_S = (1000, 20000, 100000, 190000)  # ages of the plant for the P1-step test


def _simulate_dgen(duration_s: int, reset_air_mass: bool):
    """Noise-free DGen record (kernel columns) and its states every 200 s.

    With ``reset_air_mass`` the air mass is set to p V / (R T0) at every 200 s
    boundary (the counterfactual). Returns (out, states, snapshots), states as rows
    (t, p, m, gas ratio) before any reset, snapshots the (state, memory) at AGES_S.
    """
    rows, snapshots = [], {}

    def hook(t_s, state, memory):
        rows.append((t_s, state[2], state[3], gas_ratio(state, memory)))
        if t_s in AGES_S:
            snapshots[t_s] = (state.copy(), memory.copy())
        if reset_air_mass:
            state[3] = state[2] * chamber_volume(memory) / (GAS_R * GAS_T0_K)

    out = _run(dgen_inputs(), [], duration_s, 400, False, 0, None, on_chunk=hook)
    states = pd.DataFrame(rows, columns=["t", "p", "m", "gas_ratio"])
    return out, states, snapshots


def _matched_window(t_lo: int, t_hi: int) -> int:
    """Start (a multiple of 100 s) in [t_lo, t_hi) whose DGen phase best matches REF_WINDOW."""
    starts = np.arange(max(t_lo, REF_WINDOW[1]), t_hi - 100, 100)
    if starts.size == 0:
        return -1
    phase = ((starts - REF_WINDOW[0]) / P2_PERIOD_S) % 1.0
    return int(starts[np.argmin(np.minimum(phase, 1.0 - phase))])


def _response_change(out: np.ndarray, start: int) -> tuple[float, float]:
    ref = out[REF_WINDOW[0] : REF_WINDOW[1]]
    win = out[start : start + 100]
    change = np.max(np.abs(win[:, 5:7] - ref[:, 5:7]), axis=0)  # X', F'
    return float(change[0]), float(change[1])


def _p1_step_recovery(state: np.ndarray, memory: np.ndarray) -> tuple[float, float]:
    """Steady X' at CV 0.5 and the seconds until X' is back within 0.002 of it after
    a +175 kPa P1 step."""
    t = np.arange(0.0, 201.0, 0.01)
    table = pd.DataFrame(
        {"t": t, "CV": 0.5, "P1": np.where(t < 100.0, 3.5e6, 3.675e6), "P2": 2.6e6, "T1": 43.0}
    )
    out = _run(series_inputs(table), [], 20000, 4, False, 0, None, initial=(state, memory))
    tt, x = out[:, 0], out[:, 5]
    level = x[np.searchsorted(tt, 99.9)]
    after = np.abs(x[tt >= 100.0] - level)
    peak = int(np.argmax(after))
    back = peak + int(np.argmax(after[peak:] < 0.002))
    return float(level), back * 0.01


def _record(out: np.ndarray) -> pd.DataFrame:
    df = pd.DataFrame(out[:, : len(BASE_COLUMNS)], columns=list(BASE_COLUMNS))
    df["t"] = np.arange(len(df), dtype=float)
    return df


def _fault_free_model(bank):
    from nnfdi.nn import ModelBank

    return ModelBank([bank.models[bank.index_of(0)]], residual_mode=bank.residual_mode)


def _residual_blocks(model, record: pd.DataFrame, block: int) -> list[tuple[float, float]]:
    r = model.residuals(record)[:, 0, :]
    rows = []
    for lo in range(0, len(record), block):
        s = slice(max(lo, 20), lo + block)
        rows.append((float(np.nanmax(np.abs(r[s, 0]))), float(np.nanmax(np.abs(r[s, 1])))))
    return rows


def _print_plant(args, runs) -> None:
    (out_a, st_a, snap_a), (out_b, _, _) = runs["DABLib"], runs["reset"]
    print("\nInputs per block (DGen sources; a trend would be the operating point's):")
    head = f"{'block [s]':>17} {'CV mean':>8} {'CV min..max':>13} {'P1 [Pa]':>10} {'P2 [Pa]':>10}"
    print(head, "   T1")
    for lo in range(0, args.duration, args.block):
        b = out_a[lo : lo + args.block]
        cv, p1, p2, t1 = b[:, 1], b[:, 2].mean() * 4e6, b[:, 3].mean() * 4e6, b[:, 4].mean() * 200
        print(
            f"{lo:>8}-{lo + args.block:<8} {cv.mean():8.4f} {cv.min():6.3f}..{cv.max():5.3f}"
            f" {p1:10.0f} {p2:10.0f} {t1:5.1f}"
        )
    print("\nChamber states at the end of each block, and the response to the same input pattern")
    print("(max |X'-X'ref|, |F'-F'ref| over the phase-matched 100 s window; ref [1000, 1100) s):")
    print(
        f"{'block end':>9} {'p [kPa]':>8} {'m [g]':>7} {'p/m':>9} {'gas ratio':>9} {'window':>7}"
        f" {'dX DABLib':>9} {'dF DABLib':>9} {'dX reset':>9} {'dF reset':>9}"
    )
    ratios = []
    for lo in range(0, args.duration, args.block):
        hi = min(lo + args.block, args.duration)
        row = st_a[st_a["t"] <= hi].iloc[-1]
        start = _matched_window(lo, hi)
        dxa, dfa = _response_change(out_a, start)
        dxb, dfb = _response_change(out_b, start)
        ratios.append((row["gas_ratio"], dxa, dfa, dxb, dfb))
        p, m = row["p"], row["m"]
        print(
            f"{row['t']:9.0f} {p / 1e3:8.1f} {m * 1e3:7.3f} {p / m:9.3e} {row['gas_ratio']:9.4f}"
            f" {start:7d} {dxa:9.4f} {dfa:9.4f} {dxb:9.4f} {dfb:9.4f}"
        )
    g = st_a[st_a["t"] >= 1000.0]
    slope = np.polyfit(g["t"], np.log(g["gas_ratio"]), 1)[0]
    print(f"gas ratio: d ln(ratio)/dt = {slope * 1000:.2e} per 1000 s (fit from 1000 s on)")
    last, first = ratios[-1], ratios[0]
    print(
        f"response change, last block / first block: X' {last[1] / first[1]:.1f}x, "
        f"F' {last[2] / first[2]:.1f}x; with the air mass reset at most "
        f"{max(r[3] for r in ratios):.4f} (X') and {max(r[4] for r in ratios):.4f} (F') per block"
    )
    print("\nCV held at 0.5 for 100 s, then a +175 kPa P1 step, from the state at age t:")
    for age, (state, memory) in sorted(snap_a.items()):
        level, back = _p1_step_recovery(state, memory)
        print(
            f"  t = {age:>7.0f} s: p/m = {state[2] / state[3]:.3e}, gas ratio "
            f"{gas_ratio(state, memory):.4f}, steady X' {level:.5f}, X' back within 0.002 "
            f"after {back:.2f} s"
        )


def _print_bank(args, runs) -> None:
    from nnfdi.fdi import read_calibration
    from nnfdi.nn import ModelBank
    from nnfdi.workflows import calibrate, diagnose_record

    bank = ModelBank.load(args.bank)
    model = _fault_free_model(bank)
    print(f"\nNNFM(0) of {args.bank}: max |residual| per block (noise-free records):")
    res = {name: _residual_blocks(model, _record(runs[name][0]), args.block) for name in runs}
    print(f"{'block [s]':>17} {'rX DABLib':>9} {'rF DABLib':>9} {'rX reset':>9} {'rF reset':>9}")
    for i, lo in enumerate(range(0, args.duration, args.block)):
        (xa, fa), (xb, fb) = res["DABLib"][i], res["reset"][i]
        print(f"{lo:>8}-{lo + args.block:<8} {xa:9.4f} {fa:9.4f} {xb:9.4f} {fb:9.4f}")
    a = res["DABLib"]
    growth = [a[-1][k] / a[0][k] for k in (0, 1)]
    print(f"last / first block (DABLib): rX {growth[0]:.1f}x, rF {growth[1]:.1f}x")

    thresholds, _, _ = read_calibration(bank, require=False)
    if thresholds is None:
        print("the bank is not calibrated: calibrating a copy in memory ...", flush=True)
        t0 = time.perf_counter()
        bank = calibrate(bank, jobs=args.jobs)
        print(f"  calibrated in {time.perf_counter() - t0:.0f} s")
        thresholds, _, _ = read_calibration(bank)
    print(f"thresholds S_k0 (X', F'): {np.round(np.asarray(thresholds.thresholds_), 4).tolist()}")

    duration = int(args.noisy_hours * 3600)
    states = runs["DABLib"][1]
    if bank.ageing_model is not None:
        print("an age-aware NNFM(0): the decision estimates the chamber age (true age from the")
        print(f"noise-free run's gas ratio at the same time); it decides from age "
              f"{bank.age_handover:g} on")  # fmt: skip
        aged = (bank.calibration.get("fdi") or {}).get("aged_thresholds")
        if aged is not None:
            print(f"  with thresholds (X', F') {np.round(aged['thresholds'], 4).tolist()}")
    for seed in args.seeds:
        record = simulate(duration, noise=True, seed=seed)[list(BASE_COLUMNS)]
        t0 = time.perf_counter()
        result = diagnose_record(bank, record)
        d = result.diagnosis
        print(
            f"\n{args.noisy_hours:g} h noisy fault-free record (seed {seed}), default decision "
            f"({time.perf_counter() - t0:.0f} s): detected={d.detected}, detection time "
            f"{d.detection_time}, diagnosis {d.most_probable} (group {d.group_name}); "
            f"{int(result.alarm.sum())} samples beyond a threshold"
        )
        # the decision's own NNFM(0) residuals: at the estimated age with an ageing model
        r0 = result.residuals[:, 0]
        blocks = range(0, len(r0), args.block)
        peaks = [np.nanmax(np.abs(r0[max(lo, 20) : lo + args.block]), axis=0) for lo in blocks]
        print("  NNFM(0) max |rX|, |rF| per block: "
              + ", ".join(f"{x:.3f}/{f:.3f}" for x, f in peaks))  # fmt: skip
        if result.chamber_age is not None:
            ends = [min(lo + args.block, len(r0)) - 1 for lo in blocks]
            true = [
                float(chamber_age(np.interp(t, states["t"], states["gas_ratio"]))) for t in ends
            ]
            print("  chamber age at block ends, estimated / true: "
                  + ", ".join(f"{result.chamber_age[t]:.3f}/{a:.3f}" for t, a in
                              zip(ends, true, strict=True)))  # fmt: skip
            print(f"  the age-aware NNFM(0) decides from t = {result.age_aware_since} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=int, default=200000, help="record length [s]")
    parser.add_argument("--block", type=int, default=20000, help="block length [s]")
    parser.add_argument("--bank", default=None, help="bank directory (nnfdi train --out)")
    parser.add_argument("--noisy-hours", type=float, default=48.0)
    parser.add_argument("--seeds", default="0", help="seeds of the noisy records, e.g. 0,1")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    args.seeds = [int(v) for v in args.seeds.split(",") if v.strip()]
    if args.duration < max(AGES_S) + 200 or args.block < 200:
        parser.error(f"--duration must be at least {max(AGES_S) + 200} s and --block 200 s")

    t0 = time.perf_counter()
    runs = {
        "DABLib": _simulate_dgen(args.duration, reset_air_mass=False),
        "reset": _simulate_dgen(args.duration, reset_air_mass=True),
    }
    print(f"simulated 2 x {args.duration:,} s in {time.perf_counter() - t0:.0f} s")
    _print_plant(args, runs)
    if args.bank:
        _print_bank(args, runs)


if __name__ == "__main__":
    main()
