"""Bad input: records, samples and banks the decision engine must refuse or flag."""

import numpy as np
import pytest

from nnfdi.fdi import (
    CalibrationError,
    Diagnoser,
    MissingColumnError,
    MissingSampleWarning,
    NotCalibratedError,
    OutOfRangeError,
    RecordError,
    SamplingPeriodError,
    ThresholdDetector,
    TimeGapError,
    prepare_record,
    write_calibration,
)

from ._fakes import FakeBank, calibrated_bank, make_record
from ._reference import window_sums


@pytest.fixture(scope="module")
def bank():
    return calibrated_bank()[0]


@pytest.mark.parametrize(
    "error",
    [
        RecordError,
        MissingColumnError,
        SamplingPeriodError,
        TimeGapError,
        OutOfRangeError,
        NotCalibratedError,
        CalibrationError,
    ],
)
def test_errors_are_value_errors(error):
    assert issubclass(error, ValueError)


def test_missing_column(bank):
    rec = make_record(50).drop(columns=["P2"])
    with pytest.raises(MissingColumnError, match="P2"):
        Diagnoser(bank).run(rec)
    monitor = Diagnoser(bank).monitor()
    with pytest.raises(MissingColumnError, match="P2"):
        monitor.update({"t": 0.0, "CV": 0.5, "P1": 0.8, "T1": 0.4, "X": 0.4, "F": 0.5})
    with pytest.raises(MissingColumnError):
        monitor.update((0.0, 0.5, 0.8))


def test_empty_and_non_numeric_records(bank):
    with pytest.raises(RecordError, match="no samples"):
        Diagnoser(bank).run(make_record(5).iloc[:0])
    rec = make_record(5).astype({"CV": object})
    rec.loc[2, "CV"] = "open"
    with pytest.raises(RecordError, match="numeric"):
        Diagnoser(bank).run(rec)


def test_nan_samples_are_flagged_and_skipped(bank):
    rec = make_record(300, fault="f6", onset=150, seed=3)
    rec.loc[[10, 160], "X"] = np.nan
    rec.loc[161, :] = [161.0] + [np.nan] * 6
    with pytest.warns(MissingSampleWarning, match="3 sample"):
        res = Diagnoser(bank).run(rec)
    assert res.n_samples == 300
    assert res.missing[[10, 160, 161]].all()
    assert np.isnan(res.residuals[[10, 160, 161]]).all()
    tab = res.to_pandas()
    assert tab.missing[[10, 160, 161]].all() and not tab.missing[150:160].any()
    # the probabilities stay defined and the diagnosis is unchanged by the skipped samples
    p = tab.loc[160:, ["P_f3", "P_f6", "P_f9"]].to_numpy()
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert res.diagnosis.most_probable == "f6"
    # the skipped samples add nothing to the sums
    tau = int(res.diagnosis.detection_time)
    expected = np.sqrt(window_sums(res.residuals, 51, start=tau).sum(axis=-1))
    np.testing.assert_allclose(res.distances[tau:], expected[tau:], rtol=1e-9)


def test_nan_in_prepare_record_is_held():
    rec = make_record(10)
    rec.loc[0, "CV"] = np.nan
    rec.loc[4, "CV"] = np.inf
    prep = prepare_record(rec)
    assert prep.missing.tolist() == [True, False, False, False, True] + [False] * 5
    assert prep.frame.loc[0, "CV"] == 0.5  # mid-scale before any valid value
    assert prep.frame.loc[4, "CV"] == rec.loc[3, "CV"]
    assert prep.n_nan == 2 and prep.n_filled == 0


def test_time_gaps_are_filled_or_refused(bank):
    rec = make_record(100).drop(index=[30, 31, 32])
    prep = prepare_record(rec)
    assert len(prep.frame) == 100 and prep.n_filled == 3
    np.testing.assert_array_equal(prep.frame.t, np.arange(100.0))
    assert prep.missing.sum() == 3
    np.testing.assert_array_equal(prep.frame.loc[30:32, "X"], rec.loc[29, "X"])
    with pytest.raises(TimeGapError, match="3 sample"):
        Diagnoser(bank, fill_gaps=False).run(rec)
    monitor = Diagnoser(bank, fill_gaps=False).monitor()
    rows = list(rec.itertuples(index=False))
    for row in rows[:30]:
        monitor.update(row)
    with pytest.raises(TimeGapError):
        monitor.update(rows[30])


def test_wrong_sampling_period(bank):
    rec = make_record(100)
    rec["t"] = rec["t"] * 0.5
    with pytest.raises(SamplingPeriodError, match="0.5"):
        Diagnoser(bank).run(rec)
    rec = make_record(100)
    rec["t"] = rec["t"] * 2.0
    with pytest.raises(SamplingPeriodError, match="every 2 s"):
        Diagnoser(bank).run(rec)
    rec = make_record(100)
    rec.loc[50, "t"] = 49.5
    with pytest.raises(SamplingPeriodError, match="multiple"):
        Diagnoser(bank).run(rec)
    monitor = Diagnoser(bank).monitor()
    monitor.update(tuple(rec.iloc[0]))
    with pytest.raises(SamplingPeriodError):
        monitor.update((0.5,) + tuple(rec.iloc[1, 1:]))


