"""calibrate(): thresholds and signature table stored in bank.calibration."""

import json

import numpy as np
import pytest

from nnfdi.fdi import (
    CALIBRATION_KEY,
    CalibrationError,
    Diagnoser,
    NotCalibratedError,
    SignatureTable,
    ThresholdDetector,
    calibrate,
    read_calibration,
)

from ._fakes import OFFSETS, FakeBank, calibrated_bank, make_record


@pytest.fixture(scope="module")
def calibrated():
    return calibrated_bank()


def test_thresholds_and_table_learnt(calibrated):
    bank, summary = calibrated
    np.testing.assert_allclose(summary.thresholds.sigma_, 1e-3, rtol=0.1)
    np.testing.assert_allclose(summary.thresholds.thresholds_, 10 * summary.thresholds.sigma_)
    table = summary.signatures
    assert table.signature("f1") == (1, 0, 1, 0)
    assert table.signature("f2") == (0, 0, 1, 0)
    assert table.undetectable_faults == ["f5", "f14"]
    assert [g.members for g in table.groups_ if g.kind == "group"] == [("f3", "f6", "f9")]
    assert summary.fault_free_alarms == 0
    assert summary.fault_free_samples == 2 * (800 - bank.max_lag)
    runs = summary.runs.set_index("fault")
    # two samples beyond a threshold detect (the default confirmation): an abrupt f6 at 1 s
    assert runs.loc["f6", "delay"] == 1.0 and np.isnan(runs.loc["f5", "tau"])
    assert summary.faults_without_runs == []
    assert "S_X0" in str(summary) and "G1" in str(summary)


def test_layout_in_bank_calibration_is_json(calibrated):
    bank, summary = calibrated
    section = json.loads(json.dumps(bank.calibration[CALIBRATION_KEY]))
    assert section["format"] == "nnfdi.fdi/1" and section["dt"] == 1.0
    assert section["thresholds"]["kappa"] == 10.0
    assert section["thresholds"]["thresholds"] == pytest.approx(
        list(summary.thresholds.thresholds_)
    )
    assert section["signatures"]["entries"] == ["X+", "X-", "F+", "F-"]
    assert section["signatures"]["faults"] == list(OFFSETS)
    assert section["signatures"]["groups"][0]["members"] == ["fault-free", "f5", "f14"]
    json.dumps(summary.to_dict())


def test_round_trip_through_json_gives_the_same_diagnosis(calibrated):
    bank, _ = calibrated
    copy = FakeBank()
    copy.calibration = json.loads(json.dumps(bank.calibration))
    det, table, dt = read_calibration(copy)
    assert isinstance(det, ThresholdDetector) and isinstance(table, SignatureTable)
    rec = make_record(400, fault="f3", onset=200, seed=21)
    a = Diagnoser(bank).run(rec)
    b = Diagnoser(copy).run(rec)
    assert a.diagnosis == b.diagnosis
    np.testing.assert_array_equal(a.probabilities, b.probabilities)


def test_min_count_and_kappa_are_used():
    bank, summary = calibrated_bank(kappa=2.0)
    np.testing.assert_allclose(summary.thresholds.thresholds_, 2 * summary.thresholds.sigma_)
    assert summary.fault_free_alarms > 0  # 2 sigma: false alarms on noise
    assert bank.calibration["fdi"]["thresholds"]["kappa"] == 2.0
    _, summary = calibrated_bank(min_count=10**6)
    assert summary.signatures.signatures_.sum() == 0
    assert summary.signatures.to_dict()["min_count"] == 10**6


def test_calibrate_bad_inputs():
    bank = FakeBank()
    free = [make_record(100)]
    with pytest.raises(CalibrationError, match="f4"):
        calibrate(bank, free, {"f4": [(make_record(100), 50.0)]})
    with pytest.raises(ValueError, match="fault-free record"):
        calibrate(bank, [], {"f1": [(make_record(100), 50.0)]})
    with pytest.raises(ValueError, match="after the record"):
        calibrate(bank, free, {"f1": [(make_record(100), 500.0)]})
    with pytest.raises(NotCalibratedError):
        read_calibration(bank)
    assert read_calibration(bank, require=False) == (None, None, 1.0)


def test_write_false_leaves_bank_untouched():
    bank = FakeBank()
    summary = calibrate(
        bank, [make_record(200)], {"f1": [(make_record(200, "f1", 100), 100.0)]}, write=False
    )
    assert bank.calibration == {}
    assert summary.faults_without_runs == ["f2", "f3", "f5", "f6", "f9", "f14"]


def test_calibrate_alone_learns_the_single_stage_ratio(calibrated):
    # the ratio comes from the fault-free records, like a threshold, not from a fallback
    from nnfdi.fdi import learn_single_stage_ratio

    bank, _ = calibrated
    section = bank.calibration[CALIBRATION_KEY]
    assert section["single_stage_window_s"] == 50.0
    fresh = [make_record(800, seed=s) for s in (11, 12)]
    assert section["single_stage_ratio"] >= 1.0
    assert learn_single_stage_ratio(bank, fresh, margin=1.0) <= 1.5 * section["single_stage_ratio"]
    assert "outlier_tolerance" not in section  # fixed-strength models keep the paper's rule
