"""Bank of NARX models NNFM(0..p): residuals, streaming, persistence and training.

NNFM(0) models the fault-free actuator, NNFM(i) the actuator with fault ``f_i``.
All models of a bank share their lags; models with the same structure are
evaluated together by one compiled kernel, in batch and in streaming.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nnfdi import defaults as D

from ._estimator import _is_int, _is_real
from ._lm import LM_DEFAULTS
from ._narx import (
    OUTPUT_COLUMNS,
    RESIDUAL_MODES,
    NARXEvaluator,
    NARXModel,
    _check_mode,
    _check_taps,
    check_outputs,
    derive_seed,
    record_arrays,
)
from ._narx import split_records as _split_records

__all__ = [
    "BANK_FORMAT",
    "BANK_FORMAT_VERSION",
    "BankFormatError",
    "BankModel",
    "BankStreamer",
    "GradedBankStreamer",
    "ModelBank",
    "fault_label",
    "train_bank",
]

#: Name written in ``bank.json`` to identify the format.
BANK_FORMAT = "nnfdi-model-bank"
#: Version of the bank format written by this code (2: strength-aware models and
#: their ``strength_grid``; version 1 files are still read).
BANK_FORMAT_VERSION = 2

_JSON_NAME = "bank.json"
_NPZ_NAME = "arrays.npz"
_ARRAY_KINDS = "biufcU"


class BankFormatError(ValueError):
    """A model bank file is missing, damaged, truncated or not a model bank."""


def fault_label(fault_number) -> str:
    """Label of a fault number: ``"fault-free"`` for 0, ``"f<i>"`` otherwise.

    Parameters
    ----------
    fault_number : int >= 0

    Returns
    -------
    str
    """
    if not _is_int(fault_number) or fault_number < 0:
        raise ValueError(f"fault_number must be an int >= 0, got {fault_number!r}")
    return "fault-free" if fault_number == 0 else f"f{int(fault_number)}"


@dataclass
class BankModel:
    """One model of a bank.

    Attributes
    ----------
    fault_number : int
        0 for the fault-free model NNFM(0), ``i`` for NNFM(i) of fault ``f_i``.
    model : NARXModel
        The fitted model (structure, scaling, weights, training record).
    strength : float or None
        Fault strength of the training data (None for fault-free, for a
        strength-aware model, or unknown).
    data_settings : dict
        JSON-able description of the training data (split, sizes, MSEs, seed).
    """

    fault_number: int
    model: NARXModel
    strength: float | None = None
    data_settings: dict = field(default_factory=dict)

    @property
    def fault_label(self) -> str:
        """``"fault-free"`` or ``"f<i>"``."""
        return fault_label(self.fault_number)


class ModelBank:
    """Bank of NARX models of fault-free and faulty behaviour.

    Parameters
    ----------
    models : list of BankModel
        Models with distinct fault numbers and common lags.
    residual_mode : {"series-parallel", "parallel"}, default "series-parallel"
        Default evaluation mode of ``estimates``, ``residuals`` and ``streamer``.
    calibration : dict or None
        Filled by the decision engine (thresholds, signature table, ...).
        String keys; values may be JSON-able data or numpy arrays (also nested
        in dicts and lists). Tuples come back as lists.
    settings : dict or None
        JSON-able bank-level settings (e.g. how the bank was trained).
    strength_grid : sequence of float or None
        Unsigned strengths at which the strength-aware models
        (``NARXModel(strength_input=True)``) are evaluated; needed when the
        bank has such a model, ignored otherwise.

    Attributes
    ----------
    models : list of BankModel
    residual_mode : str
    calibration : dict
    settings : dict
    strength_grid : ndarray of shape (n_grid,) or None
        The grid, None for a bank of fixed-strength models only.
    graded : ndarray of shape (n_models,), bool
        Which models are strength-aware.

    Notes
    -----
    Each strength-aware model is evaluated as ``n_grid`` ordinary models,
    one per strength of the grid (``NARXModel.at_strength``), all in the
    same compiled kernel as the other models. ``grid_residuals`` and
    ``streamer`` then give residuals per model and strength; the decision
    block (``nnfdi.fdi``) estimates each model's strength from them.
    """

    def __init__(
        self,
        models,
        residual_mode="series-parallel",
        calibration=None,
        settings=None,
        strength_grid=None,
    ):
        models = list(models)
        if not models:
            raise ValueError("a ModelBank needs at least one model")
        nums = []
        for m in models:
            if not isinstance(m, BankModel):
                raise TypeError(f"models must be BankModel instances, got {type(m).__name__}")
            fault_label(m.fault_number)
            m.model._check_fitted()
            nums.append(int(m.fault_number))
        if len(set(nums)) != len(nums):
            raise ValueError(f"fault numbers must be distinct, got {nums}")
        _check_mode(residual_mode)
        self.models = models
        self.residual_mode = residual_mode
        self.calibration = {} if calibration is None else calibration
        self.settings = {} if settings is None else settings
        self.graded = np.array([bool(m.model.strength_input) for m in models])
        self.strength_grid = _check_grid(strength_grid) if self.graded.any() else None
        if self.graded.any() and self.strength_grid is None:
            raise ValueError("a bank with strength-aware models needs a strength_grid")
        if any(g and m.fault_number == 0 for m, g in zip(models, self.graded, strict=True)):
            raise ValueError("the fault-free model NNFM(0) cannot be strength-aware")
        virtual, columns = [], []
        for bm, graded in zip(models, self.graded, strict=True):
            if graded:
                members = [bm.model.at_strength(g) for g in self.strength_grid]
            else:
                members = [bm.model]
            first = len(virtual)
            virtual.extend(members)
            n_grid = 1 if self.strength_grid is None else self.strength_grid.size
            columns.append([first + min(g, len(members) - 1) for g in range(n_grid)])
        self._columns = np.array(columns, dtype=np.int64)
        self._evaluator = NARXEvaluator(virtual)

    # ------------------------------------------------------------------ description
    def __len__(self):
        return len(self.models)

    def __repr__(self):
        return (
            f"ModelBank(n_models={len(self)}, faults={self.fault_labels}, "
            f"residual_mode={self.residual_mode!r})"
        )

    @property
    def fault_numbers(self) -> list[int]:
        """Fault number of each model, in bank order."""
        return [int(m.fault_number) for m in self.models]

    @property
    def fault_labels(self) -> list[str]:
        """Fault label of each model (``"fault-free"``, ``"f1"``, ...)."""
        return [m.fault_label for m in self.models]

    @property
    def max_lag(self) -> int:
        """Largest lag; residuals are NaN for the first ``max_lag`` samples."""
        return int(self._evaluator.max_lag)

    @property
    def input_lags(self) -> tuple[int, ...]:
        """Input lags common to all models."""
        return self._evaluator.input_lags

    @property
    def output_lags(self) -> tuple[int, ...]:
        """Output lags common to all models."""
        return self._evaluator.output_lags

    @property
    def outputs(self) -> tuple[str, ...]:
        """Outputs every model estimates (record columns, X first): the residuals' last axis."""
        return self._evaluator.outputs

    def index_of(self, fault_number) -> int:
        """Position of the model of ``fault_number`` in the bank."""
        try:
            return self.fault_numbers.index(int(fault_number))
        except ValueError:
            raise KeyError(f"no model for fault number {fault_number}") from None

    # ------------------------------------------------------------------ batch
    def _mode(self, mode):
        mode = self.residual_mode if mode is None else mode
        return _check_mode(mode)

    def estimates(self, record, mode=None, start=None):
        """Estimates of the outputs (X, F, ...) by every model.

        Parameters
        ----------
        record : DataFrame
            Columns ``CV, P1, P2, T1`` and the bank's ``outputs``.
        mode : {"series-parallel", "parallel"} or None
            None uses ``residual_mode``.
        start : int or None
            First sample to estimate (default ``max_lag``). In parallel mode the
            models free-run from ``start``, their past outputs initialised with
            the measured ones; earlier samples are NaN.

        Returns
        -------
        ndarray of shape (n_samples, n_models, n_outputs)
            Estimates of X (``[..., 0]``), F (``[..., 1]``) and any further
            ``outputs``. A
            strength-aware model gives its estimate at the strength of the
            grid that fits the whole record best (least squares); use
            ``grid_estimates`` for every strength.
        """
        return self._grid_pick(self.grid_estimates(record, mode, start), record)

    def grid_estimates(self, record, mode=None, start=None):
        """Estimates of every model at every strength of the grid.

        Parameters
        ----------
        record, mode, start
            As in ``estimates``.

        Returns
        -------
        ndarray of shape (n_samples, n_models, n_grid, n_outputs)
            ``[:, i, g]`` is model i at ``strength_grid[g]``; a fixed-strength
            model repeats its estimate along the grid (``n_grid`` is 1 for a
            bank without strength-aware models).
        """
        parallel = self._mode(mode)
        U, Y = record_arrays(record, self.outputs)
        est = self._evaluator.estimates(U, Y, RESIDUAL_MODES[int(parallel)], start)
        return est[:, self._columns, :]

    def grid_residuals(self, record, mode=None, start=None):
        """Residuals ``measured - estimate`` of every model at every strength.

        Returns
        -------
        ndarray of shape (n_samples, n_models, n_grid, n_outputs)
            As ``grid_estimates``, measured minus estimate.
        """
        U, Y = record_arrays(record, self.outputs)
        return Y[:, None, None, :] - self.grid_estimates(record, mode, start)

    def _grid_pick(self, grid_values, record):
        """Per model, the grid column of the strength that fits the whole record best."""
        if self.strength_grid is None:
            return grid_values[:, :, 0, :]
        _, Y = record_arrays(record, self.outputs)
        sq = np.nansum((Y[:, None, None, :] - grid_values) ** 2, axis=(0, 3))
        best = np.argmin(sq, axis=1)
        return grid_values[:, np.arange(len(self)), best, :]

    def residuals(self, record, mode=None, start=None):
        """Residuals ``measured - estimate`` of every model.

        Parameters
        ----------
        record : DataFrame
            Columns ``CV, P1, P2, T1`` and the bank's ``outputs``.
        mode : {"series-parallel", "parallel"} or None
            None uses ``residual_mode``.
        start : int or None
            As in ``estimates``.

        Returns
        -------
        ndarray of shape (n_samples, n_models, n_outputs)
            ``r[t, i, 0] = X(t) - X'_i(t)``, ``r[t, i, 1] = F(t) - F'_i(t)``, and
            so on for the further ``outputs``;
            NaN for the first ``max_lag`` samples (and before ``start``). A
            strength-aware model at the strength that fits the record best, as
            in ``estimates``.
        """
        U, Y = record_arrays(record, self.outputs)
        return Y[:, None, :] - self.estimates(record, mode, start)

    def streamer(self, mode=None):
        """Sample-by-sample residual computation (see ``BankStreamer``).

        Parameters
        ----------
        mode : {"series-parallel", "parallel"} or None
            None uses ``residual_mode``.

        Returns
        -------
        BankStreamer or GradedBankStreamer
            The latter for a bank with strength-aware models: residuals per
            model and strength.
        """
        if self.strength_grid is not None:
            return GradedBankStreamer(self._evaluator, self._mode(mode), self._columns)
        return BankStreamer(self._evaluator, self._mode(mode))

    # ------------------------------------------------------------------ persistence
    def save(self, path):
        """Write the bank to directory ``path`` (created if needed).

        Parameters
        ----------
        path : str or os.PathLike
            Directory; ``bank.json`` and ``arrays.npz`` are (over)written there.

        Notes
        -----
        ``bank.json`` holds ``format`` ("nnfdi-model-bank"), ``format_version``,
        ``residual_mode``, ``settings``, ``calibration`` (arrays replaced by
        ``{"__ndarray__": name}``), one entry per model (fault number, label,
        strength, data settings, model metadata and the prefix of its arrays)
        and, for every array, its dtype, shape and SHA-256 checksum.
        ``arrays.npz`` holds the arrays (no pickled objects). Both files are
        written to temporary names first and then renamed.
        """
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        arrays = {}
        models_meta = []
        for i, bm in enumerate(self.models):
            d = bm.model.to_dict()
            prefix = f"model{i}/"
            for name, arr in d["arrays"].items():
                arrays[prefix + name] = arr
            strength = bm.strength
            if strength is not None:
                if not _is_real(strength):
                    raise ValueError(f"strength must be a real or None, got {strength!r}")
                strength = float(strength)
            models_meta.append(
                {
                    "fault_number": int(bm.fault_number),
                    "fault_label": bm.fault_label,
                    "strength": strength,
                    "data_settings": _check_json(bm.data_settings, "data_settings"),
                    "array_prefix": prefix,
                    "model": d["meta"],
                }
            )
        calibration = _encode(self.calibration, arrays, "calibration", "calibration")
        index = {}
        for name, arr in arrays.items():
            arr = np.ascontiguousarray(arr)
            if arr.dtype.kind not in _ARRAY_KINDS:
                raise ValueError(f"array {name!r} has unsupported dtype {arr.dtype}")
            arrays[name] = arr
            index[name] = {"dtype": arr.dtype.str, "shape": list(arr.shape), "sha256": _sha(arr)}
        doc = {
            "format": BANK_FORMAT,
            "format_version": BANK_FORMAT_VERSION,
            "created_by": _creator(),
            "residual_mode": self.residual_mode,
            "strength_grid": None
            if self.strength_grid is None
            else [float(g) for g in self.strength_grid],
            "settings": _check_json(self.settings, "settings"),
            "calibration": calibration,
            "models": models_meta,
            "arrays": index,
        }
        text = json.dumps(doc, indent=1, allow_nan=False)
        _atomic_write(path / _NPZ_NAME, lambda f: np.savez(f, **arrays))
        _atomic_write(path / _JSON_NAME, lambda f: f.write(text.encode("utf-8")))

    @classmethod
    def load(cls, path) -> ModelBank:
        """Read a bank written by ``save``.

        Parameters
        ----------
        path : str or os.PathLike
            Directory holding ``bank.json`` and ``arrays.npz``.

        Returns
        -------
        ModelBank

        Raises
        ------
        BankFormatError
            If a file is missing, not valid JSON / NPZ, of another format or
            version, truncated, or if an array is missing, unexpected or does
            not match its recorded dtype, shape or checksum. The message names
            the file and the problem.
        """
        path = Path(path)
        jpath, npath = path / _JSON_NAME, path / _NPZ_NAME
        try:
            raw = jpath.read_bytes()
        except OSError as e:
            raise BankFormatError(f"{jpath}: cannot read ({e.strerror or e})") from e
        try:
            doc = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise BankFormatError(f"{jpath}: not valid JSON ({e})") from e
        if not isinstance(doc, dict) or doc.get("format") != BANK_FORMAT:
            fmt = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
            raise BankFormatError(f"{jpath}: not an nnfdi model bank (format={fmt!r})")
        ver = doc.get("format_version")
        if not _is_int(ver) or not 1 <= ver <= BANK_FORMAT_VERSION:
            raise BankFormatError(
                f"{jpath}: unsupported format_version {ver!r} "
                f"(this nnfdi reads 1..{BANK_FORMAT_VERSION})"
            )
        index = doc.get("arrays")
        if not isinstance(index, dict):
            raise BankFormatError(f"{jpath}: missing or invalid 'arrays' index")
        arrays = _read_npz(npath, index)
        try:
            models = []
            for mm in doc["models"]:
                prefix = mm["array_prefix"]
                arrs = {n[len(prefix) :]: a for n, a in arrays.items() if n.startswith(prefix)}
                model = NARXModel.from_dict({"meta": mm["model"], "arrays": arrs})
                models.append(
                    BankModel(
                        fault_number=int(mm["fault_number"]),
                        model=model,
                        strength=None if mm["strength"] is None else float(mm["strength"]),
                        data_settings=dict(mm["data_settings"]),
                    )
                )
            calibration = _decode(doc["calibration"], arrays)
            return cls(
                models,
                residual_mode=doc["residual_mode"],
                calibration=calibration,
                settings=doc["settings"],
                strength_grid=doc.get("strength_grid"),
            )
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
            if isinstance(e, BankFormatError):
                raise
            raise BankFormatError(f"{jpath}: invalid content ({type(e).__name__}: {e})") from e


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
        ny = len(self._ev.outputs)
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

    def update(self, u, y):
        """Process one sample; residuals of shape ``(n_models, n_grid, n_outputs)``."""
        return self._inner.update(u, y)[..., self._columns, :]


