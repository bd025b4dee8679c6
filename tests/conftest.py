"""Shared fixtures: the DAMADICS reference data folder, skipped when absent."""

from pathlib import Path

import pytest

from nnfdi.damadics.data import DATA_ENV_VAR, ReferenceDataMissing, reference_data_dir


@pytest.fixture(scope="session")
def damadics_data() -> Path:
    """Folder of the DAMADICS reference files (``$NNFDI_DAMADICS_DATA`` overrides)."""
    try:
        return reference_data_dir()
    except ReferenceDataMissing as exc:
        pytest.skip(f"DAMADICS reference data absent ({exc}); set {DATA_ENV_VAR}")
