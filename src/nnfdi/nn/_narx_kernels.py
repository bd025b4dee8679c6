"""Numba kernels that evaluate a bank of NARX models one sample at a time.

A bank is flattened by ``NARXEvaluator`` into a float buffer ``fc`` (weights
and scalings) and an int buffer ``ic`` (header, lags and a table of packs);
the state of one stream is a float row (past inputs, past outputs, past
outputs seen by each model, then each model's recent predicted pressures).
Models with pressure predictors read their predicted P1, P2 from their own
columns of the regressor row: each sample computes one prediction per model
from the input history, and earlier lags come from the state.

Networks of the same shape form a pack whose weights are interleaved network
by network, so that the innermost loops run over the networks of the pack and
vectorise, and tanh is applied to a whole layer of a pack at once
(``_tanh_block``). Each network reads only the regressor columns it uses;
there are no zero blocks. Networks whose first layer differs only in its
biases (a strength-aware model at the strengths of the bank's grid) share
it: the first ``L`` networks of a pack (the leaders) compute the weighted
sum of their inputs, and every other network takes its leader's sum and adds
its own biases. When the followers come in blocks that repeat the first
leaders in order (``P_TILE``: a bank of strength-aware models on one grid),
each block of sums is copied at once.

Batch (``_narx_run``) and streaming (``bank_step``, called by the monitor's
fused kernel) run the same per-sample code, ``_bank_sample``, so their
results are identical. Kernels do not validate; callers allocate.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "HEADER",
    "PACK_FIELDS",
    "_bank_sample",
    "_narx_run",
    "bank_step",
    "one_stream_buffers",
    "state_length",
]

_YMIN = -1.0  # mapminmax lower bound of the scaled range

# ---- header of ``ic`` ----
H_MODELS = 0  # M
H_PACKS = 1  # number of packs of networks
H_N_IN_LAGS = 2
H_N_OUT_LAGS = 3
H_MAX_LAG = 4
H_LU = 5  # rows of the input history: max(largest input lag, pressure taps)
H_LY = 6  # largest output lag (rows of the output histories)
H_WIDTH = 7  # regressor width D (the last column is X(t) when H_POSITION)
H_POSITION = 8  # 1: some network takes X(t) as regressor column D - 1
H_BUFFER = 9  # scratch length of a layer of a pack (max width * nets)
H_YOFF = 10  # offset in fc of yoff (M, Y); ygain (M, Y) follows it
H_TAPS = 11  # largest taps N of the pressure predictors (0: none)
H_PREDICTOR = 12  # offset in fc of their coefficients (M, 2, N + 1): a model's own taps
#                   first, zeros up to N, then the constant
H_ROW = 13  # length of a regressor row: D + 1, then M blocks of 2 * n_in_lags
H_PRED_ROWS = 14  # rows of each model's predicted P1, P2 (lags 0..largest input lag); 0: none
H_PRED_OWNER = 15  # offset in ic of each model's predictor owner (M): the first model with
#                    the same predictor, which alone computes the predictions all of them read
H_NY = 16  # outputs per model (Y): X, F, and any others such as Ps'
H_NFB = 17  # fed-back outputs (the first NFB of them, whose past values are regressors)
H_PRED_TAPS = 18  # offset in ic of each model's own taps (M), at most N
HEADER = 19
# ---- one row per pack in the table after the lags ----
P_NETS = 0  # networks in the pack (P)
P_LAYERS = 1  # weight layers
P_SIZES = 2  # offset in ic of the layer sizes (n_layers + 1 ints)
P_COLS = 3  # offset in ic of the input columns, (n_in, P); column D = constant 0
P_MODEL = 4  # offset in ic of each network's model index (P)
P_Q0 = 5  # offset in ic of each network's first output, 0 = X, 1 = F, ... (P)
P_X = 6  # offset in fc of the input offsets (n_in, P), then the input gains
P_W = 7  # offset in fc of the layers: W (n_in, n_out, P), then b (n_out, P)
P_STAGE = 8  # 0, or 1 for networks that take X(t) (evaluated after stage 0)
P_LEADERS = 9  # networks 0..L-1 compute their first layer; the others share a leader's
P_LEAD = 10  # offset in ic of each network's leader (P); a leader is its own
P_TILE = 11  # T > 0: the followers are blocks of T that repeat leaders 0..T-1 in order; 0: not
PACK_FIELDS = 12


@njit(cache=True, error_model="numpy")
def _tanh_block(x, n, tmp):
    """``x[:n] = tanh(x[:n])`` in three loops that vectorise; ``tmp`` is scratch.

    exp(2x) = 2**k * e**r with k = round(2x / ln 2) and |r| <= ln2 / 2: a
    degree-13 Taylor polynomial (Estrin's scheme) for e**r, and 2**k from the
    bits of ``k + 1023`` left by the round-to-integer trick, shifted into the
    exponent field. Absolute error below 4e-16 against ``np.tanh`` (the
    cancellation of ``1 - 2 / (e**2x + 1)`` near 0 is absolute, not
    relative); about three times faster than libm's tanh on AVX2.
    """
    bits = tmp.view(np.int64)
    for i in range(n):
        z = 2.0 * x[i]
        z = -40.0 if z < -40.0 else z  # tanh(20) is 1 to double precision; NaN stays NaN
        z = 40.0 if z > 40.0 else z
        kb = z * 1.4426950408889634 + 6755399441055744.0  # 1.5 * 2**52: rounds z / ln2
        k = kb - 6755399441055744.0
        r = (z - k * 6.93147180369123816490e-01) - k * 1.90821492927058770002e-10
        r2 = r * r
        r4 = r2 * r2
        r8 = r4 * r4
        q0 = 1.0 + r
        q1 = 0.5 + r * (1.0 / 6.0)
        q2 = 1.0 / 24.0 + r * (1.0 / 120.0)
        q3 = 1.0 / 720.0 + r * (1.0 / 5040.0)
        q4 = 1.0 / 40320.0 + r * (1.0 / 362880.0)
        q5 = 1.0 / 3628800.0 + r * (1.0 / 39916800.0)
        q6 = 1.0 / 479001600.0 + r * (1.0 / 6227020800.0)
        x[i] = (q0 + r2 * q1) + r4 * (q2 + r2 * q3) + r8 * ((q4 + r2 * q5) + r4 * q6)
        tmp[i] = kb + 1023.0  # low mantissa bits: k + 1023, the biased exponent
    for i in range(n):
        bits[i] = bits[i] << 52
    for i in range(n):
        x[i] = 1.0 - 2.0 / (x[i] * tmp[i] + 1.0)


@njit(cache=True, inline="always")
def _shift_rows(st, base, rows, width):
    """Move the ``rows`` rows of ``width`` values of a history at ``st[base:]`` one row older."""
    for j in range(rows - 1, 0, -1):
        for q in range(width):
            st[base + width * j + q] = st[base + width * (j - 1) + q]


@njit(cache=True, error_model="numpy")
def _bank_sample(u, y, out, fc, ic, st, active, parallel, V, a, b, work):
    """Estimates of every model for one sample of one stream; update its state.

    Parameters
    ----------
    u : (4,) inputs CV, P1, P2, T1 at t; y : (Y,) measured outputs X, F, ... at t.
    out : (M, Y) estimates, written (NaN when not ``active``).
    fc, ic : flattened bank (see the module docstring).
    st : (state_size,) the stream's state, updated.
    active : bool, estimate this sample (lags filled and free run started).
    parallel : bool, feed back the models' own estimates.
    V : (M, H_ROW) in a free run, (1, H_ROW) one step ahead; a, b, work : (H_BUFFER,) scratch.
    """
    M = ic[H_MODELS]
    n_packs = ic[H_PACKS]
    n_il = ic[H_N_IN_LAGS]
    n_ol = ic[H_N_OUT_LAGS]
    Lu = ic[H_LU]
    Ly = ic[H_LY]
    D = ic[H_WIDTH]
    position = ic[H_POSITION] == 1
    NY = ic[H_NY]
    NB = ic[H_NFB]
    yoff = ic[H_YOFF]
    ygain = yoff + NY * M
    il0 = HEADER
    ol0 = il0 + n_il
    pt0 = ol0 + n_ol
    yh0 = Lu * 4
    yhat0 = yh0 + Ly * NB
    taps = ic[H_TAPS]
    Lp = ic[H_PRED_ROWS]
    ph0 = yhat0 + M * Ly * NB
    owner0 = ic[H_PRED_OWNER]
    taps0 = ic[H_PRED_TAPS]
    if taps > 0:
        # every sample, also before the lags are filled: shift each model's
        # predicted P1, P2 by one row and predict them at t from u(t-1..t-taps)
        for m in range(M):
            if ic[owner0 + m] != m:
                continue
            base = ph0 + m * Lp * 2
            _shift_rows(st, base, Lp, 2)
            c0 = ic[H_PREDICTOR] + m * 2 * (taps + 1)
            # a model's own taps only: a NaN input leaves its predictions as soon as it
            # leaves its own taps, as in the model evaluated alone
            n_taps = ic[taps0 + m]
            for q in range(2):
                cq = c0 + q * (taps + 1)
                acc = fc[cq + taps]
                for k in range(n_taps):
                    acc += fc[cq + k] * st[k * 4 + 1 + q]
                st[base + q] = acc
    if active:
        # regressors: one row shared by all models, or one per model (free run)
        rows = M if parallel else 1
        for m in range(rows):
            k = 0
            for i in range(n_il):
                lag = ic[il0 + i]
                for q in range(4):
                    V[m, k] = u[q] if lag == 0 else st[(lag - 1) * 4 + q]
                    k += 1
            src0 = yhat0 + m * Ly * NB if parallel else yh0
            for i in range(n_ol):
                lag = ic[ol0 + i]
                for q in range(NB):
                    V[m, k] = st[src0 + (lag - 1) * NB + q]
                    k += 1
            if position:
                V[m, D - 1] = y[0]
            V[m, D] = 0.0
        if taps > 0:
            K = 2 * n_il
            for m in range(M):
                pm = ic[owner0 + m]
                if pm != m and not parallel:
                    continue  # the shared row already holds the owner's columns
                r = m if parallel else 0
                base = ph0 + pm * Lp * 2
                for i in range(n_il):
                    lag = ic[il0 + i]
                    V[r, D + 1 + pm * K + 2 * i] = st[base + 2 * lag]
                    V[r, D + 1 + pm * K + 2 * i + 1] = st[base + 2 * lag + 1]
        staged = False
        for p in range(n_packs):
            row = pt0 + p * PACK_FIELDS
            P = ic[row + P_NETS]
            n_layers = ic[row + P_LAYERS]
            so = ic[row + P_SIZES]
            co = ic[row + P_COLS]
            mo = ic[row + P_MODEL]
            qo = ic[row + P_Q0]
            xo = ic[row + P_X]
            off = ic[row + P_W]
            if parallel and position and ic[row + P_STAGE] == 1 and not staged:
                # free run: the stage-1 networks see their model's own X(t)
                for m in range(M):
                    V[m, D - 1] = out[m, 0]
                staged = True
            nin = ic[so]
            g = xo + nin * P
            # in a free run every network sees its own model's regressors: no sharing
            L = P if parallel else ic[row + P_LEADERS]
            lo = ic[row + P_LEAD]
            tile = ic[row + P_TILE]
            for j in range(nin):
                for n in range(L):
                    m = ic[mo + n] if parallel else 0
                    c = j * P + n
                    a[c] = (V[m, ic[co + c]] - fc[xo + c]) * fc[g + c] + _YMIN
            src = a
            dst = b
            for l in range(n_layers):
                ni = ic[so + l]
                no = ic[so + l + 1]
                bo = off + ni * no * P
                width = L if l == 0 else P
                # each sum runs bias first (last for a shared sum), then the inputs in order,
                # the same in every caller
                if P == 1:
                    # a network alone in its pack (a bank's NNFM(0), restarts merged): the
                    # loop over its units vectorises
                    d = dst[:no]
                    d[:] = fc[bo : bo + no]
                    for j in range(ni):
                        w = fc[off + j * no : off + (j + 1) * no]
                        sj = src[j]
                        for i in range(no):
                            d[i] += w[i] * sj
                else:
                    # one unit's row of the pack at a time, through slices: LLVM then sees
                    # contiguous rows and vectorises them (index arithmetic on the whole buffers
                    # ran twice as slow)
                    for i in range(no):
                        d = dst[i * P : i * P + width]
                        if width == P:
                            d[:] = fc[bo + i * P : bo + i * P + width]
                        else:
                            d[:] = 0.0
                        for j in range(ni):
                            w0 = off + (j * no + i) * P
                            w = fc[w0 : w0 + width]
                            s = src[j * P : j * P + width]
                            for n in range(width):
                                d[n] += w[n] * s[n]
                if width < P:
                    for i in range(no):
                        d0 = i * P
                        if tile > 0:
                            sums = dst[d0 : d0 + tile]
                            for n0 in range(d0 + L, d0 + P, tile):
                                block = dst[n0 : n0 + tile]
                                for n in range(tile):
                                    block[n] = sums[n]
                        else:
                            for n in range(L, P):
                                dst[d0 + n] = dst[d0 + ic[lo + n]]
                        d = dst[d0 : d0 + P]
                        bias = fc[bo + d0 : bo + d0 + P]
                        for n in range(P):
                            d[n] += bias[n]
                if l < n_layers - 1:
                    _tanh_block(dst, no * P, work)
                off = bo + no * P
                src, dst = dst, src
            for q in range(ic[so + n_layers]):
                for n in range(P):
                    m = ic[mo + n]
                    qq = ic[qo + n] + q
                    out[m, qq] = (src[q * P + n] - _YMIN) / fc[ygain + NY * m + qq] + fc[
                        yoff + NY * m + qq
                    ]
    else:
        for m in range(M):
            for q in range(NY):
                out[m, q] = np.nan
    if Ly > 0:
        for m in range(M):
            base = yhat0 + m * Ly * NB
            _shift_rows(st, base, Ly, NB)
            for q in range(NB):
                st[base + q] = out[m, q] if parallel and active else y[q]
        _shift_rows(st, yh0, Ly, NB)
        for q in range(NB):
            st[yh0 + q] = y[q]
    for j in range(Lu - 1, 0, -1):
        for q in range(4):
            st[4 * j + q] = st[4 * (j - 1) + q]
    if Lu > 0:
        for q in range(4):
            st[q] = u[q]


@njit(cache=True, error_model="numpy", nogil=True)
def _narx_run(U, Y, out, fc, ic, state, count, parallel, free_from):
    """Estimates of a bank over a block of steps of several streams.

    Parameters
    ----------
    U : (T, S, 4) inputs; Y : (T, S, NY) measured outputs.
    out : (T, S, M, NY) estimates, NaN where not computed.
    fc, ic : flattened bank.
    state : (S, state_size) stream states, updated.
    count : int64 (1,) samples seen so far by the streams, updated.
    parallel : bool; free_from : int, first sample number to estimate.
    """
    T = U.shape[0]
    S = U.shape[1]
    # one regressor row serves every model one step ahead; a free run needs one per model
    V = np.zeros((ic[H_MODELS] if parallel else 1, ic[H_ROW]))
    a = np.empty(max(ic[H_BUFFER], 1))
    b = np.empty(max(ic[H_BUFFER], 1))
    work = np.empty(max(ic[H_BUFFER], 1))
    for t in range(T):
        c = count[0]
        active = c >= ic[H_MAX_LAG] and c >= free_from
        for s in range(S):
            _bank_sample(
                U[t, s], Y[t, s], out[t, s], fc, ic, state[s], active, parallel, V, a, b, work
            )
        count[0] = c + 1


# ---- one stream in one buffer: the fused streaming path of nnfdi.fdi ----
C_COUNT = 0  # samples seen
C_PARALLEL = 1  # 1: free run
C_STATE = 2  # length of the stream state at the start of the buffer
N_CONTROL = 3


def state_length(ic):
    """Length of one stream's state: past inputs, past outputs, per-model
    outputs, per-model predicted pressures."""
    M = int(ic[H_MODELS])
    NB = int(ic[H_NFB])
    return 4 * int(ic[H_LU]) + NB * int(ic[H_LY]) * (1 + M) + 2 * M * int(ic[H_PRED_ROWS])


def one_stream_buffers(ic, parallel):
    """Float state and int64 control of ``bank_step`` for one stream."""
    n_state = state_length(ic)
    nst = np.zeros(n_state)
    ctl = np.zeros(N_CONTROL, dtype=np.int64)
    ctl[C_PARALLEL] = int(bool(parallel))
    ctl[C_STATE] = n_state
    return nst, ctl


@njit(cache=True, error_model="numpy")
def bank_step(u, y, out, fc, ic, nst, ctl):
    """``_bank_sample`` on the buffers of ``one_stream_buffers`` (counts the sample)."""
    M = ic[H_MODELS]
    W = ic[H_ROW]
    buf = max(ic[H_BUFFER], 1)
    parallel = ctl[C_PARALLEL] == 1
    # scratch is allocated per call rather than kept in the stream's state: a monitor of many
    # valves then reuses one block that stays in cache, and a saved state holds no scratch
    V = np.empty((M if parallel else 1, W))
    a = np.empty(buf)
    b = np.empty(buf)
    work = np.empty(buf)
    c = ctl[C_COUNT]
    active = c >= ic[H_MAX_LAG]
    _bank_sample(u, y, out, fc, ic, nst[: ctl[C_STATE]], active, parallel, V, a, b, work)
    ctl[C_COUNT] = c + 1
