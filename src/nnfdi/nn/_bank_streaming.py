"""Residuals of a bank one sample at a time: the streaming twins of ``ModelBank.residuals``."""

from __future__ import annotations

import numpy as np

__all__ = ["BankStreamer", "GradedBankStreamer"]


class BankStreamer:
    """Residuals of a bank computed one sample at a time.

    Obtained from ``ModelBank.streamer``. The state holds, per stream, the
    last inputs and measured outputs up to the largest lag and, per model,
    the past outputs the model sees: memory proportional to
    ``n_streams * n_models * max_lag``. Streamed residuals equal
    ``ModelBank.residuals`` of the same record.

    Attributes
    ----------
    parallel : bool
        Free-run (True) or one-step-ahead (False).
    n_streams : int or None
        Number of streams, fixed by the first ``update`` (None before).
    n_samples_seen : int
        Samples processed since the last ``reset``.
    """

    def __init__(self, evaluator, parallel):
        self._ev = evaluator
        self._ny = len(evaluator.outputs)
        self.parallel = bool(parallel)
        self.reset()

    def reset(self):
        """Forget all past samples (lags must be filled again)."""
        self._state = None
        self._fast = None
        self.n_streams = None
        self.n_samples_seen = 0

    def resync(self):
        """Restart the free run: set each model's past outputs to the measured ones.

        In parallel mode, calling ``resync()`` before the sample with index
        ``s`` gives the residuals of ``ModelBank.residuals(record, "parallel",
        start=s)`` from ``s`` on. No effect in series-parallel mode.
        """
        if self._state is not None:
            self._ev.resync(self._state)

    def fingerprint(self):
        """str: SHA-256 of the models this streamer evaluates and of its mode (its identity)."""
        import hashlib

        digest = hashlib.sha256(self._ev.identity.encode())
        digest.update(bytes([self.parallel]))
        return digest.hexdigest()

    def state_dict(self):
        """The streamer's state as plain data: JSON-able scalars and arrays.

        Returns
        -------
        dict
            ``n_samples_seen``, ``n_streams`` and, once a sample was seen, the
            arrays ``rows`` and ``counter``; :meth:`load_state_dict` resumes from it.
        """
        state = {"n_samples_seen": int(self.n_samples_seen), "n_streams": self.n_streams}
        if self._state is not None:
            state["rows"] = self._state[0].copy()
            state["counter"] = self._state[1].copy()
        return state

    def load_state_dict(self, state):
        """Resume from :meth:`state_dict` (of a streamer of the same bank)."""
        self.reset()
        if state.get("rows") is None:
            return
        rows = np.ascontiguousarray(state["rows"], dtype=np.float64)
        counter = np.ascontiguousarray(state["counter"], dtype=np.int64)
        n_streams = int(state["n_streams"])
        if rows.shape != (n_streams, self._ev.state_size) or counter.shape != (1,):
            raise ValueError(
                f"streamer state of shape {rows.shape}; this bank's is "
                f"({n_streams}, {self._ev.state_size})"
            )
        self._state = (rows, counter)
        self.n_streams = n_streams
        self.n_samples_seen = int(state["n_samples_seen"])
        if n_streams == 1:
            ny, m = self._ny, self._ev.n_models
            self._fast = (np.empty((1, 1, 4)), np.empty((1, 1, ny)), np.empty((1, 1, m, ny)))

    def write_parameters(self, positions, values):
        """Change entries of the flattened bank in place (see ``ModelBank.age_parameters``).

        Only for a streamer of its own (``ModelBank.streamer(private=True)``):
        the buffer is shared with the bank otherwise. The next samples, and
        the step of :meth:`one_stream_kernel`, use the new values.
        """
        self._ev.fc[positions] = values

    def one_stream_kernel(self):
        """Buffers of the compiled one-stream step, for callers that fuse it.

        Returns
        -------
        fc, ic : ndarray
            The flattened bank (read only).
        state : ndarray of float64
            A fresh state of one stream, with scratch space.
        control : ndarray of int64
            Samples seen, parallel flag and state length.

        Notes
        -----
        ``nnfdi.nn._narx_kernels.bank_step(u, y, out, fc, ic, state, control)``
        advances that state by one sample exactly as ``update`` would; the
        streamer's own state is not used (the monitor of ``nnfdi.fdi`` calls it
        from its fused kernel).
        """
        from ._narx_kernels import one_stream_buffers

        state, control = one_stream_buffers(self._ev.ic, self.parallel)
        return self._ev.fc, self._ev.ic, state, control

    def update(self, u, y):
        """Process one sample and return its residuals.

        Parameters
        ----------
        u : array-like of shape (4,) or (n_streams, 4)
            ``CV, P1, P2, T1`` at time t.
        y : array-like of shape (n_outputs,) or (n_streams, n_outputs)
            The measured outputs (X, F, ...) at time t.

        Returns
        -------
        ndarray of shape (n_models, n_outputs) or (n_streams, n_models, n_outputs)
            ``measured - estimate`` for each model; NaN while the lags are not
            yet filled (the first ``max_lag`` samples).
        """
        ny = self._ny
        if (
            self._fast is not None
            and getattr(u, "shape", None) == (4,)
            and getattr(y, "shape", None) == (ny,)
        ):
            # One stream, the monitor's case: reuse preallocated buffers.
            U, Y, out = self._fast
            U[0, 0] = u
            Y[0, 0] = y
            self._ev.run(U, Y, self._state, self.parallel, 0, out)
            self.n_samples_seen += 1
            return Y[0, 0][None, :] - out[0, 0]
        u = np.asarray(u, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        single = u.ndim == 1
        if single:
            u = u[None, :]
            y = y[None, :] if y.ndim == 1 else y
        if u.ndim != 2 or u.shape[1] != 4 or y.shape != (u.shape[0], ny):
            raise ValueError(
                f"u must have shape (4,) or (n_streams, 4) and y ({ny},) or (n_streams, {ny}); "
                f"got {u.shape} and {y.shape}"
            )
        S = u.shape[0]
        if self._state is None:
            self._state = self._ev.new_state(S)
            self.n_streams = S
            if single:
                self._fast = (np.empty((1, 1, 4)), np.empty((1, 1, ny)),
                              np.empty((1, 1, self._ev.n_models, ny)))  # fmt: skip
        elif S != self.n_streams:
            raise ValueError(f"this streamer has {self.n_streams} streams, got {S}; call reset()")
        est = self._ev.run(u[None], y[None], self._state, self.parallel, 0)[0]
        self.n_samples_seen += 1
        res = y[:, None, :] - est
        return res[0] if single else res


class GradedBankStreamer:
    """Residuals per model and strength of a bank with strength-aware models.

    Obtained from ``ModelBank.streamer``; as ``BankStreamer``, but ``update``
    returns an array of shape ``(n_models, n_grid, n_outputs)`` (or
    ``(n_streams, n_models, n_grid, n_outputs)``) equal to ``ModelBank.grid_residuals`` sample by
    sample.

    Attributes
    ----------
    parallel : bool
        Free-run (True) or one-step-ahead (False).
    n_grid : int
        Strengths of the grid.
    """

    def __init__(self, evaluator, parallel, columns):
        self._inner = BankStreamer(evaluator, parallel)
        self._columns = columns
        self.parallel = self._inner.parallel
        self.n_grid = int(columns.shape[1])

    @property
    def n_samples_seen(self) -> int:
        """Samples processed since the last ``reset``."""
        return self._inner.n_samples_seen

    def reset(self):
        """Forget all past samples (lags must be filled again)."""
        self._inner.reset()

    def resync(self):
        """Restart the free run (see ``BankStreamer.resync``)."""
        self._inner.resync()

    def fingerprint(self):
        """str: see ``BankStreamer.fingerprint`` (the grid's columns included)."""
        import hashlib

        extra = np.ascontiguousarray(self._columns).tobytes()
        return hashlib.sha256(self._inner.fingerprint().encode() + extra).hexdigest()

    def state_dict(self):
        """See ``BankStreamer.state_dict``."""
        return self._inner.state_dict()

    def load_state_dict(self, state):
        """See ``BankStreamer.load_state_dict``."""
        self._inner.load_state_dict(state)

    def write_parameters(self, positions, values):
        """See ``BankStreamer.write_parameters``."""
        self._inner.write_parameters(positions, values)

    def update(self, u, y):
        """Process one sample; residuals of shape ``(n_models, n_grid, n_outputs)``."""
        return self._inner.update(u, y)[..., self._columns, :]

    @property
    def grid_columns(self):
        """ndarray of int64, shape (n_models, n_grid): the row of the estimates that
        :meth:`one_stream_kernel`'s step writes for each model at each strength of the grid."""
        return self._columns

    @property
    def n_estimates(self):
        """int: rows of the estimates that :meth:`one_stream_kernel`'s step writes."""
        return self._inner._ev.n_models

    def one_stream_kernel(self):
        """See ``BankStreamer.one_stream_kernel``: the step writes ``n_estimates`` rows of
        estimates, model ``m`` at grid strength ``g`` in row ``grid_columns[m, g]``."""
        return self._inner.one_stream_kernel()
