"""Numba kernels of the decision engine.

One kernel, :func:`_diagnose_sample`, processes one sample; the batch kernel
:func:`_diagnose_record` loops it over a record, and the streaming monitor calls
it once per sample, so batch and streaming results are identical. Kernels take
arrays and scalars and write into caller-allocated arrays; they do not
validate. Layouts of the packed state and output arrays are the constants
below.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# ---- integer parameters (iparams) ----
P_WINDOW = 0  # window length in samples; 0 = unlimited (T = inf)
P_CONFIRM = 1  # confirmation count c
P_TOLERANCE = 2  # outlier tolerance of threshold isolation
P_MIN_COUNT = 3  # exceeding samples needed for a signature entry
P_SCHEME = 4  # 0 hierarchical, 1 single-stage, 2 combined
P_SS_GROUP = 5  # group id reported by the single stage (-1 none)
P_RECOMPUTE = 6  # exact recomputation of the window sums every this many samples
P_VOTE = 7  # samples of the isolation vote; 0 = none (the largest P_i decides each sample)
N_IPARAMS = 8

# ---- float parameters (fparams) ----
F_DT = 0  # sampling period (s)
F_RATIO = 1  # single stage: detected when max_j P_j > ratio * P_0
N_FPARAMS = 2

SCHEME_HIERARCHICAL = 0
SCHEME_SINGLE_STAGE = 1
SCHEME_COMBINED = 2

# ---- integer state (istate) ----
S_N = 0  # samples processed
S_TAU = 1  # threshold detection sample (-1: none)
S_SS_IDX = 2  # single-stage detection sample (-1: none)
S_SS_RUN = 3  # consecutive single-stage exceedances
S_ISO_MODEL = 4  # model isolated by thresholds (-1: none)
S_ISO_IDX = 5  # sample since which it is isolated
S_SINCE_RECOMPUTE = 6
S_VALID = 7  # samples in a row with all residuals finite
S_BASE = 8  # then run_k (n_out), tau_k (n_out), entry counts (2 n_out),
# then the isolation vote: votes per model (n_models), the votes' ring (P_VOTE samples)

# ---- sums: (4, n_models, n_out) ----
SUM_H = 0  # hierarchical sum since tau (value), then its compensation
SUM_H_C = 1
SUM_S = 2  # single-stage sum since t = 0
SUM_S_C = 3

# ---- integer outputs per sample (out_i) ----
O_ALARM = 0  # raw alarm: some |r_k0| > S_k0 at this sample
O_DETECTED = 1  # latched detection
O_DET_IDX = 2  # detection sample (-1)
O_TAU = 3  # threshold detection sample tau (-1)
O_MISSING = 4  # some residual NaN at this sample
O_BEST = 5  # most probable model: the isolation vote's winner (argmin D without vote) or -1
O_ISOLATED = 6  # model isolated by thresholds or -1
O_ISO_IDX = 7  # sample since which it is isolated or -1
O_GROUP = 8  # signature group formed by the candidates or -1
O_UNKNOWN = 9  # observed entries match no signature
O_STAGE = 10  # 0 none, 1 hierarchical, 2 single stage
O_OBSERVED = 11  # bit mask of observed signature entries
O_LEADER = 12  # model of the largest P_i (argmin D) at this sample, before the vote, or -1
N_OUT_I = 13

# ---- candidate flags (out_cand) ----
C_CANDIDATE = 1  # considered by the decision at this sample
C_REMAINING = 2  # candidate not eliminated by threshold isolation


def new_state(n_models, n_out, window, vote=0):
    """Fresh kernel state for a bank of ``n_models`` models and ``n_out`` outputs, with a
    window of ``window`` samples and an isolation vote over ``vote`` samples.

    Returns
    -------
    istate : ndarray of shape (S_BASE + 4 n_out + n_models + vote,), int64
    elim : ndarray of shape (n_models,), int64
        Exceeding samples of each faulty model since tau.
    sums : ndarray of shape (4, n_models, n_out), float64
    ring : ndarray of shape (max(window, 1), n_models, n_out), float64
        Last ``window`` values of r^2 dt.
    """
    istate = np.zeros(S_BASE + 4 * n_out + n_models + vote, dtype=np.int64)
    istate[S_BASE + 4 * n_out + n_models :] = -1  # no vote cast yet
    istate[S_TAU] = -1
    istate[S_SS_IDX] = -1
    istate[S_ISO_MODEL] = -1
    istate[S_ISO_IDX] = -1
    istate[S_BASE + n_out : S_BASE + 2 * n_out] = -1
    elim = np.zeros(n_models, dtype=np.int64)
    sums = np.zeros((4, n_models, n_out), dtype=np.float64)
    ring = np.zeros((max(window, 1), n_models, n_out), dtype=np.float64)
    return istate, elim, sums, ring


@njit(cache=True)
def _compensated_add(sums, i_sum, i_comp, m, k, x):
    """Neumaier compensated ``sums[i_sum] += x``."""
    s = sums[i_sum, m, k]
    t = s + x
    if abs(s) >= abs(x):
        sums[i_comp, m, k] += (s - t) + x
    else:
        sums[i_comp, m, k] += (x - t) + s
    sums[i_sum, m, k] = t


@njit(cache=True)
def _probabilities(sums, i_sum, i_comp, consider, out_p, out_d, out_rho, row):
    """Distances D_i, probabilities P_i over ``consider``; returns (argmin, CF)."""
    n_models, n_out = sums.shape[1], sums.shape[2]
    d_min = np.inf
    n_zero = 0
    for m in range(n_models):
        d2 = 0.0
        for k in range(n_out):
            rho2 = sums[i_sum, m, k] + sums[i_comp, m, k]
            if rho2 < 0.0:
                rho2 = 0.0
            out_rho[row, m, k] = np.sqrt(rho2)
            d2 += rho2
        d = np.sqrt(d2)
        out_d[row, m] = d
        if consider[m]:
            if d == 0.0:
                n_zero += 1
            if d < d_min:
                d_min = d
    # P_i = (1 / D_i) / sum_k (1 / D_k), scaled by D_min against overflow
    total = 0.0
    if n_zero == 0:
        for m in range(n_models):
            if consider[m]:
                total += d_min / out_d[row, m]
    best = -1
    p_max = -1.0
    for m in range(n_models):
        if not consider[m]:
            out_p[row, m] = np.nan
            continue
        if n_zero > 0:
            p = 1.0 / n_zero if out_d[row, m] == 0.0 else 0.0
        else:
            p = (d_min / out_d[row, m]) / total
        out_p[row, m] = p
        if p > p_max:
            p_max = p
            best = m
    if best < 0:
        return -1, np.nan
    p_second = 0.0
    for m in range(n_models):
        if consider[m] and m != best and out_p[row, m] > p_second:
            p_second = out_p[row, m]
    return best, (p_max - p_second) / p_max


@njit(cache=True)
def _recompute_sums(ring, sums, n, pos, tau):
    """Exact sums over the ring buffer (guard against drift of running sums)."""
    window, n_models, n_out = ring.shape
    for m in range(n_models):
        for k in range(n_out):
            s = 0.0
            c = 0.0
            sh = 0.0
            ch = 0.0
            for j in range(window):
                idx = n - ((pos - j) % window)
                if idx < 0:
                    continue
                x = ring[j, m, k]
                t = s + x
                if abs(s) >= abs(x):
                    c += (s - t) + x
                else:
                    c += (x - t) + s
                s = t
                if tau >= 0 and idx >= tau:
                    t = sh + x
                    if abs(sh) >= abs(x):
                        ch += (sh - t) + x
                    else:
                        ch += (x - t) + sh
                    sh = t
            sums[SUM_S, m, k] = s
            sums[SUM_S_C, m, k] = c
            if tau >= 0:
                sums[SUM_H, m, k] = sh
                sums[SUM_H_C, m, k] = ch


@njit(cache=True)
def _vote(istate, i_votes, n_models, vote, n, cast, cf, p):
    """The isolation vote of sample ``n``: returns (winner, CF).

    ``cast`` is the model of the largest P_i at this sample once detected (-1:
    no vote), ``p`` the sample's P_i (NaN: not a candidate). The winner is the
    candidate cast most often over the last ``vote`` samples, a tie going to
    the one cast last. ``cf`` is the CF of the sample's leader; where the
    winner is another candidate, whose P_i is below the leader's, CF is 0
    (eq. (15) for the winner, which is negative, clipped at 0).
    """
    i_ring = i_votes + n_models
    slot = i_ring + n % vote
    old = istate[slot]
    if old >= 0:
        istate[i_votes + old] -= 1
    istate[slot] = cast
    if cast < 0:
        return cast, cf
    istate[i_votes + cast] += 1
    top = istate[i_votes + cast]
    for m in range(n_models):
        if np.isfinite(p[m]) and istate[i_votes + m] > top:
            top = istate[i_votes + m]
    if istate[i_votes + cast] == top:
        return cast, cf
    for back in range(1, min(vote, n + 1)):
        m = istate[i_ring + (n - back) % vote]
        if m >= 0 and np.isfinite(p[m]) and istate[i_votes + m] == top:
            return m, 0.0
    return cast, cf  # not reached: the top count was cast in the ring


@njit(cache=True)
def _diagnose_sample(
    r,
    thresholds,
    sig_masks,
    sig_model,
    sig_group,
    group_size,
    ss_models,
    iparams,
    fparams,
    istate,
    elim,
    sums,
    ring,
    out_p,
    out_d,
    out_rho,
    out_cf,
    out_i,
    out_tv,
    out_cand,
    row,
):
    """Main body of `Diagnoser.run` and `Monitor.update`, for one sample.

    ``r`` has shape (n_models, n_out); outputs are written to row ``row``.
    """
    n_models, n_out = r.shape
    n = istate[S_N]
    window = iparams[P_WINDOW]
    confirm = iparams[P_CONFIRM]
    scheme = iparams[P_SCHEME]
    dt = fparams[F_DT]
    i_run = S_BASE
    i_tauk = S_BASE + n_out
    i_count = S_BASE + 2 * n_out
    i_votes = S_BASE + 4 * n_out

    missing = False
    for m in range(n_models):
        for k in range(n_out):
            if not np.isfinite(r[m, k]):
                missing = True

    # ---- detection on R_0: three-valued residuals, confirmation, tau_k, tau ----
    alarm = False
    for k in range(n_out):
        v = r[0, k]
        tv = 0
        if v > thresholds[k]:
            tv = 1
        elif v < -thresholds[k]:
            tv = -1
        out_tv[row, k] = tv
        if tv != 0:
            alarm = True
        if np.isfinite(v):
            if tv != 0:
                istate[i_run + k] += 1
            else:
                istate[i_run + k] = 0
            if istate[i_tauk + k] < 0 and istate[i_run + k] >= confirm:
                istate[i_tauk + k] = n
    tau = istate[S_TAU]
    if tau < 0 and scheme != SCHEME_SINGLE_STAGE:
        for k in range(n_out):
            if istate[i_tauk + k] == n:
                tau = n
        istate[S_TAU] = tau

    # ---- running window sums of r^2 dt (NaN skipped) ----
    pos = 0
    leaving = -1
    if window > 0:
        pos = n % window
        leaving = n - window
    for m in range(n_models):
        for k in range(n_out):
            v = r[m, k]
            sq = v * v * dt if np.isfinite(v) else 0.0
            old = ring[pos, m, k] if (window > 0 and leaving >= 0) else 0.0
            _compensated_add(sums, SUM_S, SUM_S_C, m, k, sq)
            if old != 0.0:
                _compensated_add(sums, SUM_S, SUM_S_C, m, k, -old)
            if tau >= 0:
                if tau == n:
                    sums[SUM_H, m, k] = 0.0
                    sums[SUM_H_C, m, k] = 0.0
                _compensated_add(sums, SUM_H, SUM_H_C, m, k, sq)
                if old != 0.0 and leaving >= tau:
                    _compensated_add(sums, SUM_H, SUM_H_C, m, k, -old)
            if window > 0:
                ring[pos, m, k] = sq
    if window > 0:
        istate[S_SINCE_RECOMPUTE] += 1
        if istate[S_SINCE_RECOMPUTE] >= iparams[P_RECOMPUTE]:
            _recompute_sums(ring, sums, n, pos, tau)
            istate[S_SINCE_RECOMPUTE] = 0

    for m in range(n_models):
        out_cand[row, m] = 0

    best = -1
    cf = np.nan
    stage = 0
    group = -1
    unknown = 0
    observed = 0
    hierarchical = tau >= 0 and scheme != SCHEME_SINGLE_STAGE
    if hierarchical:
        stage = 1
        # observed signature entries since tau
        for k in range(n_out):
            if out_tv[row, k] == 1:
                istate[i_count + 2 * k] += 1
            elif out_tv[row, k] == -1:
                istate[i_count + 2 * k + 1] += 1
        for e in range(2 * n_out):
            if istate[i_count + e] >= iparams[P_MIN_COUNT]:
                observed |= 1 << e
        # exceedances of the faulty models since tau
        for m in range(1, n_models):
            exceed = False
            for k in range(n_out):
                if abs(r[m, k]) > thresholds[k]:
                    exceed = True
            if exceed:
                elim[m] += 1
        # candidates: signatures that contain every observed entry
        n_table = sig_masks.shape[0]
        n_cand = 0
        for i in range(n_table):
            if (sig_masks[i] & observed) == observed:
                n_cand += 1
        best_overlap = -1
        if n_cand == 0:
            unknown = 1
            for i in range(n_table):
                x = sig_masks[i] & observed
                c = 0
                while x:
                    c += x & 1
                    x >>= 1
                if c > best_overlap:
                    best_overlap = c
        g = -1
        n_in = 0
        for i in range(n_table):
            if n_cand > 0:
                ok = (sig_masks[i] & observed) == observed
            else:
                x = sig_masks[i] & observed
                c = 0
                while x:
                    c += x & 1
                    x >>= 1
                ok = c == best_overlap
            if ok:
                out_cand[row, sig_model[i]] = C_CANDIDATE
                n_in += 1
                if g == -1:
                    g = sig_group[i]
                elif g != sig_group[i]:
                    g = -2
        if g >= 0 and n_in == group_size[g]:
            group = g
        # threshold isolation within the candidates
        n_rem = 0
        rem = -1
        for m in range(n_models):
            if out_cand[row, m] != 0 and elim[m] <= iparams[P_TOLERANCE]:
                out_cand[row, m] = C_CANDIDATE | C_REMAINING
                n_rem += 1
                rem = m
        if n_rem == 1:
            if istate[S_ISO_MODEL] != rem:
                istate[S_ISO_MODEL] = rem
                istate[S_ISO_IDX] = n
        else:
            istate[S_ISO_MODEL] = -1
            istate[S_ISO_IDX] = -1
        consider = out_cand[row] != 0
        best, cf = _probabilities(sums, SUM_H, SUM_H_C, consider, out_p, out_d, out_rho, row)

    if scheme == SCHEME_SINGLE_STAGE or (scheme == SCHEME_COMBINED and not hierarchical):
        stage = 2
        group = iparams[P_SS_GROUP]
        for m in range(n_models):
            if ss_models[m]:
                out_cand[row, m] = C_CANDIDATE
        best, cf = _probabilities(sums, SUM_S, SUM_S_C, ss_models, out_p, out_d, out_rho, row)
        # detection when some P_j, j >= 1, exceeds ratio * P_0
        p0 = out_p[row, 0]
        above = False
        for m in range(1, n_models):
            if ss_models[m] and out_p[row, m] > fparams[F_RATIO] * p0:
                above = True
        # the test runs while the window holds T/dt + 1 valid samples and nothing else:
        # a window thinned by missing samples would decide on a few noisy ones
        if missing:
            istate[S_VALID] = 0
        else:
            istate[S_VALID] += 1
        if not missing and istate[S_VALID] >= max(window, 1):
            if above:
                istate[S_SS_RUN] += 1
            else:
                istate[S_SS_RUN] = 0
            if istate[S_SS_IDX] < 0 and istate[S_SS_RUN] >= confirm:
                istate[S_SS_IDX] = n

    if stage == 0:
        for m in range(n_models):
            out_p[row, m] = np.nan
            out_d[row, m] = np.nan
            for k in range(n_out):
                out_rho[row, m, k] = np.nan

    ss_idx = istate[S_SS_IDX]
    det_idx = -1
    if scheme == SCHEME_HIERARCHICAL:
        det_idx = tau
    elif scheme == SCHEME_SINGLE_STAGE:
        det_idx = ss_idx
    else:
        det_idx = tau
        if ss_idx >= 0 and (det_idx < 0 or ss_idx < det_idx):
            det_idx = ss_idx

    leader = best
    if iparams[P_VOTE] > 0:
        # only the samples since detection vote; before it the leader stands
        winner, winner_cf = _vote(istate, i_votes, n_models, iparams[P_VOTE], n,
                                  best if det_idx >= 0 else -1, cf, out_p[row])  # fmt: skip
        if det_idx >= 0:
            best, cf = winner, winner_cf

    out_cf[row] = cf
    out_i[row, O_ALARM] = 1 if alarm else 0
    out_i[row, O_DETECTED] = 1 if det_idx >= 0 else 0
    out_i[row, O_DET_IDX] = det_idx
    out_i[row, O_TAU] = tau
    out_i[row, O_MISSING] = 1 if missing else 0
    out_i[row, O_BEST] = best
    out_i[row, O_ISOLATED] = istate[S_ISO_MODEL] if hierarchical else -1
    out_i[row, O_ISO_IDX] = istate[S_ISO_IDX] if hierarchical else -1
    out_i[row, O_GROUP] = group
    out_i[row, O_UNKNOWN] = unknown
    out_i[row, O_STAGE] = stage
    out_i[row, O_OBSERVED] = observed
    out_i[row, O_LEADER] = leader
    istate[S_N] = n + 1


@njit(cache=True, nogil=True)
def _diagnose_record(
    residuals,
    thresholds,
    sig_masks,
    sig_model,
    sig_group,
    group_size,
    ss_models,
    iparams,
    fparams,
    istate,
    elim,
    sums,
    ring,
    out_p,
    out_d,
    out_rho,
    out_cf,
    out_i,
    out_tv,
    out_cand,
):
    """Main body of `Diagnoser.run`: `_diagnose_sample` over every sample."""
    for row in range(residuals.shape[0]):
        _diagnose_sample(
            residuals[row],
            thresholds,
            sig_masks,
            sig_model,
            sig_group,
            group_size,
            ss_models,
            iparams,
            fparams,
            istate,
            elim,
            sums,
            ring,
            out_p,
            out_d,
            out_rho,
            out_cf,
            out_i,
            out_tv,
            out_cand,
            row,
        )


# ---- packed state of the streaming monitor: two flat buffers ----
FLOAT_FIELDS = ("thresholds", "fparams", "sums", "ring", "out_p", "out_d", "out_rho", "out_cf")
INT_FIELDS = (
    "sig_masks",
    "sig_model",
    "sig_group",
    "group_size",
    "ss_models",
    "iparams",
    "istate",
    "elim",
    "out_i",
    "out_tv",
    "out_cand",
)


def field_positions(float_fields, int_fields):
    """Position in ``offsets`` (of :func:`pack_fields`) of each field's start; its end is the
    next entry. Kernels read their arrays at these positions, named, not by hand."""
    pos = {name: k for k, name in enumerate(float_fields)}
    pos.update({name: len(float_fields) + 1 + k for k, name in enumerate(int_fields)})
    return pos


# positions of the fields in ``offsets`` (compile-time constants of the packed kernel)
_P = field_positions(FLOAT_FIELDS, INT_FIELDS)
_THRESHOLDS, _FPARAMS, _SUMS, _RING = _P["thresholds"], _P["fparams"], _P["sums"], _P["ring"]
_OUT_P, _OUT_D, _OUT_RHO, _OUT_CF = _P["out_p"], _P["out_d"], _P["out_rho"], _P["out_cf"]
_SIG_MASKS, _SIG_MODEL, _SIG_GROUP = _P["sig_masks"], _P["sig_model"], _P["sig_group"]
_GROUP_SIZE, _SS_MODELS, _IPARAMS = _P["group_size"], _P["ss_models"], _P["iparams"]
_ISTATE, _ELIM, _OUT_I, _OUT_TV = _P["istate"], _P["elim"], _P["out_i"], _P["out_tv"]
_OUT_CAND = _P["out_cand"]


def pack(arrays):
    """Pack named arrays into a float64 and an int64 buffer, with views.

    Parameters
    ----------
    arrays : dict of str to ndarray
        Every name of FLOAT_FIELDS and INT_FIELDS.

    Returns
    -------
    fbuf, ibuf : ndarray
        Flat buffers holding copies of the arrays.
    offsets : ndarray of int64
        Start of each field (FLOAT_FIELDS then INT_FIELDS), each list closed
        by its end.
    views : dict of str to ndarray
        Views of the buffers with the original shapes.
    """
    return pack_fields(arrays, FLOAT_FIELDS, INT_FIELDS)


def pack_fields(arrays, float_fields, int_fields):
    """:func:`pack` for any lists of float and int fields (the strength stage's too)."""
    views = {}
    bufs = []
    offsets = []
    for fields, dtype in ((float_fields, np.float64), (int_fields, np.int64)):
        sizes = [int(np.asarray(arrays[name]).size) for name in fields]
        starts = np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
        buf = np.zeros(max(int(starts[-1]), 1), dtype=dtype)
        for name, lo, hi in zip(fields, starts[:-1], starts[1:], strict=True):
            a = np.asarray(arrays[name])
            view = buf[lo:hi].reshape(a.shape)
            view[...] = a
            views[name] = view
        bufs.append(buf)
        offsets.append(starts)
    return bufs[0], bufs[1], np.concatenate(offsets), views


@njit(cache=True)
def _diagnose_sample_packed(r, fbuf, ibuf, offsets):
    """Main body of `Monitor.update`: `_diagnose_sample` on packed buffers."""
    n_models, n_out = r.shape
    o = offsets
    window_rows = (o[_RING + 1] - o[_RING]) // (n_models * n_out)
    _diagnose_sample(
        r,
        fbuf[o[_THRESHOLDS] : o[_THRESHOLDS + 1]],
        ibuf[o[_SIG_MASKS] : o[_SIG_MASKS + 1]],
        ibuf[o[_SIG_MODEL] : o[_SIG_MODEL + 1]],
        ibuf[o[_SIG_GROUP] : o[_SIG_GROUP + 1]],
        ibuf[o[_GROUP_SIZE] : o[_GROUP_SIZE + 1]],
        ibuf[o[_SS_MODELS] : o[_SS_MODELS + 1]],
        ibuf[o[_IPARAMS] : o[_IPARAMS + 1]],
        fbuf[o[_FPARAMS] : o[_FPARAMS + 1]],
        ibuf[o[_ISTATE] : o[_ISTATE + 1]],
        ibuf[o[_ELIM] : o[_ELIM + 1]],
        fbuf[o[_SUMS] : o[_SUMS + 1]].reshape((4, n_models, n_out)),
        fbuf[o[_RING] : o[_RING + 1]].reshape((window_rows, n_models, n_out)),
        fbuf[o[_OUT_P] : o[_OUT_P + 1]].reshape((1, n_models)),
        fbuf[o[_OUT_D] : o[_OUT_D + 1]].reshape((1, n_models)),
        fbuf[o[_OUT_RHO] : o[_OUT_RHO + 1]].reshape((1, n_models, n_out)),
        fbuf[o[_OUT_CF] : o[_OUT_CF + 1]],
        ibuf[o[_OUT_I] : o[_OUT_I + 1]].reshape((1, o[_OUT_I + 1] - o[_OUT_I])),
        ibuf[o[_OUT_TV] : o[_OUT_TV + 1]].reshape((1, n_out)),
        ibuf[o[_OUT_CAND] : o[_OUT_CAND + 1]].reshape((1, n_models)),
        np.int64(0),  # not a literal 0, which would compile _diagnose_sample a second time
    )
