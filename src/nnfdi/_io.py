"""Small I/O helpers shared by the library and the CLI."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pandas as pd

__all__ = ["write_table"]

TABLE_SUFFIXES = (".csv", ".parquet", ".pq")


def write_table(df: pd.DataFrame, path: str | Path) -> Path:
    """Write a DataFrame to ``.csv`` or ``.parquet`` atomically.

    The data go to a temporary file in the target folder that is renamed
    into place only once complete, so a failure never leaves a partial file.

    Raises
    ------
    ValueError
        If the suffix is neither ``.csv`` nor ``.parquet``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in TABLE_SUFFIXES:
        raise ValueError(f"{path}: output must end in .csv or .parquet, not {suffix or '(none)'}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        if suffix == ".csv":
            df.to_csv(tmp, index=False)
        else:
            df.to_parquet(tmp, index=False)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
