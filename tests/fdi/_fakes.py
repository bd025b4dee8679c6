"""A small fake model bank and synthetic records for the decision-engine tests.

The "models" are linear: NNFM(i) estimates X' = 0.2 + 0.5 CV + dX_i and
F' = 0.1 + 0.6 CV + 0.1 (P1 - P2) + dF_i, so a record made with fault f_j
(outputs shifted by (dX_j, dF_j) from the onset on) gives small residuals for
model j and residuals offset by the difference of shifts for the others.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

NOISE = 1e-3

#: Output shifts (dX, dF) of each fault; f5 and f14 stay below 10 sigma.
OFFSETS = {
    "f1": (0.05, 0.05),
    "f2": (0.0, 0.05),
    "f3": (0.0, -0.04),
    "f5": (0.004, 0.0),
    "f6": (0.0, -0.08),
    "f9": (0.0, -0.06),
    "f14": (-0.004, 0.0),
}


def base_estimate(u):
    """Fault-free estimate (X', F') of inputs u (..., 4) = CV, P1, P2, T1."""
    u = np.asarray(u, dtype=np.float64)
    x = 0.2 + 0.5 * u[..., 0]
    f = 0.1 + 0.6 * u[..., 0] + 0.1 * (u[..., 1] - u[..., 2])
    return np.stack([x, f], axis=-1)


class FakeStreamer:
    def __init__(self, bank):
        self.bank = bank
        self.n = 0

    def reset(self):
        self.n = 0

    def update(self, u, y):
        u = np.asarray(u, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        est = base_estimate(u)[..., None, :] + self.bank.offsets
        r = y[..., None, :] - est
        if self.n < self.bank.max_lag:
            r = np.full_like(r, np.nan)
        self.n += 1
        return r


class FakeBank:
    """Bank following the ResidualBank protocol with linear models."""

    def __init__(self, offsets=None, max_lag=2):
        offsets = OFFSETS if offsets is None else offsets
        self.fault_labels = ["fault-free"] + list(offsets)
        self.fault_numbers = [0] + [int(lab[1:]) for lab in offsets]
        self.offsets = np.array([(0.0, 0.0)] + [offsets[k] for k in offsets], dtype=np.float64)
        self.max_lag = max_lag
        self.calibration = {}

    def __len__(self):
        return len(self.fault_labels)

    def residuals(self, record, mode=None):
        u = record[["CV", "P1", "P2", "T1"]].to_numpy(dtype=np.float64)
        y = record[["X", "F"]].to_numpy(dtype=np.float64)
        r = y[:, None, :] - (base_estimate(u)[:, None, :] + self.offsets[None])
        r[: self.max_lag] = np.nan
        return r

    def streamer(self, mode=None):
        return FakeStreamer(self)


class PrecomputedBank:
    """Bank returning given residuals (the record only sets the length)."""

    def __init__(self, residuals, labels, max_lag=0):
        self._r = np.asarray(residuals, dtype=np.float64)
        self.fault_labels = list(labels)
        self.fault_numbers = [0] + [int(lab[1:]) for lab in labels[1:]]
        self.max_lag = max_lag
        self.calibration = {}

    def __len__(self):
        return len(self.fault_labels)

    def residuals(self, record, mode=None):
        return self._r[: len(record)].copy()

    def streamer(self, mode=None):
        bank = self

        class _S:
            n = 0

            def reset(self):
                self.n = 0

            def update(self, u, y):
                r = bank._r[self.n].copy()
                self.n += 1
                return r

            def state_dict(self):
                return {"n": self.n}

            def load_state_dict(self, state):
                self.n = int(state["n"])

        return _S()


def make_record(n=600, fault=None, onset=300, noise=NOISE, seed=0, offsets=None, t0=0.0):
    """Synthetic record: slow sinusoidal CV, outputs = fault-free estimate + noise + shift."""
    offsets = OFFSETS if offsets is None else offsets
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n, dtype=np.float64)
    cv = 0.5 + 0.3 * np.sin(2 * np.pi * 0.01 * t)
    p1 = np.full(n, 0.8)
    p2 = 0.3 + 0.02 * np.sin(2 * np.pi * 0.003 * t)
    t1 = np.full(n, 0.4)
    u = np.stack([cv, p1, p2, t1], axis=1)
    y = base_estimate(u) + rng.normal(0.0, noise, (n, 2))
    if fault is not None:
        y[t - t0 >= onset] += np.asarray(offsets[fault])
    return pd.DataFrame(
        {"t": t, "CV": cv, "P1": p1, "P2": p2, "T1": t1, "X": y[:, 0], "F": y[:, 1]}
    )


def calibrated_bank(min_count=1, kappa=10.0, seed=100):
    """A FakeBank calibrated on synthetic fault-free and faulty records."""
    from nnfdi.fdi import calibrate

    bank = FakeBank()
    free = [make_record(800, seed=seed), make_record(800, seed=seed + 1)]
    faulty = {
        lab: [(make_record(400, fault=lab, onset=200, seed=seed + 10 + i), 200.0)]
        for i, lab in enumerate(OFFSETS)
    }
    summary = calibrate(bank, free, faulty, kappa=kappa, min_count=min_count)
    return bank, summary
