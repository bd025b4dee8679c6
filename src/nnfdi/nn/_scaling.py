"""MATLAB-compatible ``mapminmax`` scaling."""

from __future__ import annotations

import numpy as np

__all__ = ["MapMinMax"]


class MapMinMax:
    """Linear scaling of each column to [ymin, ymax], as MATLAB's ``mapminmax``.

    Parameters
    ----------
    ymin, ymax : float, default -1.0, 1.0
        Target range.

    Attributes
    ----------
    x_min_, x_max_ : ndarray of shape (n_features,)
        Column minima and maxima of the fitted data.
    gain_ : ndarray of shape (n_features,)
        ``(ymax - ymin) / (x_max_ - x_min_)``; 1 for constant columns.
    x_offset_ : ndarray of shape (n_features,)
        ``x_min_``; ``ymin`` for constant columns.
    constant_ : ndarray of bool, shape (n_features,)
        Columns whose range is zero (or below machine epsilon).

    Notes
    -----
    ``transform(x) = (x - x_offset_) * gain_ + ymin`` and
    ``inverse_transform(y) = (y - ymin) / gain_ + x_offset_``. As in MATLAB, a
    constant column gets ``gain = 1`` and ``x_offset = ymin``, so it passes
    through unchanged (up to one rounding of ``x - ymin + ymin``). Models that
    use this class for their inputs drop constant input columns (MATLAB's
    ``removeconstantrows``) instead.
    """

    def __init__(self, ymin=-1.0, ymax=1.0):
        self.ymin = ymin
        self.ymax = ymax

    def fit(self, X):
        """Learn column minima and maxima.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Finite data, at least one sample.

        Returns
        -------
        self : MapMinMax
        """
        X = _as_2d(X, "X")
        if X.shape[0] == 0:
            raise ValueError("X must have at least one sample")
        if not float(self.ymax) > float(self.ymin):
            raise ValueError(f"ymax must be > ymin, got ymin={self.ymin}, ymax={self.ymax}")
        x_min = X.min(axis=0)
        x_max = X.max(axis=0)
        self._set(x_min, x_max)
        return self

    def _set(self, x_min, x_max):
        ymin, ymax = float(self.ymin), float(self.ymax)
        x_min = np.asarray(x_min, dtype=np.float64).copy()
        x_max = np.asarray(x_max, dtype=np.float64).copy()
        xrange = x_max - x_min
        constant = ~(np.abs(xrange) >= np.finfo(np.float64).eps)
        # a range below eps (even a subnormal one, whose gain overflows) is constant
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            gain = (ymax - ymin) / xrange
        gain[constant] = 1.0
        offset = x_min.copy()
        offset[constant] = ymin
        self.x_min_ = x_min
        self.x_max_ = x_max
        self.gain_ = gain
        self.x_offset_ = offset
        self.constant_ = constant
        return self

    @classmethod
    def from_min_max(cls, x_min, x_max, ymin=-1.0, ymax=1.0):
        """Build a fitted scaler from stored minima and maxima.

        Parameters
        ----------
        x_min, x_max : array-like of shape (n_features,)
            Column minima and maxima.
        ymin, ymax : float
            Target range.

        Returns
        -------
        MapMinMax
        """
        return cls(ymin=ymin, ymax=ymax)._set(x_min, x_max)

    def _check(self, X):
        if not hasattr(self, "gain_"):
            raise RuntimeError("MapMinMax is not fitted; call fit first")
        X = _as_2d(X, "X")
        if X.shape[1] != self.gain_.shape[0]:
            raise ValueError(
                f"X has {X.shape[1]} columns, scaler was fitted on {self.gain_.shape[0]}"
            )
        return X

    def transform(self, X):
        """Scale ``X`` to the target range.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        ndarray of shape (n_samples, n_features)
        """
        X = self._check(X)
        return (X - self.x_offset_) * self.gain_ + float(self.ymin)

    def inverse_transform(self, Y):
        """Map scaled values back to the original units.

        Parameters
        ----------
        Y : array-like of shape (n_samples, n_features)

        Returns
        -------
        ndarray of shape (n_samples, n_features)
        """
        Y = self._check(Y)
        return (Y - float(self.ymin)) / self.gain_ + self.x_offset_

    def fit_transform(self, X):
        """Fit and scale ``X``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        ndarray of shape (n_samples, n_features)
        """
        return self.fit(X).transform(X)


def _as_2d(X, name):
    X = np.asarray(X, dtype=np.float64)
    if X.ndim == 1:
        X = X[:, None]
    if X.ndim != 2:
        raise ValueError(f"{name} must be 1-D or 2-D, got shape {X.shape}")
    return X
