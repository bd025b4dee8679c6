"""Speed and memory of the DAMADICS simulator.

Prints, in one run:
- the real-time factor (simulated seconds per wall second, one core) for a
  1500 s abrupt scenario and for a 24 h incipient scenario;
- the speed-up of the compiled kernel over the pure-Python reference;
- the wall time of all 44 benchmark scenarios on all cores;
- the peak memory (Python allocations and the process's resident set).

Run: ``python benchmarks/bench_simulator.py [--repeats 5] [--jobs N] [--skip-44]``.
Figures are medians of the repeats; the machine's other load shows in them.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import time
import tracemalloc

import numpy as np

from nnfdi.damadics import dgen_inputs, profile_for_mode, simulate, simulate_many
from nnfdi.damadics._params import NOISE_SIGMA
from nnfdi.damadics._reference import reference_run
from nnfdi.damadics.faults import fault_vector
from nnfdi.damadics.scenarios import SCENARIOS
from nnfdi.damadics.simulator import SimulationConfig


def _median_wall(fn, repeats: int) -> float:
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--skip-44", action="store_true", help="skip the 44-scenario run")
    args = parser.parse_args()

    simulate(5, noise=False)  # compile or load the cached kernel
    abrupt = profile_for_mode("f7", "abrupt-big")
    wall = _median_wall(lambda: simulate(1500, abrupt, seed=1), args.repeats)
    print(
        f"1500 s abrupt scenario (f7 big, noise on): {wall:.3f} s wall, "
        f"real-time factor {1500 / wall:,.0f}x"
    )

    day = profile_for_mode("f18", "incipient")
    wall_day = _median_wall(lambda: simulate(86400, day, seed=1), max(1, args.repeats // 2))
    print(
        f"24 h incipient scenario (f18, noise on): {wall_day:.2f} s wall, "
        f"real-time factor {86400 / wall_day:,.0f}x"
    )

    # Speed-up over the readable pure-Python reference on the same 20 s run.
    n_steps = 20 * 400
    inputs = dgen_inputs()
    rng = np.random.default_rng(0)
    cv_noise = NOISE_SIGMA * rng.standard_normal(n_steps)
    out_noise = NOISE_SIGMA * rng.standard_normal((n_steps // 400 + 1, 8))
    t0 = time.perf_counter()
    reference_run(
        n_steps,
        400,
        lambda t: tuple(inputs.at(t)),
        lambda t: fault_vector(t, []),
        True,
        cv_noise,
        out_noise,
    )
    wall_ref = time.perf_counter() - t0
    wall_kernel = _median_wall(lambda: simulate(20, None, inputs, seed=0), args.repeats)
    print(
        f"pure-Python reference: {20 / wall_ref:,.1f}x real time; compiled kernel "
        f"{20 / wall_kernel:,.0f}x; speed-up {wall_ref / wall_kernel:,.0f}x"
    )

    if not args.skip_44:
        configs = [
            SimulationConfig(duration_s=s.duration_s, faults=(s.profile,), seed=s.number, name=s.id)
            for s in SCENARIOS.values()
        ]
        total_s = sum(c.duration_s for c in configs)
        t0 = time.perf_counter()
        records = simulate_many(configs, n_jobs=args.jobs)
        wall_44 = time.perf_counter() - t0
        rows = sum(len(r) for r in records)
        print(
            f"all 44 scenarios ({total_s:,.0f} s simulated, {rows:,} samples) on "
            f"{args.jobs} threads: {wall_44:.1f} s wall "
            f"({total_s / wall_44:,.0f}x real time overall)"
        )
        del records

    tracemalloc.start()
    df = simulate(86400, day, seed=2)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    out_mb = df.memory_usage(deep=True).sum() / 2**20
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"peak Python allocations for a 24 h run: {peak / 2**20:.1f} MiB "
        f"(the 1 s output itself: {out_mb:.1f} MiB); process peak RSS {rss_mb:.0f} MiB"
    )


if __name__ == "__main__":
    main()
