"""Fused streaming kernel: the residuals of a NARX bank and the decision in one call.

The monitor's per-sample cost is dominated by calls from Python into
compiled code (each costs microseconds of argument checking); with a bank
whose streamer follows :class:`~nnfdi.fdi.base.FusableStreamer` (the NARX
models of ``nnfdi.nn``), one call computes the 20 models' estimates, the
residuals and the decision, through the public step ``nnfdi.nn.bank_step``; for a
bank of strength-aware models (:class:`~nnfdi.fdi.base.FusableGradedStreamer`),
the strength estimate of each model too, between its residuals and the decision.
It runs the same per-sample kernels as the batch path (``nnfdi.nn._narx_kernels._bank_sample`` and
``_kernels._diagnose_sample``), so results are identical to
``Diagnoser.run``. No fast-math flags anywhere on that path: results must
not depend on how each caller's copy of the code is vectorised.

Numba's on-disk cache of this kernel does not notice edits to the kernels it
calls in other modules; after changing ``nnfdi/nn/_narx_kernels.py`` or
``_kernels.py`` in a source tree, delete the ``*.nbi`` / ``*.nbc`` files
under ``src/nnfdi`` (an installed release changes every file at once).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from nnfdi.nn import bank_step

from ._kernels import _diagnose_sample_packed
from ._strength import _OUT_RES, _strength_sample_packed

__all__ = ["_monitor_sample_packed", "_monitor_graded_sample_packed"]


@njit(cache=True)
def _monitor_sample_packed(values, missing, fc, ic, nst, ctl, r, fbuf, ibuf, offsets):
    """One sample of `Monitor.update` on a NARX bank.

    Parameters
    ----------
    values : (4 + n_outputs,) CV, P1, P2, T1, X, F, ... (held values for a missing sample).
    missing : bool, the sample is missing (its residuals are NaN).
    fc, ic, nst, ctl : the bank and its one-stream state
        (``nnfdi.nn._narx_kernels.one_stream_buffers``), updated.
    r : (n_models, n_outputs) scratch; holds the residuals afterwards.
    fbuf, ibuf, offsets : the monitor's packed decision state, updated.
    """
    ny = r.shape[1]
    bank_step(values[:4], values[4 : 4 + ny], r, fc, ic, nst, ctl)
    for m in range(r.shape[0]):
        for q in range(ny):
            r[m, q] = np.nan if missing else values[4 + q] - r[m, q]
    _diagnose_sample_packed(r, fbuf, ibuf, offsets)


@njit(cache=True)
def _monitor_graded_sample_packed(
    values, missing, growth_on, fc, ic, nst, ctl, est, columns, grid_r,
    sfbuf, sibuf, soffsets, fbuf, ibuf, offsets,
):  # fmt: skip
    """One sample of `Monitor.update` on a NARX bank of strength-aware models.

    As :func:`_monitor_sample_packed`, with the strength estimate between the
    models and the decision (``StrengthStream.update``, then the decision on
    each model's residuals at its estimate).

    Parameters
    ----------
    values, missing, fc, ic, nst, ctl :
        As :func:`_monitor_sample_packed`.
    growth_on : bool, the sample may enter the growth fit (``StrengthStream.update``).
    est : (n_estimates, n_outputs) scratch for the bank's estimates.
    columns : (n_models, n_grid) int64, the row of ``est`` of each model at each grid strength.
    grid_r : (n_models, n_grid, n_outputs) scratch; holds the grid residuals afterwards.
    sfbuf, sibuf, soffsets : the strength stream's packed state, updated.
    fbuf, ibuf, offsets : the monitor's packed decision state, updated.
    """
    n_models, n_grid, ny = grid_r.shape
    bank_step(values[:4], values[4 : 4 + ny], est, fc, ic, nst, ctl)
    for m in range(n_models):
        for g in range(n_grid):
            j = columns[m, g]
            for q in range(ny):
                grid_r[m, g, q] = np.nan if missing else values[4 + q] - est[j, q]
    _strength_sample_packed(grid_r, sfbuf, sibuf, soffsets, growth_on)
    r = sfbuf[soffsets[_OUT_RES] : soffsets[_OUT_RES + 1]].reshape((n_models, ny))
    _diagnose_sample_packed(r, fbuf, ibuf, offsets)
