"""The whole chain on short simulated records: simulate, train, calibrate, diagnose."""

import warnings

import pytest

from nnfdi.damadics import profile_for_mode, simulate
from nnfdi.damadics.records import RecordSettings
from nnfdi.fdi import read_calibration
from nnfdi.workflows import (
    CalibrationSettings,
    ModelSettings,
    calibrate_damadics_bank,
    train_damadics_bank,
)

FAULTS = ("f1", "f7", "f15", "f18")
# f14 changes nothing in X and F: its model is a second fault-free model, the
# case that makes a naive single-stage test fire on fault-free data.
TRAINED = (*FAULTS, "f14")


@pytest.fixture(scope="module")
def bank():
    # One network per output, 20 pressure taps and one record per model, NNFM(0) too: the
    # chain is the same as with NNFM(0)'s mean of three restarts on two records and 60 taps,
    # at a fraction of the training time.
    bank = train_damadics_bank(
        ",".join(TRAINED),
        ModelSettings(
            pressure_taps=20,
            n_restarts=1,
            reference_restarts=1,
            reference_pressure_taps=0,
            reference_ageing=False,
        ),
        records=RecordSettings(duration_s=2000.0, excitations=("dgen",), reference_records=1),
        random_state=3,
    )
    calibrate_damadics_bank(
        bank, CalibrationSettings(run_duration_s=500.0, onset_s=200.0,
                                  fault_free=RecordSettings(duration_s=1200.0,
                                                           excitations=("dgen",))),
    )  # fmt: skip
    # The single-stage ratio is learnt like a threshold, from fault-free records.
    assert bank.calibration["fdi"]["single_stage_ratio"] >= 1.0
    return bank


@pytest.mark.parametrize("fault", FAULTS)
def test_big_abrupt_faults_are_found(bank, fault):
    _, table, _ = read_calibration(bank)
    assert table.group_of(fault) is not None
    record = simulate(900, profile_for_mode(fault, "abrupt-big", onset_s=500), seed=77)
    record = record[record["t"] >= 20]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from nnfdi.fdi import Diagnoser

        d = Diagnoser(bank, window=50.0).run(record).diagnosis
    assert d.detected and 500 <= d.detection_time <= 520
    # Candidates are the faults whose signature contains every entry seen since
    # tau: the fault itself and those whose signature is a superset of its own.
    own = set(table.signatures_[table.faults_.index(fault)].nonzero()[0])
    expected = {
        f for f, sig in zip(table.faults_, table.signatures_, strict=True)
        if f != "fault-free" and own <= set(sig.nonzero()[0])
    }  # fmt: skip
    assert set(d.candidates) == expected
    assert d.most_probable == fault
    assert d.probability > 0.5


@pytest.mark.parametrize("seed", [78, 79])
def test_fault_free_record_is_not_flagged(bank, seed):
    record = simulate(900, None, seed=seed)
    record = record[record["t"] >= 20]
    from nnfdi.fdi import Diagnoser

    d = Diagnoser(bank, window=50.0).run(record).diagnosis  # combined scheme
    assert not d.detected and d.most_probable == "fault-free"
