"""Tests of the DAMADICS benchmark indices on hand-made decision sequences.

Unless a test says otherwise: 1-s samples t = 0..1500, t_on = 300, t_hor = 1500
and an abrupt fault with fs = 1 from t = 900 s, so the false-alarm window is
[300, 900) (600 s) and the fault window [900, 1500) (600 s).
"""

import numpy as np
import pytest

from nnfdi.damadics.indices import (
    INDEX_NAMES,
    BenchmarkIndices,
    benchmark_indices,
    diagnosis_accuracy,
    theoretical_mean_accuracy,
)

T = np.arange(0.0, 1501.0)
FS = (T >= 900).astype(float)


def on_between(t, *intervals):
    """0/1 signal that is on over each half-open [start, stop) interval."""
    x = np.zeros_like(t)
    for start, stop in intervals:
        x[(t >= start) & (t < stop)] = 1.0
    return x


def test_detection_rises_falls_and_rises_again():
    # Set-up-zone alarm (ignored), a 10 s false alarm, then detection with a dropout.
    dd = on_between(T, (100, 150), (400, 410), (920, 950), (1000, 2000))
    res = benchmark_indices(T, FS, dd, t_hor=1500.0)
    assert res.t_from == 900.0
    assert res.t_to is None
    assert res.t_dt == 100.0  # the last leading edge, 1000 s
    assert res.fs_d == 1.0
    assert res.r_fd == pytest.approx(10 / 600)
    assert res.r_td == pytest.approx((30 + 500) / 600)
    assert res.t_drt is None
    assert res.t_it is None and res.r_mi is None and res.dacc is None


def test_isolation_and_mismatch():
    dd = on_between(T, (920, 2000))
    pid = on_between(T, (500, 505), (1100, 2000))
    cid = on_between(T, (1050, 1100)) + 2 * on_between(T, (1100, 1150))
    res = benchmark_indices(T, FS, dd, pid, cid, t_hor=1500.0)
    assert res.t_it == 200.0
    assert res.fs_i == 1.0
    assert res.r_fi == pytest.approx(5 / 600)
    assert res.r_ti == pytest.approx(400 / 600)
    assert res.t_irt is None
    assert res.r_mi == pytest.approx((50 * 1 + 50 * 2) / 1200)
    # At the end only the true fault is indicated.
    assert res.dacc == 1.0


def test_dacc_counts_primary_complementary_and_fault_free():
    dd = on_between(T, (920, 2000))
    pid = on_between(T, (1100, 2000))
    cid = 2 * on_between(T, (1400, 2000))
    ffid = on_between(T, (1450, 2000))
    assert benchmark_indices(T, FS, dd, pid, cid, t_hor=1500.0).dacc == pytest.approx(1 / 3)
    assert benchmark_indices(T, FS, dd, pid, cid, ffid, t_hor=1500.0).dacc == pytest.approx(1 / 4)
    nothing = np.zeros_like(T)
    assert benchmark_indices(T, FS, dd, nothing, nothing, t_hor=1500.0).dacc is None


def test_never_detected():
    res = benchmark_indices(T, FS, np.zeros_like(T), np.zeros_like(T), t_hor=1500.0)
    assert res.t_dt is None and res.fs_d is None
    assert res.r_td == 0.0 and res.r_fd == 0.0
    assert res.t_it is None and res.r_ti == 0.0
    assert res.to_dict(undefined=-1.0)["t_dt"] == -1.0


def test_alarm_already_on_at_fault_start_is_not_a_detection():
    # On from 800 s without a leading edge inside the fault zone: no t_dt, and
    # the true rate stays 0 because PICalc needs a latched t_dt.
    res = benchmark_indices(T, FS, on_between(T, (800, 2000)), t_hor=1500.0)
    assert res.t_dt is None
    assert res.r_td == 0.0
    assert res.r_fd == pytest.approx(100 / 600)


def test_incipient_fault_strength_and_explicit_t_from():
    fs = np.clip((T - 900) / 900, 0.0, 1.0)  # fs(900) = 0, as FGen produces
    dd = on_between(T, (1350, 2000))
    found = benchmark_indices(T, fs, dd, t_hor=1500.0)
    assert found.t_from == 901.0
    assert found.t_dt == 449.0
    assert found.fs_d == pytest.approx(0.5)
    given = benchmark_indices(T, fs, dd, t_hor=1500.0, t_from=900.0)
    assert given.t_dt == 450.0
    assert given.r_td == pytest.approx(150 / 600)