# ----------------------------------------------------------------------------- helpers
def _check_grid(grid):
    if grid is None:
        return None
    g = np.asarray(grid, dtype=np.float64)
    if g.ndim != 1 or g.size == 0 or not np.all(np.isfinite(g)):
        raise ValueError(f"strength_grid must be a non-empty 1-D sequence of reals, got {grid!r}")
    if np.any(g < 0) or np.any(g > 1) or np.any(np.diff(g) <= 0):
        raise ValueError(f"strength_grid must increase strictly within [0, 1], got {grid!r}")
    return g


def _creator():
    try:
        from nnfdi import __version__
    except ImportError:  # pragma: no cover
        __version__ = "unknown"
    return f"nnfdi {__version__}"


def _sha(arr) -> str:
    return hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest()


def _atomic_write(target: Path, writer):
    fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            writer(f)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _umask():
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _check_json(obj, what):
    try:
        json.dumps(obj, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what} must be JSON-able (finite floats, str keys): {e}") from e
    return obj


def _encode(obj, arrays, prefix, where):
    """JSON-able form of a calibration value; arrays go to ``arrays``."""
    if isinstance(obj, np.ndarray):
        name = f"{prefix}/{len([k for k in arrays if k.startswith(prefix + '/')])}"
        while name in arrays:
            name += "_"
        arrays[name] = obj
        return {"__ndarray__": name}
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise ValueError(f"{where}: keys must be str, got {k!r}")
            if k in ("__ndarray__", "__float__"):
                raise ValueError(f"{where}: key {k!r} is reserved")
            out[k] = _encode(v, arrays, prefix, f"{where}[{k!r}]")
        return out
    if isinstance(obj, (list, tuple)):
        return [_encode(v, arrays, prefix, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, float) and not math.isfinite(obj):
        return {"__float__": repr(obj)}
    if obj is None or isinstance(obj, (str, bool, int, float)):
        return obj
    raise ValueError(f"{where}: unsupported value of type {type(obj).__name__}")


def _decode(obj, arrays):
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return arrays[obj["__ndarray__"]]
        if set(obj) == {"__float__"}:
            return float(obj["__float__"])
        return {k: _decode(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_decode(v, arrays) for v in obj]
    return obj


def _read_npz(npath, index):
    try:
        with open(npath, "rb") as fh:
            data = fh.read()
    except OSError as e:
        raise BankFormatError(f"{npath}: cannot read ({e.strerror or e})") from e
    import io

    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            names = set(z.files)
            missing = sorted(set(index) - names)
            if missing:
                raise BankFormatError(f"{npath}: missing arrays {missing[:5]}")
            extra = sorted(names - set(index))
            if extra:
                raise BankFormatError(f"{npath}: unexpected arrays {extra[:5]}")
            arrays = {name: z[name] for name in index}
    except BankFormatError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as e:
        raise BankFormatError(f"{npath}: damaged or not an NPZ file ({e})") from e
    for name, info in index.items():
        arr = arrays[name]
        try:
            dtype, shape, sha = info["dtype"], tuple(info["shape"]), info["sha256"]
        except (KeyError, TypeError) as e:
            raise BankFormatError(f"{npath}: invalid index entry for {name!r}") from e
        if arr.dtype.str != dtype or arr.shape != shape:
            raise BankFormatError(
                f"{npath}: array {name!r} has dtype {arr.dtype.str} shape {arr.shape}, "
                f"expected {dtype} {shape}"
            )
        if _sha(arr) != sha:
            raise BankFormatError(f"{npath}: checksum mismatch for array {name!r}")
    return arrays


# ----------------------------------------------------------------------------- training
def _resolve_strengths(fault_numbers, strengths):
    if strengths is None:
        return [None] * len(fault_numbers)
    if _is_real(strengths):
        return [None if f == 0 else float(strengths) for f in fault_numbers]
    if isinstance(strengths, dict):
        return [None if strengths.get(f) is None else float(strengths[f]) for f in fault_numbers]
    s = list(strengths)
    if len(s) != len(fault_numbers):
        raise ValueError(f"strengths has {len(s)} entries for {len(fault_numbers)} fault numbers")
    return [None if v is None else float(v) for v in s]


def _nan_to_none(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _train_one(records_for, fault_number, narx_params, fractions):
    """Train NNFM(fault_number); returns plain data (runs in worker processes)."""
    records = records_for(fault_number)
    if hasattr(records, "columns"):
        records = [records]
    records = list(records)
    if not records:
        raise ValueError(f"records_for({fault_number}) returned no records")
    train, val, test = _split_records(records, fractions)
    model = NARXModel(**narx_params).fit(train, val or None)
    data_settings = {
        "fractions": [float(f) for f in fractions],
        "n_records": len(records),
        "n_samples": [len(r) for r in records],
        "train_mse": _nan_to_none(model.mse(train)),
        "val_mse": _nan_to_none(model.mse(val)) if val else None,
        "test_mse": _nan_to_none(model.mse(test)) if test else None,
        "random_state": narx_params["random_state"],
    }
    return fault_number, model.to_dict(), data_settings


def train_bank(
    records_for,
    fault_numbers,
    strengths=None,
    hidden_layer_sizes=D.HIDDEN_LAYER_SIZES,
    outputs=OUTPUT_COLUMNS,
    feedback_outputs=None,
    input_lags=D.INPUT_LAGS,
    output_lags=D.OUTPUT_LAGS,
    separate_outputs=D.SEPARATE_OUTPUTS,
    flow_from_position=D.FLOW_FROM_POSITION,
    pressure_taps=D.PRESSURE_TAPS,
    n_restarts=D.N_RESTARTS,
    combine_restarts=D.COMBINE_RESTARTS,
    strength_input=False,
    strength_grid=None,
    fractions=(0.7, 0.15, 0.15),
    lm_params=None,
    residual_mode="series-parallel",
    settings=None,
    jobs=1,
    random_state=0,
    progress=None,
) -> ModelBank:
    """Train NNFM(i) for each fault number and assemble a bank.

    Parameters
    ----------
    records_for : callable
        ``records_for(fault_number) -> list of DataFrame`` (columns ``CV, P1,
        P2, T1`` and the outputs): the training records of that model, with the fault
        present from t = 0. Must be picklable when ``jobs > 1`` (a top-level
        function or a ``functools.partial`` of one).
    fault_numbers : sequence of int >= 0
        Models to train, 0 for fault-free; bank order follows this sequence.
    strengths : None, float, dict or sequence, default None
        Fault strength of each model's data (metadata only): one value for all
        faulty models, a dict by fault number or one entry per fault number.
    hidden_layer_sizes, outputs, feedback_outputs, input_lags, output_lags
        ``NARXModel`` structure (defaults: ``nnfdi.defaults``, as ``NARXModel``).
    separate_outputs, flow_from_position, pressure_taps
        ``NARXModel`` structure.
    n_restarts : int >= 1
        Networks trained per output of each model (``NARXModel``).
    combine_restarts : {"best", "mean"}
        Keep the restart with the lowest validation MSE, or the mean of all
        restarts as one network (``NARXModel``).
    strength_input : bool, default False
        Strength-aware faulty models (``NARXModel(strength_input=True)``):
        ``records_for(i)`` must then give records with a ``strength``
        column. NNFM(0) is never strength-aware.
    strength_grid : sequence of float or None
        Strengths at which the bank evaluates the strength-aware models
        (needed with ``strength_input``).
    fractions : sequence of float, default (0.7, 0.15, 0.15)
        Contiguous train / validation / test split of each record.
    lm_params : dict or None
        Levenberg-Marquardt parameters (keys of ``nnfdi.nn.LM_DEFAULTS``).
    residual_mode : {"series-parallel", "parallel"}
        Default mode of the bank.
    settings : dict or None
        Extra JSON-able bank settings; the training settings are stored under
        ``settings["training"]``.
    jobs : int, default 1
        Worker processes (``ProcessPoolExecutor`` with the spawn start method).
    random_state : int >= 0, default 0
        Model ``i`` is seeded with ``derive_seed(random_state, i)``, so results
        do not depend on ``jobs``.
    progress : callable or None
        ``progress(done, total, label)`` after each model.

    Returns
    -------
    ModelBank
    """
    fault_numbers = [int(f) for f in fault_numbers]
    if not fault_numbers:
        raise ValueError("fault_numbers must not be empty")
    for f in fault_numbers:
        fault_label(f)
    if len(set(fault_numbers)) != len(fault_numbers):
        raise ValueError(f"fault_numbers must be distinct, got {fault_numbers}")
    if not _is_int(jobs) or jobs < 1:
        raise ValueError(f"parameter 'jobs' must be an int >= 1, got {jobs!r}")
    if not _is_int(random_state) or random_state < 0:
        raise ValueError(f"parameter 'random_state' must be an int >= 0, got {random_state!r}")
    _check_mode(residual_mode)
    strengths = _resolve_strengths(fault_numbers, strengths)
    lm = dict(LM_DEFAULTS)
    if lm_params:
        unknown = set(lm_params) - set(LM_DEFAULTS)
        if unknown:
            raise ValueError(f"unknown lm_params {sorted(unknown)}")
        lm.update(lm_params)
    outputs, n_feedback = check_outputs(outputs, feedback_outputs)
    base = {
        "hidden_layer_sizes": tuple(int(h) for h in hidden_layer_sizes),
        "outputs": outputs,
        "feedback_outputs": outputs[:n_feedback],
        "input_lags": tuple(int(v) for v in input_lags),
        "output_lags": tuple(int(v) for v in output_lags),
        "separate_outputs": bool(separate_outputs),
        "flow_from_position": bool(flow_from_position),
        "pressure_taps": _check_taps(pressure_taps),
        "n_restarts": n_restarts,
        "combine_restarts": combine_restarts,
        **lm,
    }
    NARXModel(**base)._validate_params()
    base["n_restarts"] = int(base["n_restarts"])  # numpy ints are not JSON
    if not isinstance(strength_input, (bool, np.bool_)):
        raise ValueError(f"parameter 'strength_input' must be a bool, got {strength_input!r}")
    strength_grid = _check_grid(strength_grid)
    if strength_input and strength_grid is None:
        raise ValueError("strength_input=True needs a strength_grid")
    tasks = [
        (
            f,
            {
                **base,
                "strength_input": bool(strength_input and f != 0),
                "random_state": derive_seed(random_state, f),
            },
            tuple(fractions),
        )
        for f in fault_numbers
    ]
    total = len(tasks)
    results = {}
    if jobs == 1 or total == 1:
        for done, (f, params, fr) in enumerate(tasks, start=1):
            results[f] = _train_one(records_for, f, params, fr)
            if progress is not None:
                progress(done, total, fault_label(f))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, total), mp_context=ctx) as ex:
            futs = {ex.submit(_train_one, records_for, f, params, fr): f for f, params, fr in tasks}
            for done, fut in enumerate(as_completed(futs), start=1):
                f = futs[fut]
                results[f] = fut.result()
                if progress is not None:
                    progress(done, total, fault_label(f))
    models = []
    for f, s in zip(fault_numbers, strengths, strict=True):
        _, mdict, ds = results[f]
        models.append(
            BankModel(
                fault_number=f,
                model=NARXModel.from_dict(mdict),
                strength=s,
                data_settings=ds,
            )
        )
    training = {
        **{k: (list(v) if isinstance(v, tuple) else v) for k, v in base.items()},
        "strength_input": bool(strength_input),
        "fractions": [float(x) for x in fractions],
        "random_state": int(random_state),
        "seeds": {str(f): derive_seed(random_state, f) for f in fault_numbers},
    }
    bank_settings = dict(settings or {})
    bank_settings["training"] = training
    return ModelBank(
        models,
        residual_mode=residual_mode,
        settings=bank_settings,
        strength_grid=strength_grid if strength_input else None,
    )
