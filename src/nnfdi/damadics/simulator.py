"""Simulation of the DAMADICS actuator: the public wrapper of the compiled kernel."""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from nnfdi.damadics import _kernels as K
from nnfdi.damadics._params import (
    DEAD_VOLUME_M3,
    DIAPHRAGM_AREA_M2,
    GAS_R,
    GAS_T0_K,
    M_INIT_KG,
    NOISE_LABELS,
    NOISE_SIGMA,
    OUTPUT_NOISE_ORDER,
    P_ATM_PA,
    STEPS_PER_SECOND,
)
from nnfdi.damadics.faults import (
    FaultProfile,
    FaultSpecError,
    check_profiles,
    fault_vector,
    profile_arrays,
)
from nnfdi.damadics.inputs import InputError, InputSignals, dgen_inputs, series_inputs

__all__ = [
    "BASE_COLUMNS",
    "CHAMBER_AGE_SPAN",
    "EXTENDED_COLUMNS",
    "KERNEL_COLUMNS",
    "STATE_COLUMNS",
    "SimulationConfig",
    "chamber_age",
    "chamber_volume",
    "gas_ratio",
    "gas_ratio_at_age",
    "plan_simulation",
    "resolve_inputs",
    "run_config",
    "simulate",
    "simulate_many",
    "state_trace",
    "summarize",
]

KERNEL_COLUMNS = (
    "t",
    "CV",
    "P1",
    "P2",
    "T1",
    "X",
    "F",
    "Ps_Pa",
    "Ps_norm",
    "Pz_norm",
    "CVI_norm",
    "X_m",
    "Fv_tph",
    "Fv3_m3h",
    "F_tph",
    "Fvc_N",
)
"""Columns the kernel writes, in order (see :func:`simulate` for their meaning)."""

BASE_COLUMNS = KERNEL_COLUMNS[:7]
EXTENDED_COLUMNS = KERNEL_COLUMNS[7:]

CHUNK_STEPS = 200 * STEPS_PER_SECOND  # noise is drawn per 200 s of simulated time

ProgressCallback = Callable[[float, float], None]


def resolve_inputs(inputs: InputSignals | str | Path | pd.DataFrame | None) -> InputSignals:
    """Turn the ``inputs`` argument of :func:`simulate` into :class:`InputSignals`.

    ``None`` or ``"dgen"`` give the DGen sinusoids, ``"constant"`` the DGen
    mean operating point, ``"lublin"`` the real actuator-3 hour, a DataFrame
    or a path a user series.
    """
    from nnfdi.damadics.inputs import constant_inputs

    if inputs is None or (isinstance(inputs, str) and inputs == "dgen"):
        return dgen_inputs()
    if isinstance(inputs, InputSignals):
        return inputs
    if isinstance(inputs, str) and inputs == "constant":
        return constant_inputs()
    if isinstance(inputs, str) and inputs == "lublin":
        from nnfdi.damadics.data import lublin_actuator3_inputs

        return lublin_actuator3_inputs()
    if isinstance(inputs, pd.DataFrame | str | Path):
        return series_inputs(inputs)
    raise InputError(f"cannot use {type(inputs).__name__} as inputs")


@dataclass
class SimulationConfig:
    """Everything :func:`simulate` needs for one run (used by :func:`simulate_many`).

    Parameters are those of :func:`simulate`.
    """

    duration_s: float = 1500.0
    faults: Sequence[FaultProfile] = field(default_factory=tuple)
    inputs: InputSignals | str | Path | pd.DataFrame | None = None
    noise: bool = True
    seed: int = 0
    extended: bool = False
    name: str = ""
    held_gas_ratio: float | Sequence[tuple[float, float]] | None = None


def _noise_rng(seed: int, label: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), NOISE_LABELS[label]]))


def _normalise_faults(faults: FaultProfile | Iterable[FaultProfile] | None) -> list[FaultProfile]:
    if faults is None:
        return []
    if isinstance(faults, FaultProfile):
        return [faults]
    return check_profiles(faults)


