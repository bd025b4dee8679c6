"""Fault detection with thresholds on the fault-free residuals, paper §4.2."""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from nnfdi.defaults import DETECTION_CONFIRMATION, THRESHOLD_KAPPA

from .base import OUTPUT_COLUMNS, CalibrationError, NotCalibratedError

__all__ = ["ThresholdDetector", "Detection", "three_valued_residuals"]


def three_valued_residuals(residuals, thresholds):
    """Three-valued evaluation of residuals: +1, -1 or 0.

    Parameters
    ----------
    residuals : array_like of shape (n_samples, n_outputs)
        Residuals r_k0 of the fault-free model, measured minus estimate.
    thresholds : array_like of shape (n_outputs,)
        Thresholds S_k0 > 0.

    Returns
    -------
    ndarray of shape (n_samples, n_outputs), int8
        +1 where r > S, -1 where r < -S, 0 otherwise (and for NaN).

    Examples
    --------
    >>> three_valued_residuals([[0.5, -2.0], [np.nan, 0.1]], [1.0, 1.0]).tolist()
    [[0, -1], [0, 0]]
    """
    r = np.asarray(residuals, dtype=np.float64)
    s = np.asarray(thresholds, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return (r > s).astype(np.int8) - (r < -s).astype(np.int8)


@dataclass
class Detection:
    """Result of threshold detection on one record.

    Attributes
    ----------
    timepts : ndarray of shape (n_samples,)
        Time in s.
    three_valued : ndarray of shape (n_samples, n_outputs), int8
        +1 / -1 / 0 evaluation of each residual r_k0.
    alarm : ndarray of shape (n_samples,), bool
        Raw per-sample alarm: some |r_k0| > S_k0 at that sample.
    detected : ndarray of shape (n_samples,), bool
        Latched detection, true from tau on.
    tau_k : ndarray of shape (n_outputs,)
        Detection time of each output in s (NaN: never).
    tau : float
        Estimated occurrence time tau = min_k tau_k in s (NaN: no detection).
    """

    timepts: np.ndarray
    three_valued: np.ndarray
    alarm: np.ndarray
    detected: np.ndarray
    tau_k: np.ndarray
    tau: float


class ThresholdDetector:
    """Detection thresholds S_k0 = kappa * sigma_k on NNFM(0) residuals.

    Parameters
    ----------
    kappa : float, default ``nnfdi.defaults.THRESHOLD_KAPPA`` (10)
        Threshold in standard deviations of the fault-free residual (paper: 10).
    confirmation : int, default ``nnfdi.defaults.DETECTION_CONFIRMATION`` (2)
        Consecutive exceeding samples of one output needed to detect. With 1
        (the paper's eq. (6)), a fault is detected at the first sample with
        some |r_k0| > S_k0; with 2, one sample beyond a threshold is not yet
        a fault.
    outputs : sequence of str, default ("X", "F")
        Names of the outputs, in residual order.

    Attributes
    ----------
    sigma_ : ndarray of shape (n_outputs,)
        Standard deviation of each fault-free residual (ddof = 1).
    thresholds_ : ndarray of shape (n_outputs,)
        S_k0 = kappa * sigma_k.
    n_samples_ : int
        Finite fault-free residual samples used.

    Notes
    -----
    Eq. (6): a fault is detected at t when |r_k0(t)| > S_k0 for some k; eq.
    (5): tau = min_k tau_k. **Reading** for ``confirmation = c``: tau_k is the
    sample at which output k has exceeded its threshold on c consecutive
    samples (NaN samples neither extend nor break a run), and tau = min tau_k.

    References
    ----------
    Kourd, Lefebvre, Guersi (2014), Computational Intelligence and
    Neuroscience, article 370486, §4.2 and §5.1.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> det = ThresholdDetector(kappa=10.0).fit(rng.normal(0, 1e-3, (5000, 2)))
    >>> r = np.zeros((10, 2)); r[6:8, 1] = -0.5
    >>> det.detect(r, timepts=np.arange(10.0)).tau
    7.0
    """

    _parameter_constraints = {
        "kappa": (numbers.Real, 0.0, False),
        "confirmation": (numbers.Integral, 1, True),
    }

    def __init__(
        self, kappa=THRESHOLD_KAPPA, confirmation=DETECTION_CONFIRMATION, outputs=OUTPUT_COLUMNS
    ):
        self.kappa = kappa
        self.confirmation = confirmation
        self.outputs = outputs

    def _validate_params(self):
        for name, (kind, low, closed) in self._parameter_constraints.items():
            value = getattr(self, name)
            ok = isinstance(value, kind) and not isinstance(value, bool)
            ok = ok and np.isfinite(value) and (value >= low if closed else value > low)
            if not ok:
                bound = ">=" if closed else ">"
                raise ValueError(
                    f"parameter {name!r} must be a {kind.__name__} {bound} {low}; got {value!r}"
                )

    def fit(self, residuals):
        """Estimate sigma_k and S_k0 from fault-free residuals.

        Parameters
        ----------
        residuals : array_like of shape (n_samples, n_outputs), or a list of such
            Residuals of NNFM(0) on fault-free data not used for training; NaN
            samples (model warm-up, missing data) are ignored; several records
            are pooled.

        Returns
        -------
        self
        """
        self._validate_params()
        if isinstance(residuals, (list, tuple)):
            parts = [np.asarray(r, dtype=np.float64) for r in residuals]
            if not parts:
                raise ValueError("no fault-free residuals given")
            r = np.concatenate(parts, axis=0)
        else:
            r = np.asarray(residuals, dtype=np.float64)
        if r.ndim != 2:
            raise ValueError(f"residuals must have shape (n_samples, n_outputs); got {r.shape}")
        finite = np.isfinite(r).all(axis=1)
        r = r[finite]
        if len(r) < 2:
            raise ValueError("need at least 2 finite fault-free residual samples")
        sigma = r.std(axis=0, ddof=1)
        if np.any(sigma <= 0):
            raise ValueError(
                f"fault-free residual has zero standard deviation for output(s) "
                f"{[self._output_names(len(sigma))[k] for k in np.flatnonzero(sigma <= 0)]}"
            )
        self.sigma_ = sigma
        self.thresholds_ = float(self.kappa) * sigma
        self.n_samples_ = int(len(r))
        return self

    def _output_names(self, n):
        names = list(self.outputs)
        return names[:n] if len(names) >= n else [f"y{k + 1}" for k in range(n)]

    def _check_fitted(self):
        if not hasattr(self, "thresholds_"):
            raise NotCalibratedError("ThresholdDetector is not fitted; call fit() first")

    def three_valued(self, residuals):
        """Three-valued residuals, see :func:`three_valued_residuals`."""
        self._check_fitted()
        return three_valued_residuals(residuals, self.thresholds_)

    def detect(self, residuals, timepts=None):
        """Detect a fault in the residuals of NNFM(0) on one record.

        Parameters
        ----------
        residuals : array_like of shape (n_samples, n_outputs)
            Residuals r_k0; NaN samples are skipped.
        timepts : array_like of shape (n_samples,), optional
            Time in s; sample numbers by default.

        Returns
        -------
        Detection
        """
        self._check_fitted()
        self._validate_params()
        r = np.asarray(residuals, dtype=np.float64)
        n, n_out = r.shape
        t = np.arange(n, dtype=np.float64) if timepts is None else np.asarray(timepts, float)
        tv = three_valued_residuals(r, self.thresholds_)
        finite = np.isfinite(r)
        tau_idx = np.full(n_out, -1, dtype=np.int64)
        for k in range(n_out):
            run = 0
            for i in np.flatnonzero(finite[:, k]):
                run = run + 1 if tv[i, k] != 0 else 0
                if run >= self.confirmation:
                    tau_idx[k] = i
                    break
        tau_k = np.where(tau_idx >= 0, t[np.maximum(tau_idx, 0)], np.nan)
        detected = np.zeros(n, dtype=bool)
        tau = np.nan
        if np.any(tau_idx >= 0):
            first = int(tau_idx[tau_idx >= 0].min())
            detected[first:] = True
            tau = float(t[first])
        return Detection(
            timepts=t,
            three_valued=tv,
            alarm=(tv != 0).any(axis=1),
            detected=detected,
            tau_k=tau_k,
            tau=tau,
        )

    def to_dict(self):
        """JSON-able layout stored in ``bank.calibration["fdi"]["thresholds"]``.

        Returns
        -------
        dict
            ``{"kappa", "confirmation", "outputs", "sigma", "thresholds", "n_samples"}``
            with lists of floats for sigma and thresholds (one per output).
        """
        self._check_fitted()
        return {
            "kappa": float(self.kappa),
            "confirmation": int(self.confirmation),
            "outputs": self._output_names(len(self.sigma_)),
            "sigma": [float(s) for s in self.sigma_],
            "thresholds": [float(s) for s in self.thresholds_],
            "n_samples": int(self.n_samples_),
        }

    @classmethod
    def from_dict(cls, data):
        """Rebuild a fitted detector from :meth:`to_dict` output.

        Raises
        ------
        CalibrationError
            When fields are missing or inconsistent.
        """
        try:
            det = cls(
                kappa=float(data["kappa"]),
                confirmation=int(data.get("confirmation", 1)),
                outputs=tuple(data.get("outputs", OUTPUT_COLUMNS)),
            )
            sigma = np.asarray(data["sigma"], dtype=np.float64)
            thresholds = np.asarray(data["thresholds"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f"invalid threshold calibration: {exc!r}") from exc
        if sigma.ndim != 1 or sigma.shape != thresholds.shape or np.any(~(thresholds > 0)):
            raise CalibrationError(
                "threshold calibration needs one positive threshold per output; got "
                f"sigma={sigma.tolist()}, thresholds={thresholds.tolist()}"
            )
        det.sigma_ = sigma
        det.thresholds_ = thresholds
        det.n_samples_ = int(data.get("n_samples", 0))
        return det
