"""Contracts of the decision engine: the bank protocol, names and exceptions.

The decision engine of `nnfdi.fdi` consumes residuals of a bank of neural
models of behaviour (NNFM(0) for the fault-free behaviour, NNFM(i) for fault
f_i). It only relies on the small protocol :class:`ResidualBank` below, so any
object with these members can be diagnosed.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from nnfdi.schema import INPUT_COLUMNS, OUTPUT_COLUMNS, RECORD_COLUMNS, record_columns

__all__ = [
    "RECORD_COLUMNS",
    "INPUT_COLUMNS",
    "OUTPUT_COLUMNS",
    "FAULT_FREE",
    "CALIBRATION_KEY",
    "CALIBRATION_FORMAT",
    "ResidualBank",
    "ResidualStreamer",
    "FusableGradedStreamer",
    "FusableStreamer",
    "RecordError",
    "MissingColumnError",
    "SamplingPeriodError",
    "TimeGapError",
    "OutOfRangeError",
    "NotCalibratedError",
    "CalibrationError",
    "MissingSampleWarning",
    "bank_outputs",
    "entry_names",
    "record_columns",
]

# The columns of a record (``nnfdi.schema``); residual index k follows a bank's ``outputs``
# (k = 0: X, k = 1: F, k = 2: Ps' when the bank has it).
#: Label of the fault-free model NNFM(0) and of the fault-free signature.
FAULT_FREE = "fault-free"
#: Key of the decision-engine section in ``bank.calibration``.
CALIBRATION_KEY = "fdi"
#: Format tag stored in that section.
CALIBRATION_FORMAT = "nnfdi.fdi/1"


def bank_outputs(bank) -> tuple[str, ...]:
    """The outputs of a bank's residuals, in order: ``bank.outputs``, else ("X", "F")."""
    return tuple(getattr(bank, "outputs", OUTPUT_COLUMNS))


def entry_names(outputs=OUTPUT_COLUMNS):
    """Names of the 2n signature entries for outputs ``outputs``.

    Parameters
    ----------
    outputs : sequence of str
        Output names, in residual order.

    Returns
    -------
    list of str
        ``[y1 + "+", y1 + "-", y2 + "+", ...]``: entry 2k is "r_k0 went above
        +S_k0", entry 2k + 1 is "r_k0 went below -S_k0".

    Examples
    --------
    >>> entry_names(("X", "F"))
    ['X+', 'X-', 'F+', 'F-']
    """
    names = []
    for name in outputs:
        names.extend([f"{name}+", f"{name}-"])
    return names


@runtime_checkable
class ResidualStreamer(Protocol):
    """One-sample-at-a-time residual generator of a bank."""

    def update(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Residuals (n_models, n_outputs) of one sample of inputs u and outputs y."""

    def reset(self) -> None:
        """Forget the models' past (start a new record)."""


@runtime_checkable
class FusableStreamer(ResidualStreamer, Protocol):
    """A streamer whose one-stream step the monitor may run inside its compiled decision kernel.

    The streamers of ``nnfdi.nn`` banks of fixed-strength models follow it;
    :class:`~nnfdi.fdi.Monitor` then evaluates the models and the decision in
    one compiled call per sample (``nnfdi.fdi._fused``), with results equal to
    ``update`` followed by the decision. Any other streamer goes through
    ``update``.
    """

    def one_stream_kernel(self) -> tuple:
        """``(fc, ic, state, control)``: the flattened bank (read only) and a fresh state
        of one stream, which ``nnfdi.nn.bank_step(u, y, out, fc, ic, state, control)``
        advances by one sample (writing the estimates to ``out``)."""


@runtime_checkable
class FusableGradedStreamer(FusableStreamer, Protocol):
    """A :class:`FusableStreamer` of a bank of strength-aware models.

    The streamers of ``nnfdi.nn`` banks of strength-aware models follow it: their
    step writes the estimates of every model at every strength of the grid, and
    :class:`~nnfdi.fdi.Monitor` runs it, the strength estimate and the decision in
    one compiled call per sample.

    Attributes
    ----------
    grid_columns : ndarray of int64, shape (n_models, n_grid)
        The row of the step's estimates of model m at grid strength g.
    n_estimates : int
        Rows of estimates the step writes.
    """

    grid_columns: np.ndarray
    n_estimates: int


@runtime_checkable
class ResidualBank(Protocol):
    """What the decision engine needs from a model bank.

    Attributes
    ----------
    fault_numbers : list of int
        0 for the fault-free model NNFM(0), i for the model of fault f_i.
    fault_labels : list of str
        ``"fault-free"``, ``"f1"``, ... in model order.
    max_lag : int
        Residuals are NaN for the first ``max_lag`` samples.
    calibration : dict
        JSON-able dictionary saved with the bank; the decision engine keeps
        its thresholds and signature table under ``calibration["fdi"]``.

    Notes
    -----
    A bank of strength-aware models also has ``strength_grid`` (the
    strengths its faulty models are evaluated at, an array of shape
    (n_grid,); None or absent for a fixed-strength bank), ``graded`` (bool
    array of shape (n_models,): which models are strength-aware),
    ``grid_residuals(record, mode=None)`` of shape (n_samples, n_models,
    n_grid, n_outputs), and a ``streamer`` whose ``update`` returns
    (n_models, n_grid, n_outputs); the decision block then estimates each
    model's strength (:class:`~nnfdi.fdi.StrengthEstimator`).
    """

    fault_numbers: list
    fault_labels: list
    max_lag: int
    calibration: dict

    def __len__(self) -> int: ...

    def residuals(self, record: Any, mode: Any = None) -> np.ndarray:
        """Residuals of shape (n_samples, n_models, n_outputs), measured minus estimate."""

    def streamer(self, mode: Any = None) -> ResidualStreamer:
        """A streaming residual generator equal to :meth:`residuals` sample by sample."""


class RecordError(ValueError):
    """A record cannot be diagnosed as given."""


class MissingColumnError(RecordError):
    """A record lacks one of the columns t, CV, P1, P2, T1, X, F."""


class SamplingPeriodError(RecordError):
    """Time is not increasing on the grid of the sampling period."""


class TimeGapError(RecordError):
    """Samples are missing from the time grid and gap filling is off."""


class OutOfRangeError(RecordError):
    """A normalised transducer output lies outside [0, 1] (plus tolerance)."""


class NotCalibratedError(ValueError):
    """The bank carries no thresholds or signature table for the decision engine."""


class CalibrationError(ValueError):
    """Calibration data are inconsistent with the bank or with each other."""


class MissingSampleWarning(UserWarning):
    """Some samples of a record were NaN or absent; they are flagged and skipped."""
