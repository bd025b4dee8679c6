"""Bank of NARX models NNFM(0..p): the container and its residuals.

The bank's streaming evaluator is in ``_bank_streaming``, its file format in
``_bank_format`` and its training in ``_bank_training``; this module re-exports
them.

NNFM(0) models the fault-free actuator, NNFM(i) the actuator with fault ``f_i``.
All models of a bank share their lags; models with the same structure are
evaluated together by one compiled kernel, in batch and in streaming.
"""

from __future__ import annotations

import copy
import numbers
from dataclasses import dataclass, field, replace

import numpy as np

from ._bank_format import BANK_FORMAT, BANK_FORMAT_VERSION, BankFormatError, read_bank, write_bank
from ._bank_streaming import BankStreamer, GradedBankStreamer
from ._estimator import _is_int
from ._evaluator import RESIDUAL_MODES, NARXEvaluator, _check_mode
from ._narx import NARXModel
from ._regressors import record_arrays

__all__ = [
    "BANK_FORMAT",
    "BANK_FORMAT_VERSION",
    "BankFormatError",
    "BankModel",
    "BankPlan",
    "BankStreamer",
    "GradedBankStreamer",
    "ModelBank",
    "fault_label",
    "plan_bank",
    "train_bank",
]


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
    ageing_model : NARXModel or None
        An age-aware NNFM(0): a ``NARXModel(strength_input=True)`` of the
        fault-free plant whose last input is the age of the plant's
        servomotor chamber in [0, 1] (``nnfdi.damadics.simulator.chamber_age``) instead
        of a fault strength. :meth:`at_age` gives the bank of an older plant;
        the decision block estimates the age online
        (``nnfdi.fdi.ChamberAgeTracker``). None (a bank without one): NNFM(0)
        is the fault-free model at every age.
    age_handover : float in [0, 1], default 0
        With an ``ageing_model``, the age from which it is NNFM(0): below it,
        the NNFM(0) of ``models``, trained on the young plant; from it, the
        ageing model at the plant's age. With 0, the bank's NNFM(0) is the
        ageing model at age 0 (that of ``models`` is replaced).
    fault_ageing_models : dict of int to NARXModel, optional
        With an ``ageing_model``, age-aware faulty models: for a fault number
        of a strength-aware model of ``models``, a ``NARXModel(strength_input=True,
        age_input=True)`` of the same structure, trained on plants of many
        chamber ages. From ``age_handover`` on, :meth:`at_age` gives that
        fault's model at the plant's age, as it gives NNFM(0)'s; the decision
        block also estimates the age from them while a fault is present.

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
    ageing_model : NARXModel or None
    age_handover : float
    fault_ageing_models : dict of int to NARXModel
        Empty without age-aware faulty models.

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
        ageing_model=None,
        age_handover=0.0,
        fault_ageing_models=None,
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
            raise ValueError(
                "the fault-free model NNFM(0) cannot be strength-aware (an age-aware NNFM(0) "
                "is the bank's ageing_model)"
            )
        self.ageing_model = ageing_model
        self.age_handover = _check_age(age_handover, "age_handover")
        if ageing_model is not None:
            if not isinstance(ageing_model, NARXModel) or not ageing_model.strength_input:
                raise ValueError("ageing_model must be a NARXModel with strength_input=True")
            if 0 not in nums:
                raise ValueError("a bank with an ageing_model needs an NNFM(0)")
            i0 = nums.index(0)
            if self.age_handover == 0.0:
                # NNFM(0) is the ageing model at age 0, computed here, so that the bank at
                # any age (at_age) differs from this one in NNFM(0)'s first-layer biases only
                models[i0] = replace(models[i0], model=ageing_model.at_strength(0.0))
            elif not _same_layout(models[i0].model, ageing_model.at_strength(0.0)):
                # the handover writes the ageing model over NNFM(0)'s parameters in place
                raise ValueError(
                    "the ageing model must have NNFM(0)'s structure (layers, lags, outputs, "
                    "pressure taps and restarts) to take over from it"
                )
        self.fault_ageing_models = self._check_fault_ageing(models, nums, fault_ageing_models)
        if self.age_handover == 0.0:
            for f, model in self.fault_ageing_models.items():
                i = nums.index(f)
                models[i] = replace(models[i], model=model.at_age(0.0))
        virtual, columns, firsts = [], [], []
        n_grid = 1 if self.strength_grid is None else self.strength_grid.size
        for bm, graded in zip(models, self.graded, strict=True):
            first = len(virtual)
            firsts.append(first)
            if graded:
                # every piece of a split model at every grid strength, of which the bank reads
                # each strength's own piece: all leaders then have as many followers, which
                # the kernel copies their first-layer sums to in blocks
                for piece in _pieces(bm.model):
                    virtual.extend(piece.at_strength(g) for g in self.strength_grid)
                piece_of = [bm.model._piece_of(g) for g in self.strength_grid]
                columns.append([first + k * n_grid + g for g, k in enumerate(piece_of)])
            else:
                virtual.append(bm.model)
                columns.append([first] * n_grid)
        self._columns = np.array(columns, dtype=np.int64)
        self._first_virtual = firsts
        self._virtual = virtual
        self._evaluator = NARXEvaluator(virtual)
        self._age_fold = None

    def _check_fault_ageing(self, models, nums, fault_ageing_models):
        """The age-aware faulty models as a dict, checked against the bank's models."""
        if not fault_ageing_models:
            return {}
        if self.ageing_model is None:
            raise ValueError("age-aware faulty models need an ageing_model (an age-aware NNFM(0))")
        out = {}
        for f, model in dict(fault_ageing_models).items():
            f = int(f)
            if f == 0 or f not in nums or not self.graded[nums.index(f)]:
                raise ValueError(
                    f"fault_ageing_models: {fault_label(f)} is not a strength-aware faulty "
                    "model of the bank"
                )
            if not isinstance(model, NARXModel) or not model.age_input:
                raise ValueError(
                    f"fault_ageing_models: the model of {fault_label(f)} must be a NARXModel "
                    "with age_input=True"
                )
            own = models[nums.index(f)].model
            if tuple(model.strength_breaks_) != tuple(own.strength_breaks_):
                raise ValueError(
                    f"fault_ageing_models: the model of {fault_label(f)} changes piece at the "
                    f"strengths {list(model.strength_breaks_)}, the bank's model of that fault "
                    f"at {list(own.strength_breaks_)}; they must be the same"
                )
            # a strength in every piece: at 0, at each break (the end of its piece) and at 1
            young_at = model.at_age(0.0)
            for strength in (0.0, *own.strength_breaks_, 1.0):
                if not _same_layout(own.at_strength(strength), young_at.at_strength(strength)):
                    raise ValueError(
                        f"fault_ageing_models: the model of {fault_label(f)} must have the "
                        "structure of the bank's model of that fault"
                    )
            out[f] = model
        return out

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
        U, Y = record_arrays(record, self.outputs)
        return self._grid_estimates(U, Y, mode, start)

    def _grid_estimates(self, U, Y, mode=None, start=None):
        """:meth:`grid_estimates` of a record's arrays (``record_arrays``)."""
        parallel = self._mode(mode)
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

    def streamer(self, mode=None, private=False):
        """Sample-by-sample residual computation (see ``BankStreamer``).

        Parameters
        ----------
        mode : {"series-parallel", "parallel"} or None
            None uses ``residual_mode``.
        private : bool, default False
            The streamer gets its own copy of the flattened bank, which its
            user may change in place (the age-dependent parameters of
            :meth:`age_parameters`) without changing this bank.

        Returns
        -------
        BankStreamer or GradedBankStreamer
            The latter for a bank with strength-aware models: residuals per
            model and strength.
        """
        evaluator = self._evaluator
        if private:
            evaluator = copy.copy(evaluator)
            evaluator.fc = evaluator.fc.copy()
        if self.strength_grid is not None:
            return GradedBankStreamer(evaluator, self._mode(mode), self._columns)
        return BankStreamer(evaluator, self._mode(mode))

    # ------------------------------------------------------------------ the plant's age
    def at_age(self, age):
        """The bank of a plant whose chamber has aged to ``age``.

        Parameters
        ----------
        age : float in [0, 1]
            Chamber age (``nnfdi.damadics.simulator.chamber_age``).

        Returns
        -------
        ModelBank
            The same models and calibration, NNFM(0) the ageing model at
            ``age``, and so the faulty models of ``fault_ageing_models``; this
            bank itself at age 0, and below ``age_handover``.
        """
        if self.ageing_model is None:
            raise ValueError("at_age needs a bank with an ageing_model")
        age = _check_age(age)
        if age == 0.0 or not self.aged(age):
            return self
        i0 = self.index_of(0)
        models = list(self.models)
        models[i0] = replace(models[i0], model=self.ageing_model.at_strength(age))
        for f, model in self.fault_ageing_models.items():
            i = self.index_of(f)
            models[i] = replace(models[i], model=model.at_age(age))
        bank = ModelBank(models, residual_mode=self.residual_mode, calibration=self.calibration,
                         settings=self.settings, strength_grid=self.strength_grid)  # fmt: skip
        # given to the constructor, the ageing models would put the bank back at age 0
        bank.ageing_model = self.ageing_model
        bank.age_handover = self.age_handover
        bank.fault_ageing_models = self.fault_ageing_models
        return bank

    def aged(self, age):
        """Whether NNFM(0) is the ageing model at ``age`` (at or past ``age_handover``)."""
        return self.ageing_model is not None and age >= self.age_handover

    def age_parameters(self, age):
        """Where and what NNFM(0)'s parameters at ``age`` are in the flattened bank.

        Parameters
        ----------
        age : float in [0, 1]

        Returns
        -------
        positions : ndarray of int64
            The entries of the bank kernel's ``fc`` buffer that depend on the
            age: NNFM(0)'s first-layer biases, and with an ``age_handover``
            every entry in which NNFM(0) and the ageing model differ; the same
            for the models of ``fault_ageing_models``.
        values : ndarray of float64
            Their values at ``age``: writing them into a copy of this bank's
            ``fc`` gives exactly the buffer of :meth:`at_age`, up to rounding
            with age-aware faulty models (the age-dependent entries from those
            at ages 0 and 1, on the line between).
        """
        if self.ageing_model is None:
            raise ValueError("age_parameters needs a bank with an ageing_model")
        age = _check_age(age)
        if self.fault_ageing_models:
            full, at_zero, slope = self._all_age_positions()
            if not self.aged(age):
                return full, self._evaluator.fc[full]
            # the age enters every age-dependent entry linearly: those of the bank at ages 0
            # and 1 give them at any age, up to rounding (at_age folds the age in instead)
            return full, at_zero + age * slope
        if not self.aged(age):
            return self._age_parameters(NARXEvaluator([self.models[self.index_of(0)].model]).fc)
        return self._age_parameters(NARXEvaluator([self.ageing_model.at_strength(age)]).fc)

    def _aged_virtual(self, age):
        """The networks the bank evaluates, of a plant of ``age`` (the handover aside)."""
        virtual = list(self._virtual)
        virtual[int(self._columns[self.index_of(0), 0])] = self.ageing_model.at_strength(age)
        n_grid = self.strength_grid.size
        for f, model in self.fault_ageing_models.items():
            first = self._first_virtual[self.index_of(f)]
            # a twin changes piece where its faulty model does (_check_fault_ageing)
            for k, piece in enumerate(_pieces(model.at_age(age))):
                for g, strength in enumerate(self.strength_grid):
                    virtual[first + k * n_grid + g] = piece.at_strength(float(strength))
        return virtual

    def _all_age_positions(self):
        """With age-aware faulty models: the entries of ``fc`` that depend on the age, their
        values at age 0 and their change from age 0 to age 1."""
        if self._age_fold is None:
            # an entry equal in this bank and in the bank at ages 0 and 1 is equal at every
            # age, since each age-dependent entry is linear in the age
            young = self._evaluator
            flat = [NARXEvaluator(self._aged_virtual(age)) for age in (0.0, 1.0)]
            if any(e.fc.shape != young.fc.shape or not np.array_equal(e.ic, young.ic)
                   for e in flat):  # fmt: skip
                raise RuntimeError("the age-aware models do not fit the bank's layout")
            full = np.flatnonzero((young.fc != flat[0].fc) | (flat[0].fc != flat[1].fc))
            at_zero = flat[0].fc[full]
            self._age_fold = (full, at_zero, flat[1].fc[full] - at_zero)
        return self._age_fold

    def _evaluator_copy(self):
        """A compiled evaluator of this bank's networks with a buffer of its own, into which
        :meth:`age_parameters` can be written."""
        evaluator = copy.copy(self._evaluator)
        evaluator.fc = self._evaluator.fc.copy()
        return evaluator

    def _age_parameters(self, alone_fc):
        """:meth:`age_parameters` from the flattened NNFM(0) alone at that age."""
        if self._age_fold is None:
            # the age-dependent entries of the whole bank and of NNFM(0) alone come in the
            # same order (NNFM(0)'s networks in their stage order), so that the small
            # evaluator of NNFM(0) gives the values to write; an entry equal in the bank's
            # NNFM(0) and in the ageing model at ages 0 and 1 is equal at every age
            column = int(self._columns[self.index_of(0), 0])
            flat_bank = [self._evaluator.fc]
            flat_alone = [NARXEvaluator([self._virtual[column]]).fc]
            for age in (0.0, 1.0):
                model = self.ageing_model.at_strength(age)
                virtual = list(self._virtual)
                virtual[column] = model
                flat_bank.append(NARXEvaluator(virtual).fc)
                flat_alone.append(NARXEvaluator([model]).fc)
            full = np.flatnonzero((flat_bank[0] != flat_bank[1]) | (flat_bank[1] != flat_bank[2]))
            own = np.flatnonzero(
                (flat_alone[0] != flat_alone[1]) | (flat_alone[1] != flat_alone[2])
            )
            if full.size != own.size or any(
                not np.array_equal(b[full], a[own])
                for b, a in zip(flat_bank, flat_alone, strict=True)
            ):
                raise RuntimeError("NNFM(0)'s age-dependent parameters could not be located")
            self._age_fold = (full, own)
        full, own = self._age_fold
        return full, alone_fc[own]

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
        write_bank(self, path)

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
        return read_bank(path, cls)


