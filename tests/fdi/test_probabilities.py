"""Fault probabilities and confidence factor: paper check values and invariants."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from nnfdi.fdi import confidence_factor, fault_distances, fault_probabilities

from ._reference import probabilities as reference_probabilities


def test_table5_check_values():
    # paper Table 5, delayed diagnosis of f3: candidates f3, f6, f9, f12, f18, f19
    d = np.array([0.90, 6.48, 1.84, 6.34, 9.92, 13.13])
    p = fault_probabilities(d)
    np.testing.assert_allclose(p, [0.518, 0.072, 0.253, 0.074, 0.047, 0.036], atol=6e-4)
    assert np.argmax(p) == 0
    assert confidence_factor(p) == pytest.approx(0.51, abs=5e-3)


def test_table6_check_values():
    # paper Table 6, delayed diagnosis of f15: candidates f1, f7, f10, f15, f17
    d = np.array([9.82, 16.27, 1.90, 0.07, 4.81])
    p = fault_probabilities(d)
    assert p[3] == pytest.approx(0.941, abs=5e-4)
    assert confidence_factor(p) == pytest.approx(0.96, abs=5e-3)


def test_distance_from_rho_matches_table6():
    rho = np.array([[8.93, 4.09], [10.38, 12.52], [1.23, 1.44], [0.06, 0.04], [1.69, 4.50]])
    np.testing.assert_allclose(fault_distances(rho), [9.82, 16.27, 1.90, 0.07, 4.81], atol=1e-2)


def test_zero_distance_takes_probability_one():
    assert fault_probabilities([0.0, 1.0, 2.0]).tolist() == [1.0, 0.0, 0.0]
    assert fault_probabilities([0.0, 3.0, 0.0, 0.0]).tolist() == pytest.approx(
        [1 / 3, 0.0, 1 / 3, 1 / 3]
    )
    assert confidence_factor(fault_probabilities([0.0, 1.0])) == 1.0
    assert confidence_factor(fault_probabilities([0.0, 0.0])) == 0.0


def test_non_candidates_are_nan_and_ignored():
    p = fault_probabilities([np.nan, 1.0, 1.0, np.nan])
    assert np.isnan(p[[0, 3]]).all()
    np.testing.assert_allclose(p[[1, 2]], [0.5, 0.5])
    assert confidence_factor([np.nan, 1.0]) == 1.0
    assert np.isnan(confidence_factor([np.nan, np.nan]))


def test_tiny_distances_do_not_overflow():
    p = fault_probabilities([1e-310, 2e-310, 1.0])
    np.testing.assert_allclose(p, [2 / 3, 1 / 3, 0.0], atol=1e-12)


def test_negative_distance_rejected():
    with pytest.raises(ValueError, match=">= 0"):
        fault_probabilities([1.0, -0.5])


@settings(max_examples=200, deadline=None)
@given(
    arrays(
        np.float64,
        st.integers(1, 12),
        elements=st.one_of(st.just(0.0), st.floats(1e-6, 1e6)),
    )
)
def test_probability_invariants(d):
    p = fault_probabilities(d)
    assert np.all(p >= 0)
    assert p.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(p, reference_probabilities(d), rtol=1e-12, atol=1e-15)
    assert p[np.argmin(d)] == pytest.approx(p.max())
    cf = confidence_factor(p)
    assert 0.0 <= cf <= 1.0
    if len(d) == 1:
        assert cf == 1.0


def test_batched_probabilities_along_last_axis():
    d = np.array([[1.0, 2.0, 4.0], [0.0, 1.0, np.nan]])
    p = fault_probabilities(d)
    np.testing.assert_allclose(p[0], [4 / 7, 2 / 7, 1 / 7])
    np.testing.assert_allclose(p[1, :2], [1.0, 0.0])
    np.testing.assert_allclose(confidence_factor(p), [0.5, 1.0])
