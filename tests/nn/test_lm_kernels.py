import numpy as np
import pytest

from nnfdi.nn import mlp_forward, mlp_jacobian, mlp_n_weights, nguyen_widrow
from nnfdi.nn._lm_kernels import BLOCK, _lm_normal_equations, _lm_sse


@pytest.mark.parametrize(
    ("sizes", "n", "block"),
    [
        ((6, 6, 3, 2), 1000, 256),  # several blocks, the last one partial
        ((3, 5, 1), 37, 8),
        ((2, 3, 4, 2, 3), 50, 16),
        ((3, 2), 20, 256),  # no hidden layer
        ((1, 1, 1), 5, 2),
        ((4, 10, 8, 2), 300, 64),
    ],
)
def test_normal_equations_match_materialised_jacobian(sizes, n, block):
    rng = np.random.default_rng(0)
    w = nguyen_widrow(sizes, random_state=1) + 0.1 * rng.normal(size=mlp_n_weights(sizes))
    X = rng.uniform(-1, 1, size=(n, sizes[0]))
    T = rng.normal(size=(n, sizes[-1]))
    si = np.array(sizes, dtype=np.int64)
    nw = mlp_n_weights(sizes)
    JJ, JE = np.full((nw, nw), np.nan), np.full(nw, np.nan)
    sse = _lm_normal_equations(w, X, T, si, JJ, JE, block)
    Y, J = mlp_jacobian(w, X, sizes)  # slow reference: J formed, then BLAS
    e = (T - Y).ravel()
    np.testing.assert_allclose(JJ, J.T @ J, rtol=1e-12, atol=1e-12 * np.abs(J.T @ J).max())
    np.testing.assert_allclose(JE, J.T @ e, rtol=1e-11, atol=1e-12 * np.abs(J.T @ e).max())
    np.testing.assert_array_equal(JJ, JJ.T)
    assert sse == pytest.approx(float(e @ e), rel=1e-13)
    # the trial MSE kernel gives bitwise the same SSE (trainlm compares them strictly)
    assert _lm_sse(w, X, T, si, block) == sse


def test_sse_matches_numpy_forward():
    sizes = (6, 6, 3, 2)
    rng = np.random.default_rng(3)
    w = nguyen_widrow(sizes, random_state=0)
    X = rng.uniform(-1, 1, size=(777, 6))
    T = rng.normal(size=(777, 2))
    ref = float(np.sum((T - mlp_forward(w, X, sizes)) ** 2))
    assert _lm_sse(w, X, T, np.array(sizes, dtype=np.int64), BLOCK) == pytest.approx(ref, rel=1e-13)


def test_non_finite_weights_propagate():
    sizes = (2, 3, 1)
    w = np.full(mlp_n_weights(sizes), np.nan)
    X, T = np.zeros((4, 2)), np.zeros((4, 1))
    JJ, JE = np.empty((13, 13)), np.empty(13)
    sse = _lm_normal_equations(w, X, T, np.array(sizes, dtype=np.int64), JJ, JE, BLOCK)
    assert np.isnan(sse) and np.isnan(JJ).any() and np.isnan(JE).any()
