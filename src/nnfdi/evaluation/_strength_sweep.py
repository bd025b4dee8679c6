"""Isolation and size by strength: sweeps of fault strengths and what a perfect residual sees.

:func:`separability_table` measures, with the noise-free simulator, which
(fault, strength) pairs are visible and which can be told from every other
fault at any strength (the analysis of ``shared/spec/observability-dgen.md``,
rerun with the project's simulator). :func:`strength_sweep` diagnoses
simulated runs of every fault over a grid of strengths and seeds with a
calibrated bank and tabulates, per run, the decision and the size estimate;
:func:`sweep_summary` reduces that table to the rates docs/strength.md and the
report quote.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable

import numpy as np
import pandas as pd

from nnfdi.damadics import FaultProfile, SimulationConfig, simulate_many
from nnfdi.damadics.faults import FAULTS, fault_info
from nnfdi.damadics.records import record_seed, with_pressure
from nnfdi.defaults import DETECTION_CONFIRMATION

__all__ = [
    "SENSOR_SIGMA",
    "SWEEP_STRENGTHS",
    "separability_table",
    "strength_sweep",
    "sweep_confusion",
    "sweep_summary",
    "visible_effect",
]

#: Standard deviation of DABLib's transducer noise on X' and F' (normalised units).
SENSOR_SIGMA = 0.00141
#: Strengths of the sweep: 0.1 to 1.0 in steps of 0.1.
SWEEP_STRENGTHS = tuple(round(0.1 * k, 1) for k in range(1, 11))
_VISIBLE_SIGMAS = 10.0
_SEPARABLE_SIGMAS = 2.0


def visible_effect(effect_x, effect_f):
    """Whether a fault's largest change of X' and F' (normalised units, from noise-free
    twin runs) is one a perfect residual sees: more than 10 sensor sigmas; None when
    neither is known."""
    known = [float(e) for e in (effect_x, effect_f) if e is not None and np.isfinite(e)]
    if not known:
        return None
    return max(known) > _VISIBLE_SIGMAS * SENSOR_SIGMA


def _fault_run(label, strength, onset_s, duration_s, noise, seed, name):
    info = fault_info(label)
    profile = FaultProfile(info.label, float(strength), onset_s=onset_s)
    return SimulationConfig(duration_s, (profile,), None, noise, seed, extended=True, name=name)


def separability_table(
    strengths: Iterable[float] | None = None,
    duration_s: float = 700.0,
    onset_s: float = 100.0,
    settle_s: float = 10.0,
    faults: Iterable[str] | None = None,
    jobs: int | None = None,
) -> pd.DataFrame:
    """Which (fault, strength) pairs a perfect residual can see and tell apart.

    Every fault runs constant from ``onset_s`` at each strength, DGen inputs,
    noise off; the outputs X', F' from ``onset_s + settle_s`` on are compared
    with the fault-free run and with every run of every other fault.

    Parameters
    ----------
    strengths : iterable of float, optional
        Default 0.05 to 1.0 in steps of 0.05 (the spec's grid).
    duration_s, onset_s, settle_s : float
        Run length, fault onset and the time left out after it [s].
    faults : iterable of str, optional
        Default all 19.
    jobs : int, optional
        Simulation threads.

    Returns
    -------
    pandas.DataFrame
        One row per (fault, strength): ``max_effect_sigma`` (largest
        |dX'| or |dF'| from the fault-free run, in sensor sigmas),
        ``visible`` (above 10 sigma), ``nearest_fault``, ``nearest_strength``
        and ``nearest_rms_sigma`` (the smallest RMS difference in (X', F')
        to another fault at any strength), ``separable`` (above 2 sigma).
    """
    levels = (
        [round(0.05 * k, 2) for k in range(1, 21)]
        if strengths is None
        else [float(s) for s in strengths]
    )
    labels = list(FAULTS) if faults is None else [fault_info(f).label for f in faults]
    configs = [SimulationConfig(duration_s, (), None, False, 0, name="fault-free")]
    keys = []
    for label in labels:
        for s in levels:
            configs.append(_fault_run(label, s, onset_s, duration_s, False, 0, f"{label}@{s}"))
            keys.append((label, s))
    records = simulate_many(configs, n_jobs=jobs)
    t = records[0]["t"].to_numpy()
    keep = t >= onset_s + settle_s
    outputs = np.stack([r[["X", "F"]].to_numpy()[keep] for r in records])
    free, runs = outputs[0], outputs[1:]
    effect = np.abs(runs - free).max(axis=(1, 2)) / SENSOR_SIGMA
    flat = runs.reshape(len(runs), -1)
    sq = (flat**2).sum(axis=1)
    dist2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * flat @ flat.T, 0.0)
    rms = np.sqrt(dist2 / flat.shape[1]) / SENSOR_SIGMA
    fault_of = np.array([k[0] for k in keys])
    rows = []
    for i, (label, s) in enumerate(keys):
        other = fault_of != label
        j = int(np.flatnonzero(other)[np.argmin(rms[i, other])])
        rows.append(
            {
                "fault": label,
                "strength": s,
                "max_effect_sigma": float(effect[i]),
                "visible": bool(effect[i] > _VISIBLE_SIGMAS),
                "nearest_fault": keys[j][0],
                "nearest_strength": keys[j][1],
                "nearest_rms_sigma": float(rms[i, j]),
                "separable": bool(effect[i] > _VISIBLE_SIGMAS and rms[i, j] > _SEPARABLE_SIGMAS),
            }
        )
    return pd.DataFrame(rows)


def strength_sweep(
    bank,
    strengths: Iterable[float] = SWEEP_STRENGTHS,
    seeds: Iterable[int] = (0, 1, 2),
    faults: Iterable[str] | None = None,
    noise: bool = True,
    duration_s: float = 1500.0,
    onset_s: float = 900.0,
    window_s: float = 50.0,
    start_s: float = 20.0,
    random_state: int = 0,
    jobs: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    scheduler=None,
    bank_path=None,
    confirmation: int = DETECTION_CONFIRMATION,
    vote_window: float | None = None,
) -> pd.DataFrame:
    """Diagnose abrupt faults over a grid of strengths and seeds.

    Parameters
    ----------
    bank : ModelBank
        Calibrated bank (strength-aware or fixed-strength models).
    strengths : iterable of float
        Fault strengths, in each fault's DGen direction.
    seeds : iterable of int
        Noise seeds (each run's seed also depends on the fault and strength).
    faults : iterable of str, optional
        Faults to run; default every faulty model of the bank.
    noise : bool
        Transducer noise.
    duration_s, onset_s : float
        Run length and abrupt onset [s] (the benchmark's 1500 s and 900 s).
    window_s : float
        Window T of the decision [s].
    start_s : float
        Samples before this time are left out (the start-up transient).
    random_state : int
        Base seed of the runs (never a training or calibration seed).
    jobs : int, optional
        Simulation threads.
    progress : callable, optional
        ``progress(done, total)`` after each diagnosed run.
    scheduler : None, "local", address or distributed.Client, optional
        With ``bank_path``: each run (simulation and diagnosis) is a task of
        :func:`nnfdi.campaign.run_tasks` there (``jobs`` worker processes of
        a ``"local"`` cluster). Without ``bank_path``, only the simulations
        run there. None: simulations in threads, diagnoses here. Same rows.
    bank_path : str or Path, optional
        The folder ``bank`` was read from, for the workers.
    confirmation : int
        Detection confirmation of the diagnoses (``nnfdi.fdi.Diagnoser``).
    vote_window : float or None
        Isolation vote of the diagnoses [s] (``nnfdi.fdi.Diagnoser``; None:
        ``window_s``).

    Returns
    -------
    pandas.DataFrame
        One row per run: ``fault, strength, seed, detected, detection_time,
        most_probable, right`` (the most probable fault at the end is the
        true one), ``probability, confidence, ambiguous`` (comma-separated),
        ``right_in_ambiguous``, ``isolation_rate`` (share of the samples from
        detection to the end whose most probable fault is the true one),
        ``strength_estimate, strength_low, strength_high, size_error``
        (absolute), ``in_interval`` and ``growth_reported`` (a growth of the
        most probable fault is reported at the end; the sweep's faults are
        abrupt, so any is false).
    """
    labels = [f for f in bank.fault_labels[1:]] if faults is None else list(faults)
    levels = [float(s) for s in strengths]
    configs, keys = [], []
    for label in labels:
        number = fault_info(label).number
        for k, s in enumerate(levels):
            for seed in seeds:
                run_seed = record_seed(random_state, number, "test", 1000 * int(seed) + k)
                name = f"{label}@{s:g}#{seed}"
                configs.append(_fault_run(label, s, onset_s, duration_s, noise, run_seed, name))
                keys.append((label, s, int(seed)))
    if scheduler is not None and bank_path is not None:
        from nnfdi.campaign import Task, run_tasks

        tasks = [
            Task(_sweep_run, {"bank": str(bank_path), "config": c, "label": label, "strength": s,
                              "seed": seed, "window_s": window_s, "start_s": start_s,
                              "confirmation": confirmation, "vote_window": vote_window},
                 label=c.name)
            for c, (label, s, seed) in zip(configs, keys, strict=True)
        ]  # fmt: skip
        done = run_tasks(tasks, jobs=jobs, scheduler=scheduler, progress=progress)
        done.raise_for_failures("sweep runs")
        return pd.DataFrame(done.results)
    records = simulate_many(configs, n_jobs=jobs, scheduler=scheduler)
    rows = []
    for done, ((label, s, seed), record) in enumerate(zip(keys, records, strict=True), start=1):
        rows.append(_diagnosed_row(bank, record, label, s, seed, window_s, start_s,
                                   confirmation, vote_window))  # fmt: skip
        if progress is not None:
            progress(done, len(keys))
    return pd.DataFrame(rows)


def _diagnosed_row(bank, record, label, strength, seed, window_s, start_s,
                   confirmation=DETECTION_CONFIRMATION, vote_window=None) -> dict:  # fmt: skip
    """Diagnose one run of :func:`strength_sweep` and tabulate it."""
    from nnfdi.workflows import diagnose_record

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        record = with_pressure(record)  # for a bank with Ps'
        result = diagnose_record(bank, record, window=window_s, start_s=start_s,
                                 confirmation=confirmation, vote_window=vote_window)  # fmt: skip
    return _run_row(result, label, strength, seed)


def _sweep_run(bank, config, label, strength, seed, window_s, start_s,
               confirmation=DETECTION_CONFIRMATION, vote_window=None) -> dict:  # fmt: skip
    """Simulate and diagnose one run of :func:`strength_sweep` (a campaign task; ``bank`` is
    the path of its folder, read once per worker process)."""
    from nnfdi.damadics.simulator import run_config

    from ._runs import cached_bank

    record = run_config(config)
    return _diagnosed_row(cached_bank(bank), record, label, strength, seed, window_s, start_s,
                          confirmation, vote_window)  # fmt: skip


def _run_row(result, label, strength, seed):
    d = result.diagnosis
    after = result.detected
    rate = float(np.mean(result.most_probable[after] == label)) if after.any() else 0.0
    est = d.strength if d.most_probable == label else None
    low = d.strength_low if est is not None else None
    high = d.strength_high if est is not None else None
    return {
        "fault": label,
        "strength": strength,
        "seed": seed,
        "detected": d.detected,
        "detection_time": d.detection_time,
        "most_probable": d.most_probable,
        "right": d.most_probable == label,
        "probability": d.probability,
        "confidence": d.confidence,
        "ambiguous": ",".join(d.ambiguous),
        "right_in_ambiguous": label in d.ambiguous,
        "isolation_rate": rate,
        "strength_estimate": est,
        "strength_low": low,
        "strength_high": high,
        "size_error": None if est is None else abs(est - strength),
        "in_interval": None if est is None else bool(low <= strength <= high),
        "growth_reported": d.growth_per_hour is not None,
    }


def _pair_flags(sweep: pd.DataFrame, separability: pd.DataFrame) -> pd.DataFrame:
    """The sweep with the ``visible`` and ``separable`` flags of its (fault, strength)."""
    sep = separability.copy()
    sep["key"] = list(zip(sep["fault"], sep["strength"].round(2), strict=True))
    flags = sep.set_index("key")[["visible", "separable"]]
    keys = list(zip(sweep["fault"], sweep["strength"].round(2), strict=True))
    missing = [k for k in set(keys) if k not in flags.index]
    if missing:
        raise ValueError(f"the separability table lacks {sorted(missing)[:3]} ...")
    out = sweep.copy()
    out["visible"] = flags.loc[keys, "visible"].to_numpy()
    out["separable"] = flags.loc[keys, "separable"].to_numpy()
    return out


def sweep_summary(sweep: pd.DataFrame, separability: pd.DataFrame | None = None) -> dict:
    """Rates of a strength sweep.

    A (fault, strength) pair counts as right when the most probable fault at
    the end is the true one in the majority of its seeds.

    Parameters
    ----------
    sweep : pandas.DataFrame
        From :func:`strength_sweep`.
    separability : pandas.DataFrame, optional
        From :func:`separability_table`, covering the sweep's pairs; adds the
        rates over the visible and the separable pairs.

    Returns
    -------
    dict
        ``runs``, ``pairs``; ``right_pairs`` (share of pairs right),
        ``right_runs``, ``in_ambiguous_runs`` (the true fault among the named
        ambiguous set), ``median_size_error`` and ``interval_coverage`` over
        runs whose most probable fault is right, ``mean_isolation_rate``; with
        ``separability`` also ``visible_pairs``, ``right_visible_pairs``,
        ``separable_pairs``, ``right_separable_pairs``, and
        ``named_visible_pairs``, ``named_separable_pairs``: the share of those
        pairs whose true fault is named (in the ambiguous set) in the majority
        of their seeds.
    """
    df = sweep if separability is None else _pair_flags(sweep, separability)
    pairs = df.groupby(["fault", "strength"])
    right = pairs["right"].mean() > 0.5
    named = pairs["right_in_ambiguous"].mean() > 0.5
    ok = df[df["right"] & df["size_error"].notna()]
    out = {
        "runs": int(len(df)),
        "pairs": int(len(right)),
        "right_pairs": float(right.mean()) if len(right) else float("nan"),
        "right_runs": float(df["right"].mean()),
        "in_ambiguous_runs": float(df["right_in_ambiguous"].mean()),
        "median_size_error": float(ok["size_error"].median()) if len(ok) else float("nan"),
        "interval_coverage": float(ok["in_interval"].astype(bool).mean())
        if len(ok)
        else float("nan"),
        "mean_isolation_rate": float(df["isolation_rate"].mean()),
        "growth_reported_runs": float(df["growth_reported"].mean()),
    }
    if separability is not None:
        flags = pairs[["visible", "separable"]].first()
        for name in ("visible", "separable"):
            sel = flags[name].to_numpy(dtype=bool)
            out[f"{name}_pairs"] = int(sel.sum())
            for kind, rate in (("right", right), ("named", named)):
                out[f"{kind}_{name}_pairs"] = (
                    float(rate.to_numpy()[sel].mean()) if sel.any() else float("nan")
                )
    return out


def sweep_confusion(sweep: pd.DataFrame) -> pd.DataFrame:
    """Confusion matrix of a sweep: true fault (rows) by most probable fault (columns)."""
    order = list(dict.fromkeys(sweep["fault"]))
    cols = order + sorted(set(sweep["most_probable"]) - set(order))
    table = pd.crosstab(sweep["fault"], sweep["most_probable"])
    return table.reindex(index=order, columns=cols, fill_value=0)
