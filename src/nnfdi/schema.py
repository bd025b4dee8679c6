"""The signals of a record and their column names, defined once.

A record is a table sampled every second: the time ``t`` [s], the inputs of the
models and their measured outputs, all transducer signals normalised to [0, 1]
by the DAMADICS conventions. Every layer (the plant, the models, the decision)
takes its column names from here. This module imports nothing heavy.
"""

__all__ = [
    "INPUT_COLUMNS",
    "KNOWN_OUTPUTS",
    "OUTPUT_COLUMNS",
    "PRESSURE_COLUMN",
    "RECORD_COLUMNS",
    "CHAMBER_AGE_COLUMN",
    "STRENGTH_COLUMN",
    "TIME_COLUMN",
    "record_columns",
]

#: Time [s].
TIME_COLUMN = "t"
#: Inputs U(t) of the models, in regressor order: the controller output CV, the pressures
#: P1 and P2 at the valve's inlet and outlet, and the fluid temperature T1.
INPUT_COLUMNS = ("CV", "P1", "P2", "T1")
#: The measured outputs of the benchmark, in residual order: the rod position X and the flow F.
OUTPUT_COLUMNS = ("X", "F")
#: The chamber-pressure transducer Ps' of DABLib's ExtAct block (normalised by its 1 MPa
#: span): an optional third output, the only signal f14 acts on.
PRESSURE_COLUMN = "Ps"
#: Outputs a model of the actuator may estimate, X first.
KNOWN_OUTPUTS = (*OUTPUT_COLUMNS, PRESSURE_COLUMN)
#: Columns of a record of the benchmark's outputs.
RECORD_COLUMNS = (TIME_COLUMN, *INPUT_COLUMNS, *OUTPUT_COLUMNS)
#: The unsigned fault strength fs(t) in [0, 1] in the records of strength-aware models.
STRENGTH_COLUMN = "strength"
#: The chamber age in [0, 1] (``nnfdi.damadics.simulator.chamber_age``) in the records of
#: age-aware faulty models.
CHAMBER_AGE_COLUMN = "chamber_age"


def record_columns(outputs=OUTPUT_COLUMNS) -> tuple[str, ...]:
    """Columns of a record for models of ``outputs``: t, the inputs, then the outputs."""
    return (TIME_COLUMN, *INPUT_COLUMNS, *outputs)