def simulate(
    duration_s: float = 1500.0,
    faults: FaultProfile | Iterable[FaultProfile] | None = None,
    inputs: InputSignals | str | Path | pd.DataFrame | None = None,
    *,
    noise: bool = True,
    seed: int = 0,
    extended: bool = False,
    steps_per_sample: int = STEPS_PER_SECOND,
    progress: ProgressCallback | None = None,
    held_gas_ratio: float | Sequence[tuple[float, float]] | None = None,
) -> pd.DataFrame:
    """Simulate the DAMADICS actuator (DABLib v1.22) and sample its outputs.

    Parameters
    ----------
    duration_s : float
        Length of the record [s]: samples at t = 0, 1, ..., duration_s - 1
        (with the default 1 s sampling). Must be a positive whole number of
        sampling periods.
    faults : FaultProfile or iterable of FaultProfile, optional
        Fault time profiles (at most one per fault); none for the fault-free
        actuator. See :func:`nnfdi.damadics.profile_for_mode`.
    inputs : InputSignals, "dgen", "constant", "lublin", DataFrame or path, optional
        Input signals CV, P1, P2, T1 (default: the DGen sinusoids). A series
        must cover the whole record.
    noise : bool
        Transducer noise on (DABLib's DGen default) or off.
    seed : int
        Seed of the noise streams (one stream per transducer, derived from the
        seed and the DABLib source's own seed). Same seed, same numbers.
    extended : bool
        Also return the internal signals (ExtAct outputs and the physical
        flows), see Returns.
    steps_per_sample : int
        Output period in RK4 steps of 0.0025 s (default 400: 1 s, the
        benchmark's sampling). Mainly for tests.
    progress : callable, optional
        Called as ``progress(simulated_s, total_s)`` after each chunk.
    held_gas_ratio : float, sequence of (start_s, ratio) or None
        None (the default): DABLib's plant, whose chamber ages over long runs
        (its gas-law ratio p V / (m R T0) falls from 1, docs/simulator.md,
        "Long runs"). A ratio in (0, 1]: a plant of that age, whose chamber
        air mass is set to p V / (R T0 ratio) at t = 0 and every 200 s
        (the ageing in between is below 0.1 %). Pairs ``(start_s, ratio)``,
        the first at 0 and the starts increasing: that ratio from each
        start on, taking effect at the first 200 s boundary at or after it.
        For the training records of a model of the ageing plant; it changes
        DABLib's states, so the benchmark's records leave it None.

    Returns
    -------
    DataFrame
        ``t`` [s]; ``CV`` the undisturbed control value; ``P1, P2, T1, X, F`` the
        normalised transducer outputs P1', P2', T1', X', F' in [0, 1] (spans
        4 MPa, 4 MPa, 200 degC, 0.0381 m, 40 t/h); then one column ``fN`` per
        fault with a non-zero profile, holding the signed fault element f_N(t)
        the model saw. With ``extended``: ``Ps_Pa`` chamber pressure (gauge,
        Pa), ``Ps_norm`` its ExtAct measurement Ps' (span 1 MPa, with f14),
        ``Pz_norm`` supply Pz', ``CVI_norm`` positioner output CVI', ``X_m``
        rod position [m], ``Fv_tph`` valve flow [t/h], ``Fv3_m3h`` bypass flow
        [m3/h], ``F_tph`` total flow Fv + Fv3 as DABLib adds them, ``Fvc_N``
        plug force [N]. ``df.attrs`` records the settings.

    Notes
    -----
    Fixed-step RK4 with h = 0.0025 s and the held-signal semantics of the
    specification (§2.9). Faults are evaluated at each major step and held
    over its RK4 stages; inputs are continuous and evaluated at the stage
    times. Where DABLib lets the servomotor chamber empty (possible with
    extreme friction, e.g. f4 near 0.75), the air mass is floored at
    1e-7 kg and the absolute pressure at 1 Pa, and an empty chamber does
    not vent further; these guards are inactive in normal operation.

    Examples
    --------
    >>> from nnfdi.damadics import simulate, profile_for_mode
    >>> df = simulate(60, profile_for_mode("f18", "abrupt-big", onset_s=30), noise=False)
    >>> list(df.columns)
    ['t', 'CV', 'P1', 'P2', 'T1', 'X', 'F', 'f18']
    """
    profiles = _normalise_faults(faults)
    signals = resolve_inputs(inputs)
    steps_per_sample = int(steps_per_sample)
    n_samples = _sample_count(duration_s, steps_per_sample, signals, seed)

    hold = _gas_ratio_hold(held_gas_ratio, profiles)
    out = _run(signals, profiles, n_samples, steps_per_sample, noise, int(seed), progress,
               on_chunk=hold)  # fmt: skip
    columns = KERNEL_COLUMNS if extended else BASE_COLUMNS
    df = pd.DataFrame(out[:, : len(columns)], columns=list(columns))
    if steps_per_sample == STEPS_PER_SECOND:
        df["t"] = np.arange(n_samples, dtype=float)  # exact integers, not n*h rounding
    t = df["t"].to_numpy()
    for p in sorted(profiles, key=lambda q: q.number):
        if p.strength > 0.0:
            df[p.fault] = p.element(t)
    df.attrs.update(
        {
            "simulator": "nnfdi DABLib v1.22 port",
            "inputs": signals.description,
            "noise": bool(noise),
            "seed": int(seed),
            "faults": [_profile_dict(p) for p in profiles],
        }
    )
    if hold is not None:
        df.attrs["held_gas_ratio"] = [list(pair) for pair in hold.schedule]
    return df


