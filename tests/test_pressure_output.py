"""Ps' as a third output: f14, invisible in X and F, is detected, isolated and sized."""

import warnings

import numpy as np
import pytest

from nnfdi.damadics import profile_for_mode, simulate
from nnfdi.damadics.records import RecordSettings, record_frame
from nnfdi.fdi import Diagnoser, read_calibration
from nnfdi.workflows import (
    CalibrationSettings,
    ModelSettings,
    calibrate_damadics_bank,
    monitor_stream,
    parse_outputs,
    train_damadics_bank,
)

# NNFM(0) trained as the faulty models (one network, one record, 20 taps): a third of the time
RECORDS = RecordSettings(duration_s=3000.0, excitations=("dgen",), reference_records=1)
CALIBRATION = CalibrationSettings(
    run_duration_s=500.0, onset_s=200.0, modes=False, strengths=(0.3, 0.6, 1.0),
    fault_free=RecordSettings(duration_s=1200.0, excitations=("dgen",)),
)  # fmt: skip


def _bank(outputs):
    bank = train_damadics_bank(
        "f1,f14",
        ModelSettings(
            hidden_layer_sizes=(6, 3),
            pressure_taps=20,
            # the best of two: these records' validation blocks are a few dozen rows per
            # strength, and one network can stop early by chance (seed 2's NNFM(14) Ps' did)
            n_restarts=2,
            outputs=outputs,
            reference_restarts=1,
            reference_pressure_taps=0,
            reference_ageing=False,
        ),
        records=RECORDS,
        random_state=2,
    )
    calibrate_damadics_bank(bank, CALIBRATION)
    return bank


@pytest.fixture(scope="module")
def banks():
    return _bank(("X", "F", "Ps")), _bank(("X", "F"))


def _f14_record(seed=31):
    sim = simulate(900, profile_for_mode("f14", "abrupt-medium", onset_s=500), seed=seed,
                   extended=True)  # fmt: skip
    return record_frame(sim[sim["t"] >= 20]).reset_index(drop=True)


def test_outputs_are_parsed_and_checked():
    assert parse_outputs("X,F,Ps") == ("X", "F", "Ps") == ModelSettings(outputs="X,F,Ps").outputs
    assert ModelSettings(outputs=["X", "F", "Ps"]).feedback_outputs == ("X", "F")
    for bad, match in (("X,Ps", "start with X,F"), ("X,F,Pz", "unknown"), ("X,F,F", "twice")):
        with pytest.raises(ValueError, match=match):
            parse_outputs(bad)


def test_f14_signature_lies_in_ps_only(banks):
    with_ps, without = banks
    assert with_ps.outputs == ("X", "F", "Ps")
    _, table, _ = read_calibration(with_ps)
    entries = dict(zip(table.entries_, table.signatures_[table.faults_.index("f14")], strict=True))
    assert entries["Ps+"] or entries["Ps-"]
    assert not any(entries[e] for e in ("X+", "X-", "F+", "F-"))
    # the X and F networks are the same in both banks (separate networks, same seeds)
    rec = _f14_record()
    np.testing.assert_array_equal(
        with_ps.grid_residuals(rec)[..., :2], without.grid_residuals(rec.drop(columns="Ps"))
    )


def test_f14_is_found_and_sized_with_ps_and_missed_without(banks):
    with_ps, without = banks
    rec = _f14_record()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = Diagnoser(with_ps, window=50.0).run(rec)
        blind = Diagnoser(without, window=50.0).run(rec.drop(columns="Ps")).diagnosis
    d = result.diagnosis
    assert d.detected and 500 <= d.detection_time <= 505
    assert d.most_probable == "f14" and d.isolated_threshold == "f14"
    assert abs(d.strength - 0.5) < 0.1  # abrupt-medium is 0.5
    assert not blind.detected
    # streaming gives the same decisions
    monitor = Diagnoser(with_ps, window=50.0).monitor()
    streamed = [monitor.update(row) for row in rec.to_dict("records")]
    assert streamed[-1].most_probable == "f14"
    assert [s.detected for s in streamed] == list(result.table["detected"])


def test_monitor_reads_the_ps_column(banks):
    with_ps, _ = banks
    rec = _f14_record(seed=32)
    lines = [",".join(rec.columns)] + [",".join(map(str, row)) for row in rec.to_numpy()]
    said = list(monitor_stream(with_ps, lines))
    assert any("f14" in line for line in said)
    with pytest.raises(ValueError, match="Ps"):
        list(monitor_stream(with_ps, [line.rsplit(",", 1)[0] for line in lines]))


def test_fixed_strength_bank_with_ps_streams_fused_as_batch():
    # fixed-strength models take the fused monitor kernel, of any number of outputs
    bank = train_damadics_bank(
        "f14",
        ModelSettings(hidden_layer_sizes=(4,), pressure_taps=5, fault_models="fixed",
                      outputs=("X", "F", "Ps")),
        records=RecordSettings(duration_s=1500.0, excitations=("dgen",)),
    )  # fmt: skip
    calibrate_damadics_bank(bank, CALIBRATION)
    rec = _f14_record(seed=33)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batch = Diagnoser(bank, window=50.0).run(rec).table
    monitor = Diagnoser(bank, window=50.0).monitor()
    streamed = [monitor.update(row) for row in rec.to_dict("records")]
    assert monitor._fused is not None  # the fused path ran
    assert [s.detected for s in streamed] == list(batch["detected"])
    np.testing.assert_array_equal(
        [s.probabilities.get("f14", np.nan) for s in streamed], batch["P_f14"].to_numpy()
    )
    assert batch["detected"].iloc[-1] and streamed[-1].most_probable == "f14"
