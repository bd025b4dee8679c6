"""Threshold detection on R_0: thresholds, three-valued residuals, tau."""

import numpy as np
import pytest

from nnfdi.fdi import (
    Diagnoser,
    NotCalibratedError,
    SignatureTable,
    ThresholdDetector,
    three_valued_residuals,
    write_calibration,
)

from ._fakes import PrecomputedBank


def test_thresholds_are_kappa_sigma_of_fault_free_residuals():
    rng = np.random.default_rng(0)
    r = rng.normal(0, [7.047e-6, 1.065e-5], (20000, 2))
    r[:3] = np.nan  # warm-up samples are ignored
    det = ThresholdDetector(kappa=10.0).fit(r)
    np.testing.assert_allclose(det.sigma_, np.nanstd(r, axis=0, ddof=1))
    np.testing.assert_allclose(det.thresholds_, 10.0 * det.sigma_)
    np.testing.assert_allclose(det.sigma_, [7.047e-6, 1.065e-5], rtol=0.03)
    assert det.n_samples_ == 19997
    pooled = ThresholdDetector(kappa=3.0).fit([r[:10000], r[10000:]])
    np.testing.assert_allclose(pooled.thresholds_, 3.0 * det.sigma_)


def test_three_valued():
    tv = three_valued_residuals([[2.0, -2.0], [0.5, 1.0], [np.nan, -1.5]], [1.0, 1.0])
    assert tv.tolist() == [[1, -1], [0, 0], [0, -1]]
    assert tv.dtype == np.int8


def _make(s, confirmation):
    det = ThresholdDetector.from_dict({"kappa": 10.0, "sigma": [s / 10] * 2, "thresholds": [s] * 2})
    det.confirmation = confirmation
    return det


def test_tau_is_min_of_tau_k_and_detection_latches():
    r = np.zeros((20, 2))
    r[8, 1] = -3.0  # F at 8
    r[5, 0] = 2.0  # X at 5
    det = _make(1.0, 1).detect(r, timepts=100.0 + np.arange(20))
    np.testing.assert_array_equal(det.tau_k, [105.0, 108.0])
    assert det.tau == 105.0
    assert det.detected.tolist() == [False] * 5 + [True] * 15
    assert det.alarm.sum() == 2  # raw alarm is per sample, not latched


def test_confirmation_needs_consecutive_exceedances():
    r = np.zeros((30, 2))
    r[[3, 4, 6, 7]] = [2.0, 0.0]  # two runs of 2
    r[[10, 11, 12]] = [0.0, 2.0]  # a run of 3 on F
    assert _make(1.0, 1).detect(r).tau == 3.0
    assert _make(1.0, 2).detect(r).tau == 4.0
    det3 = _make(1.0, 3).detect(r)
    assert det3.tau == 12.0 and np.isnan(det3.tau_k[0])
    assert np.isnan(_make(1.0, 4).detect(r).tau)


def test_nan_samples_neither_extend_nor_break_a_run():
    r = np.zeros((10, 2))
    r[[2, 4]] = [2.0, 0.0]
    r[3] = np.nan
    assert _make(1.0, 2).detect(r).tau == 4.0


def test_no_detection():
    det = _make(1.0, 1).detect(np.full((5, 2), 0.5))
    assert np.isnan(det.tau) and not det.detected.any()


def test_unfitted_detector_and_bad_parameters():
    with pytest.raises(NotCalibratedError):
        ThresholdDetector().detect(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="kappa"):
        ThresholdDetector(kappa=-1.0).fit(np.ones((4, 2)))
    with pytest.raises(ValueError, match="confirmation"):
        ThresholdDetector(confirmation=0).fit(np.random.default_rng(0).normal(size=(4, 2)))
    with pytest.raises(ValueError, match="zero standard deviation"):
        ThresholdDetector().fit(np.ones((10, 2)))


@pytest.mark.parametrize("confirmation", [1, 2, 3])
def test_diagnoser_detection_matches_detector(confirmation):
    rng = np.random.default_rng(confirmation)
    n = 200
    r = rng.normal(0, 0.4, (n, 3, 2))
    r[rng.random(n) < 0.05] = np.nan
    labels = ["fault-free", "f1", "f2"]
    bank = PrecomputedBank(r, labels)
    det = _make(1.0, confirmation)
    write_calibration(
        bank, det, SignatureTable.from_signatures({"f1": [1, 1, 1, 1], "f2": [0, 0, 0, 1]})
    )
    res = Diagnoser(bank, scheme="hierarchical", confirmation=confirmation).run_residuals(r)
    ref = det.detect(r[:, 0, :])
    np.testing.assert_array_equal(res.alarm, ref.alarm)
    np.testing.assert_array_equal(res.detected, ref.detected)
    np.testing.assert_array_equal(res.three_valued, ref.three_valued)
    assert res.diagnosis.detection_time == (None if np.isnan(ref.tau) else ref.tau)