class _GasRatioHold:
    """``on_chunk`` hook that puts the chamber's air mass back on a gas-law ratio."""

    def __init__(self, schedule, profiles):
        self.schedule = schedule
        self.starts = np.array([t for t, _ in schedule])
        self.profiles = profiles

    def __call__(self, t_s, state, memory):
        ratio = self.schedule[int(np.searchsorted(self.starts, t_s, side="right")) - 1][1]
        f10 = fault_vector(t_s, self.profiles)[9] if self.profiles else 0.0
        state[3] = state[2] * chamber_volume(memory, f10) / (GAS_R * GAS_T0_K * ratio)


def _gas_ratio_hold(held, profiles):
    """The hook of ``simulate(held_gas_ratio=...)``, None for DABLib's own plant."""
    if held is None:
        return None
    if isinstance(held, numbers.Real) and not isinstance(held, bool):
        held = [(0.0, held)]
    try:
        schedule = [(float(t), float(r)) for t, r in held]
    except (TypeError, ValueError):
        raise ValueError(
            f"held_gas_ratio must be a ratio or a sequence of (start_s, ratio) pairs, got {held!r}"
        ) from None
    starts = [t for t, _ in schedule]
    if (
        not schedule
        or starts[0] != 0.0
        or any(b <= a for a, b in zip(starts[:-1], starts[1:], strict=True))
    ):
        raise ValueError(f"held_gas_ratio's start times must begin at 0 and increase, got {starts}")
    bad = [r for _, r in schedule if not 0.0 < r <= 1.0]
    if bad:
        raise ValueError(f"held_gas_ratio's ratios must be in (0, 1], got {bad}")
    return _GasRatioHold(schedule, profiles)


def _sample_count(duration_s, steps_per_sample: int, signals: InputSignals, seed) -> int:
    """Check the arguments of a run and return its number of samples."""
    if steps_per_sample < 1:
        raise ValueError(f"steps_per_sample must be >= 1, got {steps_per_sample}")
    try:
        duration_s = float(duration_s)
    except (TypeError, ValueError):
        raise ValueError(f"duration_s must be a number, got {duration_s!r}") from None
    period_s = steps_per_sample / STEPS_PER_SECOND
    n_samples_f = duration_s / period_s
    if not math.isfinite(duration_s) or duration_s <= 0:
        raise ValueError(f"duration_s must be positive and finite, got {duration_s:g}")
    n_samples = int(round(n_samples_f))
    if abs(n_samples - n_samples_f) > 1e-9:
        raise ValueError(
            f"duration_s = {duration_s:g} is not a whole number of sampling periods "
            f"({period_s:g} s)"
        )
    last_t = (n_samples - 1) * period_s
    if last_t > signals.end_s + 1e-9:
        raise InputError(
            f"the input series ends at {signals.end_s:g} s but the record needs inputs "
            f"up to {last_t:g} s (duration {duration_s:g} s)"
        )
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return n_samples