def test_time_not_increasing(bank):
    rec = make_record(100)
    rec.loc[60, "t"] = 59.0
    with pytest.raises(SamplingPeriodError, match=r"step 59 -> 60 is 0 s$"):
        Diagnoser(bank).run(rec)
    rec = make_record(100)
    rec.loc[60, "t"] = np.nan
    with pytest.raises(SamplingPeriodError, match="sample 61 .after t = 59 s. is nan"):
        Diagnoser(bank).run(rec)
    monitor = Diagnoser(bank).monitor()
    monitor.update(tuple(rec.iloc[5]))
    with pytest.raises(
        SamplingPeriodError,
        match=r"^time t = 4 s does not increase \(the previous sample is at 5 s\); expected",
    ):
        monitor.update(tuple(rec.iloc[4]))


def test_values_outside_unit_range_are_invalid_data(bank):
    rec = make_record(100)
    rec.loc[70, "F"] = 1.02
    with pytest.warns(MissingSampleWarning, match="out-of-range"):
        res = Diagnoser(bank).run(rec)
    table = res.table
    assert table.loc[70, "quality"] == "invalid: F"
    assert table.loc[70, "missing"] and not table["detected"].any()
    # within the tolerance the value is valid
    res = Diagnoser(bank, range_tolerance=0.05).run(rec)
    assert (res.table["quality"] == "ok").all()
    monitor = Diagnoser(bank).monitor()
    decisions = [monitor.update(tuple(row)) for row in rec.itertuples(index=False)]
    assert decisions[70].quality == "invalid: F" and decisions[70].missing
    assert [d.quality for d in decisions] == list(table["quality"])


def test_bank_without_thresholds():
    bank = FakeBank()
    with pytest.raises(NotCalibratedError, match="calibrate"):
        Diagnoser(bank).run(make_record(20))
    with pytest.raises(NotCalibratedError):
        Diagnoser(bank, scheme="hierarchical").monitor()
    # thresholds without a signature table: only the single stage can run
    det = ThresholdDetector.from_dict(
        {"kappa": 10.0, "sigma": [1e-3] * 2, "thresholds": [1e-2] * 2}
    )
    write_calibration(bank, det)
    with pytest.raises(NotCalibratedError, match="signature table"):
        Diagnoser(bank).run(make_record(20))
    res = Diagnoser(bank, scheme="single-stage").run(make_record(200, fault="f9", onset=100))
    assert res.diagnosis.most_probable == "f9"
    # an uncalibrated bank can still run the single stage (no thresholds needed)
    res = Diagnoser(FakeBank(), scheme="single-stage").run(make_record(200, fault="f9", onset=100))
    assert res.diagnosis.detected and res.diagnosis.most_probable == "f9"


def test_inconsistent_calibration(bank):
    other = FakeBank(offsets={"f1": (0.05, 0.05), "f2": (0.0, 0.05)})
    other.calibration = {"fdi": dict(bank.calibration["fdi"])}
    with pytest.raises(CalibrationError, match="no model"):
        Diagnoser(other).run(make_record(20))
    other.calibration["fdi"]["thresholds"] = {"kappa": 10.0, "sigma": [1.0], "thresholds": [0.0]}
    with pytest.raises(CalibrationError):
        Diagnoser(other).run(make_record(20))
    other.calibration["fdi"] = {"format": "something-else/9", "thresholds": {}}
    with pytest.raises(CalibrationError, match="format"):
        Diagnoser(other).run(make_record(20))


class _WrongOutputsBank(FakeBank):
    def residuals(self, record, mode=None):
        return super().residuals(record)[:, :, :1]

    def streamer(self, mode=None):
        inner = super().streamer()

        class _S:
            def reset(self):
                inner.reset()

            def update(self, u, y):
                return inner.update(u, y)[:, :1]

        return _S()


def test_bank_returning_wrong_residual_shape(bank):
    wrong = _WrongOutputsBank()
    wrong.calibration = bank.calibration
    with pytest.raises(ValueError, match="shape"):
        Diagnoser(wrong).run(make_record(20))
    with pytest.raises(ValueError, match="shape"):
        Diagnoser(wrong).monitor().update(tuple(make_record(1).iloc[0]))


def test_sample_decision_export(bank):
    monitor = Diagnoser(bank).monitor()
    rec = make_record(5)
    decisions = [monitor.update(row._asdict()) for row in rec.itertuples(index=False)]
    d = decisions[-1].to_dict()
    assert d["t"] == 4.0 and d["detected"] is False and d["missing"] is False
    assert d["candidates"] == ["fault-free", "f5", "f14"]
    assert set(d["probabilities"]) == set(d["candidates"])
    assert sum(d["probabilities"].values()) == pytest.approx(1.0)
    assert decisions[0].missing and decisions[0].to_dict()["confidence"] is not None
    assert decisions[-1] == decisions[-1] and decisions[-1] != decisions[-2]
