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


def _strength_run(label, strength, effect, onset=200.0, column_onset=None, seed=0):
    """A run of ``label`` at ``strength`` whose outputs move by ``effect`` times its offset."""
    offsets = {label: tuple(effect * v for v in OFFSETS[label])}
    record = make_record(400, fault=label, onset=onset, seed=seed, offsets=offsets)
    start = onset if column_onset is None else column_onset
    record[label] = np.where(record["t"] >= start, strength, 0.0)
    return label, record, strength


def test_detection_limits_are_the_smallest_strength_from_which_every_run_is_detected(calibrated):
    from nnfdi.fdi import learn_detection_limits

    bank, _ = calibrated
    runs = [
        _strength_run("f1", 0.1, 0.02, seed=1),  # 0.001 in X and F, one sigma: not detected
        _strength_run("f1", 0.5, 0.5, seed=2),
        _strength_run("f1", 1.0, 1.0, seed=3),
        # detected at 0.1, missed at 0.5: the limit is where detection holds for good
        _strength_run("f2", 0.1, 1.0, seed=4),
        _strength_run("f2", 0.5, 0.0, seed=5),
        _strength_run("f2", 1.0, 1.0, seed=6),
        # its effect begins before the onset its column gives: a detection before it is none
        _strength_run("f6", 1.0, 1.0, onset=100.0, column_onset=300.0, seed=7),
        _strength_run("f3", 0.3, 1.0, seed=8),
        ("no-such-model", make_record(400), 1.0),
    ]
    learnt = learn_detection_limits(bank, runs)
    assert learnt["limits"] == {"f1": 0.5, "f2": 1.0, "f6": None, "f3": 0.3}
    assert learnt["runs"]["f1"] == [[0.1, 0], [0.5, 1], [1.0, 1]]
    assert learnt["runs"]["f2"] == [[0.1, 1], [0.5, 0], [1.0, 1]]
    json.dumps(learnt)


def test_calibration_with_runs_of_known_strength_stores_the_limits_and_prints_them():
    from nnfdi.fdi import learn_detection_limits

    bank = FakeBank()
    free = [make_record(800, seed=100), make_record(800, seed=101)]
    faulty = {
        lab: [(make_record(400, fault=lab, onset=200, seed=110 + i), 200.0)]
        for i, lab in enumerate(OFFSETS)
    }
    runs = [
        _strength_run("f1", s, e, seed=20 + i)
        for i, (s, e) in enumerate(((0.1, 0.02), (0.5, 0.5), (1.0, 1.0)))
    ]
    runs.append(_strength_run("f9", 1.0, 0.0, seed=30))
    summary = calibrate(bank, free, faulty, strength_runs=runs)
    section = bank.calibration[CALIBRATION_KEY]
    assert section["detection_limits"] == learn_detection_limits(bank, runs)
    assert summary.detection_limits == {"f1": 0.5, "f9": None}
    assert "detection limits" in str(summary) and "f1 0.5" in str(summary)
    assert "at no strength: f9" in str(summary)
    assert summary.to_dict()["detection_limits"] == {"f1": 0.5, "f9": None}
