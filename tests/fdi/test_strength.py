"""Strength estimator: reference, batch against streaming, synthetic strengths, validation."""

import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nnfdi.fdi._strength import StrengthEstimator, StrengthTrack

from ._strength_reference import strength_reference

FIELDS = (
    "residuals",
    "strength",
    "strength_low",
    "strength_high",
    "grid_index",
    "growth_per_hour",
    "growth_significant",
)
GRID = np.linspace(0.05, 1.0, 20)


def _random_case(rng, n, n_grid, n_out, kind, nan_fraction):
    """Grid residuals of 3 models (the first ungraded), a non-uniform grid and scales."""
    grid = np.sort(rng.choice(np.linspace(0.0, 1.0, 1001), n_grid, replace=False))
    scale = rng.lognormal(0.0, 0.5, n_out)
    shape = (n, 3, n_grid, n_out)
    if kind == "noise":
        r = rng.normal(0.0, 1.0, shape) * scale * rng.lognormal(0.0, 1.0, (n, 1, 1, 1))
    else:
        # residuals linear in the strength: S close to a parabola, narrow or wide intervals
        theta = rng.uniform(-0.2, 1.2, (1, 3, 1, 1))
        gain = rng.lognormal(0.0, 1.0, (n, 1, 1, n_out)) * 10.0 ** rng.uniform(-1, 2)
        r = (theta - grid[None, None, :, None]) * gain * scale
        r = r + rng.normal(0.0, 1.0, (n, 3, 1, n_out)) * scale
    r[rng.random(shape) < nan_fraction / (n_grid * n_out)] = np.nan  # scattered values
    r[rng.random(n) < nan_fraction, 1] = np.nan  # whole samples of model 1
    return r, grid, scale


def _assert_bitwise_equal(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype
    if a.dtype == np.float64:
        assert np.array_equal(a.view(np.uint64), b.view(np.uint64))
    else:
        assert np.array_equal(a, b)


@settings(max_examples=80, deadline=None)
@given(
    n=st.integers(1, 70),
    window=st.sampled_from([0, 1, 2, 3, 7, 20]),
    n_grid=st.sampled_from([1, 2, 3, 4, 7]),
    n_out=st.integers(1, 3),
    growth_samples=st.sampled_from([2, 3, 5, 16]),
    recompute_every=st.sampled_from([None, 1, 4]),
    kind=st.sampled_from(["noise", "linear"]),
    nan_fraction=st.sampled_from([0.0, 0.05, 0.3]),
    dt=st.sampled_from([1.0, 0.1, 7.0]),
    seed=st.integers(0, 2**31),
)
def test_matches_reference(
    n, window, n_grid, n_out, growth_samples, recompute_every, kind, nan_fraction, dt, seed
):
    rng = np.random.default_rng(seed)
    r, grid, scale = _random_case(rng, n, n_grid, n_out, kind, nan_fraction)
    graded = np.array([False, True, True])
    kw = {"growth_samples": growth_samples, "dt": dt, "confidence": 0.9, "growth_z": 2.0}
    est = StrengthEstimator(grid, scale, window, graded, recompute_every=recompute_every, **kw)
    track = est.run(r)
    ref = strength_reference(r, grid, scale, window, graded, **kw)
    for name in ("strength", "strength_low", "strength_high", "residuals"):
        np.testing.assert_allclose(getattr(track, name), ref[name], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(track.grid_index, ref["grid_index"])
    per_hour = 3600.0 / dt
    np.testing.assert_allclose(
        track.growth_per_hour, ref["growth_per_hour"], rtol=1e-7, atol=1e-10 * per_hour
    )
    np.testing.assert_array_equal(track.growth_significant, ref["growth_significant"])
    defined = ~np.isnan(track.strength)
    assert np.array_equal(defined, track.grid_index >= 0)
    assert np.all(track.strength_low[defined] <= track.strength[defined])
    assert np.all(track.strength[defined] <= track.strength_high[defined])
    assert np.all(track.strength_low[defined] >= grid[0])
    assert np.all(track.strength_high[defined] <= grid[-1])


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 120),
    window=st.sampled_from([0, 1, 5, 33]),
    n_grid=st.sampled_from([1, 2, 5]),
    growth_samples=st.sampled_from([2, 7, 40]),
    recompute_every=st.sampled_from([None, 3]),
    kind=st.sampled_from(["noise", "linear"]),
    nan_fraction=st.sampled_from([0.0, 0.2]),
    seed=st.integers(0, 2**31),
)
def test_batch_equals_streaming_bitwise(
    n, window, n_grid, growth_samples, recompute_every, kind, nan_fraction, seed
):
    rng = np.random.default_rng(seed)
    r, grid, scale = _random_case(rng, n, n_grid, 2, kind, nan_fraction)
    est = StrengthEstimator(
        grid,
        scale,
        window,
        [False, True, True],
        growth_samples=growth_samples,
        recompute_every=recompute_every,
    )
    track = est.run(r)
    stream = est.stream()
    for _ in range(2):  # a reset starts the record again
        rows = [stream.update(row) for row in r]
        assert stream.n_samples == n
        for name in FIELDS:
            _assert_bitwise_equal(np.stack([getattr(s, name) for s in rows]), getattr(track, name))
        stream.reset()
    assert stream.n_samples == 0


