"""Rich input signals for identifying models of the actuator.

The DGen sinusoids trace one closed curve through the operating range; a
model trained on them alone has seen a single phase relation between CV, P1
and P2. These generators cover the same ranges with other trajectories:
random-phase multisines and filtered random steps of CV, with P1, P2 and T1
varied within the benchmark's ranges. Each is seeded.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from nnfdi.damadics.inputs import InputSignals, series_inputs

__all__ = ["BENCHMARK_RANGES", "multisine_inputs", "random_step_inputs"]

# Ranges swept by the DGen sources (spec §3.3): CV 0.5 +- 0.25, P1 3.5 MPa
# +- 175 kPa, P2 2.6 MPa +- 26 kPa, T1 43 degC (a few degrees of play added).
BENCHMARK_RANGES = {
    "CV": (0.25, 0.75),
    "P1": (3.325e6, 3.675e6),
    "P2": (2.574e6, 2.626e6),
    "T1": (41.0, 45.0),
}
# Frequency bands [Hz] of each input's multisine: CV slow like DGen's 0.01 Hz,
# the pressures as fast as DGen's 0.1 Hz and 0.32 Hz, T1 very slow.
_BANDS = {"CV": (0.002, 0.03), "P1": (0.02, 0.15), "P2": (0.05, 0.35), "T1": (0.0005, 0.003)}
_TABLE_STEP_S = 0.05  # table resolution; far finer than the fastest component


def _check(duration_s: float, seed: int) -> None:
    if not np.isfinite(duration_s) or duration_s <= 0:
        raise ValueError(f"duration_s must be positive, got {duration_s}")
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")


def _multisine(t, low, high, band, n_components, rng):
    freqs = rng.uniform(band[0], band[1], n_components)
    phases = rng.uniform(0.0, 2.0 * np.pi, n_components)
    raw = np.sin(2.0 * np.pi * freqs[:, None] * t[None, :] + phases[:, None]).sum(axis=0)
    # Scale so that the sum spans [low, high] (peak factor of a random-phase multisine).
    span = np.max(np.abs(raw)) or 1.0
    return 0.5 * (low + high) + 0.5 * (high - low) * raw / span


def multisine_inputs(
    duration_s: float,
    random_state: int = 0,
    n_components: int = 5,
    ranges: dict[str, tuple[float, float]] | None = None,
) -> InputSignals:
    """Random-phase multisines of CV, P1, P2 and T1 within the benchmark ranges.

    Parameters
    ----------
    duration_s : float
        Length the signals must cover [s].
    random_state : int
        Seed of the frequencies and phases.
    n_components : int
        Sines per input.
    ranges : dict, optional
        ``{"CV": (low, high), ...}`` overriding :data:`BENCHMARK_RANGES`
        (CV fraction, P1 and P2 in Pa, T1 in degC).

    Returns
    -------
    InputSignals
        A series sampled every 0.05 s, interpolated by the simulator.
    """
    _check(duration_s, random_state)
    limits = {**BENCHMARK_RANGES, **(ranges or {})}
    rng = np.random.default_rng(np.random.SeedSequence([int(random_state), 1]))
    t = np.arange(0.0, duration_s + 1.0 + _TABLE_STEP_S, _TABLE_STEP_S)
    table = {"t": t}
    for name in ("CV", "P1", "P2", "T1"):
        low, high = limits[name]
        table[name] = _multisine(t, low, high, _BANDS[name], n_components, rng)
    return series_inputs(
        pd.DataFrame(table), description=f"multisine (seed {random_state}, {n_components} sines)"
    )


def random_step_inputs(
    duration_s: float,
    random_state: int = 0,
    hold_s: tuple[float, float] = (20.0, 120.0),
    ranges: dict[str, tuple[float, float]] | None = None,
) -> InputSignals:
    """Random steps of CV (held 20-120 s) with multisine P1, P2 and slow T1.

    Parameters
    ----------
    duration_s : float
        Length the signals must cover [s].
    random_state : int
        Seed.
    hold_s : (float, float)
        Range of the hold time of each CV level [s].
    ranges : dict, optional
        As in :func:`multisine_inputs`.
    """
    _check(duration_s, random_state)
    limits = {**BENCHMARK_RANGES, **(ranges or {})}
    rng = np.random.default_rng(np.random.SeedSequence([int(random_state), 2]))
    t = np.arange(0.0, duration_s + 1.0 + _TABLE_STEP_S, _TABLE_STEP_S)
    cv = np.empty_like(t)
    start = 0.0
    while start <= t[-1]:
        stop = start + rng.uniform(*hold_s)
        cv[(t >= start) & (t < stop)] = rng.uniform(*limits["CV"])
        start = stop
    table = {"t": t, "CV": cv}
    for name in ("P1", "P2", "T1"):
        low, high = limits[name]
        table[name] = _multisine(t, low, high, _BANDS[name], 4, rng)
    return series_inputs(pd.DataFrame(table), description=f"random CV steps (seed {random_state})")
