"""What a task may take and return: plain data, its fingerprint and its JSON form.

A task's arguments are settings and seeds: numbers, strings, paths, lists,
tuples, dicts, dataclasses of those, NumPy arrays, DataFrames, and references
to top-level functions (alone or in a ``functools.partial`` of plain
arguments). Never a closure, a lambda, a bound method or a live object such as
a bank: a bank travels as the path of its JSON + npz folder.
"""

from __future__ import annotations

import base64
import dataclasses
import enum
import functools
import hashlib
import importlib
import io
import json
import math
from pathlib import PurePath
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["PlainDataError", "check_function", "check_plain", "decode", "encode", "fingerprint"]


class PlainDataError(TypeError):
    """A task's function or argument that is not a top-level function or plain data."""


def function_name(fn) -> str:
    """``module:qualname`` of a top-level function."""
    return f"{fn.__module__}:{fn.__qualname__}"


def check_function(fn, where: str = "task") -> None:
    """Refuse anything but a module-level function that its module gives back by name."""
    if isinstance(fn, functools.partial):
        check_function(fn.func, where)
        check_plain(fn.args, f"{where} partial arguments")
        check_plain(fn.keywords, f"{where} partial arguments")
        return
    name = getattr(fn, "__qualname__", None)
    module = getattr(fn, "__module__", None)
    if not callable(fn) or name is None or module is None:
        raise PlainDataError(f"{where}: {fn!r} is not a function")
    if "<" in name or "." in name:
        raise PlainDataError(
            f"{where}: {module}.{name} is not a top-level function (no lambdas, closures or "
            "methods: tasks are named functions of an importable module)"
        )
    try:
        found = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        raise PlainDataError(f"{where}: {module}.{name} cannot be imported by name") from None
    if found is not fn and getattr(found, "__wrapped__", None) is not fn:
        raise PlainDataError(f"{where}: {module}.{name} is not the function of that name")


_SCALARS = (type(None), bool, int, float, complex, str, bytes, PurePath, enum.Enum, np.generic)


def check_plain(obj, where: str = "argument") -> None:
    """Refuse what is not plain data (see the module's docstring)."""
    if isinstance(obj, _SCALARS):
        return
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            for item in obj.ravel():
                check_plain(item, where)
        return
    if isinstance(obj, pd.DataFrame | pd.Series | pd.Index):
        return
    if isinstance(obj, dict):
        for k, v in obj.items():
            check_plain(k, where)
            check_plain(v, f"{where}[{k!r}]")
        return
    if isinstance(obj, list | tuple | set | frozenset):
        for i, v in enumerate(obj):
            check_plain(v, f"{where}[{i}]")
        return
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            check_plain(getattr(obj, f.name), f"{where}.{f.name}")
        return
    if callable(obj):
        check_function(obj, where)
        return
    raise PlainDataError(
        f"{where}: a {type(obj).__name__} is not plain data; pass settings, seeds, arrays or "
        "paths (a bank as the path of its folder)"
    )


