"""The bank's file format: ``bank.json`` (metadata, checksums) and ``arrays.npz`` (arrays).

Plain data only, never pickle; a damaged or foreign file raises :class:`BankFormatError`
with the file and the problem. :meth:`ModelBank.save` and :meth:`ModelBank.load` call
:func:`write_bank` and :func:`read_bank`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ._estimator import _is_int, _is_real
from ._narx import NARXModel

__all__ = ["BANK_FORMAT", "BANK_FORMAT_VERSION", "BankFormatError", "read_bank", "write_bank"]

#: Name written in ``bank.json`` to identify the format.
BANK_FORMAT = "nnfdi-model-bank"
#: Newest version of the bank format (2: strength-aware models and their ``strength_grid``;
#: 3: models of any outputs, ``outputs`` and ``feedback_outputs`` in their parameters; 4: an
#: age-aware NNFM(0), ``ageing_model``, in place of NNFM(0); 5: an ageing model that takes
#: over from NNFM(0) at ``age_handover``; 6: age-aware faulty models, ``fault_ageing_models``).
#: A bank is written in the oldest version that holds it. Files of every version from 1 are
#: read (1 and 2: models of X and F).
BANK_FORMAT_VERSION = 6

_JSON_NAME = "bank.json"
_NPZ_NAME = "arrays.npz"
_ARRAY_KINDS = "biufcU"


class BankFormatError(ValueError):
    """A model bank file is missing, damaged, truncated or not a model bank."""


def write_bank(bank, path):
    """Write ``bank`` to directory ``path`` (created if needed); see ``ModelBank.save``."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    arrays = {}
    models_meta = []
    for i, bm in enumerate(bank.models):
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
    ageing = None
    if getattr(bank, "ageing_model", None) is not None:
        d = bank.ageing_model.to_dict()
        for name, arr in d["arrays"].items():
            arrays["ageing/" + name] = arr
        ageing = {
            "array_prefix": "ageing/",
            "model": d["meta"],
            "age_handover": float(bank.age_handover),
        }
    fault_ageing = []
    for f, model in sorted(getattr(bank, "fault_ageing_models", {}).items()):
        d = model.to_dict()
        prefix = f"fault_ageing{int(f)}/"
        for name, arr in d["arrays"].items():
            arrays[prefix + name] = arr
        fault_ageing.append({"fault_number": int(f), "array_prefix": prefix, "model": d["meta"]})
    calibration = _encode(bank.calibration, arrays, "calibration", "calibration")
    index = {}
    for name, arr in arrays.items():
        arr = np.ascontiguousarray(arr)
        if arr.dtype.kind not in _ARRAY_KINDS:
            raise ValueError(f"array {name!r} has unsupported dtype {arr.dtype}")
        arrays[name] = arr
        index[name] = {"dtype": arr.dtype.str, "shape": list(arr.shape), "sha256": _sha(arr)}
    doc = {
        "format": BANK_FORMAT,
        # a bank is written in the oldest version that holds it, readable by the nnfdi that
        # wrote that version: 3 without an age-aware NNFM(0), 4 when it replaces NNFM(0)
        "format_version": 6
        if fault_ageing
        else (3 if ageing is None else (4 if bank.age_handover == 0 else 5)),
        "created_by": _creator(),
        "residual_mode": bank.residual_mode,
        "strength_grid": None
        if bank.strength_grid is None
        else [float(g) for g in bank.strength_grid],
        "settings": _check_json(bank.settings, "settings"),
        "calibration": calibration,
        "models": models_meta,
        **({} if ageing is None else {"ageing_model": ageing}),
        **({"fault_ageing_models": fault_ageing} if fault_ageing else {}),
        "arrays": index,
    }
    text = json.dumps(doc, indent=1, allow_nan=False)
    _atomic_write(path / _NPZ_NAME, lambda f: np.savez(f, **arrays))
    _atomic_write(path / _JSON_NAME, lambda f: f.write(text.encode("utf-8")))


def read_manifest(jpath, fmt, version, what):
    """The JSON manifest ``jpath`` of format ``fmt``, versions 1 to ``version``.

    Raises
    ------
    BankFormatError
        One line naming the file: unreadable, not JSON, another format (``what``
        says what was expected), or an unsupported ``format_version``.
    """
    if jpath.parent.is_file():
        raise BankFormatError(
            f"{jpath.parent}: a file, not a bank; expected the folder that nnfdi train --out "
            f"writes (with {jpath.name})"
        )
    try:
        raw = jpath.read_bytes()
    except OSError as e:
        raise BankFormatError(f"{jpath}: cannot read ({e.strerror or e})") from e
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise BankFormatError(f"{jpath}: not valid JSON ({e})") from e
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise BankFormatError(f"{jpath}: not {what} (format={found!r})")
    ver = doc.get("format_version")
    if not _is_int(ver) or not 1 <= ver <= version:
        raise BankFormatError(
            f"{jpath}: unsupported format_version {ver!r} (this nnfdi reads 1..{version})"
        )
    return doc


def read_bank(path, bank_class):
    """Read a bank written by ``write_bank`` as a ``bank_class``; see ``ModelBank.load``."""
    from .bank import BankModel

    path = Path(path)
    jpath, npath = path / _JSON_NAME, path / _NPZ_NAME
    doc = read_manifest(jpath, BANK_FORMAT, BANK_FORMAT_VERSION, "an nnfdi model bank")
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
        ageing = doc.get("ageing_model")
        if ageing is not None:
            prefix = ageing["array_prefix"]
            arrs = {n[len(prefix) :]: a for n, a in arrays.items() if n.startswith(prefix)}
            handover = float(ageing.get("age_handover", 0.0))
            ageing = NARXModel.from_dict({"meta": ageing["model"], "arrays": arrs})
        fault_ageing = {}
        for entry in doc.get("fault_ageing_models", []):
            prefix = entry["array_prefix"]
            arrs = {n[len(prefix) :]: a for n, a in arrays.items() if n.startswith(prefix)}
            model = NARXModel.from_dict({"meta": entry["model"], "arrays": arrs})
            fault_ageing[int(entry["fault_number"])] = model
        return bank_class(
            models,
            residual_mode=doc["residual_mode"],
            calibration=calibration,
            settings=doc["settings"],
            strength_grid=doc.get("strength_grid"),
            ageing_model=ageing,
            **({} if ageing is None else {"age_handover": handover}),
            **({"fault_ageing_models": fault_ageing} if fault_ageing else {}),
        )
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
        if isinstance(e, BankFormatError):
            raise
        raise BankFormatError(f"{jpath}: invalid content ({type(e).__name__}: {e})") from e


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
