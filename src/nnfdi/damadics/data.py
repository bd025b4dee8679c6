"""Loaders for the DAMADICS reference data (genuine DABLib output, real plant data).

The data files are not part of the package. They are looked up in the
folder named by the environment variable ``NNFDI_DAMADICS_DATA``, else in
``shared/data/damadics`` beside the project checkout (``../shared`` from the
repository root, as laid out for the developers and CI).
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from nnfdi.damadics.inputs import InputSignals, read_table, series_inputs

__all__ = [
    "DATA_ENV_VAR",
    "ReferenceDataMissing",
    "load_dablib_f13_incipient",
    "load_lublin_actuator3",
    "lublin_actuator3_inputs",
    "reference_data_dir",
]

DATA_ENV_VAR = "NNFDI_DAMADICS_DATA"
DABLIB_F13_FILE = "dablib_dgen_f13_incipient.csv"
LUBLIN_A3_FILE = "lublin_actuator3_2001-10-11_1h.csv"


class ReferenceDataMissing(FileNotFoundError):
    """The DAMADICS reference data folder or one of its files is absent."""


def _candidates() -> list[Path]:
    env = os.environ.get(DATA_ENV_VAR)
    if env:
        return [Path(env)]
    here = Path(__file__).resolve()
    found = []
    for parent in [Path.cwd(), *Path.cwd().parents, *here.parents]:
        found.append(parent / "shared" / "data" / "damadics")
    return found


def reference_data_dir() -> Path:
    """The folder holding the DAMADICS reference files.

    Raises
    ------
    ReferenceDataMissing
        If neither ``$NNFDI_DAMADICS_DATA`` nor a ``shared/data/damadics``
        folder above the working directory or the package exists.
    """
    for path in _candidates():
        if path.is_dir():
            return path
    raise ReferenceDataMissing(
        f"DAMADICS reference data not found; set {DATA_ENV_VAR} to the folder "
        "holding dablib_dgen_f13_incipient.csv and lublin_actuator3_2001-10-11_1h.csv"
    )


def _file(name: str, path: str | Path | None) -> Path:
    target = Path(path) if path is not None else reference_data_dir() / name
    if not target.is_file():
        raise ReferenceDataMissing(f"reference file not found: {target}")
    return target


def load_dablib_f13_incipient(path: str | Path | None = None) -> pd.DataFrame:
    """Genuine DABLib v1.22 output: DGen inputs, noise on, f13 incipient from 900 s.

    Returns
    -------
    DataFrame
        Columns ``t, CV, P1, P2, X, F, T1, f13`` (1725 rows, t = 0..1724 s), the
        normalised transducer outputs as DABLib wrote them; ``f13`` is the
        fault strength (0 until 900 s, then rising by 1/900 per second).
    """
    return read_table(_file(DABLIB_F13_FILE, path))


def load_lublin_actuator3(path: str | Path | None = None) -> pd.DataFrame:
    """One hour of real measurements of actuator 3, Lublin sugar factory, 11 Oct 2001.

    Returns
    -------
    DataFrame
        One row per second with ``t`` [s], ``CV`` and ``X`` as fractions
        (percent / 100), ``P1``, ``P2`` [Pa] (kPa x 1000), ``T1`` [degC],
        ``F`` [t/h], and the normalised measurements ``X_norm`` (= X) and
        ``F_norm`` (= F / 40), as DABLib's validation example scales them.
    """
    raw = read_table(_file(LUBLIN_A3_FILE, path))
    df = pd.DataFrame(
        {
            "t": raw["t"].astype(float),
            "CV": raw["LC74_20CV_pct"] / 100.0,
            "P1": raw["P74_00_P1_kPa"] * 1000.0,
            "P2": raw["P74_01_P2_kPa"] * 1000.0,
            "T1": raw["T74_00_T1_C"].astype(float),
            "X": raw["LC74_20X_pct"] / 100.0,
            "F": raw["F74_00_F_t_per_h"].astype(float),
        }
    )
    df["X_norm"] = df["X"]
    df["F_norm"] = df["F"] / 40.0
    return df


def lublin_actuator3_inputs(path: str | Path | None = None) -> InputSignals:
    """The real actuator-3 hour as simulator inputs (kPa -> Pa, % -> fraction)."""
    df = load_lublin_actuator3(path)
    return series_inputs(df, description="real Lublin actuator 3, 2001-10-11, 1 h")
