"""Slow reference of the strength estimator, straight from its definition.

Written apart from the kernel of ``nnfdi.fdi._strength``: every window sum is
summed afresh, the parabola is solved as a linear system, the interval ends
and the residuals use ``np.interp`` and the growth is an explicit centred
least-squares fit per sample, over the defined estimates of the growth window
since the last sample where ``growth_on`` is False.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

VAR_FLOOR_RELATIVE = 1e-9


def _parabola(grid, s, g):
    """Vertex, minimum value and leading coefficient of the parabola through g-1, g, g+1."""
    u = grid[g - 1 : g + 2] - grid[g]
    a, b, c = np.linalg.solve(np.vander(u, 3), s[g - 1 : g + 2])
    if not a > 0:
        return None
    v = np.clip(-b / (2 * a), u[0], u[2])
    return grid[g] + v, a * v * v + b * v + c, a


def estimate(grid, s, n_valid, n_out, q):
    """theta_hat, low, high, g* from the window sums ``s`` (G,) of one model."""
    g = int(np.argmin(s))
    theta, s_min, curvature = grid[g], s[g], None
    if 0 < g < len(grid) - 1:
        fit = _parabola(grid, s, g)
        if fit is not None:
            theta, p_min, curvature = fit
            s_min = min(max(p_min, 0.0), s[g])
    delta = q * max(s_min / max(n_valid * n_out - 1, 1), 1.0)
    level = s_min + delta
    if curvature is not None and s[g - 1] > level:
        low = max(theta - np.sqrt(delta / curvature), grid[g - 1])
    else:
        j = g
        while j > 0 and s[j - 1] <= level:
            j -= 1
        low = grid[0] if j == 0 else np.interp(level, [s[j], s[j - 1]], [grid[j], grid[j - 1]])
    if curvature is not None and s[g + 1] > level:
        high = min(theta + np.sqrt(delta / curvature), grid[g + 1])
    else:
        j = g
        while j < len(grid) - 1 and s[j + 1] <= level:
            j += 1
        last = len(grid) - 1
        high = (
            grid[last] if j == last else np.interp(level, [s[j], s[j + 1]], [grid[j], grid[j + 1]])
        )
    return theta, min(low, theta), max(high, theta), g


def growth(times_h, values, span, z, var_floor):
    """Slope per hour and its significance of the defined estimates of a growth window."""
    n = len(values)
    x = times_h - times_h.mean()
    y = values - values[-1]  # an exactly constant estimate gives exactly zero
    y = y - y.mean()
    sxx = np.sum(x * x)
    slope = np.sum(x * y) / sxx
    if n < 3:
        return slope, False
    var = max(np.sum((y - slope * x) ** 2) / (n - 2), var_floor)
    c = min(span + 1.5 * span * (span - 1) / n, 1.5 * n)
    return slope, bool(abs(slope) > z * np.sqrt(c * var / sxx))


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
        e = np.sum((r / np.asarray(scale)) ** 2, axis=-1)  # (n, m, G)
    valid = np.isfinite(r).all(axis=(2, 3)) & np.isfinite(e).all(axis=-1)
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
                s = e[rows, m, :].sum(axis=0)
                theta, low, high, g = estimate(grid, s, len(rows), n_out, q)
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
                slope, significant = growth(hours[us], theta_m[us], span, growth_z, var_floor)
                out["growth_per_hour"][t, m] = slope
                out["growth_significant"][t, m] = significant
    return out
