"""Speed of the whole decision chain with a real 20-model bank.

Times, with NNFM(0) and the 19 fixed-strength faulty models of a bank with the default
structure ((10, 8) networks per output, the flow network also taking X(t),
pressure predictors of 60 taps, each output the mean of 5 networks, stored
as one (50, 40) block-diagonal network); ``--model single`` trains one
(10, 8) network per output with 20 taps instead (the CLI's and the
reproduction's kind of bank):
- one stream: ``Diagnoser.monitor().update(sample)`` per sample, i.e. parsing,
  the 20 models' residuals and the decision (samples/s, median latency);
- batched: the bank's streamer over many actuators at once (model
  evaluations/s per core);
- batch: ``Diagnoser.run`` over a whole record (samples/s);
- the monitor's memory against the record length.

The bank is trained on short simulated records unless ``--bank`` names a
calibrated one. Run::

    python benchmarks/bench_fdi_bank.py [--bank DIR] [--model default|single]
        [--samples 20000] [--streams 1000]
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc
import warnings

import numpy as np

from nnfdi.damadics import profile_for_mode, simulate
from nnfdi.damadics.records import RecordSettings
from nnfdi.fdi import Diagnoser
from nnfdi.nn import ModelBank
from nnfdi.workflows import (
    CalibrationSettings,
    ModelSettings,
    calibrate_damadics_bank,
    train_damadics_bank,
)

# fixed-strength faulty models, the fused kernel's path; bench_strength.py times the
# strength-aware ones (size estimation included)
MODELS = {
    "default": ModelSettings(fault_models="fixed"),
    # one network per output on one record, 20 taps, NNFM(0) as the faulty models
    "single": ModelSettings(
        pressure_taps=20,
        n_restarts=1,
        fault_models="fixed",
        reference_restarts=1,
        reference_pressure_taps=0,
    ),
}


def _bank(path, model):
    if path:
        return ModelBank.load(path)
    bank = train_damadics_bank(
        "all", MODELS[model], records=RecordSettings(duration_s=600.0, excitations=("dgen",)),
        jobs=2,
    )  # fmt: skip
    calibrate_damadics_bank(bank, CalibrationSettings(run_duration_s=400.0, onset_s=150.0,
                                                      modes=False))  # fmt: skip
    return bank


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bank", default=None)
    parser.add_argument("--model", choices=sorted(MODELS), default="default")
    parser.add_argument("--samples", type=int, default=20000)
    parser.add_argument("--streams", type=int, default=1000)
    args = parser.parse_args()
    bank = _bank(args.bank, args.model)
    n_models = len(bank)
    record = simulate(
        args.samples + 20, profile_for_mode("f18", "abrupt-big", onset_s=args.samples // 2), seed=5
    )
    record = record[record["t"] >= 20].reset_index(drop=True)  # fmt: skip
    rows = record[["t", "CV", "P1", "P2", "T1", "X", "F"]].to_numpy()
    diagnoser = Diagnoser(bank)

    warm = diagnoser.monitor()  # compile or load every kernel before timing
    for row in rows[:100]:
        warm.update(row)
    monitor = diagnoser.monitor()
    lat = np.empty(len(rows))
    t_all = time.perf_counter()
    for i, row in enumerate(rows):
        t0 = time.perf_counter()
        monitor.update(row)
        lat[i] = time.perf_counter() - t0
    wall = time.perf_counter() - t_all
    print(f"one stream, {n_models} models: {len(rows) / wall:,.0f} samples/s, "
          f"median latency {1e6 * np.median(lat):.1f} us, p99 {1e6 * np.quantile(lat, 0.99):.1f} us")  # noqa: E501  # fmt: skip

    streamer = bank.streamer()
    u = np.tile(rows[:, 1:5], (1, 1))
    y = rows[:, 5:7]
    s = args.streams
    walls = []
    for _ in range(3):
        streamer.reset()
        t0 = time.perf_counter()
        for i in range(200):
            streamer.update(np.repeat(u[i][None, :], s, axis=0), np.repeat(y[i][None, :], s, 0))
        walls.append(time.perf_counter() - t0)
    evals = 200 * s * n_models / statistics.median(walls)
    print(f"batched over {s} actuators: {evals:,.0f} model evaluations/s (one core)")

    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = diagnoser.run(record)
        walls.append(time.perf_counter() - t0)
    print(f"batch Diagnoser.run: {len(record) / statistics.median(walls):,.0f} samples/s "
          f"(diagnosis: {result.diagnosis.most_probable}, detected at "
          f"{result.diagnosis.detection_time})")  # fmt: skip

    monitor = diagnoser.monitor()
    tracemalloc.start()
    marks = {}
    for i, row in enumerate(rows):
        monitor.update(row)
        if i + 1 in (1000, 5000, len(rows)):
            marks[i + 1] = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    print("monitor memory (bytes allocated since start) after n samples: "
          + ", ".join(f"{n}: {b:,}" for n, b in marks.items()))  # fmt: skip


if __name__ == "__main__":
    main()
