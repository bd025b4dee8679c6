"""Slow reference of the strength estimator, straight from its definition.

Written apart from the kernel of ``nnfdi.fdi._strength``: each segment's window
sum of the interpolated residuals is summed afresh as a polynomial in the position
w on the segment, its minimum is taken where its derivative vanishes and the
interval ends are its ``np.roots`` at the level; the residuals use ``np.interp`` and
the growth is an explicit centred least-squares fit per sample, over the defined
estimates of the growth window since the last sample where ``growth_on`` is False.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from nnfdi.fdi._strength import RECENT_DIVISOR, RECENT_MIN_SPANS

VAR_FLOOR_RELATIVE = 1e-9
TIE_RELATIVE = 1e-12


def _segment_polynomials(v):
    """S_j(w) = sum over the window of |v_j + w (v_(j+1) - v_j)|^2, highest power first,
    for each segment j, from the scaled residuals ``v`` (rows, G, k)."""
    polys = []
    for j in range(v.shape[1] - 1):
        d = v[:, j + 1] - v[:, j]
        polys.append(np.array([np.sum(d * d), 2 * np.sum(v[:, j] * d), np.sum(v[:, j] ** 2)]))
    return polys


def _crossing(poly, level, lo, hi):
    """The root of poly(w) = level in [lo, hi] (the end of the level set there)."""
    roots = np.roots(poly - np.array([0.0, 0.0, level]))
    real = roots[np.abs(roots.imag) < 1e-9].real
    inside = real[(real >= lo - 1e-9) & (real <= hi + 1e-9)]
    assert inside.size, f"no crossing of {level} in [{lo}, {hi}]"
    return float(np.clip(inside[0], lo, hi))


def estimate(grid, v, n_out, q):
    """theta_hat, low, high, g* from the scaled residuals ``v`` (rows, G, k) of one
    model's window: the least squares of the residuals interpolated between grid columns."""
    s = np.sum(v**2, axis=(0, 2))
    g = int(np.argmin(s))
    if len(grid) == 1:
        return grid[0], grid[0], grid[0], g
    polys = _segment_polynomials(v)
    best = None
    for j, poly in enumerate(polys):
        if poly[0] > 0:
            w = float(np.clip(-poly[1] / (2 * poly[0]), 0.0, 1.0))
        else:
            w = 1.0 if np.polyval(poly, 1.0) < poly[2] else 0.0
        value = max(float(np.polyval(poly, w)), 0.0)
        if best is None or value < best[0] - TIE_RELATIVE * (s[j] + s[j + 1]):
            best = (value, j, w)
    s_min, j, w = best
    theta = grid[j] + w * (grid[j + 1] - grid[j])
    level = s_min + q * max(s_min / max(len(v) * n_out - 1, 1), 1.0)

    def end(right):
        k, at = j, w
        while True:
            if np.polyval(polys[k], 1.0 if right else 0.0) <= level:
                if k == (len(grid) - 2 if right else 0):
                    return grid[-1] if right else grid[0]
                k, at = (k + 1, 0.0) if right else (k - 1, 1.0)
                continue
            lo, hi = (at, 1.0) if right else (0.0, at)
            x = _crossing(polys[k], level, lo, hi)
            return grid[k] + x * (grid[k + 1] - grid[k])

    return theta, min(end(False), theta), max(end(True), theta), g


def line(times_h, values, span, var_floor):
    """Slope per hour of the least-squares line through the estimates, and its standard
    error (NaN with fewer than 3 estimates)."""
    n = len(values)
    x = times_h - times_h.mean()
    y = values - values[-1]  # an exactly constant estimate gives exactly zero
    y = y - y.mean()
    sxx = np.sum(x * x)
    slope = np.sum(x * y) / sxx
    if n < 3:
        return slope, np.nan
    var = max(np.sum((y - slope * x) ** 2) / (n - 2), var_floor)
    c = min(span + 1.5 * span * (span - 1) / n, 1.5 * n)
    return slope, np.sqrt(c * var / sxx)


def growth(times_h, values, recent, span, z, var_floor, recent_samples, window_samples,
           min_growth=0.0):  # fmt: skip
    """Slope per hour and its significance of the defined estimates of a growth window.

    ``recent`` marks the estimates of the window's last ``recent_samples`` samples. Where
    the whole window's slope is significant and the recent part's slope differs from the
    slope before it by more than z times their combined error, the growth has changed
    within the window, and the recent slope is the growth. A growth slower than
    ``min_growth`` per hour is not significant.
    """
    slope, significant = _growth(times_h, values, recent, span, z, var_floor, recent_samples,
                                 window_samples)  # fmt: skip
    return slope, significant and abs(slope) >= min_growth


