"""A bank composed of a plant's own models and a simulator's fault effects.

A plant with fault-free history and no faulty records gets its fault-free model NNFM(0)
from its own data; its faulty models take the simulator's *fault effects*, the difference
between the simulator's faulty and fault-free models evaluated on the plant's record:

    estimate_i,plant = estimate_0,plant + (estimate_i,sim - estimate_0,sim)

or, in residuals, ``r_i = r_0,plant + (r_i,sim - r_0,sim)``, per strength of the grid for
strength-aware models; by default the simulator's fault-free estimate is that of the faulty
model itself at strength 0 (``reference="zero-strength"``). :class:`ComposedBank` follows
the decision engine's ``ResidualBank`` protocol (``nnfdi.fdi.base``) in batch and in
streaming, and is saved as a folder: a JSON manifest (``composed.json``), the calibration's
arrays (``calibration.npz``) and the two banks written by ``ModelBank.save`` in the
subfolders ``plant`` and ``effects``. The assumption behind it and its limits are in
docs/plant-data-models.md.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from ._bank_format import (
    BankFormatError,
    _atomic_write,
    _check_json,
    _creator,
    _decode,
    _encode,
    _read_npz,
    _sha,
    read_manifest,
)
from ._estimator import _is_int
from ._evaluator import _check_mode
from ._regressors import INPUT_COLUMNS, record_arrays
from .bank import BankModel, ModelBank, fault_label

__all__ = [
    "COMPOSED_FORMAT",
    "COMPOSED_FORMAT_VERSION",
    "COMPOSED_MANIFEST",
    "REFERENCES",
    "ComposedBank",
    "ComposedStreamer",
]

#: Name written in the manifest to identify the format.
COMPOSED_FORMAT = "nnfdi-composed-bank"
#: Version of the composed-bank format written by this code.
COMPOSED_FORMAT_VERSION = 1
#: File name of the manifest in a composed bank's folder.
COMPOSED_MANIFEST = "composed.json"
_ARRAYS = "calibration.npz"
_PLANT, _EFFECTS = "plant", "effects"
_SUB_MANIFEST = "bank.json"
#: What a composed fault's effect is taken against (``ComposedBank(reference=...)``).
REFERENCES = ("fault-free", "zero-strength")


class ComposedBank:
    """NNFM(0) of a plant with the fault effects of a simulator's bank.

    Parameters
    ----------
    plant_bank : ModelBank
        Models trained on the plant's records: NNFM(0), and NNFM(i) for the
        faults the plant has faulty records of (used as they are).
    effect_bank : ModelBank
        A bank trained on the simulator (NNFM(0) and faulty models): the
        source of the fault effects ``estimate_i,sim - estimate_0,sim``.
    faults : sequence of int or str, optional
        Faults whose model is composed from ``effect_bank`` (numbers or
        labels ``"f7"``); default every faulty model of ``effect_bank`` that
        ``plant_bank`` has no model of.
    calibration : dict, optional
        The decision engine's calibration (as ``ModelBank.calibration``); this
        bank's own, never the sub-banks'.
    settings : dict, optional
        JSON-able settings (how the bank was made).
    clip_inputs : bool, default True
        Evaluate the simulator's models with each input CV, P1, P2, T1 clipped
        to the range its NNFM(0) was trained on (``effect_input_range``): on a
        plant whose operating point lies outside the simulator's (the Lublin
        actuator's T1 is 0.50, DGen's 0.21-0.22) the networks would
        extrapolate; clipped, the effect is the one at the nearest edge of the
        simulated range. Records inside that range are not changed.
    reference : {"zero-strength", "fault-free"}, default "zero-strength"
        What a fault's effect is taken against. ``"zero-strength"``: for a
        strength-aware model, the same network at strength 0, the simulator's
        fault-free behaviour as that model knows it (``estimate_i,sim(s) -
        estimate_i,sim(0)``); a fixed-strength model keeps NNFM(0).
        ``"fault-free"``: the simulator's NNFM(0) for every model
        (``estimate_i,sim - estimate_0,sim``). The first cancels the
        disagreement of two networks trained apart, which on a plant outside
        the simulated operating region is larger than most fault effects
        (docs/plant-data-models.md has the figures of both).

    Attributes
    ----------
    plant_bank, effect_bank : ModelBank
    composed_faults : list of int
        Fault numbers whose model is composed.
    fault_numbers, fault_labels : list
        0 first, then the faults in increasing order.
    strength_grid : ndarray or None
        The grid of the strength-aware models (both banks must agree on it).
    graded : ndarray of bool, shape (n_models,)
    calibration, settings : dict
    residual_mode : str
        The plant bank's; both banks are evaluated in the same mode.
    effect_input_range : ndarray of shape (2, 4)
        Low and high limits of CV, P1, P2, T1 for the simulator's models
        (infinite where it does not clip).
    clip_inputs : bool
    reference : str
    """

    def __init__(self, plant_bank, effect_bank, faults=None, calibration=None, settings=None,
                 clip_inputs=True, reference="zero-strength"):  # fmt: skip
        for name, b in (("plant_bank", plant_bank), ("effect_bank", effect_bank)):
            if not isinstance(b, ModelBank):
                raise TypeError(f"{name} must be a ModelBank, got {type(b).__name__}")
            if 0 not in b.fault_numbers:
                raise ValueError(f"{name} has no fault-free model NNFM(0)")
        if tuple(plant_bank.outputs) != tuple(effect_bank.outputs):
            raise ValueError(
                f"the plant bank estimates {','.join(plant_bank.outputs)} and the fault-effect "
                f"bank {','.join(effect_bank.outputs)}: train both on the same outputs"
            )
        own = [f for f in plant_bank.fault_numbers if f]
        offered = [f for f in effect_bank.fault_numbers if f]
        if faults is None:
            composed = [f for f in offered if f not in own]
        else:
            composed = [_number(f) for f in faults]
            if len(set(composed)) != len(composed):
                raise ValueError(f"a fault is listed twice in {list(faults)!r}")
            absent = [fault_label(f) for f in composed if f not in offered]
            if absent:
                raise ValueError(f"the fault-effect bank has no model of {', '.join(absent)}")
            clash = [fault_label(f) for f in composed if f in own]
            if clash:
                raise ValueError(
                    f"{', '.join(clash)}: the plant bank has its own model; compose only the others"
                )
        self.plant_bank = plant_bank
        self.effect_bank = effect_bank
        self.composed_faults = sorted(composed)
        self.calibration = {} if calibration is None else calibration
        self.settings = {} if settings is None else settings
        self.clip_inputs = bool(clip_inputs)
        if reference not in REFERENCES:
            raise ValueError(f"reference must be one of {REFERENCES}, got {reference!r}")
        self.reference = reference
        self.residual_mode = plant_bank.residual_mode
        numbers = [0, *sorted(set(own) | set(composed))]
        self._numbers = numbers
        plant_pos, plant_idx, eff_pos, eff_idx, graded = [], [], [], [], []
        for j, f in enumerate(numbers):
            if f == 0 or f in own:
                i = plant_bank.index_of(f)
                plant_pos.append(j)
                plant_idx.append(i)
                graded.append(bool(plant_bank.graded[i]))
            else:
                i = effect_bank.index_of(f)
                eff_pos.append(j)
                eff_idx.append(i)
                graded.append(bool(effect_bank.graded[i]))
        self.graded = np.array(graded, dtype=bool)
        self.strength_grid = self._grid(own, composed) if self.graded.any() else None
        n_grid = 1 if self.strength_grid is None else self.strength_grid.size
        self._plant_pos = np.array(plant_pos, np.int64)
        self._plant_idx = np.array(plant_idx, np.int64)
        self._eff_pos = np.array(eff_pos, np.int64)
        self._eff_idx = np.array(eff_idx, np.int64)
        self._plant0 = plant_bank.index_of(0)
        self._eff0 = effect_bank.index_of(0)
        self._plant_cols = _grid_columns(plant_bank, n_grid)
        self._eff_cols = _grid_columns(effect_bank, n_grid)
        self.effect_input_range = _input_range(effect_bank.models[self._eff0].model)
        if not self.clip_inputs:
            self.effect_input_range = np.array([[-np.inf] * 4, [np.inf] * 4])
        # the reference of each composed fault: a model of the reference bank (NNFM(0) of
        # the simulator first, then the strength-aware composed models at strength 0)
        self._reference_bank = None
        self._ref_idx = np.zeros(len(eff_idx), np.int64)
        if reference == "zero-strength" and eff_idx:
            base = effect_bank.models[self._eff0]
            models = [BankModel(0, base.model)]
            for k, (f, i) in enumerate(zip(self._numbers_of(eff_pos), eff_idx, strict=True)):
                if effect_bank.graded[i]:
                    self._ref_idx[k] = len(models)
                    models.append(BankModel(f, effect_bank.models[i].model.at_strength(0.0)))
            if len(models) > 1:
                self._reference_bank = ModelBank(models, residual_mode=effect_bank.residual_mode)

    def _numbers_of(self, positions):
        return [self._numbers[j] for j in positions]

    def _grid(self, own, composed):
        grids = []
        if any(self.plant_bank.graded[self.plant_bank.index_of(f)] for f in own):
            grids.append(("plant", self.plant_bank.strength_grid))
        if any(self.effect_bank.graded[self.effect_bank.index_of(f)] for f in composed):
            grids.append(("fault-effect", self.effect_bank.strength_grid))
        if len(grids) == 2 and not np.array_equal(grids[0][1], grids[1][1]):
            raise ValueError(
                "the plant bank and the fault-effect bank evaluate their strength-aware models "
                f"on different strength grids ({list(grids[0][1])} and {list(grids[1][1])})"
            )
        return np.array(grids[0][1], dtype=np.float64)

    # ------------------------------------------------------------------ description
    def __len__(self):
        return len(self._numbers)

    def __repr__(self):
        return (
            f"ComposedBank(n_models={len(self)}, faults={self.fault_labels}, "
            f"composed={[fault_label(f) for f in self.composed_faults]}, "
            f"residual_mode={self.residual_mode!r})"
        )

    @property
    def fault_numbers(self) -> list[int]:
        """Fault number of each model: 0, then the faults in increasing order."""
        return list(self._numbers)

    @property
    def fault_labels(self) -> list[str]:
        """Fault label of each model (``"fault-free"``, ``"f1"``, ...)."""
        return [fault_label(f) for f in self._numbers]

    @property
    def max_lag(self) -> int:
        """The larger ``max_lag`` of the two banks; residuals are NaN before it."""
        lags = [self.plant_bank.max_lag]
        if self._eff_pos.size:
            lags.append(self.effect_bank.max_lag)
        return int(max(lags))

    @property
    def outputs(self) -> tuple[str, ...]:
        """Outputs every model estimates (those of both banks): the residuals' last axis."""
        return tuple(self.plant_bank.outputs)

    def index_of(self, fault_number) -> int:
        """Position of the model of ``fault_number`` in the bank."""
        try:
            return self._numbers.index(int(fault_number))
        except ValueError:
            raise KeyError(f"no model for fault number {fault_number}") from None

    def composition(self) -> list[dict]:
        """How each model is made: one dict per model, in bank order.

        Returns
        -------
        list of dict
            ``fault_number``, ``fault`` (label), ``source`` (``"plant"``: a
            model of the plant bank; ``"composed"``: the plant's NNFM(0) plus
            the simulator's fault effect) and ``formula`` (text).
        """
        rows = []
        for f in self._numbers:
            if f in self.composed_faults:
                source, formula = "composed", f"plant NNFM(0) + sim NNFM({f}) - sim NNFM(0)"
                if self._reference_of(f) != 0:
                    formula = f"plant NNFM(0) + sim NNFM({f}) - sim NNFM({f}) at strength 0"
            else:
                source, formula = "plant", f"plant NNFM({f})"
            rows.append({"fault_number": f, "fault": fault_label(f), "source": source,
                         "formula": formula})  # fmt: skip
        return rows

    def _reference_of(self, fault_number) -> int:
        """Index in the reference bank of a composed fault's reference (0: sim NNFM(0))."""
        k = self._numbers_of(self._eff_pos).index(int(fault_number))
        return int(self._ref_idx[k]) if self._reference_bank is not None else 0

    # ------------------------------------------------------------------ batch
    def _mode(self, mode):
        mode = self.residual_mode if mode is None else mode
        _check_mode(mode)
        return mode

    def effect_record(self, record):
        """The record as the simulator's models see it: inputs clipped to
        ``effect_input_range`` (the record itself when nothing is clipped)."""
        lo, hi = self.effect_input_range
        if not self.clip_inputs:
            return record
        U, _ = record_arrays(record, self.outputs)
        clipped = np.clip(U, lo, hi)
        if np.array_equal(clipped, U, equal_nan=True):
            return record
        out = record.copy()
        for k, name in enumerate(INPUT_COLUMNS):
            out[name] = clipped[:, k]
        return out

    def _combine(self, rp, re, rr=None):
        """Composed residuals from the grid residuals of the two banks.

        ``rp`` of shape (..., n_plant, n_grid_plant, n_outputs), ``re`` likewise
        for the fault-effect bank (None when no model is composed), ``rr`` for the
        reference bank of ``reference="zero-strength"`` (one grid column); returns
        (..., n_models, n_grid, n_outputs). Batch and streaming both call it,
        so their results are equal.
        """
        rp = rp[..., self._plant_cols, :]
        lead = rp.shape[:-3]
        n_grid, ny = rp.shape[-2], rp.shape[-1]
        out = np.empty((*lead, len(self), n_grid, ny))
        out[..., self._plant_pos, :, :] = rp[..., self._plant_idx, :, :]
        if self._eff_pos.size:
            re = re[..., self._eff_cols, :]
            base = rp[..., self._plant0 : self._plant0 + 1, :, :]
            if rr is None:
                reference = re[..., self._eff0 : self._eff0 + 1, :, :]
            else:
                reference = rr[..., self._ref_idx, :, :]
            effect = re[..., self._eff_idx, :, :] - reference
            out[..., self._eff_pos, :, :] = base + effect
        return out

    def grid_residuals(self, record, mode=None, start=None):
        """Residuals of every model at every strength of the grid.

        Parameters
        ----------
        record : DataFrame
            Columns ``CV, P1, P2, T1`` and the bank's ``outputs``.
        mode : {"series-parallel", "parallel"} or None
            None uses ``residual_mode``; both banks run in it.
        start : int or None
            As in ``ModelBank.estimates``.

        Returns
        -------
        ndarray of shape (n_samples, n_models, n_grid, n_outputs)
            ``r_0,plant`` for NNFM(0), a plant model's own residuals, and
            ``r_0,plant + (r_i,sim - r_0,sim)`` for a composed model (a
            fixed-strength model repeats along the grid; ``n_grid`` is 1 for a
            bank without strength-aware models).
        """
        mode = self._mode(mode)
        rp = self.plant_bank.grid_residuals(record, mode, start)
        re = rr = None
        if self._eff_pos.size:
            seen = self.effect_record(record)
            re = self.effect_bank.grid_residuals(seen, mode, start)
            if self._reference_bank is not None:
                rr = self._reference_bank.grid_residuals(seen, mode, start)
        return self._combine(rp, re, rr)

    def fault_effects(self, record, strength=None, faults=None, mode=None):
        """The simulator's fault effects on a record: ``estimate_i,sim(s) - reference_i``.

        Evaluated on ``effect_record(record)``, as the composed models take them.

        Parameters
        ----------
        record : DataFrame
        strength : float in [0, 1] or None
            Strength of the strength-aware models (needed when one is asked for);
            a fixed-strength model gives its own.
        faults : sequence of int, optional
            Composed faults (default all of ``composed_faults``).
        mode : str, optional
            As in ``residuals``.

        Returns
        -------
        ndarray of shape (n_samples, n_faults, n_outputs)
            The change of each output the fault brings (NaN during the warm-up).
        """
        faults = list(self.composed_faults if faults is None else [int(f) for f in faults])
        effect = self.effect_bank
        models = [BankModel(0, effect.models[self._eff0].model)]
        pairs = []
        for f in faults:
            if f not in self.composed_faults:
                raise ValueError(f"{fault_label(f)} is not a composed fault of this bank")
            bm = effect.models[effect.index_of(f)]
            model = bm.model
            if model.strength_input:
                if strength is None:
                    raise ValueError(f"{fault_label(f)} is strength-aware: give a strength")
                model = model.at_strength(strength)
            ref = self._reference_of(f)
            if ref:
                ref_model = self._reference_bank.models[ref].model
                models.append(BankModel(1000 + f, ref_model))
                ref = len(models) - 1
            models.append(BankModel(f, model))
            pairs.append((len(models) - 1, ref))
        bank = ModelBank(models, residual_mode=effect.residual_mode)
        est = bank.estimates(self.effect_record(record), self._mode(mode))
        return np.stack([est[:, i, :] - est[:, r, :] for i, r in pairs], axis=1)

    def residuals(self, record, mode=None, start=None):
        """Residuals ``measured - estimate`` of every model.

        Returns
        -------
        ndarray of shape (n_samples, n_models, n_outputs)
            A strength-aware model at the strength of the grid that fits the
            whole record best (least squares), as ``ModelBank.residuals``.
        """
        return self._pick(self.grid_residuals(record, mode, start))

    def _pick(self, grid_values):
        if self.strength_grid is None:
            return grid_values[:, :, 0, :]
        sq = np.nansum(grid_values**2, axis=(0, 3))
        best = np.argmin(sq, axis=1)
        return grid_values[:, np.arange(len(self)), best, :]

    def estimates(self, record, mode=None, start=None):
        """Estimates of the outputs by every model: measured minus ``residuals``.

        Returns
        -------
        ndarray of shape (n_samples, n_models, n_outputs)
        """
        _, Y = record_arrays(record, self.outputs)
        return Y[:, None, :] - self.residuals(record, mode, start)

    def grid_estimates(self, record, mode=None, start=None):
        """Estimates of every model at every strength: measured minus ``grid_residuals``."""
        _, Y = record_arrays(record, self.outputs)
        return Y[:, None, None, :] - self.grid_residuals(record, mode, start)

    def streamer(self, mode=None):
        """Sample-by-sample residuals, equal to ``residuals`` (``grid_residuals``
        for a bank with strength-aware models) sample by sample.

        Returns
        -------
        ComposedStreamer
        """
        return ComposedStreamer(self, self._mode(mode))

    # ------------------------------------------------------------------ persistence
    def save(self, path):
        """Write the bank to the folder ``path`` (created if needed).

        ``plant/`` and ``effects/`` receive the two banks (``ModelBank.save``),
        ``calibration.npz`` the arrays of the calibration, and ``composed.json``
        (written last, to a temporary name and renamed) the manifest: format
        and version, the composed faults, ``clip_inputs``, settings,
        calibration (arrays replaced by references, with checksums) and the
        SHA-256 of each sub-bank's ``bank.json``. A model bank's ``bank.json``
        and ``arrays.npz`` left in ``path`` itself from an earlier save are
        removed, so that the folder holds one kind of bank.
        """
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        self.plant_bank.save(path / _PLANT)
        self.effect_bank.save(path / _EFFECTS)
        arrays = {}
        calibration = _encode(self.calibration, arrays, "calibration", "calibration")
        index = {}
        for name, arr in arrays.items():
            arr = np.ascontiguousarray(arr)
            arrays[name] = arr
            index[name] = {"dtype": arr.dtype.str, "shape": list(arr.shape), "sha256": _sha(arr)}
        doc = {
            "format": COMPOSED_FORMAT,
            "format_version": COMPOSED_FORMAT_VERSION,
            "created_by": _creator(),
            "plant": {"folder": _PLANT, "sha256": _file_sha(path / _PLANT / _SUB_MANIFEST)},
            "effects": {"folder": _EFFECTS, "sha256": _file_sha(path / _EFFECTS / _SUB_MANIFEST)},
            "fault_numbers": self.fault_numbers,
            "composed_faults": list(self.composed_faults),
            "clip_inputs": self.clip_inputs,
            "reference": self.reference,
            "settings": _check_json(self.settings, "settings"),
            "calibration": calibration,
            "arrays": index,
        }
        text = json.dumps(doc, indent=1, allow_nan=False)
        _atomic_write(path / _ARRAYS, lambda f: np.savez(f, **arrays))
        _atomic_write(path / COMPOSED_MANIFEST, lambda f: f.write(text.encode("utf-8")))
        for stale in (_SUB_MANIFEST, "arrays.npz"):
            (path / stale).unlink(missing_ok=True)

    @classmethod
    def load(cls, path) -> ComposedBank:
        """Read a bank written by ``save``.

        Raises
        ------
        BankFormatError
            A one-line message naming the file and the problem: the manifest
            missing, not JSON, of another format or version, or of invalid
            content; a sub-bank changed since the manifest was written (its
            checksum), missing or damaged (``ModelBank.load``'s errors); the
            calibration's arrays missing, damaged or not matching.
        """
        path = Path(path)
        mpath = path / COMPOSED_MANIFEST
        doc = read_manifest(
            mpath, COMPOSED_FORMAT, COMPOSED_FORMAT_VERSION, "an nnfdi composed bank"
        )
        try:
            banks = []
            for key in ("plant", "effects"):
                entry = doc[key]
                folder = path / str(entry["folder"])
                sub = folder / _SUB_MANIFEST
                if sub.is_file() and _file_sha(sub) != entry["sha256"]:
                    raise BankFormatError(
                        f"{sub}: changed since {mpath.name} was written (checksum mismatch)"
                    )
                banks.append(ModelBank.load(folder))
            index = doc["arrays"]
            if not isinstance(index, dict):
                raise BankFormatError(f"{mpath}: missing or invalid 'arrays' index")
            arrays = _read_npz(path / _ARRAYS, index)
            bank = cls(
                banks[0],
                banks[1],
                faults=doc["composed_faults"],
                calibration=_decode(doc["calibration"], arrays),
                settings=doc["settings"],
                clip_inputs=bool(doc["clip_inputs"]),
                reference=doc.get("reference", "fault-free"),
            )
        except BankFormatError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
            raise BankFormatError(f"{mpath}: invalid content ({type(e).__name__}: {e})") from e
        if bank.fault_numbers != doc["fault_numbers"]:
            raise BankFormatError(
                f"{mpath}: lists models {doc['fault_numbers']} but its banks give "
                f"{bank.fault_numbers}"
            )
        return bank

    @staticmethod
    def is_composed(path) -> bool:
        """Whether the folder ``path`` holds a composed bank (its manifest)."""
        return (Path(path) / COMPOSED_MANIFEST).is_file()