GROWTH_FIELDS = ("growth_per_hour", "growth_significant")


def _growth_mask(rng, n, kind):
    """A growth_on mask: independent samples, a few long runs, all on or all off."""
    if kind == "samples":
        return rng.random(n) < 0.7
    if kind == "runs":
        cuts = np.sort(rng.integers(0, n + 1, 4))
        return (np.searchsorted(cuts, np.arange(n), side="right") % 2).astype(bool)
    return np.full(n, kind == "on")


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 90),
    window=st.sampled_from([0, 1, 3, 20]),
    n_grid=st.sampled_from([1, 3, 5]),
    growth_samples=st.sampled_from([2, 3, 8, 16]),
    mask=st.sampled_from(["samples", "runs", "on", "off"]),
    kind=st.sampled_from(["noise", "linear"]),
    nan_fraction=st.sampled_from([0.0, 0.2]),
    seed=st.integers(0, 2**31),
)
def test_growth_on_matches_reference_and_streaming(
    n, window, n_grid, growth_samples, mask, kind, nan_fraction, seed
):
    rng = np.random.default_rng(seed)
    r, grid, scale = _random_case(rng, n, n_grid, 2, kind, nan_fraction)
    on = _growth_mask(rng, n, mask)
    graded = np.array([False, True, True])
    kw = {"growth_samples": growth_samples, "dt": 3.0, "growth_z": 2.0}
    est = StrengthEstimator(grid, scale, window, graded, recompute_every=4, **kw)
    track = est.run(r, on)
    ref = strength_reference(r, grid, scale, window, graded, growth_on=on, **kw)
    np.testing.assert_allclose(
        track.growth_per_hour, ref["growth_per_hour"], rtol=1e-7, atol=1e-10 * 1200.0
    )
    np.testing.assert_array_equal(track.growth_significant, ref["growth_significant"])
    assert np.isnan(track.growth_per_hour[~on]).all() and not track.growth_significant[~on].any()
    # everything but the growth is independent of growth_on
    plain = est.run(r)
    for name in FIELDS:
        if name not in GROWTH_FIELDS:
            _assert_bitwise_equal(getattr(track, name), getattr(plain, name))
    if mask == "on":
        for name in GROWTH_FIELDS:
            _assert_bitwise_equal(getattr(track, name), getattr(plain, name))
    # the streaming twin with the same sequence (numpy and Python booleans)
    stream = est.stream()
    rows = [
        stream.update(row, bool(f) if t % 2 else f)
        for t, (row, f) in enumerate(zip(r, on, strict=True))
    ]
    for name in FIELDS:
        _assert_bitwise_equal(np.stack([getattr(s, name) for s in rows]), getattr(track, name))