# ----------------------------------------------------------------------------- helpers
def _check_age(age, name="age") -> float:
    if isinstance(age, bool) or not isinstance(age, numbers.Real) or not 0.0 <= age <= 1.0:
        raise ValueError(f"{name} must be a real in [0, 1], got {age!r}")
    return float(age)


def _same_layout(first, second) -> bool:
    """Whether two fault-free models flatten to buffers of the same layout."""
    a, b = NARXEvaluator([first]), NARXEvaluator([second])
    return a.fc.shape == b.fc.shape and np.array_equal(a.ic, b.ic)


def _pieces(model):
    """The strength-aware models of a model's pieces: its own, or itself if it has one."""
    return list(getattr(model, "pieces_", None) or [model])


def _check_grid(grid):
    if grid is None:
        return None
    g = np.asarray(grid, dtype=np.float64)
    if g.ndim != 1 or g.size == 0 or not np.all(np.isfinite(g)):
        raise ValueError(f"strength_grid must be a non-empty 1-D sequence of reals, got {grid!r}")
    if np.any(g < 0) or np.any(g > 1) or np.any(np.diff(g) <= 0):
        raise ValueError(f"strength_grid must increase strictly within [0, 1], got {grid!r}")
    return g


# the training assembles a ModelBank: imported last, once the classes exist
from ._bank_training import BankPlan, plan_bank, train_bank  # noqa: E402
