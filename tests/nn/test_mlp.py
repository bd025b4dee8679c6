import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from nnfdi.nn import (
    MapMinMax,
    mlp_forward,
    mlp_jacobian,
    mlp_layer_slices,
    mlp_mean_weights,
    mlp_n_weights,
    nguyen_widrow,
    unpack_weights,
)

from ._reference import jacobian_fd, jacobian_numpy


@pytest.mark.parametrize("sizes", [(3, 5, 1), (3, 5, 2), (4, 6, 3, 2), (2, 3, 4, 2, 3)])
def test_jacobian_matches_finite_differences(sizes):
    rng = np.random.default_rng(1)
    w = nguyen_widrow(sizes, random_state=3) + 0.1 * rng.normal(size=mlp_n_weights(sizes))
    X = rng.uniform(-1, 1, size=(7, sizes[0]))
    Y, J = mlp_jacobian(w, X, sizes)
    assert J.shape == (7 * sizes[-1], mlp_n_weights(sizes))
    np.testing.assert_array_equal(Y, mlp_forward(w, X, sizes))
    Jfd = jacobian_fd(w, X, sizes)
    rel = np.linalg.norm(J - Jfd) / np.linalg.norm(Jfd)
    assert rel < 1e-6
    Yn, Jn = jacobian_numpy(w, X, sizes)
    np.testing.assert_allclose(J, Jn, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(Y, Yn, rtol=1e-13, atol=1e-15)


def test_jacobian_without_hidden_layer_is_inputs_and_ones():
    X = np.array([[1.0, 2.0], [3.0, 4.0]])
    _, J = mlp_jacobian(np.zeros(3), X, (2, 1))
    np.testing.assert_array_equal(J, [[1.0, 2.0, 1.0], [3.0, 4.0, 1.0]])


@pytest.mark.parametrize("sizes", [(3, 4, 2), (3, 5, 4, 1), (2, 1), (4, 3, 2, 3, 2)])
@pytest.mark.parametrize("n_members", [1, 2, 3])
def test_mean_weights_compute_the_mean_of_the_members(sizes, n_members):
    rng = np.random.default_rng(len(sizes) + n_members)
    members = [rng.normal(size=mlp_n_weights(sizes)) for _ in range(n_members)]
    w, merged = mlp_mean_weights(members, sizes)
    assert merged == (sizes[0], *(n_members * h for h in sizes[1:-1]), sizes[-1])
    assert w.shape == (mlp_n_weights(merged),)
    X = rng.uniform(-2, 2, size=(9, sizes[0]))
    expected = np.mean([mlp_forward(m, X, sizes) for m in members], axis=0)
    np.testing.assert_allclose(mlp_forward(w, X, merged), expected, rtol=1e-12, atol=1e-14)
    if n_members == 1:
        np.testing.assert_array_equal(w, members[0])
    if len(sizes) > 3:  # members are not connected to each other
        W2 = unpack_weights(w, merged)[1][0]
        h1, h2 = sizes[1], sizes[2]
        assert not W2[:h2, h1:].any() and not W2[h2:, :h1].any()


def test_mean_weights_refuse_bad_members():
    with pytest.raises(ValueError, match="at least one"):
        mlp_mean_weights([], (2, 3, 1))
    with pytest.raises(ValueError, match="shape"):
        mlp_mean_weights([np.zeros(13), np.zeros(12)], (2, 3, 1))


def test_weight_layout_row_major_w_then_b():
    sizes = (2, 3, 1)
    w = np.arange(mlp_n_weights(sizes), dtype=float)
    assert w.size == 3 * 2 + 3 + 1 * 3 + 1
    (W1, b1), (W2, b2) = unpack_weights(w, sizes)
    np.testing.assert_array_equal(W1, [[0, 1], [2, 3], [4, 5]])
    np.testing.assert_array_equal(b1, [6, 7, 8])
    np.testing.assert_array_equal(W2, [[9, 10, 11]])
    np.testing.assert_array_equal(b2, [12])
    assert mlp_layer_slices(sizes)[1] == (slice(9, 12), slice(12, 13))
    x = np.array([[0.3, -0.2]])
    expected = np.tanh(x @ W1.T + b1) @ W2.T + b2
    np.testing.assert_allclose(mlp_forward(w, x, sizes), expected, rtol=1e-15)


def test_wrong_weight_length_raises():
    with pytest.raises(ValueError, match="shape"):
        unpack_weights(np.zeros(5), (2, 3, 1))


def test_nguyen_widrow_magnitude_and_seed():
    sizes = (4, 6, 3, 2)
    w = nguyen_widrow(sizes, random_state=7)
    np.testing.assert_array_equal(w, nguyen_widrow(sizes, random_state=7))
    assert not np.array_equal(w, nguyen_widrow(sizes, random_state=8))
    (W1, b1), (W2, b2), (W3, b3) = unpack_weights(w, sizes)
    np.testing.assert_allclose(np.linalg.norm(W1, axis=1), 0.7 * 6 ** (1 / 4))
    np.testing.assert_allclose(np.linalg.norm(W2, axis=1), 0.7 * 3 ** (1 / 6))
    np.testing.assert_allclose(np.abs(b1), 0.7 * 6 ** (1 / 4) * np.abs(np.linspace(-1, 1, 6)))
    assert np.all(np.abs(W3) <= 1) and np.all(np.abs(b3) <= 1)


def test_mapminmax_round_trip_and_range():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(50, 3)) * [1.0, 100.0, 1e-3] + [0.0, 5.0, -2.0]
    sc = MapMinMax().fit(X)
    Z = sc.transform(X)
    np.testing.assert_allclose(Z.min(axis=0), -1.0, atol=1e-12)
    np.testing.assert_allclose(Z.max(axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(sc.inverse_transform(Z), X, rtol=1e-12, atol=1e-12)


def test_mapminmax_constant_column_passes_through():
    X = np.column_stack([np.linspace(0, 1, 5), np.full(5, 0.37)])
    sc = MapMinMax().fit(X)
    assert sc.constant_.tolist() == [False, True]
    Z = sc.transform(X)
    np.testing.assert_allclose(Z[:, 1], X[:, 1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sc.inverse_transform(Z), X, atol=1e-15)
    sc2 = MapMinMax.from_min_max(sc.x_min_, sc.x_max_)
    np.testing.assert_array_equal(sc2.transform(X), Z)


def test_mapminmax_subnormal_range_is_constant_without_warning():
    import warnings

    X = np.array([[0.0, 0.0], [1e-308, 1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sc = MapMinMax().fit(X)
    assert sc.constant_.tolist() == [True, False]
    assert np.isfinite(sc.gain_).all()


@settings(max_examples=50, deadline=None)
@given(
    arrays(
        np.float64,
        st.tuples(st.integers(1, 20), st.integers(1, 4)),
        elements=st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False),
    )
)
def test_mapminmax_round_trip_property(X):
    sc = MapMinMax().fit(X)
    Z = sc.transform(X)
    var = ~sc.constant_
    assert np.all(Z[:, var] >= -1 - 1e-12) and np.all(Z[:, var] <= 1 + 1e-12)
    np.testing.assert_allclose(Z[:, ~var], X[:, ~var], rtol=1e-15, atol=1e-15)
    scale = np.maximum(np.abs(X).max(axis=0), 1.0)
    np.testing.assert_allclose(sc.inverse_transform(Z), X, rtol=0, atol=1e-9 * scale.max())
