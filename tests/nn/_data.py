"""Toy actuator-like records for the tests (top-level functions: picklable)."""

from __future__ import annotations

import numpy as np
import pandas as pd


def toy_record(n=400, seed=0, fault=0, linear=False):
    """A first-order dynamic system with the column layout of the simulator.

    X(t) = a X(t-1) + (1 - a) g CV(t); F(t) = c F(t-1) + (1 - c) h(X(t), P1, P2);
    Ps(t) a static function of X(t) and CV(t) (a chamber pressure).
    ``fault`` changes the gain g; ``linear`` makes h linear.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    cv = 0.5 + 0.3 * np.sin(2 * np.pi * t / 90 + seed) + 0.05 * rng.standard_normal(n)
    p1 = 0.6 + 0.05 * np.sin(2 * np.pi * t / 170) + 0.01 * rng.standard_normal(n)
    p2 = 0.3 + 0.05 * np.cos(2 * np.pi * t / 130) + 0.01 * rng.standard_normal(n)
    t1 = 0.4 + 0.02 * np.sin(2 * np.pi * t / 250)
    g = 1.0 - 0.15 * fault
    x = np.zeros(n)
    f = np.zeros(n)
    for k in range(1, n):
        x[k] = 0.7 * x[k - 1] + 0.3 * g * cv[k]
        h = 0.8 * x[k] + 0.2 * (p1[k] - p2[k]) if linear else x[k] * np.sqrt(p1[k] - p2[k])
        f[k] = 0.5 * f[k - 1] + 0.5 * h
    ps = 0.2 + 0.5 * x + 0.1 * cv**2
    return pd.DataFrame({"t": t, "CV": cv, "P1": p1, "P2": p2, "T1": t1, "X": x, "F": f, "Ps": ps})


def toy_records_for(fault_number, n=300, n_records=2):
    """``records_for`` callable for ``train_bank``."""
    return [
        toy_record(n, seed=100 * fault_number + i, fault=fault_number) for i in range(n_records)
    ]


#: The small structure the unit tests train on toy records (one joint network, the current
#: sample of the inputs, no pressure predictors), not the project's defaults.
TOY = {
    "hidden_layer_sizes": (6, 3),
    "input_lags": (0,),
    "output_lags": (1,),
    "separate_outputs": False,
    "flow_from_position": False,
    "pressure_taps": 0,
}


def toy_model(*hidden, **params):
    """``NARXModel`` with ``TOY`` where ``params`` (or a positional structure) says nothing."""
    from nnfdi.nn import NARXModel

    if hidden:
        params["hidden_layer_sizes"] = hidden[0]
    return NARXModel(**{**TOY, **params})


def toy_bank(records_for, fault_numbers, *args, **params):
    """``train_bank`` with ``TOY`` where ``params`` says nothing."""
    from nnfdi.nn import train_bank

    return train_bank(records_for, fault_numbers, *args, **{**TOY, **params})
