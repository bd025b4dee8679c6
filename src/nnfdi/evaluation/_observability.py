"""What the chamber-pressure measurement Ps' adds: f14 is invisible in X and F.

f14 (pressure sensor fault) changes only the measurement Ps' (column
``Ps_norm`` of ``simulate(..., extended=True)``). This module measures the
effect of f14 on X, F and Ps' and tries the simplest residual on Ps': a
linear fault-free model of Ps' from CV, X and their previous samples,
fitted by least squares on one fault-free record, thresholded at kappa
times the standard deviation of its residual on another fault-free record.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from nnfdi.damadics import SimulationConfig, profile_for_mode, simulate_many
from nnfdi.damadics.records import record_seed

__all__ = ["ps_regressors", "ps_residual_analysis"]

_MODES = ("abrupt-small", "abrupt-medium", "abrupt-big")


def ps_regressors(df: pd.DataFrame) -> np.ndarray:
    """Regressors of the linear Ps' model: 1, CV, X, F, P1, P2 at t and t - 1.

    Returns
    -------
    ndarray of shape (n_samples - 1, 11)
    """
    cols = [df[c].to_numpy(dtype=float) for c in ("CV", "X", "F", "P1", "P2")]
    now = [c[1:] for c in cols]
    prev = [c[:-1] for c in cols]
    return np.column_stack([np.ones(len(df) - 1), *now, *prev])


def ps_residual_analysis(
    noise: bool,
    kappa: float = 10.0,
    duration_s: float = 1500.0,
    onset_s: float = 900.0,
    discard_s: float = 20.0,
    random_state: int = 0,
    jobs: int = 1,
) -> dict:
    """Effect of f14 on X, F, Ps' and a threshold test on a Ps' residual.

    Parameters
    ----------
    noise : bool
        Transducer noise of every run.
    kappa : float
        Threshold S = kappa * sigma of the Ps' residual.
    duration_s, onset_s : float
        Length of the f14 runs and their onset [s] (Step-I timing).
    discard_s : float
        Start-up transient dropped [s].
    random_state : int
        Base seed.
    jobs : int
        Simulation threads.

    Returns
    -------
    dict
        ``sigma``, ``threshold`` of the Ps' residual; ``noise_std_Ps``; and
        per mode: ``effect_X``, ``effect_F``, ``effect_Ps`` (largest change
        caused by f14, same seed), ``detected``, ``detection_delay`` of the
        Ps' residual test.
    """
    seeds = [record_seed(random_state, 14, "calibrate", 500 + k) for k in range(3)]
    configs = [
        SimulationConfig(duration_s, (), None, noise, seeds[0], extended=True),
        SimulationConfig(duration_s, (), None, noise, seeds[1], extended=True),
        SimulationConfig(duration_s, (), None, False, seeds[2], extended=True),
    ]
    for mode in _MODES:
        configs.append(
            SimulationConfig(
                duration_s,
                (profile_for_mode("f14", mode, onset_s),),
                None,
                noise,
                seeds[1],
                extended=True,
            )
        )
    frames = [
        df[df["t"] >= discard_s].reset_index(drop=True) for df in simulate_many(configs, jobs)
    ]
    fit, free, clean = frames[:3]
    coef, *_ = np.linalg.lstsq(ps_regressors(fit), fit["Ps_norm"].to_numpy()[1:], rcond=None)

    def residual(df):
        return df["Ps_norm"].to_numpy()[1:] - ps_regressors(df) @ coef

    sigma = float(np.std(residual(free)))
    threshold = kappa * sigma
    out = {
        "noise": noise,
        "kappa": kappa,
        "sigma": sigma,
        "threshold": threshold,
        "noise_std_Ps": float(np.std(free["Ps_norm"].to_numpy() - clean["Ps_norm"].to_numpy()))
        if noise
        else 0.0,
        "false_alarms": int(np.sum(np.abs(residual(free)) > threshold)),
        "modes": {},
    }
    t = free["t"].to_numpy()[1:]
    after = t >= onset_s
    for mode, df in zip(_MODES, frames[3:], strict=True):
        r = residual(df)
        alarm = np.abs(r) > threshold
        first = np.flatnonzero(alarm & after)
        eff = {
            f"effect_{c}": float(np.max(np.abs(df[c].to_numpy() - free[c].to_numpy())))
            for c in ("X", "F", "Ps_norm")
        }
        out["modes"][mode] = {
            **eff,
            "alarms_before_onset": int(np.sum(alarm & ~after)),
            "detected": bool(first.size),
            "detection_delay": float(t[first[0]] - onset_s) if first.size else None,
        }
    return out