# --------------------------------------------------------------------------- fingerprint
def _canonical(obj) -> Any:
    """A JSON-able form of plain data that changes whenever the data change."""
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    if isinstance(obj, float):
        return {"float": obj.hex()}
    if isinstance(obj, np.generic):
        return {"np": obj.dtype.str, "v": _canonical(obj.item())}
    if isinstance(obj, complex | bytes):
        return {"repr": repr(obj)}
    if isinstance(obj, PurePath):
        return {"path": str(obj)}
    if isinstance(obj, enum.Enum):
        return {"enum": f"{type(obj).__qualname__}.{obj.name}"}
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            return {"objarray": [_canonical(v) for v in obj.ravel()], "shape": obj.shape}
        data = np.ascontiguousarray(obj).tobytes()
        return {"array": obj.dtype.str, "shape": obj.shape, "sha": _sha(data)}
    if isinstance(obj, pd.DataFrame | pd.Series | pd.Index):
        frame = obj.to_frame() if isinstance(obj, pd.Series | pd.Index) else obj
        values = pd.util.hash_pandas_object(frame, index=True).to_numpy()
        return {"frame": [str(c) for c in frame.columns], "sha": _sha(values.tobytes())}
    if isinstance(obj, dict):
        return {"dict": sorted(([_key(k), _canonical(v)] for k, v in obj.items()), key=str)}
    if isinstance(obj, list | tuple):
        return [_canonical(v) for v in obj]
    if isinstance(obj, set | frozenset):
        return {"set": sorted((_canonical(v) for v in obj), key=str)}
    if isinstance(obj, functools.partial):
        return {
            "partial": function_name(obj.func),
            "args": _canonical(obj.args),
            "kwargs": _canonical(obj.keywords),
        }
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        fields = {f.name: _canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
        return {"dataclass": type(obj).__qualname__, "fields": fields}
    if callable(obj):
        return {"function": function_name(obj)}
    raise PlainDataError(f"cannot fingerprint a {type(obj).__name__}")


def _key(k) -> str:
    return json.dumps(_canonical(k), sort_keys=True)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def fingerprint(*parts) -> str:
    """SHA-256 (hex, 24 characters) of plain data."""
    text = json.dumps([_canonical(p) for p in parts], sort_keys=True, separators=(",", ":"))
    return _sha(text.encode())[:24]


# --------------------------------------------------------------------------- JSON form
def encode(obj) -> Any:
    """A strict-JSON form of a task's result that :func:`decode` turns back, bit for bit."""
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else {"__float__": repr(obj)}
    if isinstance(obj, np.generic):
        return encode(obj.item()) if obj.dtype.kind in "biuf" else encode(np.asarray(obj))
    if isinstance(obj, PurePath):
        return {"__path__": str(obj)}
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            return {"__objarray__": [encode(v) for v in obj.ravel()], "shape": list(obj.shape)}
        data = base64.b64encode(np.ascontiguousarray(obj).tobytes()).decode()
        return {"__ndarray__": obj.dtype.str, "shape": list(obj.shape), "data": data}
    if isinstance(obj, pd.DataFrame):
        buffer = io.BytesIO()
        obj.to_parquet(buffer)
        return {"__parquet__": base64.b64encode(buffer.getvalue()).decode()}
    if isinstance(obj, tuple):
        return {"__tuple__": [encode(v) for v in obj]}
    if isinstance(obj, list):
        return [encode(v) for v in obj]
    if isinstance(obj, dict):
        if all(isinstance(k, str) and not k.startswith("__") for k in obj):
            return {k: encode(v) for k, v in obj.items()}
        return {"__dict__": [[encode(k), encode(v)] for k, v in obj.items()]}
    raise PlainDataError(
        f"a task returned a {type(obj).__name__}: return numbers, strings, paths, arrays, "
        "DataFrames, or lists, tuples and dicts of them"
    )


def decode(obj) -> Any:
    """Inverse of :func:`encode`."""
    if isinstance(obj, list):
        return [decode(v) for v in obj]
    if not isinstance(obj, dict):
        return obj
    if "__float__" in obj:
        return float(obj["__float__"])
    if "__path__" in obj:
        from pathlib import Path

        return Path(obj["__path__"])
    if "__ndarray__" in obj:
        data = base64.b64decode(obj["data"])
        return np.frombuffer(data, dtype=obj["__ndarray__"]).reshape(obj["shape"]).copy()
    if "__objarray__" in obj:
        items = [decode(v) for v in obj["__objarray__"]]
        out = np.empty(len(items), dtype=object)
        out[:] = items
        return out.reshape(obj["shape"])
    if "__parquet__" in obj:
        return pd.read_parquet(io.BytesIO(base64.b64decode(obj["__parquet__"])))
    if "__tuple__" in obj:
        return tuple(decode(v) for v in obj["__tuple__"])
    if "__dict__" in obj:
        return {_hashable(decode(k)): decode(v) for k, v in obj["__dict__"]}
    return {k: decode(v) for k, v in obj.items()}


def _hashable(k):
    return tuple(_hashable(v) for v in k) if isinstance(k, list) else k


def describe(obj, limit: int = 300) -> str:
    """A short readable form of a task's settings, for failure reports."""
    try:
        text = json.dumps(_readable(obj), sort_keys=True, default=str)
    except (TypeError, ValueError):
        text = repr(obj)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _readable(obj):
    if isinstance(obj, dict):
        return {str(k): _readable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_readable(v) for v in obj]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _readable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, np.ndarray):
        return f"array{obj.shape}"
    if isinstance(obj, pd.DataFrame):
        return f"DataFrame{obj.shape}"
    if isinstance(obj, functools.partial):
        return {"partial": function_name(obj.func), "kwargs": _readable(obj.keywords)}
    if isinstance(obj, np.generic):
        return obj.item()
    if callable(obj):
        return function_name(obj)
    if isinstance(obj, float | int | str | bool) or obj is None:
        return obj
    return str(obj)