def test_fault_removed_gives_recovery_time_and_both_false_windows():
    fs = on_between(T, (900, 1200))
    dd = on_between(T, (950, 1250), (1300, 1310))
    res = benchmark_indices(T, fs, dd, t_hor=1500.0)
    assert res.t_from == 900.0
    assert res.t_to == 1200.0
    assert res.t_dt == 50.0  # the rise at 1300 s is outside BZ_Fault
    assert res.t_drt == 110.0  # last falling edge, 1310 s
    # False windows [300, 900) and [1200, 1500): 50 s + 10 s of alarm in 900 s.
    assert res.r_fd == pytest.approx(60 / 900)
    assert res.r_td == pytest.approx(250 / 300)


def test_no_fault_at_all():
    res = benchmark_indices(
        T, np.zeros_like(T), on_between(T, (400, 460)), np.zeros_like(T), t_hor=1500.0
    )
    assert res.t_from is None and res.t_to is None
    assert res.r_fd == pytest.approx(60 / 1200)
    assert res.r_td is None and res.t_dt is None and res.r_ti is None


def test_record_shorter_than_horizon_uses_observed_time():
    t = np.arange(0.0, 1200.0)  # last sample 1199 s
    res = benchmark_indices(t, (t >= 900).astype(float), on_between(t, (1000, 2000)), t_hor=1500.0)
    assert res.t_dt == 100.0
    assert res.r_td == pytest.approx(199 / 299)


def test_threshold_and_bool_decisions():
    graded = np.where(T >= 1000, 0.5, 0.49)
    as_bool = T >= 1000
    a = benchmark_indices(T, FS, graded, t_hor=1500.0)
    b = benchmark_indices(T, FS, as_bool, t_hor=1500.0)
    assert a.t_dt == 100.0
    assert a == b


def test_finer_sampling_gives_the_same_indices():
    dd_intervals = ((400, 410), (920, 950), (1000, 2000))
    coarse = benchmark_indices(T, FS, on_between(T, *dd_intervals), t_hor=1500.0)
    t_fine = np.arange(0.0, 1500.5, 0.5)
    fine = benchmark_indices(
        t_fine, (t_fine >= 900).astype(float), on_between(t_fine, *dd_intervals), t_hor=1500.0
    )
    for name in ("t_dt", "r_fd", "r_td", "fs_d"):
        assert getattr(fine, name) == pytest.approx(getattr(coarse, name))


def test_to_dict_order_and_placeholder():
    res = benchmark_indices(T, FS, on_between(T, (920, 2000)), t_hor=1500.0)
    d = res.to_dict()
    assert tuple(d) == INDEX_NAMES
    assert d["t_dt"] == 20.0 and d["dacc"] is None
    assert res.to_dict(undefined=-1.0)["dacc"] == -1.0
    assert isinstance(res, BenchmarkIndices)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"t": np.arange(10.0)}, "same length"),
        ({"detection": np.zeros((1501, 1))}, "1-D"),
        ({"t": np.r_[T[:-1], T[-2]]}, "strictly increasing"),
        ({"detection": np.r_[np.zeros(1500), np.nan]}, "finite"),
        ({"isolation": np.zeros(3)}, "isolation"),
        ({"t_hor": 300.0}, "t_hor"),
        ({"t_from": 900.0, "t_to": 800.0}, "t_to"),
    ],
)
def test_invalid_input(kwargs, message):
    args = {"t": T, "fault_strength": FS, "detection": np.zeros_like(T), "t_hor": 1500.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        benchmark_indices(**args)


def test_accuracy_helpers():
    assert diagnosis_accuracy([0, 1, 1, 0]) == 0.5
    assert diagnosis_accuracy([0.7, 0.2], fault_free_indication=1.0) == 0.5
    assert diagnosis_accuracy([0, 0]) is None
    assert theoretical_mean_accuracy([1, 2, 4]) == pytest.approx((1 + 0.5 + 0.25) / 3)
    with pytest.raises(ValueError, match="integers"):
        theoretical_mean_accuracy([0, 2])
