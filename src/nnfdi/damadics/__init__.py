"""The DAMADICS electro-pneumatic valve actuator: a compiled port of DABLib v1.22.

Simulation
----------
simulate
    Simulate the actuator under given inputs and fault profiles; returns a
    DataFrame of the 1 s benchmark outputs (optionally the internal signals).
simulate_many
    Several simulations in parallel threads.
SimulationConfig
    One run's settings, for :func:`simulate_many`.

Faults
------
FAULTS
    The fault table f1..f19 (:class:`FaultInfo` rows).
FaultProfile
    The FGen time profile of one fault (strength, onset, ramp, end).
profile_for_mode
    The DGen profile of a benchmark mode (abrupt small/medium/big, incipient).

Scenarios and indices
---------------------
SCENARIOS, Scenario, get_scenario, scenario_table
    The 44 Step-I benchmark scenarios with their time zones.
benchmark_indices
    The DAMADICS performance indices (t_dt, r_fd, r_td, t_it, ... dacc).

Inputs
------
dgen_inputs, constant_inputs, series_inputs
    The DGen sinusoids, a constant operating point, a user time series.

Reference data
--------------
reference_data_dir, load_dablib_f13_incipient, load_lublin_actuator3,
lublin_actuator3_inputs
    Genuine DABLib output and the real Lublin actuator-3 hour.
"""

from nnfdi.damadics.data import (
    ReferenceDataMissing,
    load_dablib_f13_incipient,
    load_lublin_actuator3,
    lublin_actuator3_inputs,
    reference_data_dir,
)
from nnfdi.damadics.faults import (
    FAULTS,
    MODES,
    FaultInfo,
    FaultProfile,
    FaultSpecError,
    fault_info,
    fault_number,
    profile_for_mode,
)
from nnfdi.damadics.indices import BenchmarkIndices, benchmark_indices
from nnfdi.damadics.inputs import (
    InputError,
    InputSignals,
    constant_inputs,
    dgen_inputs,
    series_inputs,
)
from nnfdi.damadics.scenarios import SCENARIOS, Scenario, get_scenario, scenario_table
from nnfdi.damadics.simulator import SimulationConfig, simulate, simulate_many

__all__ = [
    "SCENARIOS",
    "BenchmarkIndices",
    "Scenario",
    "benchmark_indices",
    "get_scenario",
    "scenario_table",
    "FAULTS",
    "MODES",
    "FaultInfo",
    "FaultProfile",
    "FaultSpecError",
    "InputError",
    "InputSignals",
    "ReferenceDataMissing",
    "SimulationConfig",
    "constant_inputs",
    "dgen_inputs",
    "fault_info",
    "fault_number",
    "load_dablib_f13_incipient",
    "load_lublin_actuator3",
    "lublin_actuator3_inputs",
    "profile_for_mode",
    "reference_data_dir",
    "series_inputs",
    "simulate",
    "simulate_many",
]
