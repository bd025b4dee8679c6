"""Online estimate of each faulty model's fault strength from grid residuals.

A strength-aware model NNFM(i) is evaluated at every strength theta_g of a
grid, which gives *grid residuals* r(t, m, g, k) of shape (n_samples,
n_models, n_grid, n_outputs). :class:`StrengthEstimator` turns them into the
least-squares strength of each model over a sliding window, an interval, the
residuals at that strength (what the decision block then uses) and the growth
of the strength per hour.

One kernel, :func:`_strength_sample`, processes one sample; the batch kernel
:func:`_strength_record` loops it over a record and the streaming twin
(:class:`StrengthStream`) calls it once per sample on packed buffers, so batch
and streaming results are bit-identical. Kernels take arrays and scalars and
write into caller-allocated arrays; they do not validate. Layouts of the
state and output arrays are the constants below. No fast-math flags: results
must not depend on how each caller's copy of the code is vectorised.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from ._kernels import _compensated_add, field_positions, pack_fields

__all__ = ["StrengthEstimator", "StrengthStream", "StrengthTrack", "StrengthSample"]

# ---- integer parameters (iparams) ----
P_WINDOW = 0  # estimation window in samples; 0 = since the start (cumulative)
P_GROWTH = 1  # window of the growth fit in samples
P_RECOMPUTE = 2  # exact recomputation of the window sums every this many samples
N_IPARAMS = 3

# ---- float parameters (fparams) ----
F_DT = 0  # sampling period (s)
F_QUANTILE = 1  # chi-square quantile (1 dof) of the interval
F_GROWTH_Z = 2  # growth significant when |slope| > z * SE
F_VAR_FLOOR = 3  # floor of the growth fit's residual variance (strength^2)
F_MIN_GROWTH = 4  # smallest growth reported (strength per hour)
N_FPARAMS = 5

#: Relative floor of the growth fit's residual standard deviation (times grid[-1]).
VAR_FLOOR_RELATIVE = 1e-9
#: Two segments' least squares within this fraction of their window sums are a tie (the
#: first one is kept), so that round-off never decides between equal minima.
TIE_RELATIVE = 1e-12

# ---- integer state (istate) ----
S_N = 0  # samples processed
S_SINCE_RECOMPUTE = 1  # samples since the last exact recomputation of the window sums
S_SINCE_REBASE = 2  # samples since the last rebase of the growth sums
S_ORIGIN = 3  # sample index that is x = 0 of the growth sums
S_GROWTH_CLEAR = 4  # 1 while the growth state is cleared (ring empty, sums zero)
S_BASE = 5  # then n_valid (n_models), n_defined (n_models), n_defined_recent (n_models)

# ---- window sums: (2, n_models, n_grid) ----
SUM_S = 0  # S(m, g), Neumaier-compensated: value, then its compensation
SUM_C = 1

# ---- growth sums: (N_GSUMS, n_models), x = sample - origin, y = theta - yref ----
G_SX = 0
G_SY = 1
G_SXX = 2
G_SXY = 3
G_SYY = 4
G_YREF = 5
G_RECENT = 6  # the same five sums over the recent part of the growth window, from here
N_GSUMS = 11

#: The recent part of the growth window is its last 1 / RECENT_DIVISOR: where its slope
#: differs significantly from the slope before it, the growth has changed within the window
#: (a ramp that stopped, or started) and the recent slope is the growth
#: (benchmarks/bench_growth.py, docs/strength.md).
RECENT_DIVISOR = 2
#: The recent part counts only when it spans at least this many estimation windows: its
#: estimates are then at least as many independent ones, and its slope says something.
RECENT_MIN_SPANS = 4

# ---- float outputs: (N_OUT_F, n_samples, n_models) ----
O_STRENGTH = 0
O_LOW = 1
O_HIGH = 2
O_GROWTH = 3
N_OUT_F = 4

# ---- integer outputs: (N_OUT_I, n_samples, n_models) ----
O_GRID_INDEX = 0
O_SIGNIFICANT = 1
N_OUT_I = 2

SECONDS_PER_HOUR = 3600.0


def new_state(n_models, n_grid, window, growth):
    """Fresh kernel state.

    Returns
    -------
    istate : ndarray of shape (S_BASE + 3 n_models,), int64
        Fresh growth state counts as cleared (``S_GROWTH_CLEAR`` = 1).
    sums : ndarray of shape (2, n_models, 2 n_grid), float64
        Window sums of the terms of a sample: S(g) in columns 0 .. G-1, the
        neighbour products X(j) in columns G .. 2G-2 (column 2G-1 stays 0).
    ring : ndarray of shape (max(window, 1), n_models, 2 n_grid), float64
        The terms of the last ``window`` samples (0 for an invalid sample).
    valid : ndarray of shape (max(window, 1), n_models), int64
        Sample u counted in model m's window sums.
    gsums : ndarray of shape (N_GSUMS, n_models), float64
    gring : ndarray of shape (growth, n_models), float64
        theta_hat of the last ``growth`` samples (NaN: undefined).
    gdef : ndarray of shape (growth, n_models), int64
        theta_hat defined.
    scratch : ndarray of shape (2, 2 n_grid), float64
        The terms of the current sample, then the window sums of the current model.
    """
    rows = max(window, 1)
    terms = 2 * n_grid
    istate = np.zeros(S_BASE + 3 * n_models, dtype=np.int64)
    istate[S_GROWTH_CLEAR] = 1
    return (
        istate,
        np.zeros((2, n_models, terms)),
        np.zeros((rows, n_models, terms)),
        np.zeros((rows, n_models), dtype=np.int64),
        np.zeros((N_GSUMS, n_models)),
        np.full((growth, n_models), np.nan),
        np.zeros((growth, n_models), dtype=np.int64),
        np.zeros((2, terms)),
    )


@njit(cache=True)
def _recompute_window(ring, sums, graded):
    """Exact window sums from the ring buffer (guard against drift of running sums)."""
    window, n_models, n_terms = ring.shape
    for m in range(n_models):
        if graded[m]:
            for g in range(n_terms):
                sums[SUM_S, m, g] = 0.0
                sums[SUM_C, m, g] = 0.0
    # invalid and not yet filled rows hold 0: they add nothing
    for j in range(window):
        for m in range(n_models):
            if graded[m]:
                for g in range(n_terms):
                    _compensated_add(sums, SUM_S, SUM_C, m, g, ring[j, m, g])


@njit(cache=True)
def _rebase_growth(gring, gdef, gsums, graded, n):
    """Growth sums from the ring buffer, about x = 0 at sample ``n`` and a recent theta.

    The ring holds samples n - growth .. n - 1. Both references keep x and y
    small, so the centred sums have no catastrophic cancellation however long
    the record; an exact recomputation also clears the running sums' drift.
    """
    growth, n_models = gring.shape
    for m in range(n_models):
        if not graded[m]:
            continue
        yref = 0.0
        for j in range(1, growth + 1):
            slot = (n - j) % growth
            if gdef[slot, m]:
                yref = gring[slot, m]
                break
        for i in range(N_GSUMS):
            gsums[i, m] = 0.0
        recent = growth // RECENT_DIVISOR
        for j in range(1, growth + 1):
            slot = (n - j) % growth
            if gdef[slot, m]:
                x = -float(j)
                y = gring[slot, m] - yref
                _add_point(gsums, 0, m, x, y, 1.0)
                if j <= recent:
                    _add_point(gsums, G_RECENT, m, x, y, 1.0)
        gsums[G_YREF, m] = yref


@njit(cache=True)
def _clear_growth(gring, gdef, gsums, istate):
    """Empty the growth ring and zero the growth sums and counts of every model."""
    growth, n_models = gring.shape
    for j in range(growth):
        for m in range(n_models):
            gring[j, m] = np.nan
            gdef[j, m] = 0
    for i in range(N_GSUMS):
        for m in range(n_models):
            gsums[i, m] = 0.0
    for m in range(2 * n_models):
        istate[S_BASE + n_models + m] = 0


@njit(cache=True)
def _add_point(gsums, base, m, x, y, sign):
    """Add (sign 1) or remove (sign -1) the point (x, y) to the line-fit sums at ``base``."""
    gsums[base + G_SX, m] += sign * x
    gsums[base + G_SY, m] += sign * y
    gsums[base + G_SXX, m] += sign * x * x
    gsums[base + G_SXY, m] += sign * x * y
    gsums[base + G_SYY, m] += sign * y * y


@njit(cache=True)
def _line_fit(sx, sy, sxx, sxy, syy, n_def, span, var_floor):
    """Slope per sample of the least-squares line through ``n_def`` points, from their
    sums, and its standard error (NaN with fewer than 3 points; both NaN without spread).

    The error allows for the overlap of successive estimation windows of ``span`` samples
    (see :class:`StrengthEstimator`).
    """
    # x are integers: n Sxx - Sx^2 is exact up to 2^53
    cxx = (n_def * sxx - sx * sx) / n_def
    if not cxx > 0.0:
        return np.nan, np.nan
    cxy = sxy - sx * sy / n_def
    b = cxy / cxx
    if n_def < 3:
        return b, np.nan
    var = (syy - sy * sy / n_def - b * cxy) / (n_def - 2)
    if not var >= var_floor:
        var = var_floor
    c = span + 1.5 * span * (span - 1.0) / n_def
    if c > 1.5 * n_def:
        c = 1.5 * n_def
    return b, np.sqrt(var * c / cxx)


@njit(cache=True)
def _segment_minimum(a, b, c):
    """``(w, value)`` minimising ``a + 2 (b - a) w + (a - 2b + c) w^2`` over w in [0, 1].

    The window sum of the residuals interpolated between two grid columns, with
    ``a`` and ``c`` their sums of squares and ``b`` the sum of their products:
    a sum of squares of affine functions of w, so convex.
    """
    curvature = a - 2.0 * b + c
    slope = b - a
    if curvature > 0.0 and curvature < np.inf:
        w = -slope / curvature
        if w < 0.0:
            w = 0.0
        elif w > 1.0:
            w = 1.0
    elif c < a:
        w = 1.0
    else:
        w = 0.0
    value = a + w * (2.0 * slope + curvature * w)
    if value < 0.0:
        value = 0.0
    return w, value


@njit(cache=True)
def _interval_end(s, grid, n_grid, seg, w, level, right):
    """One end of the strengths around theta_hat (segment ``seg``, position ``w``) where the
    window sum of the interpolated residuals stays at or below ``level``.

    ``s`` holds S(g) in its first ``n_grid`` entries and the neighbour products X(j)
    after them. The sum is convex on each segment, so from theta_hat the level is
    crossed at most once per side; a grid end inside the level is the interval's end.
    """
    j = seg
    at = w
    while True:
        a = s[j]
        b = s[n_grid + j]
        c = s[j + 1]
        if (c if right else a) <= level:
            if right:
                if j == n_grid - 2:
                    return grid[n_grid - 1]
                j += 1
                at = 0.0
            else:
                if j == 0:
                    return grid[0]
                j -= 1
                at = 1.0
            continue
        # roots of (a - 2b + c) x^2 + 2 (b - a) x + (a - level), without cancellation
        curvature = a - 2.0 * b + c
        beta = b - a
        c0 = a - level
        disc = beta * beta - curvature * c0
        if disc < 0.0:
            disc = 0.0
        root = np.sqrt(disc)
        if beta >= 0.0:
            qq = -(beta + root)
            small = qq / curvature if curvature > 0.0 else at
            large = c0 / qq if qq != 0.0 else at
        else:
            qq = root - beta
            small = c0 / qq
            large = qq / curvature if curvature > 0.0 else at
        x = large if right else small
        if not np.isfinite(x):
            x = at
        if right:
            if x < at:
                x = at
            elif x > 1.0:
                x = 1.0
        else:
            if x > at:
                x = at
            elif x < 0.0:
                x = 0.0
        return _on_segment(grid, j, x)


@njit(cache=True)
def _on_segment(grid, j, x):
    """The strength at position x in [0, 1] of segment j, exactly a grid strength at its ends
    (round-off never takes it past the grid)."""
    if x <= 0.0:
        return grid[j]
    if x >= 1.0:
        return grid[j + 1]
    return grid[j] + x * (grid[j + 1] - grid[j])


@njit(cache=True)
def _strength_sample(
    r,
    grid,
    scale,
    graded,
    iparams,
    fparams,
    istate,
    sums,
    ring,
    valid,
    gsums,
    gring,
    gdef,
    scratch,
    out_res,
    out_f,
    out_i,
    row,
    growth_on,
):
    """Main body of `StrengthEstimator.run` and `StrengthStream.update`, for one sample.

    ``r`` has shape (n_models, n_grid, n_outputs); outputs are written to row ``row``.
    ``growth_on`` (bool): the sample enters the growth fit; when False the growth
    state is cleared (once per run of False samples) and the growth outputs are
    NaN / 0.
    """
    n_models, n_grid, n_out = r.shape
    n_terms = 2 * n_grid
    n = istate[S_N]
    window = iparams[P_WINDOW]
    growth = iparams[P_GROWTH]
    q = fparams[F_QUANTILE]
    z = fparams[F_GROWTH_Z]
    per_hour = SECONDS_PER_HOUR / fparams[F_DT]
    i_valid = S_BASE
    i_def = S_BASE + n_models
    i_rdef = S_BASE + 2 * n_models
    recent = growth // RECENT_DIVISOR
    e = scratch[0]
    s = scratch[1]

    # exact sums at the start of a sample, so both paths recompute at the same one
    if window > 0 and istate[S_SINCE_RECOMPUTE] >= iparams[P_RECOMPUTE]:
        _recompute_window(ring, sums, graded)
        istate[S_SINCE_RECOMPUTE] = 0
    if growth_on:
        istate[S_GROWTH_CLEAR] = 0
    elif istate[S_GROWTH_CLEAR] == 0:
        # a later run of growth_on starts a fresh fit; clearing once per run of
        # False samples keeps their cost O(1) in the growth window
        _clear_growth(gring, gdef, gsums, istate)
        istate[S_GROWTH_CLEAR] = 1
    if istate[S_SINCE_REBASE] >= growth:
        _rebase_growth(gring, gdef, gsums, graded, n)
        istate[S_ORIGIN] = n
        istate[S_SINCE_REBASE] = 0
    origin = istate[S_ORIGIN]

    pos = 0
    leaving = -1
    if window > 0:
        pos = n % window
        leaving = n - window
    gpos = n % growth
    g_leaving = n - growth
    r_leaving = n - recent
    rpos = r_leaving % growth
    # samples spanned by the estimation window at this sample
    span = n + 1
    if window > 0 and window < span:
        span = window

    for m in range(n_models):
        if not graded[m]:
            for k in range(n_out):
                out_res[row, m, k] = r[m, 0, k]
            out_f[O_STRENGTH, row, m] = np.nan
            out_f[O_LOW, row, m] = np.nan
            out_f[O_HIGH, row, m] = np.nan
            out_f[O_GROWTH, row, m] = np.nan
            out_i[O_GRID_INDEX, row, m] = -1
            out_i[O_SIGNIFICANT, row, m] = 0
            continue

        # ---- the terms of the sample: e(t, m, g) = sum_k v_g^2 and the neighbour
        # products x(t, m, j) = sum_k v_j v_(j+1), v = r / scale; a non-finite residual
        # (or an overflow) drops the sample ----
        ok = True
        for g in range(n_grid):
            acc = 0.0
            cross = 0.0
            for k in range(n_out):
                v = r[m, g, k] / scale[k]
                acc += v * v
                if g + 1 < n_grid:
                    cross += v * (r[m, g + 1, k] / scale[k])
            e[g] = acc
            e[n_grid + g] = cross
            if not (np.isfinite(acc) and np.isfinite(cross)):
                ok = False

        # ---- running window sums S(m, g), X(m, j) and n_valid(m) ----
        if leaving >= 0 and valid[pos, m] != 0:
            for g in range(n_terms):
                _compensated_add(sums, SUM_S, SUM_C, m, g, -ring[pos, m, g])
            istate[i_valid + m] -= 1
        if ok:
            for g in range(n_terms):
                _compensated_add(sums, SUM_S, SUM_C, m, g, e[g])
            istate[i_valid + m] += 1
        if window > 0:
            for g in range(n_terms):
                ring[pos, m, g] = e[g] if ok else 0.0
            valid[pos, m] = 1 if ok else 0
        n_valid = istate[i_valid + m]

        theta = np.nan
        low = np.nan
        high = np.nan
        best = -1
        seg = -1
        w = 0.0
        if n_valid > 0:
            best = 0
            s_min = np.inf
            for g in range(n_terms):
                v = sums[SUM_S, m, g] + sums[SUM_C, m, g]
                if g < n_grid and v < 0.0:
                    v = 0.0
                s[g] = v
            # ---- g* = first argmin of S ----
            for g in range(n_grid):
                if s[g] < s_min:
                    s_min = s[g]
                    best = g
            theta = grid[best]
            # ---- theta_hat: least squares of the interpolated residuals. Between
            # grid[j] and grid[j+1] the residual is (1 - w) r_j + w r_(j+1), whose window
            # sum is exactly A + 2 (B - A) w + (A - 2B + C) w^2 (A = S(j), B = X(j),
            # C = S(j+1)); its minimum over every segment is the estimate ----
            if n_grid > 1:
                s_min = np.inf
                for j in range(n_grid - 1):
                    wj, vj = _segment_minimum(s[j], s[n_grid + j], s[j + 1])
                    # a later segment must be lower by more than round-off: a window of one
                    # residual reaches 0 at each of its zero crossings, and the first one wins
                    if vj < s_min - TIE_RELATIVE * (s[j] + s[j + 1]):
                        s_min = vj
                        seg = j
                        w = wj
                if seg < 0:  # no finite segment sum
                    s_min = s[best]
                else:
                    theta = _on_segment(grid, seg, w)
            # ---- interval: the strengths where that sum is <= S_min + q max(s2, 1) ----
            dof = n_valid * n_out - 1
            if dof < 1:
                dof = 1
            s2 = s_min / dof
            if s2 < 1.0:
                s2 = 1.0
            level = s_min + q * s2
            if seg < 0:
                low = theta
                high = theta
            else:
                low = _interval_end(s, grid, n_grid, seg, w, level, False)
                high = _interval_end(s, grid, n_grid, seg, w, level, True)
            if low > theta:
                low = theta
            if high < theta:
                high = theta

        # ---- residuals at the estimate ----
        if ok:
            if seg < 0:
                for k in range(n_out):
                    out_res[row, m, k] = r[m, best, k]
            else:
                for k in range(n_out):
                    out_res[row, m, k] = (1.0 - w) * r[m, seg, k] + w * r[m, seg + 1, k]
        else:
            for k in range(n_out):
                out_res[row, m, k] = np.nan

        if not growth_on:
            # outside the growth fit: the state stays cleared
            out_f[O_STRENGTH, row, m] = theta
            out_f[O_LOW, row, m] = low
            out_f[O_HIGH, row, m] = high
            out_f[O_GROWTH, row, m] = np.nan
            out_i[O_GRID_INDEX, row, m] = best
            out_i[O_SIGNIFICANT, row, m] = 0
            continue

        # ---- growth: running sums of the line fit theta_hat(t), over the growth window
        # and over its recent part ----
        if g_leaving >= 0 and gdef[gpos, m] != 0:
            istate[i_def + m] -= 1
            if istate[i_def + m] == 0:
                # the recent part, within the window, is empty too
                for i in range(N_GSUMS):
                    if i != G_YREF:
                        gsums[i, m] = 0.0
            else:
                x = float(g_leaving - origin)
                _add_point(gsums, 0, m, x, gring[gpos, m] - gsums[G_YREF, m], -1.0)
        if recent > 0 and r_leaving >= 0 and gdef[rpos, m] != 0:
            istate[i_rdef + m] -= 1
            if istate[i_rdef + m] == 0:
                for i in range(G_RECENT, N_GSUMS):
                    gsums[i, m] = 0.0
            else:
                x = float(r_leaving - origin)
                _add_point(gsums, G_RECENT, m, x, gring[rpos, m] - gsums[G_YREF, m], -1.0)
        if best >= 0:
            if istate[i_def + m] == 0:
                # an exactly constant estimate then gives exactly zero sums of y
                gsums[G_YREF, m] = theta
            x = float(n - origin)
            y = theta - gsums[G_YREF, m]
            _add_point(gsums, 0, m, x, y, 1.0)
            istate[i_def + m] += 1
            if recent > 0:
                _add_point(gsums, G_RECENT, m, x, y, 1.0)
                istate[i_rdef + m] += 1
            gdef[gpos, m] = 1
        else:
            gdef[gpos, m] = 0
        gring[gpos, m] = theta

        slope = np.nan
        significant = 0
        n_def = istate[i_def + m]
        if n_def >= 2 and n_def >= growth // 2:
            floor = fparams[F_VAR_FLOOR]
            b, se = _line_fit(gsums[G_SX, m], gsums[G_SY, m], gsums[G_SXX, m],
                              gsums[G_SXY, m], gsums[G_SYY, m], n_def, span, floor)  # fmt: skip
            slope = b * per_hour
            if se == se and abs(b) > z * se:
                significant = 1
                # has the growth changed within the window? the recent part's slope
                # against the slope before it, each with its own error
                n_recent = istate[i_rdef + m]
                n_before = n_def - n_recent
                if (recent >= RECENT_MIN_SPANS * span and n_recent >= 3
                        and n_recent >= recent // 2 and n_before >= 3
                        and n_before >= (growth - recent) // 2):  # fmt: skip
                    r0 = G_RECENT
                    b_recent, se_recent = _line_fit(
                        gsums[r0 + G_SX, m], gsums[r0 + G_SY, m], gsums[r0 + G_SXX, m],
                        gsums[r0 + G_SXY, m], gsums[r0 + G_SYY, m], n_recent, span, floor,
                    )  # fmt: skip
                    b_before, se_before = _line_fit(
                        gsums[G_SX, m] - gsums[r0 + G_SX, m],
                        gsums[G_SY, m] - gsums[r0 + G_SY, m],
                        gsums[G_SXX, m] - gsums[r0 + G_SXX, m],
                        gsums[G_SXY, m] - gsums[r0 + G_SXY, m],
                        gsums[G_SYY, m] - gsums[r0 + G_SYY, m],
                        n_before, span, floor,
                    )  # fmt: skip
                    change = abs(b_recent - b_before)
                    if change > z * np.sqrt(se_recent * se_recent + se_before * se_before):
                        slope = b_recent * per_hour
                        significant = 1 if abs(b_recent) > z * se_recent else 0
            if significant and not abs(slope) >= fparams[F_MIN_GROWTH]:
                significant = 0  # significant, but too slow to matter

        out_f[O_STRENGTH, row, m] = theta
        out_f[O_LOW, row, m] = low
        out_f[O_HIGH, row, m] = high
        out_f[O_GROWTH, row, m] = slope
        out_i[O_GRID_INDEX, row, m] = best
        out_i[O_SIGNIFICANT, row, m] = significant

    if window > 0:
        istate[S_SINCE_RECOMPUTE] += 1
    istate[S_SINCE_REBASE] += 1
    istate[S_N] = n + 1


@njit(cache=True, nogil=True)
def _strength_record(
    residuals,
    grid,
    scale,
    graded,
    iparams,
    fparams,
    istate,
    sums,
    ring,
    valid,
    gsums,
    gring,
    gdef,
    scratch,
    out_res,
    out_f,
    out_i,
    growth_on,
):
    """Main body of `StrengthEstimator.run`: `_strength_sample` over every sample.

    ``growth_on`` : bool array of shape (n_samples,).
    """
    for row in range(residuals.shape[0]):
        _strength_sample(
            residuals[row],
            grid,
            scale,
            graded,
            iparams,
            fparams,
            istate,
            sums,
            ring,
            valid,
            gsums,
            gring,
            gdef,
            scratch,
            out_res,
            out_f,
            out_i,
            row,
            growth_on[row],
        )


# ---- packed state of the streaming twin: two flat buffers ----
FLOAT_FIELDS = (
    "grid",
    "scale",
    "fparams",
    "sums",
    "ring",
    "gsums",
    "gring",
    "scratch",
    "out_res",
    "out_f",
)
INT_FIELDS = ("graded", "iparams", "istate", "valid", "gdef", "out_i")
_P = field_positions(FLOAT_FIELDS, INT_FIELDS)
_GRID, _SCALE, _FPARAMS, _SUMS, _RING = (_P[n] for n in FLOAT_FIELDS[:5])
_GSUMS, _GRING, _SCRATCH, _OUT_RES, _OUT_F = (_P[n] for n in FLOAT_FIELDS[5:])
_GRADED, _IPARAMS, _ISTATE, _VALID, _GDEF, _OUT_I = (_P[n] for n in INT_FIELDS)


@njit(cache=True)
def _strength_sample_packed(r, fbuf, ibuf, offsets, growth_on):
    """Main body of `StrengthStream.update`: `_strength_sample` on packed buffers."""
    n_models, n_grid, n_out = r.shape
    n_terms = 2 * n_grid
    o = offsets
    rows = (o[_RING + 1] - o[_RING]) // (n_models * n_terms)
    growth = (o[_GRING + 1] - o[_GRING]) // n_models
    _strength_sample(
        r,
        fbuf[o[_GRID] : o[_GRID + 1]],
        fbuf[o[_SCALE] : o[_SCALE + 1]],
        ibuf[o[_GRADED] : o[_GRADED + 1]],
        ibuf[o[_IPARAMS] : o[_IPARAMS + 1]],
        fbuf[o[_FPARAMS] : o[_FPARAMS + 1]],
        ibuf[o[_ISTATE] : o[_ISTATE + 1]],
        fbuf[o[_SUMS] : o[_SUMS + 1]].reshape((2, n_models, n_terms)),
        fbuf[o[_RING] : o[_RING + 1]].reshape((rows, n_models, n_terms)),
        ibuf[o[_VALID] : o[_VALID + 1]].reshape((rows, n_models)),
        fbuf[o[_GSUMS] : o[_GSUMS + 1]].reshape((N_GSUMS, n_models)),
        fbuf[o[_GRING] : o[_GRING + 1]].reshape((growth, n_models)),
        ibuf[o[_GDEF] : o[_GDEF + 1]].reshape((growth, n_models)),
        fbuf[o[_SCRATCH] : o[_SCRATCH + 1]].reshape((2, n_terms)),
        fbuf[o[_OUT_RES] : o[_OUT_RES + 1]].reshape((1, n_models, n_out)),
        fbuf[o[_OUT_F] : o[_OUT_F + 1]].reshape((N_OUT_F, 1, n_models)),
        ibuf[o[_OUT_I] : o[_OUT_I + 1]].reshape((N_OUT_I, 1, n_models)),
        np.int64(0),  # not a literal 0, which would compile _strength_sample a second time
        growth_on,
    )


# ---- Python side ----


def _is_int(v):
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_real(v):
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


def _float_vector(name, value, what):
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"parameter {name!r} must be {what}; got {value!r}") from None
    return a


@dataclass
class StrengthTrack:
    """Per-sample strength estimates of a record (n samples, m models, k outputs).

    Attributes
    ----------
    strength : ndarray of shape (n, m)
        Least-squares strength theta_hat over the window; NaN for a model that
        is not graded or has no valid sample in the window.
    strength_low, strength_high : ndarray of shape (n, m)
        Interval around theta_hat (NaN where theta_hat is).
    grid_index : ndarray of shape (n, m), int64
        Index g* of the grid strength with the smallest window sum, -1 where
        theta_hat is NaN.
    growth_per_hour : ndarray of shape (n, m)
        Least-squares slope of theta_hat in strength per hour over the growth
        window; NaN until enough estimates are in it, and where ``growth_on``
        of :meth:`StrengthEstimator.run` is False.
    growth_significant : ndarray of shape (n, m), bool
        ``|growth| > growth_z * SE``; False where ``growth_on`` is False.
    residuals : ndarray of shape (n, m, k)
        Residuals at theta_hat (interpolated between grid columns); column 0
        unchanged for a model that is not graded; NaN for a missing sample of
        a graded model.
    """

    strength: np.ndarray
    strength_low: np.ndarray
    strength_high: np.ndarray
    grid_index: np.ndarray
    growth_per_hour: np.ndarray
    growth_significant: np.ndarray
    residuals: np.ndarray

    def __len__(self):
        return len(self.strength)


class StrengthSample(NamedTuple):
    """Outputs of one sample of :meth:`StrengthStream.update` (row t of a `StrengthTrack`).

    Fresh arrays, not overwritten by later updates.
    """

    residuals: np.ndarray  # (m, k)
    strength: np.ndarray  # (m,)
    strength_low: np.ndarray  # (m,)
    strength_high: np.ndarray  # (m,)
    grid_index: np.ndarray  # (m,) int64
    growth_per_hour: np.ndarray  # (m,)
    growth_significant: np.ndarray  # (m,) bool


class StrengthEstimator:
    """Online least-squares estimate of each faulty model's fault strength over a sliding window.

    Parameters
    ----------
    grid : array_like of shape (G,)
        Strictly increasing fault strengths theta_g in [0, 1] at which the
        graded models are evaluated (G >= 1).
    scale : array_like of shape (k,)
        Positive per-output scales sigma_k, the fault-free residual standard
        deviations: a sample contributes e(t, m, g) = sum_k (r_k / sigma_k)^2.
    window_samples : int
        Estimation window: the last ``window_samples`` samples, the current
        one included; 0 for every sample since the start (cumulative).
    graded : array_like of shape (m,), bool
        Models evaluated on the grid. The others (NNFM(0), a fixed-strength
        model) only have grid column 0 meaningful: their residuals pass
        through unchanged and their estimates are NaN / -1 / False.
    growth_samples : int, default 1800
        Window of the growth fit in samples (>= 2).
    dt : float, default 1.0
        Sampling period in s; the growth is reported per hour of
        ``sample index * dt``.
    confidence : float, default 0.95
        Level of the interval, in (0, 1).
    growth_z : float, default 3.0
        The growth is significant when ``|slope| > growth_z * SE``.
    min_growth_per_hour : float, default 0.0
        Smallest growth reported as significant, in strength per hour (>= 0):
        a precise estimate makes a drift of a few thousandths per hour
        significant, which no operator needs to hear of.
    recompute_every : int, optional
        Running window sums (Neumaier-compensated) are recomputed exactly from
        the ring buffer every this many samples; default ``window_samples``.
        Unused with a cumulative window.

    Attributes
    ----------
    quantile : float
        chi-square quantile with 1 degree of freedom at ``confidence``.

    Notes
    -----
    Per sample t and graded model m, over the valid samples u of the window
    (a sample with a non-finite residual of model m, in any column, is not
    valid for m):

    - S(g) = sum_u e(u, m, g) and X(j) = sum_u sum_k v(u, j, k) v(u, j+1, k)
      (v = r / scale), kept as running sums over a ring buffer of the terms
      (O(m G) per sample); g* = first argmin of S.
    - The residuals at a strength between grid[j] and grid[j+1] interpolate
      the two grid columns linearly, (1 - w) r_j + w r_(j+1); their window sum
      is then exactly S_j(w) = S(j) + 2 (X(j) - S(j)) w + (S(j) - 2 X(j) +
      S(j+1)) w^2, a convex quadratic on the segment. theta_hat minimises it
      over every segment (the first segment wins a tie within round-off),
      and S_min is that minimum: the least-squares strength of the very
      residuals the decision then uses, however sharply a model's residuals
      change between grid strengths. With one grid strength, theta_hat is it.
    - The residuals at theta_hat are those interpolated residuals at the
      current sample; NaN when the sample is missing for m.
    - Interval: with s2 = S_min / max(n_valid k - 1, 1), the per-term
      variance at the best fit, the strengths around theta_hat where the
      window sum of the interpolated residuals stays at or below
      S_min + q max(s2, 1) (q = :attr:`quantile`; at least the nominal noise
      level, since ``scale`` is the noise sigma): on each side, the level's
      crossing of S_j on the first segment whose far end is above it, or the
      end of the grid. The interval always contains theta_hat.
    - Growth: ordinary least squares of theta_hat against time in hours over
      the last ``growth_samples`` samples where theta_hat is defined, once
      there are at least max(growth_samples // 2, 2) of them (else NaN). The
      sums are running sums about a recent origin in time and a recent
      estimate, rebuilt exactly every ``growth_samples`` samples (no
      cancellation however long the record). Only samples where ``growth_on``
      of :meth:`run` is True enter the fit, and a False sample empties it: the
      fit then covers the samples since the last False one (at most
      ``growth_samples``), e.g. since the fault was detected, so that the step
      of theta_hat at an abrupt fault's onset does not read as growth.
    - Change of growth: where the whole window's slope is significant, the
      slope over its recent part (the last ``growth_samples // 2`` samples,
      when they span at least four estimation windows: four independent
      estimates) is compared with the slope over the rest, each with its standard error
      (below). When they differ by more than ``growth_z`` times their
      combined error, the growth has changed within the window (a ramp that
      stopped, or started), and the growth is the recent slope, significant
      when it is by itself; otherwise the window's slope is the growth. A
      straight line through a ramp and the hold after it keeps climbing for a
      whole window; the recent part's slope does not. (Asking the recent part
      to show growth by itself would end the report sooner after a ramp, but
      would miss slow ramps, whose recent half is too short to be significant.)
      A growth below ``min_growth_per_hour`` is never significant.

    Standard error of the growth. The fit's residual variance is
    s^2 = (S_yy - S_xy^2 / S_xx) / (n - 2) over the n estimates of the growth
    window (n >= 3; with n = 2 the growth is not significant). For
    independent errors Var(slope) = sigma^2 / S_xx, but theta_hat(t) comes
    from a window spanning L samples (``window_samples``, or fewer while it
    fills; t + 1 when cumulative), so its error is close to a moving average
    of L independent terms, with autocorrelation max(0, 1 - |h| / L):

    - L << n: Var(slope) = (sigma^2 / S_xx) sum_h rho(h) = L sigma^2 / S_xx,
      i.e. the n estimates count as n_eff = n / L independent ones;
    - L >> n: the error is a random walk over the growth window (one sample
      enters, one leaves); its slope has variance 1.2 v / n and its detrended
      residual variance v n / 15 (step variance v, x in samples), so
      Var(slope) = 1.5 n s^2 / S_xx.

    Between the two, s^2 itself underestimates sigma^2 (the window removes
    part of the slowly varying error); simulations of moving averages fit
    ``c = min(L + 1.5 L (L - 1) / n, 1.5 n)`` within about 10 % in variance
    for all L / n, and c = 1 exactly for independent estimates (L = 1). So
    SE = sqrt(c s^2 / S_xx) (n_eff = n / c), with s^2 floored at (1e-9 grid[-1])^2 so that
    round-off alone never makes a constant estimate's slope significant.
    """

    def __init__(
        self,
        grid,
        scale,
        window_samples,
        graded,
        growth_samples=1800,
        dt=1.0,
        confidence=0.95,
        growth_z=3.0,
        min_growth_per_hour=0.0,
        recompute_every=None,
    ):
        what = "a strictly increasing 1-D array of G >= 1 finite strengths in [0, 1]"
        g = _float_vector("grid", grid, what)
        if not (
            g.ndim == 1
            and g.size >= 1
            and np.isfinite(g).all()
            and (g >= 0).all()
            and (g <= 1).all()
            and (np.diff(g) > 0).all()
        ):
            raise ValueError(f"parameter 'grid' must be {what}; got {grid!r}")
        what = "a 1-D array of k >= 1 positive finite per-output scales"
        sc = _float_vector("scale", scale, what)
        if not (sc.ndim == 1 and sc.size >= 1 and np.isfinite(sc).all() and (sc > 0).all()):
            raise ValueError(f"parameter 'scale' must be {what}; got {scale!r}")
        if not (_is_int(window_samples) and window_samples >= 0):
            raise ValueError(
                "parameter 'window_samples' must be an int >= 0 (0: since the start); "
                f"got {window_samples!r}"
            )
        what = "a 1-D array of m >= 1 booleans (or 0/1)"
        gr = np.asarray(graded)
        ok = gr.ndim == 1 and gr.size >= 1
        if ok and gr.dtype != bool:
            ok = np.issubdtype(gr.dtype, np.integer) and bool(np.isin(gr, (0, 1)).all())
        if not ok:
            raise ValueError(f"parameter 'graded' must be {what}; got {graded!r}")
        if not (_is_int(growth_samples) and growth_samples >= 2):
            raise ValueError(
                f"parameter 'growth_samples' must be an int >= 2; got {growth_samples!r}"
            )
        if not (_is_real(dt) and dt > 0):
            raise ValueError(f"parameter 'dt' must be a finite real > 0 (s); got {dt!r}")
        if not (_is_real(confidence) and 0 < confidence < 1):
            raise ValueError(f"parameter 'confidence' must be a real in (0, 1); got {confidence!r}")
        if not (_is_real(growth_z) and growth_z > 0):
            raise ValueError(f"parameter 'growth_z' must be a finite real > 0; got {growth_z!r}")
        if not (_is_real(min_growth_per_hour) and min_growth_per_hour >= 0):
            raise ValueError(
                "parameter 'min_growth_per_hour' must be a finite real >= 0 (strength per "
                f"hour); got {min_growth_per_hour!r}"
            )
        if recompute_every is not None and not (_is_int(recompute_every) and recompute_every >= 1):
            raise ValueError(
                f"parameter 'recompute_every' must be None or an int >= 1; got {recompute_every!r}"
            )
        from scipy.stats import chi2

        self.grid = g
        self.scale = sc
        self.window_samples = int(window_samples)
        self.graded = gr.astype(bool)
        self.growth_samples = int(growth_samples)
        self.dt = float(dt)
        self.confidence = float(confidence)
        self.growth_z = float(growth_z)
        self.min_growth_per_hour = float(min_growth_per_hour)
        self.recompute_every = None if recompute_every is None else int(recompute_every)
        self.quantile = float(chi2.ppf(self.confidence, 1))
        self._graded_i = self.graded.astype(np.int64)
        self._iparams = np.zeros(N_IPARAMS, dtype=np.int64)
        self._iparams[P_WINDOW] = self.window_samples
        self._iparams[P_GROWTH] = self.growth_samples
        recompute = self.recompute_every
        self._iparams[P_RECOMPUTE] = max(self.window_samples, 1) if recompute is None else recompute
        self._fparams = np.zeros(N_FPARAMS)
        self._fparams[F_DT] = self.dt
        self._fparams[F_QUANTILE] = self.quantile
        self._fparams[F_GROWTH_Z] = self.growth_z
        self._fparams[F_VAR_FLOOR] = (VAR_FLOOR_RELATIVE * self.grid[-1]) ** 2
        self._fparams[F_MIN_GROWTH] = self.min_growth_per_hour

    @property
    def n_models(self):
        """int: models m."""
        return self.graded.size

    @property
    def n_grid(self):
        """int: grid strengths G."""
        return self.grid.size

    @property
    def n_outputs(self):
        """int: outputs k."""
        return self.scale.size

    @property
    def row_shape(self):
        """tuple: shape (m, G, k) of one sample of grid residuals."""
        return (self.n_models, self.n_grid, self.n_outputs)

    def _constants(self):
        return self.grid, self.scale, self._graded_i, self._iparams, self._fparams

    def _new_state(self):
        return new_state(self.n_models, self.n_grid, self.window_samples, self.growth_samples)

    def run(self, grid_residuals, growth_on=None):
        """Estimate the strengths over a whole record.

        Parameters
        ----------
        grid_residuals : array_like of shape (n_samples, m, G, k)
            Residuals of each model at each grid strength (NaN: missing).
        growth_on : array_like of shape (n_samples,), bool, optional
            Samples that may enter the growth fit (typically: a fault is
            detected). At a False sample the growth fit is cleared, so the
            next True sample starts a fresh one, and the growth outputs are
            NaN / False. Default: every sample. The estimates, intervals and
            residuals do not depend on it.

        Returns
        -------
        StrengthTrack
        """
        r = np.ascontiguousarray(grid_residuals, dtype=np.float64)
        if r.ndim != 4 or r.shape[1:] != self.row_shape:
            raise ValueError(
                f"grid_residuals must have shape (n_samples, {', '.join(map(str, self.row_shape))})"
                f"; got {r.shape}"
            )
        n, m = r.shape[0], self.n_models
        if growth_on is None:
            on = np.ones(n, dtype=np.bool_)
        else:
            on = np.asarray(growth_on)
            if on.dtype != np.bool_ or on.shape != (n,):
                raise ValueError(
                    f"growth_on must be None or a bool array of shape ({n},); "
                    f"got dtype {on.dtype} and shape {on.shape}"
                )
            on = np.ascontiguousarray(on)
        out_res = np.empty((n, m, self.n_outputs))
        out_f = np.empty((N_OUT_F, n, m))
        out_i = np.empty((N_OUT_I, n, m), dtype=np.int64)
        _strength_record(r, *self._constants(), *self._new_state(), out_res, out_f, out_i, on)
        return StrengthTrack(
            strength=out_f[O_STRENGTH],
            strength_low=out_f[O_LOW],
            strength_high=out_f[O_HIGH],
            grid_index=out_i[O_GRID_INDEX],
            growth_per_hour=out_f[O_GROWTH],
            growth_significant=out_i[O_SIGNIFICANT] != 0,
            residuals=out_res,
        )

    def stream(self):
        """A streaming twin of :meth:`run` (bit-identical results, sample by sample).

        Returns
        -------
        StrengthStream
        """
        return StrengthStream(self)


class StrengthStream:
    """Streaming strength estimator; create with :meth:`StrengthEstimator.stream`.

    Its state is fixed-size ring buffers of ``window_samples`` x m x 2G and
    ``growth_samples`` x m values; nothing grows with the record.

    Parameters
    ----------
    estimator : StrengthEstimator
        Configuration.
    """

    def __init__(self, estimator):
        self._estimator = estimator
        self._shape = estimator.row_shape
        self.reset()

    def reset(self):
        """Start a new record: clear the state."""
        est = self._estimator
        m = est.n_models
        arrays = dict(
            zip(("grid", "scale", "graded", "iparams", "fparams"), est._constants(), strict=True)
        )
        names = ("istate", "sums", "ring", "valid", "gsums", "gring", "gdef", "scratch")
        arrays.update(zip(names, est._new_state(), strict=True))
        arrays["out_res"] = np.zeros((1, m, est.n_outputs))
        arrays["out_f"] = np.zeros((N_OUT_F, 1, m))
        arrays["out_i"] = np.zeros((N_OUT_I, 1, m), dtype=np.int64)
        self._fbuf, self._ibuf, self._offsets, views = pack_fields(arrays, FLOAT_FIELDS, INT_FIELDS)
        self._out_res = views["out_res"][0]
        self._out_f = views["out_f"][:, 0]
        self._out_i = views["out_i"][:, 0]
        self._istate = views["istate"]

    @property
    def n_samples(self):
        """int: samples processed since the last reset."""
        return int(self._istate[S_N])

    def state_arrays(self):
        """Copies of the packed state (float and int buffers), for a monitor that restarts."""
        return self._fbuf.copy(), self._ibuf.copy()

    def load_state_arrays(self, fbuf, ibuf):
        """Resume from :meth:`state_arrays` of a stream of the same configuration."""
        if np.shape(fbuf) != self._fbuf.shape or np.shape(ibuf) != self._ibuf.shape:
            raise ValueError(
                f"strength state of sizes {np.shape(fbuf)}, {np.shape(ibuf)}; this "
                f"configuration's are {self._fbuf.shape}, {self._ibuf.shape}"
            )
        np.copyto(self._fbuf, fbuf)
        np.copyto(self._ibuf, ibuf)

    def packed(self):
        """``(fbuf, ibuf, offsets)``: the packed state that ``_strength_sample_packed`` updates
        (the monitor's fused kernel runs it in place of :meth:`update`)."""
        return self._fbuf, self._ibuf, self._offsets

    def last_sample(self):
        """The strength fields of the last sample: estimate, interval low and high, grid
        index, growth per hour (arrays over the models, views of the state) and whether
        the growth is significant."""
        f, i = self._out_f, self._out_i
        return f[0], f[1], f[2], i[0], f[3], i[1] != 0

    def update(self, grid_residual_row, growth_on=True):
        """Process one sample.

        Parameters
        ----------
        grid_residual_row : array_like of shape (m, G, k)
            Residuals of each model at each grid strength (NaN: missing).
        growth_on : bool, default True
            The sample may enter the growth fit; False clears the fit (growth
            outputs NaN / False), as ``growth_on[t]`` of
            :meth:`StrengthEstimator.run`.

        Returns
        -------
        StrengthSample
            Row t of the :class:`StrengthTrack` that :meth:`StrengthEstimator.run`
            gives on the record so far (with the same ``growth_on`` sequence).
        """
        r = np.ascontiguousarray(grid_residual_row, dtype=np.float64)
        if r.shape != self._shape:
            raise ValueError(f"grid_residual_row must have shape {self._shape}; got {r.shape}")
        if not isinstance(growth_on, (bool, np.bool_)):
            raise ValueError(f"growth_on must be a bool; got {growth_on!r}")
        _strength_sample_packed(r, self._fbuf, self._ibuf, self._offsets, bool(growth_on))
        return StrengthSample(self._out_res.copy(), *(v.copy() for v in self.last_sample()))
