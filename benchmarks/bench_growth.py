"""The growth of a fault's size: how soon it is reported, how right, and how soon it stops.

Every run is one fault that grows linearly from 0 at ``--onset`` to ``--strength`` over
``--ramp`` seconds and then holds its size to the end of the record (noise on, DGen
inputs), diagnosed with a calibrated bank (``nnfdi train`` and ``nnfdi calibrate``). Per
run, from the per-sample table's ``growth_per_hour`` (the most probable fault's growth,
reported while significant):

- ``first_s``: the first report of growth, in s after the onset;
- ``rate_error``: the median relative error of the reported growth while the fault grows
  (the true rate is strength / ramp, per hour);
- ``ramp_share``: the share of the ramp's samples from one growth window after the onset on
  that report growth;
- ``after_end_s``: how long after the ramp's end growth is still reported (0: never after);
- ``after_end_share``: the share of the samples of the growth window after the ramp's end
  that report growth;
- ``held_share``: the share of the samples from the ramp's end plus one growth window to
  the record's end that report growth (a size that holds is no growth);
- ``right``: the most probable fault at the ramp's end is the true one.

``--abrupt`` adds the same faults at the same strength from the onset on (no ramp) and
counts the runs that ever report growth.

Run::

    python benchmarks/bench_growth.py --bank BANK [--faults f1,f2,f10,f11,f13,f15,f16,f17,f18,f19]
        [--seeds 2] [--strength 0.6] [--ramp 3600] [--abrupt] [--jobs 2]
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd

from nnfdi.damadics import FaultProfile, simulate
from nnfdi.defaults import GROWTH_WINDOW_S
from nnfdi.nn import ModelBank
from nnfdi.workflows import diagnose_record

ONSET_S = 900.0
HOLD_S = 4500.0  # the size held after the ramp, longer than two growth windows


def _run(bank_path, fault, strength, ramp_s, seed):
    bank = ModelBank.load(bank_path)
    duration = ONSET_S + ramp_s + HOLD_S
    record = simulate(duration, FaultProfile(fault, strength, onset_s=ONSET_S, ramp_s=ramp_s),
                      seed=seed)  # fmt: skip
    table = diagnose_record(bank, record).to_pandas()
    t = table["t"].to_numpy()
    growth = table["growth_per_hour"].to_numpy()
    reported = np.isfinite(growth)
    end = ONSET_S + ramp_s
    row = {"fault": fault, "seed": seed, "ramp_s": ramp_s, "reported": bool(reported.any())}
    at_end = table.loc[np.searchsorted(t, end) - 1 if ramp_s > 0 else len(t) - 1]
    row["right"] = at_end["most_probable"] == fault
    if ramp_s > 0:
        rate = strength / ramp_s * 3600.0
        growing = reported & (t >= ONSET_S) & (t < end)
        row["first_s"] = float(t[reported][0] - ONSET_S) if reported.any() else np.nan
        window = GROWTH_WINDOW_S  # the diagnosis's default growth window
        late = (t >= ONSET_S + window) & (t < end)
        row["ramp_share"] = float(reported[late].mean()) if late.any() else np.nan
        row["rate_error"] = (
            float(np.median(np.abs(growth[growing] - rate)) / rate) if growing.any() else np.nan
        )
        after = reported & (t >= end)
        row["after_end_s"] = float(t[after][-1] - end) if after.any() else 0.0
        first_window = (t >= end) & (t < end + window)
        row["after_end_share"] = float(reported[first_window].mean())
        held = t >= end + window
        row["held_share"] = float(reported[held].mean()) if held.any() else np.nan
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bank", required=True, help="a calibrated bank folder")
    parser.add_argument("--faults", default="f1,f2,f10,f11,f13,f15,f16,f17,f18,f19")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--strength", type=float, default=0.6)
    parser.add_argument("--ramp", type=float, default=3600.0, help="ramp length [s]")
    parser.add_argument("--abrupt", action="store_true", help="also the abrupt runs")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    if args.seeds < 1 or args.jobs < 1:
        parser.error("--seeds and --jobs must be at least 1")
    if not 0.0 < args.strength <= 1.0 or args.ramp <= 0.0:
        parser.error("--strength must be in (0, 1] and --ramp positive")
    faults = [f.strip() for f in args.faults.split(",") if f.strip()]
    ramps = [args.ramp] + ([0.0] if args.abrupt else [])
    runs = [(f, r, s) for r in ramps for f in faults for s in range(args.seeds)]
    started = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(_run, args.bank, f, args.strength, r, s) for f, r, s in runs]
        rows = [fu.result() for fu in futures]
    table = pd.DataFrame(rows)
    ramped = table[table["ramp_s"] > 0]
    print(f"{len(rows)} runs in {time.perf_counter() - started:.0f} s; strength "
          f"{args.strength} over {args.ramp:.0f} s from {ONSET_S:.0f} s, then held "
          f"{HOLD_S:.0f} s; noise on")  # fmt: skip
    with pd.option_context("display.width", 160, "display.max_rows", 200):
        print(ramped.drop(columns=["ramp_s"]).round(3).to_string(index=False))
    reported = ramped[ramped["reported"]]

    def median(column):
        values = reported[column].dropna()
        return statistics.median(values) if len(values) else float("nan")

    print(f"growth reported in {len(reported)} of {len(ramped)} ramps; medians over those: "
          f"first report {median('first_s'):.0f} s after the onset, rate error "
          f"{100 * median('rate_error'):.1f} %, reported at {100 * median('ramp_share'):.1f} % "
          f"of the ramp's samples, still reported {median('after_end_s'):.0f} s "
          f"after the ramp's end (longest {reported['after_end_s'].max():.0f} s; in "
          f"{100 * median('after_end_share'):.1f} % of the window after it), share of the "
          f"held size reported as growth {100 * median('held_share'):.1f} %; right fault at the "
          f"ramp's end {int(ramped['right'].sum())} of {len(ramped)}")  # fmt: skip
    abrupt = table[table["ramp_s"] == 0]
    if len(abrupt):
        print(f"abrupt runs reporting growth: {int(abrupt['reported'].sum())} of {len(abrupt)}")


if __name__ == "__main__":
    main()