def _growth(times_h, values, recent, span, z, var_floor, recent_samples, window_samples):
    slope, se = line(times_h, values, span, var_floor)
    if not abs(slope) > z * se:  # also False for an undefined error
        return slope, False
    n_recent, n_before = int(recent.sum()), int((~recent).sum())
    if not (recent_samples >= RECENT_MIN_SPANS * span and n_recent >= max(3, recent_samples // 2)
            and n_before >= max(3, (window_samples - recent_samples) // 2)):  # fmt: skip
        return slope, True
    b_recent, se_recent = line(times_h[recent], values[recent], span, var_floor)
    b_before, se_before = line(times_h[~recent], values[~recent], span, var_floor)
    if abs(b_recent - b_before) > z * np.hypot(se_recent, se_before):
        return b_recent, bool(abs(b_recent) > z * se_recent)
    return slope, True


def strength_reference(
    grid_residuals,
    grid,
    scale,
    window_samples,
    graded,
    growth_samples=1800,
    dt=1.0,
    confidence=0.95,
    growth_z=3.0,
    growth_on=None,
    min_growth_per_hour=0.0,
):
    """Per-sample outputs of the estimator, as a dict of the StrengthTrack fields."""
    r = np.asarray(grid_residuals, dtype=np.float64)
    grid = np.asarray(grid, dtype=np.float64)
    n, n_models, n_grid, n_out = r.shape
    on = np.ones(n, dtype=bool) if growth_on is None else np.asarray(growth_on, dtype=bool)
    # first sample of the growth fit at t: after the last False of growth_on up to t
    fit_start = np.zeros(n, dtype=np.int64)
    start = 0
    for t in range(n):
        if not on[t]:
            start = t + 1
        fit_start[t] = start
    q = chi2.ppf(confidence, 1)
    with np.errstate(over="ignore", invalid="ignore"):
        scaled = r / np.asarray(scale)  # (n, m, G, k)
        e = np.sum(scaled**2, axis=-1)  # (n, m, G)
        products = np.sum(scaled[:, :, :-1] * scaled[:, :, 1:], axis=-1)
    valid = (
        np.isfinite(r).all(axis=(2, 3))
        & np.isfinite(e).all(axis=-1)
        & np.isfinite(products).all(axis=-1)
    )
    out = {
        "strength": np.full((n, n_models), np.nan),
        "strength_low": np.full((n, n_models), np.nan),
        "strength_high": np.full((n, n_models), np.nan),
        "grid_index": np.full((n, n_models), -1, dtype=np.int64),
        "growth_per_hour": np.full((n, n_models), np.nan),
        "growth_significant": np.zeros((n, n_models), dtype=bool),
        "residuals": np.full((n, n_models, n_out), np.nan),
    }
    hours = np.arange(n) * dt / 3600.0
    var_floor = (VAR_FLOOR_RELATIVE * grid[-1]) ** 2
    for m in range(n_models):
        if not graded[m]:
            out["residuals"][:, m] = r[:, m, 0]
            continue
        for t in range(n):
            lo = 0 if window_samples == 0 else max(0, t - window_samples + 1)
            rows = [u for u in range(lo, t + 1) if valid[u, m]]
            if rows:
                theta, low, high, g = estimate(grid, scaled[rows, m], n_out, q)
                out["strength"][t, m] = theta
                out["strength_low"][t, m] = low
                out["strength_high"][t, m] = high
                out["grid_index"][t, m] = g
                if valid[t, m]:
                    out["residuals"][t, m] = [
                        np.interp(theta, grid, r[t, m, :, k]) for k in range(n_out)
                    ]
            if not on[t]:
                continue
            theta_m = out["strength"][: t + 1, m]
            first = max(0, t - growth_samples + 1, fit_start[t])
            us = [u for u in range(first, t + 1) if np.isfinite(theta_m[u])]
            if len(us) >= max(growth_samples // 2, 2):
                span = t + 1 if window_samples == 0 else min(window_samples, t + 1)
                recent_samples = growth_samples // RECENT_DIVISOR
                recent = np.array([u > t - recent_samples for u in us])
                slope, significant = growth(hours[us], theta_m[us], recent, span, growth_z,
                                            var_floor, recent_samples, growth_samples,
                                            min_growth_per_hour)  # fmt: skip
                out["growth_per_hour"][t, m] = slope
                out["growth_significant"][t, m] = significant
    return out
