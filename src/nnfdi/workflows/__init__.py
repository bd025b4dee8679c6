"""End-to-end tasks on the DAMADICS benchmark: the library twins of the CLI commands.

Each function here joins the plant (``nnfdi.damadics``), the models (``nnfdi.nn``) and
the decision engine (``nnfdi.fdi``):

- ``train_damadics_bank`` (``nnfdi.train``): generate records with the simulator (or read
  them) and train NNFM(0..p);
- ``calibrate`` and ``calibrate_damadics_bank``: thresholds, the signature table and the
  decision's tolerances from simulated (or given) records;
- ``diagnose`` and ``diagnose_record``: the decision block over a record;
- ``monitor`` and ``monitor_stream``: the streaming decision (``nnfdi monitor``);
- ``structure_selection_table``: the candidate structures of NNFM(0), the paper's Table 3;
- ``bank_summary``, ``residual_table``: what a bank is, and its residuals over a record;
- ``read_records``: a folder of records, the fault of each taken from its ``fN`` column;
- ``train_plant_bank``, ``calibrate_plant_bank``: a plant's bank from its fault-free history
  alone, NNFM(0) its own and the faulty models composed with a simulator bank's fault
  effects (``nnfdi.nn.ComposedBank``; docs/plant-data-models.md).
"""

from __future__ import annotations

from nnfdi.workflows._calibration import (
    CalibrationSettings,
    calibrate,
    calibrate_damadics_bank,
    calibration_runs,
    training_records,
)
from nnfdi.workflows._diagnosis import (
    MonitorSummary,
    describe_decision,
    diagnose,
    diagnose_record,
    monitor,
    monitor_stream,
)
from nnfdi.workflows._settings import (
    ALL_FAULT_NUMBERS,  # noqa: F401 (public here before the split, not in __all__)
    FAULT_MODELS,  # noqa: F401
    FED_BACK_OUTPUTS,  # noqa: F401
    PLANT_HOLDOUT,
    PRESETS,
    SYNTHETIC_STRENGTHS,
    ModelSettings,
    parse_faults,
    parse_outputs,
    training_settings,
)
from nnfdi.workflows._training import (
    bank_summary,
    read_records,
    residual_table,
    structure_selection_table,
    train,
    train_damadics_bank,
)

__all__ = [
    "PLANT_HOLDOUT",
    "PRESETS",
    "SYNTHETIC_STRENGTHS",
    "CalibrationSettings",
    "ModelSettings",
    "MonitorSummary",
    "bank_summary",
    "calibrate",
    "calibrate_damadics_bank",
    "calibration_runs",
    "describe_decision",
    "diagnose",
    "diagnose_record",
    "monitor",
    "monitor_stream",
    "parse_faults",
    "parse_outputs",
    "training_settings",
    "read_records",
    "residual_table",
    "structure_selection_table",
    "train",
    "train_damadics_bank",
    "training_records",
]


def __getattr__(name):
    # the plant-data functions live in nnfdi.plant_bank (which imports this module); they are
    # also reachable from here, loaded on first use
    from nnfdi import plant_bank

    if name in getattr(plant_bank, "__all__", ()):
        return getattr(plant_bank, name)
    raise AttributeError(f"module 'nnfdi.workflows' has no attribute {name!r}")