def _linear_record(theta, n, dt=1.0, n_grid=GRID, sigma=(0.05, 0.08), seed=0):
    """r(t, g) = (theta(t) - grid[g]) a(t) + noise, with an ungraded model 0 of pure noise."""
    rng = np.random.default_rng(seed)
    sigma = np.asarray(sigma)
    t = np.arange(n)
    gain = np.stack([1.0 + 0.5 * np.sin(t / 40.0), 0.8 + 0.4 * np.cos(t / 65.0)], axis=-1)
    noise = rng.normal(0.0, 1.0, (n, 2, 2)) * sigma
    theta = np.broadcast_to(np.asarray(theta, dtype=np.float64), (n,))
    r = np.empty((n, 2, len(n_grid), 2))
    r[:, 0] = noise[:, None, 0, :]
    r[:, 1] = (theta[:, None, None] - n_grid[None, :, None]) * gain[:, None, :]
    r[:, 1] += noise[:, None, 1, :]
    return r, sigma, noise


@pytest.mark.parametrize("theta", [0.37, 0.4, 0.8123])
def test_recovers_a_constant_strength(theta):
    n, window = 7200, 600
    r, sigma, noise = _linear_record(theta, n, seed=1)
    track = StrengthEstimator(GRID, sigma, window, [False, True]).run(r)
    est = track.strength[window:, 1]
    assert np.max(np.abs(est - theta)) < 0.01
    assert track.grid_index[-1, 1] == np.argmin(np.abs(GRID - theta))
    inside = (track.strength_low[window:, 1] <= theta) & (theta <= track.strength_high[window:, 1])
    assert inside[-1] and inside.mean() > 0.85
    width = track.strength_high[window:, 1] - track.strength_low[window:, 1]
    assert np.median(width) < 0.02  # sub-cell interval, not a grid cell
    # residuals at the estimate are the noise, to the strength error
    resid = track.residuals[window:, 1] - noise[window:, 1]
    assert np.max(np.abs(resid)) < 0.02
    # z = 3 on strongly correlated slopes: rare, short false positives at most
    assert track.growth_significant[:, 1].mean() < 0.02 and not track.growth_significant[-1, 1]
    assert np.nanmax(np.abs(track.growth_per_hour[:, 1])) < 0.05


@pytest.mark.parametrize(("dt", "window", "growth_samples"), [(1.0, 300, 1800), (5.0, 60, 360)])
def test_ramp_growth_is_measured_and_significant(dt, window, growth_samples):
    rate = 0.1  # strength per hour
    hours = 6.0
    n = int(hours * 3600 / dt)
    t_h = np.arange(n) * dt / 3600.0
    r, sigma, _ = _linear_record(0.2 + rate * t_h, n, seed=2)
    est = StrengthEstimator(
        GRID, sigma, window, [False, True], growth_samples=growth_samples, dt=dt
    )
    track = est.run(r)
    warm = window + growth_samples
    growth = track.growth_per_hour[warm:, 1]
    # each slope has a standard error of 5 % (dt 1 s) to 15 % (dt 5 s) of the rate
    assert growth.mean() == pytest.approx(rate, rel=0.02)
    assert np.quantile(np.abs(growth - rate), 0.95) < 0.3 * rate
    assert track.growth_per_hour[-1, 1] == pytest.approx(rate, rel=0.3)
    assert track.growth_significant[warm:, 1].mean() > 0.98 and track.growth_significant[-1, 1]
    # the estimate follows the ramp with the lag of the window's centre (noise
    # sd about 0.06 / sqrt(window), up to twice that where the gain is low)
    lag_h = (window - 1) / 2 * dt / 3600.0
    lagged = 0.2 + rate * (t_h[warm:] - lag_h)
    np.testing.assert_allclose(track.strength[warm:, 1], lagged, atol=0.25 / np.sqrt(window))