def chamber_volume(memory: np.ndarray, f10: float = 0.0) -> float:
    """Chamber volume V = V0 + Aef X⁻ [m3] for a kernel memory array (10,)."""
    area = DIAPHRAGM_AREA_M2 * (1.0 - min(max(float(f10), 0.0), 1.0))
    return DEAD_VOLUME_M3 + area * float(memory[K.MEM_X])


def gas_ratio(state: np.ndarray, memory: np.ndarray, f10: float = 0.0) -> float:
    """Isothermal gas-law ratio p V / (m R T0) of a kernel state (6,) and memory (10,).

    1 when the chamber's pressure and air mass agree; see :func:`state_trace`.
    """
    return float(state[2] * chamber_volume(memory, f10) / (state[3] * GAS_R * GAS_T0_K))


#: Gas-law ratio lost over the chamber age 0 to 1: age 1 is a ratio of 0.3, which DABLib's
#: chamber reaches after about 300,000 s under DGen's inputs, where its drift levels off.
CHAMBER_AGE_SPAN = 0.7


def chamber_age(ratio):
    """The chamber age in [0, 1] of a gas-law ratio p V / (m R T0) (1: a new plant).

    The age is ``(1 - ratio) / CHAMBER_AGE_SPAN``, clipped to [0, 1]: the input of an
    age-aware NNFM(0) (``ModelBank.ageing_model``).

    Examples
    --------
    >>> from nnfdi.damadics.simulator import chamber_age, gas_ratio_at_age
    >>> round(float(chamber_age(0.65)), 6), round(float(gas_ratio_at_age(0.5)), 6)
    (0.5, 0.65)
    """
    return np.clip((1.0 - np.asarray(ratio, dtype=np.float64)) / CHAMBER_AGE_SPAN, 0.0, 1.0)


def gas_ratio_at_age(age):
    """The gas-law ratio p V / (m R T0) of a chamber age in [0, 1] (see :func:`chamber_age`)."""
    a = np.asarray(age, dtype=np.float64)
    if np.any(~np.isfinite(a)) or np.any(a < 0) or np.any(a > 1):
        raise ValueError(f"chamber ages must be in [0, 1], got {age!r}")
    return 1.0 - CHAMBER_AGE_SPAN * a


STATE_COLUMNS = ("t", "s1", "s2", "p_Pa", "m_kg", "v_m_s", "xi_m", "X_m", "gas_ratio")
"""Columns of :func:`state_trace`."""


