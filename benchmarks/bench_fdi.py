"""Speed and memory of the decision engine (nnfdi.fdi) alone.

A fake bank of 20 models (NNFM(0) and 19 faulty models) serves precomputed
synthetic residuals (fault-free noise, then a fault from mid-record that makes
one model's residuals small), so only the decision logic is timed: record
parsing, detection, group tracking, threshold isolation, windowed sums,
probabilities and the per-sample decision object. Model evaluation is not
included; add the real bank's figures separately.

Run::

    python benchmarks/bench_fdi.py [--samples 20000] [--models 20] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
import tracemalloc

import numpy as np
import pandas as pd

from nnfdi.fdi import Diagnoser, SignatureTable, ThresholdDetector, write_calibration

OUTPUTS = 2


class _Streamer:
    def __init__(self, residuals):
        self._r = residuals
        self._n = 0

    def reset(self):
        self._n = 0

    def update(self, u, y):
        r = self._r[self._n % len(self._r)]
        self._n += 1
        return r


class SyntheticBank:
    """ResidualBank serving precomputed residuals of shape (n_samples, n_models, 2)."""

    def __init__(self, residuals):
        self._r = residuals
        n_models = residuals.shape[1]
        self.fault_numbers = list(range(n_models))
        self.fault_labels = ["fault-free"] + [f"f{i}" for i in range(1, n_models)]
        self.max_lag = 0
        self.calibration = {}

    def __len__(self):
        return len(self.fault_labels)

    def residuals(self, record, mode=None):
        return self._r[: len(record)]

    def streamer(self, mode=None):
        return _Streamer(self._r)


def synthetic_setup(n_samples, n_models, seed=0):
    """Residuals, a calibrated synthetic bank and a matching record."""
    rng = np.random.default_rng(seed)
    sigma = 1e-3
    faults = [f"f{i}" for i in range(1, n_models)]
    # synthetic signatures: groups of three faults sharing F-, some unique ones,
    # and an undetectable group
    patterns = [(0, 0, 0, 1), (1, 1, 1, 1), (0, 0, 1, 0), (0, 1, 0, 1), (0, 0, 0, 0)]
    signatures = {f: patterns[i % len(patterns)] for i, f in enumerate(faults)}
    # the true fault is f1 (signature F-): its model gets the small residuals
    shift = np.zeros((n_models, OUTPUTS))
    for i, f in enumerate(faults, start=1):
        shift[i] = np.array(signatures[f][1::2]) * -0.03 + np.array(signatures[f][0::2]) * 0.03
        shift[i] += rng.normal(0, 0.005, OUTPUTS)
    r = rng.normal(0, sigma, (n_samples, n_models, OUTPUTS))
    onset = n_samples // 2
    # before the onset: model i's residual is -shift_i; after: shift_true - shift_i
    r[:onset] -= shift[None]
    r[onset:] += (shift[1] - shift)[None]
    r[onset:, 0, 1] = np.minimum(r[onset:, 0, 1], -0.02)  # R_0 shows F- after the onset
    bank = SyntheticBank(r)
    det = ThresholdDetector.from_dict(
        {"kappa": 10.0, "sigma": [sigma] * OUTPUTS, "thresholds": [10 * sigma] * OUTPUTS}
    )
    write_calibration(bank, det, SignatureTable.from_signatures(signatures))
    t = np.arange(n_samples, dtype=np.float64)
    record = pd.DataFrame(
        {
            "t": t,
            "CV": 0.5 + 0.3 * np.sin(2 * np.pi * 0.01 * t),
            "P1": 0.8,
            "P2": 0.3,
            "T1": 0.4,
            "X": 0.45,
            "F": 0.5,
        }
    )
    return r, bank, record


def bench_stream_residuals(diagnoser, residuals):
    monitor = diagnoser.monitor()
    for x in residuals[:200]:  # warm-up (JIT compilation)
        monitor.update_residuals(x)
    monitor.reset()
    lat = np.empty(len(residuals), dtype=np.int64)
    clock = time.perf_counter_ns
    t0 = time.perf_counter()
    for i, x in enumerate(residuals):
        s = clock()
        monitor.update_residuals(x)
        lat[i] = clock() - s
    elapsed = time.perf_counter() - t0
    return {
        "samples_per_s": len(residuals) / elapsed,
        "latency_median_us": float(np.median(lat)) / 1e3,
        "latency_p99_us": float(np.percentile(lat, 99)) / 1e3,
        "diagnosis": monitor.diagnosis.most_probable,
    }


def bench_stream_samples(diagnoser, record):
    rows = [tuple(row) for row in record.itertuples(index=False)]
    monitor = diagnoser.monitor()
    for row in rows[:200]:
        monitor.update(row)
    monitor.reset()
    lat = np.empty(len(rows), dtype=np.int64)
    clock = time.perf_counter_ns
    t0 = time.perf_counter()
    for i, row in enumerate(rows):
        s = clock()
        monitor.update(row)
        lat[i] = clock() - s
    elapsed = time.perf_counter() - t0
    return {
        "samples_per_s": len(rows) / elapsed,
        "latency_median_us": float(np.median(lat)) / 1e3,
        "latency_p99_us": float(np.percentile(lat, 99)) / 1e3,
    }


def bench_batch(diagnoser, residuals, record, repeat=3):
    diagnoser.run_residuals(residuals[:100])  # warm-up
    best_kernel = best_run = best_table = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        diagnoser.run_residuals(residuals)
        best_kernel = min(best_kernel, time.perf_counter() - t0)
        t0 = time.perf_counter()
        res = diagnoser.run(record)
        best_run = min(best_run, time.perf_counter() - t0)
        t0 = time.perf_counter()
        res.to_pandas()
        best_table = min(best_table, time.perf_counter() - t0)
    n = len(residuals)
    return {
        "run_residuals_samples_per_s": n / best_kernel,
        "run_record_samples_per_s": n / best_run,
        "to_pandas_samples_per_s": n / best_table,
        "diagnosis": res.diagnosis.most_probable,
    }


def bench_memory(diagnoser, residuals, checkpoints):
    monitor = diagnoser.monitor()
    for x in residuals[:100]:
        monitor.update_residuals(x)
    monitor.reset()
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    out = []
    n = 0
    for stop in checkpoints:
        while n < stop:
            monitor.update_residuals(residuals[n % len(residuals)])
            n += 1
        current, peak = tracemalloc.get_traced_memory()
        out.append({"samples": stop, "current_bytes": current - base, "peak_bytes": peak - base})
    tracemalloc.stop()
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=20000)
    parser.add_argument("--models", type=int, default=20)
    parser.add_argument("--json", default=None, help="write the figures to this file")
    args = parser.parse_args(argv)
    residuals, bank, record = synthetic_setup(args.samples, args.models)
    results = {
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "n_models": args.models,
        "n_samples": args.samples,
        "cases": {},
    }
    print(f"decision engine, {args.models}-model synthetic bank, {args.samples} samples")
    for scheme, window in [("combined", 50.0), ("combined", None), ("hierarchical", 50.0)]:
        diagnoser = Diagnoser(bank, window=window, scheme=scheme)
        name = f"{scheme}, T={'inf' if window is None else f'{window:g} s'}"
        case = {
            "stream_residuals": bench_stream_residuals(diagnoser, residuals),
            "stream_samples": bench_stream_samples(diagnoser, record),
            "batch": bench_batch(diagnoser, residuals, record),
        }
        results["cases"][name] = case
        s, u, b = case["stream_residuals"], case["stream_samples"], case["batch"]
        print(f"\n[{name}]  final most probable: {b['diagnosis']}")
        print(
            f"  stream, update_residuals: {s['samples_per_s']:>10,.0f} samples/s  "
            f"median {s['latency_median_us']:.1f} us  p99 {s['latency_p99_us']:.1f} us"
        )
        print(
            f"  stream, update(sample):   {u['samples_per_s']:>10,.0f} samples/s  "
            f"median {u['latency_median_us']:.1f} us  p99 {u['latency_p99_us']:.1f} us"
        )
        print(f"  batch run_residuals:      {b['run_residuals_samples_per_s']:>10,.0f} samples/s")
        print(f"  batch run(record):        {b['run_record_samples_per_s']:>10,.0f} samples/s")
        print(f"  per-sample table:         {b['to_pandas_samples_per_s']:>10,.0f} samples/s")
    diagnoser = Diagnoser(bank, window=50.0)
    memory = bench_memory(diagnoser, residuals, [1_000, 10_000, 50_000, 200_000])
    results["monitor_memory"] = memory
    print("\nmonitor memory (tracemalloc, after reset) vs samples processed:")
    for m in memory:
        print(
            f"  {m['samples']:>8,} samples: current {m['current_bytes']:>7,} B, "
            f"peak {m['peak_bytes']:>7,} B"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
    return results


if __name__ == "__main__":
    main()