def test_growth_stops_being_reported_soon_after_a_ramp_stops():
    # 0.2 -> 0.6 at 0.4 per hour, then held: the whole window's line still climbs for a
    # growth window after the ramp's end; the recent half's slope says it stopped, once it
    # differs significantly from the slope before it
    dt, window, growth_samples = 1.0, 50, 1800
    ramp_end = 3600 + 3600
    n = ramp_end + 3600
    t = np.arange(n)
    theta = np.clip(0.2 + 0.4 * (t - 3600) / 3600.0, 0.2, 0.6)
    r, sigma, _ = _linear_record(theta, n, seed=4)
    kw = {"growth_samples": growth_samples, "dt": dt}
    track = StrengthEstimator(GRID, sigma, window, [False, True], **kw).run(r)
    reported = track.growth_significant[:, 1]
    growth = track.growth_per_hour[:, 1]
    # while it grows, the growth is measured, as before
    growing = slice(3600 + window + growth_samples, ramp_end)
    assert reported[growing].mean() > 0.98
    assert np.median(growth[growing][reported[growing]]) == pytest.approx(0.4, rel=0.05)
    # once the recent half (900 s) lies after the end, what is still reported is a small
    # remainder of the ramp, not the straight line's slow descent from its rate (that line
    # reads 0.19 per hour there); after a whole window, nothing
    late = slice(ramp_end + growth_samples // 2 + window, ramp_end + growth_samples)
    assert np.all(growth[late][reported[late]] < 0.1)
    assert not reported[ramp_end + growth_samples + window :].any()
    # the same rule, written apart from the kernel, on the part around the ramp's end
    part = slice(ramp_end - growth_samples - window, ramp_end + growth_samples)
    ref = strength_reference(r[part], GRID, sigma, window, [False, True], **kw)
    sub = StrengthEstimator(GRID, sigma, window, [False, True], **kw).run(r[part])
    np.testing.assert_array_equal(sub.growth_significant, ref["growth_significant"])
    np.testing.assert_allclose(sub.growth_per_hour, ref["growth_per_hour"], rtol=1e-7,
                               atol=1e-10 * 3600.0)  # fmt: skip


def test_growth_reported_once_half_the_growth_window_is_defined():
    r, sigma, _ = _linear_record(0.5, 100, seed=3)
    r[:10, 1] = np.nan  # no estimate before sample 10 (window 4)
    track = StrengthEstimator(GRID, sigma, 4, [False, True], growth_samples=20).run(r)
    assert np.isnan(track.strength[:10, 1]).all() and not np.isnan(track.strength[10:, 1]).any()
    assert np.isnan(track.growth_per_hour[:19, 1]).all()  # samples 10..18: 9 estimates < 10
    assert np.isfinite(track.growth_per_hour[19:, 1]).all()
    assert np.isnan(track.growth_per_hour[:, 0]).all() and not track.growth_significant.any()


def test_growth_fit_starts_where_growth_on_turns_on():
    # fault-free (strength at the bottom of the grid), then a fault of 0.3 that
    # grows by 0.1 per hour; growth_on once the estimation window is past the onset
    dt, window, growth_samples = 5.0, 60, 360
    rate = 0.1
    n = int(6.0 * 3600 / dt)
    t = np.arange(n)
    t_h = t * dt / 3600.0
    onset = n // 3
    theta = np.where(t < onset, GRID[0], 0.3 + rate * (t_h - t_h[onset]))
    r, sigma, _ = _linear_record(theta, n, seed=10)
    start = onset + window
    on = t >= start
    kw = {"growth_samples": growth_samples, "dt": dt}
    est = StrengthEstimator(GRID, sigma, window, [False, True], **kw)
    track = est.run(r, on)
    ref = strength_reference(r, GRID, sigma, window, [False, True], growth_on=on, **kw)
    np.testing.assert_allclose(
        track.growth_per_hour, ref["growth_per_hour"], rtol=1e-7, atol=1e-10 * 720.0
    )
    np.testing.assert_array_equal(track.growth_significant, ref["growth_significant"])
    growth = track.growth_per_hour[:, 1]
    # a fresh fit: NaN until half the growth window holds estimates since `start`
    first = start + growth_samples // 2 - 1
    assert np.isnan(growth[:first]).all() and np.isfinite(growth[first:]).all()
    # the slope is the line fitted to the estimates since `start` only
    for u in (first, start + growth_samples - 1, start + growth_samples + 7, n - 1):
        lo = max(start, u - growth_samples + 1)
        slope = np.polyfit(t_h[lo : u + 1], track.strength[lo : u + 1, 1], 1)[0]
        assert growth[u] == pytest.approx(slope, rel=1e-6)
    warm = start + growth_samples
    assert growth[warm:].mean() == pytest.approx(rate, rel=0.05)
    assert track.growth_significant[warm:, 1].mean() > 0.95
    # without growth_on, the onset's step reads as growth many times the rate
    plain = est.run(r)
    assert np.nanmax(plain.growth_per_hour[onset : onset + growth_samples, 1]) > 5 * rate


def test_step_while_growth_off_is_not_growth():
    # an abrupt fault of 0.35 after an hour fault-free; growth_on once the
    # estimation window is past the onset, over a constant strength
    window, growth_samples = 300, 1800
    n = 4 * 3600
    t = np.arange(n)
    onset = 3600
    r, sigma, _ = _linear_record(np.where(t < onset, GRID[0], 0.35), n, seed=0)
    est = StrengthEstimator(GRID, sigma, window, [False, True], growth_samples=growth_samples)
    on = t >= onset + window
    track = est.run(r, on)
    assert not track.growth_significant.any()
    assert np.nanmax(np.abs(track.growth_per_hour[:, 1])) < 0.02
    assert np.isnan(track.growth_per_hour[~on]).all()
    # the same record with every sample in the growth fit: the step reads as growth
    plain = est.run(r)
    assert plain.growth_significant[onset : onset + growth_samples, 1].any()
    assert np.nanmax(plain.growth_per_hour[onset:, 1]) > 0.5


def test_ungraded_models_pass_column_zero_through():
    rng = np.random.default_rng(4)
    r = rng.normal(0.0, 1.0, (300, 3, 5, 2))
    r[::7, 0, 0, 1] = np.nan
    grid = np.array([0.0, 0.1, 0.3, 0.6, 1.0])
    est = StrengthEstimator(grid, [1.0, 2.0], 10, [False, True, False])
    track = est.run(r)
    for m in (0, 2):
        _assert_bitwise_equal(track.residuals[:, m], r[:, m, 0])
        assert np.isnan(track.strength[:, m]).all()
        assert (
            np.isnan(track.strength_low[:, m]).all() and np.isnan(track.strength_high[:, m]).all()
        )
        assert (track.grid_index[:, m] == -1).all()
        assert np.isnan(track.growth_per_hour[:, m]).all()
        assert not track.growth_significant[:, m].any()
    # the other columns of an ungraded model are ignored, even NaN
    r2 = r.copy()
    r2[:, 0, 1:] = np.nan
    r2[:, 2, 1:] = 1e300
    track2 = est.run(r2)
    for name in FIELDS:
        _assert_bitwise_equal(getattr(track2, name), getattr(track, name))


def test_missing_samples_leave_the_window():
    r, sigma, _ = _linear_record(0.5, 12, seed=5)
    r[5:8, 1, 3, 0] = np.nan  # one value is enough to drop the sample
    track = StrengthEstimator(GRID, sigma, 3, [False, True]).run(r)
    assert np.isnan(track.residuals[5:8, 1]).all()
    assert np.isfinite(track.residuals[8:, 1]).all() and np.isfinite(track.residuals[:5, 1]).all()
    # windows {3, 4, 5} and {4, 5, 6} still hold valid samples; {5, 6, 7} none
    assert np.isfinite(track.strength[5:7, 1]).all()
    assert np.isnan(track.strength[7, 1]) and track.grid_index[7, 1] == -1
    assert np.isfinite(track.strength[8:, 1]).all()
    # the estimate from the samples that are left equals the one without the missing ones
    lone = StrengthEstimator(GRID, sigma, 1, [False, True]).run(r[4:5])
    assert track.strength[6, 1] == lone.strength[0, 1]


def test_unlimited_window_is_cumulative():
    r, sigma, _ = _linear_record(0.63, 500, seed=6)
    cumulative = StrengthEstimator(GRID, sigma, 0, [False, True]).run(r)
    whole = StrengthEstimator(GRID, sigma, 500, [False, True]).run(r)
    np.testing.assert_allclose(cumulative.strength, whole.strength, rtol=1e-12)
    np.testing.assert_allclose(cumulative.strength_low, whole.strength_low, rtol=1e-12)


@pytest.mark.parametrize("window", [1, 7, 50])
def test_running_sums_do_not_drift(window):
    # huge residuals leave the window, small ones remain: running sums without a
    # guard keep an absolute error ~ eps * 1e12 that swamps the small sums
    n = 600
    rng = np.random.default_rng(7)
    grid = np.linspace(0.0, 1.0, 6)
    r = (0.43 - grid[None, None, :, None]) * rng.lognormal(0, 0.3, (n, 1, 1, 2))
    r = r + rng.normal(0.0, 1e-3, (n, 1, 1, 2))
    r[:100] *= 1e6
    est = StrengthEstimator(grid, [1.0, 1.0], window, [True], growth_samples=10)
    track = est.run(r)
    tail = slice(100 + window, n)
    ref = strength_reference(r[:, :, :, :], grid, [1.0, 1.0], window, [True], growth_samples=10)
    np.testing.assert_allclose(track.strength[tail], ref["strength"][tail], rtol=1e-12)
    np.testing.assert_allclose(track.strength_low[tail], ref["strength_low"][tail], rtol=1e-9)


def test_grid_of_one_or_two_points():
    r, sigma, _ = _linear_record(0.3, 50, n_grid=np.array([0.25]), seed=8)
    track = StrengthEstimator([0.25], sigma, 5, [False, True], growth_samples=4).run(r)
    assert (track.strength[:, 1] == 0.25).all() and (track.grid_index[:, 1] == 0).all()
    assert (track.strength_low[:, 1] == 0.25).all() and (track.strength_high[:, 1] == 0.25).all()
    _assert_bitwise_equal(track.residuals[:, 1], r[:, 1, 0])
    assert (track.growth_per_hour[3:, 1] == 0.0).all() and not track.growth_significant.any()
    # two points: one segment, on which residuals linear in the strength are interpolated
    # exactly, so the estimate is the least-squares strength between them
    grid2 = np.array([0.2, 0.9])
    r, sigma, _ = _linear_record(0.3, 50, n_grid=grid2, seed=8)
    track = StrengthEstimator(grid2, sigma, 5, [False, True]).run(r)
    assert np.abs(track.strength[4:, 1] - 0.3).max() < 0.1
    ref = strength_reference(r, grid2, sigma, 5, [False, True])
    np.testing.assert_allclose(track.strength, ref["strength"], rtol=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_estimate_minimises_the_sum_of_the_interpolated_residuals(seed):
    # residuals that are far from linear in the strength between grid points (a sharp
    # minimum, as a fault that pins the valve at a strength-dependent bound gives): the
    # estimate is where the window sum of the residuals the decision uses is least, not the
    # vertex of a parabola through the sums at three grid points
    rng = np.random.default_rng(seed)
    grid = np.linspace(0.1, 1.0, 10)
    true = rng.uniform(0.15, 0.95)
    n, window = 80, 40
    r = np.zeros((n, 2, len(grid), 2))
    r[:, 0, 0] = rng.normal(0.0, 1.0, (n, 2))
    r[:, 1, :, 0] = np.sign(grid - true) * np.sqrt(np.abs(grid - true)) * 30.0
    r[:, 1] += rng.normal(0.0, 1.0, (n, 1, 2))
    track = StrengthEstimator(grid, [1.0, 1.0], window, [False, True]).run(r)
    rows = r[-window:, 1]

    def window_sum(theta):
        return sum(
            np.interp(theta, grid, rows[u, :, k]) ** 2 for u in range(window) for k in range(2)
        )

    scan = np.linspace(grid[0], grid[-1], 2001)
    best = min(window_sum(theta) for theta in scan)
    assert window_sum(track.strength[-1, 1]) <= best + 1e-9 * best
    assert abs(track.strength[-1, 1] - true) < 0.02


def test_shapes_and_streaming_memory():
    est = StrengthEstimator(GRID, [1.0, 1.0], 30, [False] + [True] * 19, growth_samples=50)
    track = est.run(np.zeros((0, 20, 20, 2)))
    assert isinstance(track, StrengthTrack) and len(track) == 0
    assert track.residuals.shape == (0, 20, 2) and track.growth_significant.dtype == bool
    with pytest.raises(ValueError, match="grid_residuals must have shape"):
        est.run(np.zeros((5, 20, 19, 2)))
    stream = est.stream()
    with pytest.raises(ValueError, match="grid_residual_row must have shape"):
        stream.update(np.zeros((20, 20, 3)))
    rows = np.random.default_rng(9).normal(0, 1, (600, 20, 20, 2))
    for row in rows[:200]:
        stream.update(row)
    tracemalloc.start()
    for row in rows[200:300]:
        stream.update(row)
    after_short, _ = tracemalloc.get_traced_memory()
    for row in rows[300:]:
        stream.update(row)
    after_long, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert after_long - after_short < 1024  # 300 more samples, no growth
    out = stream.update(rows[0])
    assert out.residuals.shape == (20, 2) and out.strength.shape == (20,)
    assert out.grid_index.dtype == np.int64 and out.growth_significant.dtype == bool


def test_quantile_is_the_chi_square_quantile():
    est = StrengthEstimator(GRID, [1.0], 10, [True])
    assert est.quantile == pytest.approx(3.841458820694124)
    assert StrengthEstimator(GRID, [1.0], 10, [True], confidence=0.99).quantile == pytest.approx(
        6.634896601021214
    )


GOOD = {"grid": GRID, "scale": [1.0, 2.0], "window_samples": 10, "graded": [False, True]}


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("grid", []),
        ("grid", [0.1, 0.1]),
        ("grid", [0.3, 0.2]),
        ("grid", [0.1, np.nan]),
        ("grid", [0.5, 1.5]),
        ("grid", [-0.1, 0.5]),
        ("grid", [[0.1, 0.2]]),
        ("grid", "abc"),
        ("scale", [1.0, 0.0]),
        ("scale", [1.0, np.inf]),
        ("scale", []),
        ("window_samples", -1),
        ("window_samples", 2.5),
        ("window_samples", True),
        ("graded", []),
        ("graded", [0, 2]),
        ("graded", [[True]]),
        ("graded", [0.0, 1.0]),
        ("growth_samples", 1),
        ("growth_samples", 10.0),
        ("dt", 0.0),
        ("dt", np.nan),
        ("confidence", 1.0),
        ("confidence", 0.0),
        ("growth_z", 0.0),
        ("growth_z", np.inf),
        ("recompute_every", 0),
        ("recompute_every", 1.5),
    ],
)
def test_invalid_parameters_raise(name, value):
    with pytest.raises(ValueError, match=f"parameter '{name}' must be") as info:
        StrengthEstimator(**{**GOOD, name: value})
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "growth_on",
    [
        np.ones(9, dtype=bool),
        np.ones(11, dtype=bool),
        np.ones((10, 1), dtype=bool),
        np.ones(10, dtype=np.int64),
        np.ones(10),
        [1] * 10,
        True,
    ],
)
def test_invalid_growth_on_raises(growth_on):
    est = StrengthEstimator(GRID, [1.0, 2.0], 10, [False, True])
    with pytest.raises(ValueError, match="growth_on must be None or a bool array of shape") as info:
        est.run(np.zeros((10, 2, GRID.size, 2)), growth_on)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("growth_on", [1, 0, None, "yes", np.array([True]), np.array(True)])
def test_invalid_streaming_growth_on_raises(growth_on):
    stream = StrengthEstimator(GRID, [1.0, 2.0], 10, [False, True]).stream()
    with pytest.raises(ValueError, match="growth_on must be a bool") as info:
        stream.update(np.zeros((2, GRID.size, 2)), growth_on)
    assert "\n" not in str(info.value)
    assert stream.n_samples == 0