def state_trace(
    duration_s: float,
    faults: FaultProfile | Iterable[FaultProfile] | None = None,
    inputs: InputSignals | str | Path | pd.DataFrame | None = None,
    *,
    noise: bool = True,
    seed: int = 0,
) -> pd.DataFrame:
    """Continuous states of the actuator every 200 s of a run.

    The run is the one :func:`simulate` makes with the same arguments (same
    numbers); this returns its internal state instead of its outputs.

    Parameters
    ----------
    duration_s, faults, inputs, noise, seed
        As in :func:`simulate`.

    Returns
    -------
    DataFrame
        One row at t = 0, 200, 400, ... s (the kernel's chunk boundaries) and
        one at the end of the run. Columns :data:`STATE_COLUMNS`: ``t`` [s];
        set-point lags ``s1``, ``s2``; chamber pressure ``p_Pa`` [Pa,
        absolute]; chamber air mass ``m_kg`` [kg]; rod velocity ``v_m_s``
        [m/s]; friction-integrator position ``xi_m`` [m]; rod position
        ``X_m`` [m] of the previous major step (DABLib's Memory X⁻); and
        ``gas_ratio`` = p V / (m R T0) with V = V0 + Aef X⁻, which is 1 while
        pressure and air mass agree with the isothermal gas law.

    Notes
    -----
    DABLib integrates the chamber pressure and the air mass as two states
    (spec §2.3): the pressure's volume term uses the velocity v of the
    friction integrator, while the volume itself follows the rod position X
    behind the friction backlash. Each reversal of the rod inside the
    backlash band therefore moves ``gas_ratio`` away from 1; under DGen
    inputs it falls by about 0.4 % per 1000 s (docs/simulator.md, "Long
    runs"). Without friction (f4 = -1) it stays at 1 to about 1e-6.

    Examples
    --------
    >>> from nnfdi.damadics.simulator import state_trace
    >>> states = state_trace(401, noise=False)
    >>> list(states["t"])
    [0.0, 200.0, 400.0, 400.0025]
    >>> bool(abs(states["gas_ratio"].iloc[0] - 1.0) < 1e-12)
    True
    """
    profiles = _normalise_faults(faults)
    signals = resolve_inputs(inputs)
    n_samples = _sample_count(duration_s, STEPS_PER_SECOND, signals, seed)
    rows: list[tuple[float, ...]] = []

    def record(t_s: float, state: np.ndarray, memory: np.ndarray) -> None:
        ratio = gas_ratio(state, memory, fault_vector(t_s, profiles)[9])
        rows.append((t_s, *(float(v) for v in state), float(memory[K.MEM_X]), ratio))

    _run(signals, profiles, n_samples, STEPS_PER_SECOND, noise, int(seed), None, on_chunk=record)
    return pd.DataFrame(rows, columns=list(STATE_COLUMNS))


def _profile_dict(p: FaultProfile) -> dict:
    return {
        "fault": p.fault,
        "strength": p.strength,
        "direction": p.direction,
        "onset_s": p.onset_s,
        "ramp_s": p.ramp_s,
        "end_s": None if math.isinf(p.end_s) else p.end_s,
    }


def initial_state() -> tuple[np.ndarray, np.ndarray]:
    """Initial continuous state (6,) and memory (10,) of the kernel (spec §2.9)."""
    state = np.array([0.0, 0.0, P_ATM_PA, M_INIT_KG, 0.0, 0.0])
    memory = np.zeros(K.N_MEMORY)
    memory[K.MEM_CONTACT] = -1.0  # no velocity reset at the first evaluation
    return state, memory


