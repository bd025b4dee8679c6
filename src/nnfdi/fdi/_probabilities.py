"""Fault probabilities and the confidence factor, paper eqs. (9)-(15)."""

from __future__ import annotations

import numpy as np

__all__ = ["fault_probabilities", "confidence_factor", "fault_distances"]


def fault_distances(rho):
    """Distance of each model to the origin, eq. (9).

    Parameters
    ----------
    rho : array_like of shape (..., n_models, n_outputs)
        Cumulative residuals rho_ki.

    Returns
    -------
    ndarray of shape (..., n_models)
        D_i = sqrt(sum_k rho_ki^2).
    """
    rho = np.asarray(rho, dtype=np.float64)
    return np.sqrt(np.sum(rho * rho, axis=-1))


def fault_probabilities(distances):
    """Probability of each fault candidate from its distance, eqs. (11), (14).

    Parameters
    ----------
    distances : array_like of shape (..., n_candidates)
        D_i >= 0 of the candidates; NaN marks a model that is not a candidate.

    Returns
    -------
    ndarray of the same shape
        P_i = (1 / D_i) / sum_k (1 / D_k) over the candidates (NaN elsewhere).
        When some candidates have D_i = 0 they share probability 1 equally
        and the others get 0.

    Examples
    --------
    >>> p = fault_probabilities([0.90, 6.48, 1.84, 6.34, 9.92, 13.13])
    >>> print(round(float(p[0]), 3), round(float(p[2]), 3))
    0.518 0.254
    >>> fault_probabilities([0.0, 2.0, 0.0]).tolist()
    [0.5, 0.0, 0.5]
    """
    d = np.asarray(distances, dtype=np.float64)
    if np.any(d < 0):
        raise ValueError("distances must be >= 0")
    considered = ~np.isnan(d)
    zero = considered & (d == 0)
    n_zero = zero.sum(axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        d_min = np.nanmin(np.where(considered, d, np.inf), axis=-1, keepdims=True)
        scaled = np.where(considered, d_min / d, 0.0)
        p = scaled / scaled.sum(axis=-1, keepdims=True)
        p_zero = np.where(zero, 1.0 / n_zero, 0.0)
    p = np.where(n_zero > 0, p_zero, p)
    return np.where(considered, p, np.nan)


def confidence_factor(probabilities):
    """Confidence factor of the most probable candidate, eq. (15).

    Parameters
    ----------
    probabilities : array_like of shape (..., n_candidates)
        P_i of the candidates; NaN marks a model that is not a candidate.

    Returns
    -------
    float or ndarray of shape (...)
        CF = (P_max - P_second) / P_max, with P_second the largest probability
        of the other candidates (0 if there is a single candidate); NaN when
        there is no candidate.

    Examples
    --------
    >>> p = fault_probabilities([9.82, 16.27, 1.90, 0.07, 4.81])
    >>> print(round(float(confidence_factor(p)), 2))
    0.96
    """
    p = np.asarray(probabilities, dtype=np.float64)
    filled = np.where(np.isnan(p), -np.inf, p)
    top2 = -np.sort(-filled, axis=-1)[..., :2] if p.shape[-1] > 1 else filled
    p_max = top2[..., 0]
    p_second = top2[..., 1] if p.shape[-1] > 1 else np.zeros_like(p_max)
    p_second = np.where(np.isfinite(p_second), p_second, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        cf = np.where(np.isfinite(p_max), (p_max - p_second) / p_max, np.nan)
    return cf[()] if cf.ndim == 0 else cf
