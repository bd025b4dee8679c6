"""Finished results of a campaign's tasks in a folder or an fsspec URL."""

from __future__ import annotations

import functools
import json
import uuid
from pathlib import Path

from ._plain import decode, encode

__all__ = ["ResultCache", "code_version"]


@functools.cache
def code_version(modules: tuple[str, ...]) -> str:
    """Fingerprint of the nnfdi version and the source of ``modules`` (packages: every file).

    Modules that are not importable by name (a script run as ``__main__``) count by
    their name only.
    """
    import importlib.util

    from nnfdi.evaluation._settings import source_fingerprint

    importable = []
    for name in modules:
        try:
            spec = importlib.util.find_spec(name)
        except (ValueError, ImportError):
            continue
        if spec is not None and spec.origin is not None and name != "__main__":
            importable.append(name)
    return source_fingerprint(tuple(importable)) + "-" + ",".join(sorted(modules))


class ResultCache:
    """One JSON file per finished task, keyed by the fingerprint of its settings and code.

    Parameters
    ----------
    location : str or Path
        A local folder, or an fsspec URL (``s3://bucket/prefix``, ``gcs://...``,
        ``file:///...``; the protocol's fsspec package must be installed).

    Notes
    -----
    Files are ``<location>/<function>/<key>.json`` in strict JSON (arrays as
    base64 of their bytes, DataFrames as Parquet bytes): plain data, never
    pickle. Only the process that runs the campaign reads and writes them; the
    workers never see the cache.
    """

    def __init__(self, location: str | Path):
        import fsspec

        self.location = str(location)
        self.fs, self.root = fsspec.core.url_to_fs(self.location)
        self.fs.makedirs(self.root, exist_ok=True)

    def _path(self, function: str, key: str) -> str:
        folder = function.replace(":", ".").replace("/", "_")
        return f"{self.root.rstrip('/')}/{folder}/{key}.json"

    def get(self, function: str, key: str):
        """``(True, result)`` of a finished task, ``(False, None)`` when absent or unreadable."""
        path = self._path(function, key)
        try:
            with self.fs.open(path, "r") as fh:
                doc = json.load(fh)
            return True, decode(doc["result"])
        except (OSError, ValueError, KeyError, TypeError):
            return False, None

    def put(self, function: str, key: str, result, settings: str = "") -> None:
        """Store a finished task's result (written whole, then moved into place)."""
        path = self._path(function, key)
        self.fs.makedirs(path.rsplit("/", 1)[0], exist_ok=True)
        doc = {"function": function, "settings": settings, "result": encode(result)}
        text = json.dumps(doc, allow_nan=False)
        tmp = f"{path}.{uuid.uuid4().hex}.tmp"
        with self.fs.open(tmp, "w") as fh:
            fh.write(text)
        self.fs.mv(tmp, path)

    def __repr__(self) -> str:
        return f"ResultCache({self.location!r})"
