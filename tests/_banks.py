"""Small calibrated DAMADICS banks shared by the tests of one session (trained once each)."""

from __future__ import annotations

import dataclasses
import functools
import warnings

from nnfdi.damadics.records import RecordSettings
from nnfdi.workflows import (
    CalibrationSettings,
    ModelSettings,
    calibrate_damadics_bank,
    train_damadics_bank,
)

# NNFM(0) trained as the faulty models (one network, one record, 2 pressure taps), without an
# age-aware NNFM(0): the service tests need a bank, not the defaults' care
SHORT = RecordSettings(duration_s=1500.0, excitations=("dgen",), noise=True, random_state=5,
                       reference_records=1)  # fmt: skip
SMALL = ModelSettings(hidden_layer_sizes=(4, 3), pressure_taps=2, n_restarts=1,
                      combine_restarts="best", reference_restarts=1, reference_pressure_taps=2,
                      epochs=60, reference_ageing=False)  # fmt: skip
CALIBRATION = CalibrationSettings(
    fault_free=RecordSettings(duration_s=600.0, excitations=("dgen",)),
    run_duration_s=400.0,
    onset_s=150.0,
    modes=False,
    strengths=(0.5,),
)


@functools.cache
def small_bank(fault_models="strength"):
    """NNFM(0), NNFM(1) and NNFM(7), small and calibrated; do not modify it."""
    settings = dataclasses.replace(SMALL, fault_models=fault_models)
    bank = train_damadics_bank("f1,f7", settings, SHORT, random_state=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        calibrate_damadics_bank(bank, CALIBRATION)
    return bank