def _run(
    signals: InputSignals,
    profiles: Sequence[FaultProfile],
    n_samples: int,
    steps_per_sample: int,
    noise: bool,
    seed: int,
    progress: ProgressCallback | None,
    cv_noise_override: np.ndarray | None = None,
    out_noise_override: np.ndarray | None = None,
    on_chunk: Callable[[float, np.ndarray, np.ndarray], None] | None = None,
    initial: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Drive the kernel chunk by chunk; memory stays proportional to the output.

    ``on_chunk(t_s, state, memory)``, if given, is called before the first
    chunk and after each one with the time the state belongs to (the next
    step's t) and the kernel's state (6,) and memory (10,) arrays; it may read
    them (see :func:`state_trace`) or change them in place (experiments).
    ``initial = (state, memory)`` starts from copies of those arrays instead
    of :func:`initial_state` (time still starts at 0).
    """
    n_steps = (n_samples - 1) * steps_per_sample + 1
    if initial is None:
        state, memory = initial_state()
    else:
        state = np.array(initial[0], dtype=float)
        memory = np.array(initial[1], dtype=float)
    faults = profile_arrays(profiles)
    out = np.zeros((n_samples, K.N_OUT))
    if out_noise_override is not None:
        out_noise = np.ascontiguousarray(out_noise_override, dtype=float)
    elif noise:
        out_noise = np.empty((n_samples, len(OUTPUT_NOISE_ORDER)))
        for j, label in enumerate(OUTPUT_NOISE_ORDER):
            out_noise[:, j] = NOISE_SIGMA * _noise_rng(seed, label).standard_normal(n_samples)
    else:
        out_noise = np.zeros((n_samples, len(OUTPUT_NOISE_ORDER)))
    cv_rng = _noise_rng(seed, "CV")
    total_s = (n_steps - 1) / STEPS_PER_SECOND
    first = 0
    if on_chunk is not None:
        on_chunk(0.0, state, memory)
    while first < n_steps:
        count = min(CHUNK_STEPS, n_steps - first)
        if cv_noise_override is not None:
            cv_noise = np.ascontiguousarray(cv_noise_override[first : first + count], dtype=float)
        elif noise:
            cv_noise = NOISE_SIGMA * cv_rng.standard_normal(count)
        else:
            cv_noise = np.zeros(count)
        K._run_chunk(
            first,
            count,
            steps_per_sample,
            state,
            memory,
            signals.mode_code,
            signals.sine,
            signals.table_t,
            signals.table_values,
            faults,
            bool(noise),
            cv_noise,
            out_noise,
            out,
        )
        first += count
        if on_chunk is not None:
            on_chunk(first / STEPS_PER_SECOND, state, memory)
        if progress is not None:
            progress(min(first / STEPS_PER_SECOND, total_s), total_s)
    return out


def simulate_many(
    configs: Sequence[SimulationConfig],
    n_jobs: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    scheduler=None,
) -> list[pd.DataFrame]:
    """Run several simulations in parallel threads (the kernel releases the GIL).

    Parameters
    ----------
    configs : sequence of SimulationConfig
        One per run.
    n_jobs : int, optional
        Number of threads (default: all cores), also those of the local Dask
        cluster's worker with ``scheduler="local"``.
    progress : callable, optional
        Called as ``progress(done, total)`` whenever a run finishes.
    scheduler : None, "local", address or distributed.Client, optional
        Run each simulation as a task of :func:`nnfdi.campaign.run_tasks`
        instead of in a thread pool: ``"local"`` a ``LocalCluster`` of one
        worker with ``n_jobs`` threads in this process (the kernel releases
        the GIL, so threads need no process of their own), an address
        (``tcp://host:8786``) or a client an existing cluster. None
        (default): a thread pool. Same records either way.

    Returns
    -------
    list of DataFrame
        In the order of ``configs``.
    """
    configs = list(configs)
    for c in configs:
        if not isinstance(c, SimulationConfig):
            raise TypeError(f"expected SimulationConfig, got {type(c).__name__}")
    n_jobs = (os.cpu_count() or 1) if n_jobs is None else int(n_jobs)
    if n_jobs < 1:
        raise ValueError(f"n_jobs must be >= 1, got {n_jobs}")

    if not configs:
        return []
    # Longest first, so that one long run does not start last (Dask too starts tasks in the
    # order they come).
    order = sorted(range(len(configs)), key=lambda i: -configs[i].duration_s)
    results: list[pd.DataFrame | None] = [None] * len(configs)
    if scheduler is None or scheduler == "local":
        # Compile (or load from cache) once here, before the threads (of the pool, or of the
        # local cluster's worker in this process) start.
        simulate(2, noise=False)
    if scheduler is not None:
        from nnfdi.campaign import Task, run_tasks

        tasks = [Task(run_config, {"config": configs[i]}, label=configs[i].name or f"run {i}")
                 for i in order]  # fmt: skip
        done = run_tasks(tasks, jobs=n_jobs, scheduler=scheduler, progress=progress,
                         processes=False)  # fmt: skip
        done.raise_for_failures("simulations")
        for i, record in zip(order, done.results, strict=True):
            results[i] = record
        return results  # type: ignore[return-value]
    with ThreadPoolExecutor(max_workers=n_jobs) as pool:
        futures = {pool.submit(run_config, configs[i]): i for i in order}
        done = 0
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            done += 1
            if progress is not None:
                progress(done, len(configs))
    return results  # type: ignore[return-value]


def plan_simulation(
    *,
    fault: str | None = None,
    mode: str | None = None,
    strength: float | None = None,
    onset_s: float = 900.0,
    ramp_s: float | None = None,
    end_s: float | None = None,
    duration_s: float | None = None,
    scenario: str | int | None = None,
    direction: int | None = None,
    inputs: InputSignals | str | Path | pd.DataFrame | None = None,
    noise: bool = True,
    seed: int = 0,
    extended: bool = False,
) -> SimulationConfig:
    """Build one run's settings from the options of ``nnfdi simulate``.

    Parameters
    ----------
    fault : str, optional
        ``"f1"`` .. ``"f19"``; none for a fault-free run.
    mode : str, optional
        Benchmark mode of the fault. Without ``mode`` and ``strength`` the
        fault runs in its biggest abrupt mode (its incipient mode where it has
        no abrupt one).
    strength : float, optional
        Maximal strength in [0, 1]; with ``mode`` it overrides the mode's
        strength, alone it gives a user profile (abrupt unless ``ramp_s``).
        A negative value, for a fault whose element may be negative, is the
        element itself (:func:`~nnfdi.damadics.faults.signed_strength`).
    onset_s, ramp_s, end_s : float
        FGen From, development time and To [s] (``end_s`` None: never).
    duration_s : float, optional
        Record length [s]; default the scenario's horizon, else 1500 s for
        abrupt and fault-free runs and onset + ramp + 600 s for ramps.
    scenario : str or int, optional
        A benchmark scenario (id or number); exclusive with the fault options.
    direction : int, optional
        +1 or -1, the fault's direction; default DGen's (-1 for f12, f14, f19).
    inputs, noise, seed, extended
        As in :func:`simulate`.

    Returns
    -------
    SimulationConfig
    """
    from nnfdi.damadics.faults import fault_info, profile_for_mode, signed_strength
    from nnfdi.damadics.scenarios import get_scenario

    end = math.inf if end_s is None else float(end_s)
    if scenario is not None:
        if fault is not None or mode is not None or strength is not None or direction is not None:
            raise FaultSpecError(
                "give either a scenario or --fault/--mode/--strength/--direction, not both"
            )
        sc = get_scenario(scenario)
        profiles: list[FaultProfile] = [sc.profile]
        default_duration = sc.duration_s
        name = sc.id
    elif fault is None:
        if mode is not None or strength is not None or direction is not None:
            raise FaultSpecError("--mode, --strength and --direction need --fault")
        profiles = []
        default_duration = 1500.0
        name = "fault-free"
    else:
        info = fault_info(fault)
        if mode is None and strength is None:
            mode = "abrupt-big" if "abrupt-big" in info.modes else "incipient"
        size = None
        if strength is not None:
            size, direction = signed_strength(info.label, strength, direction)
        if mode is not None:
            profile = profile_for_mode(info.label, mode, onset_s, ramp_s, end, size, direction)
        else:
            profile = FaultProfile(info.label, size, onset_s, ramp_s or 0.0, end, direction)
        profiles = [profile]
        ramp = profile.ramp_s
        default_duration = 1500.0 if ramp == 0 else onset_s + min(ramp, 84000.0) + 600.0
        name = f"{info.label}-{mode}" if mode else f"{info.label}-s{strength:g}"
    return SimulationConfig(
        duration_s=default_duration if duration_s is None else duration_s,
        faults=tuple(profiles),
        inputs=inputs,
        noise=noise,
        seed=seed,
        extended=extended,
        name=name,
    )


def run_config(config: SimulationConfig, progress: ProgressCallback | None = None) -> pd.DataFrame:
    """Run one :class:`SimulationConfig` (see :func:`simulate`)."""
    df = simulate(
        config.duration_s,
        config.faults,
        config.inputs,
        noise=config.noise,
        seed=config.seed,
        extended=config.extended,
        progress=progress,
        held_gas_ratio=config.held_gas_ratio,
    )
    df.attrs["name"] = config.name
    return df


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """Per-column statistics of a simulated record (min, mean, max, std)."""
    cols = [c for c in df.columns if c != "t"]
    return pd.DataFrame(
        {
            "column": cols,
            "min": [df[c].min() for c in cols],
            "mean": [df[c].mean() for c in cols],
            "max": [df[c].max() for c in cols],
            "std": [df[c].std() for c in cols],
        }
    )