class ComposedStreamer:
    """Residuals of a :class:`ComposedBank` one sample at a time.

    Obtained from ``ComposedBank.streamer``: the streamers of the two banks
    advance together and their residuals are combined as in the batch. The
    state (``state_dict``) is that of both, its arrays ``rows`` and
    ``counter`` the two banks' side by side, so that
    ``nnfdi.fdi.Monitor.save_state`` stores it like a bank streamer's.

    Attributes
    ----------
    parallel : bool
    n_grid : int
        Strengths of the grid (1 for a bank without strength-aware models).
    """

    def __init__(self, bank, mode):
        self._bank = bank
        self._plant = bank.plant_bank.streamer(mode)
        self._effect = bank.effect_bank.streamer(mode) if bank._eff_pos.size else None
        self._reference = None
        if bank._reference_bank is not None:
            self._reference = bank._reference_bank.streamer(mode)
        self.parallel = self._plant.parallel
        self._graded = bank.strength_grid is not None
        self.n_grid = 1 if bank.strength_grid is None else int(bank.strength_grid.size)
        self._lo, self._hi = bank.effect_input_range

    def _parts(self):
        return [s for s in (self._plant, self._effect, self._reference) if s is not None]

    @property
    def n_samples_seen(self) -> int:
        """Samples processed since the last ``reset``."""
        return self._plant.n_samples_seen

    @property
    def n_streams(self):
        """Number of streams, fixed by the first ``update`` (None before)."""
        inner = getattr(self._plant, "_inner", self._plant)
        return inner.n_streams

    def reset(self):
        """Forget all past samples (lags must be filled again)."""
        for s in self._parts():
            s.reset()

    def resync(self):
        """Restart the free run of both banks (see ``BankStreamer.resync``)."""
        for s in self._parts():
            s.resync()

    def fingerprint(self):
        """str: SHA-256 of both banks' streamers and of the composition (its identity)."""
        digest = hashlib.sha256()
        for s in self._parts():
            digest.update(s.fingerprint().encode())
        bank = self._bank
        layout = {
            "numbers": bank.fault_numbers,
            "composed": bank.composed_faults,
            "range": np.asarray(bank.effect_input_range).tolist(),
            "reference": bank.reference,
        }
        digest.update(json.dumps(layout, sort_keys=True).encode())
        return digest.hexdigest()

    def state_dict(self):
        """The state of both streamers as plain data.

        Returns
        -------
        dict
            ``n_samples_seen``, ``n_streams``, ``widths`` (the state length of
            each bank) and, once a sample was seen, ``rows`` (the two banks'
            state rows side by side) and ``counter`` (theirs, one after the other).
        """
        states = [s.state_dict() for s in self._parts()]
        state = {"n_samples_seen": int(self.n_samples_seen), "n_streams": states[0]["n_streams"]}
        if all(st.get("rows") is not None for st in states):
            state["widths"] = [int(st["rows"].shape[1]) for st in states]
            state["rows"] = np.concatenate([st["rows"] for st in states], axis=1)
            state["counter"] = np.concatenate([st["counter"] for st in states])
        return state

    def load_state_dict(self, state):
        """Resume from :meth:`state_dict` (of a streamer of the same bank)."""
        self.reset()
        if state.get("rows") is None:
            return
        parts = self._parts()
        widths = [int(w) for w in state["widths"]]
        rows = np.asarray(state["rows"], dtype=np.float64)
        counter = np.asarray(state["counter"], dtype=np.int64)
        if len(widths) != len(parts) or rows.ndim != 2 or rows.shape[1] != sum(widths):
            raise ValueError(
                f"streamer state of {len(widths)} bank(s), rows of shape {rows.shape}; this "
                f"composed bank streams {len(parts)} bank(s)"
            )
        if counter.shape != (len(parts),):
            raise ValueError(f"streamer counter of shape {counter.shape}, expected ({len(parts)},)")
        at = 0
        for k, (s, w) in enumerate(zip(parts, widths, strict=True)):
            s.load_state_dict({
                "n_samples_seen": int(state["n_samples_seen"]),
                "n_streams": int(state["n_streams"]),
                "rows": rows[:, at : at + w],
                "counter": counter[k : k + 1],
            })  # fmt: skip
            at += w

    def update(self, u, y):
        """Process one sample and return its residuals.

        Parameters
        ----------
        u : array-like of shape (4,) or (n_streams, 4)
            ``CV, P1, P2, T1`` at time t.
        y : array-like of shape (n_outputs,) or (n_streams, n_outputs)
            The measured outputs.

        Returns
        -------
        ndarray of shape (n_models, n_grid, n_outputs) or (n_models, n_outputs)
            The latter for a bank without strength-aware models; with a leading
            stream axis for several streams.
        """
        bank = self._bank
        u = np.asarray(u, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        rp = self._plant.update(u, y)
        if bank.plant_bank.strength_grid is None:
            rp = rp[..., None, :]
        re = rr = None
        if self._effect is not None:
            ue = np.clip(u, self._lo, self._hi) if bank.clip_inputs else u
            re = self._effect.update(ue, y)
            if bank.effect_bank.strength_grid is None:
                re = re[..., None, :]
            if self._reference is not None:
                rr = self._reference.update(ue, y)[..., None, :]
        out = bank._combine(rp, re, rr)
        return out if self._graded else out[..., 0, :]


# ----------------------------------------------------------------------------- helpers
def _number(fault) -> int:
    if isinstance(fault, str):
        text = fault.strip().lower()
        if text.startswith("f") and text[1:].isdigit():
            return int(text[1:])
        raise ValueError(f"not a fault label: {fault!r}")
    if not _is_int(fault) or fault < 1:
        raise ValueError(f"not a faulty model's number: {fault!r}")
    return int(fault)


def _grid_columns(bank, n_grid):
    """Columns of a bank's grid residuals that give the composed grid's ``n_grid`` columns."""
    own = 1 if bank.strength_grid is None else bank.strength_grid.size
    if own == n_grid:
        return np.arange(n_grid)
    # a bank without a grid repeats its one column; a grid a composed fixed-strength bank
    # does not use gives its first column (the same for every fixed-strength model)
    return np.zeros(n_grid, dtype=np.int64)


def _input_range(model):
    """Low and high limits of CV, P1, P2, T1 in the training data of a NARX model.

    Read from the networks' input scaling (``mapminmax``: the minimum and maximum of each
    regressor), over every lag; an input no network uses (a constant column) is not limited.
    """
    lo = np.full(len(INPUT_COLUMNS), np.inf)
    hi = np.full(len(INPUT_COLUMNS), -np.inf)
    n_lags = len(model.input_lags_)
    for net in model.networks_:
        mask = np.asarray(net.input_mask_, dtype=bool)
        position = np.cumsum(mask) - 1
        for lag in range(n_lags):
            for c in range(len(INPUT_COLUMNS)):
                j = lag * len(INPUT_COLUMNS) + c
                if mask[j]:
                    lo[c] = min(lo[c], float(net.x_scaler_.x_min_[position[j]]))
                    hi[c] = max(hi[c], float(net.x_scaler_.x_max_[position[j]]))
    lo[~np.isfinite(lo)] = -np.inf
    hi[~np.isfinite(hi)] = np.inf
    return np.array([lo, hi])


def _file_sha(path) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def load_bank(path):
    """Load the bank in folder ``path``: a :class:`ComposedBank` or a :class:`ModelBank`.

    Parameters
    ----------
    path : str or os.PathLike
        A folder written by ``ModelBank.save`` or ``ComposedBank.save``.

    Returns
    -------
    ModelBank or ComposedBank
        The composed bank when the folder holds a composed bank's manifest.

    Raises
    ------
    BankFormatError
        One line naming the file, for a missing, damaged or foreign bank.
    """
    from .bank import ModelBank

    if ComposedBank.is_composed(path):
        return ComposedBank.load(path)
    return ModelBank.load(path)
