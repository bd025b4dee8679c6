"""The data-quality stage: states, batch against streaming, and no fault from bad data."""

import math
import warnings

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nnfdi.fdi import QUALITY_STATES, Diagnoser, QualityTracker, assess_quality, learn_frozen_limits
from nnfdi.fdi._quality import FLAG_FROZEN, FLAG_NOT_FINITE, FLAG_OUT_OF_RANGE, describe_quality

from ._fakes import calibrated_bank, make_record

COLUMNS = ("CV", "P1", "P2", "T1", "X", "F")


@pytest.fixture(scope="module")
def bank():
    return calibrated_bank()[0]


def _diagnose(diagnoser, record):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return diagnoser.run(record)


def _stream(diagnoser, record):
    monitor = diagnoser.monitor()
    return [d for row in record.itertuples(index=False) for d in monitor.update_all(tuple(row))]


def test_states_of_a_damaged_record():
    values = np.full((12, 2), 0.5) + np.arange(12)[:, None] * 1e-3
    absent = np.zeros(12, dtype=bool)
    absent[2] = True
    values[2] = np.nan
    values[5, 1] = np.inf
    values[8, 0] = 1.2
    state, flags = assess_quality(values, absent, refill_samples=1)
    names = [QUALITY_STATES[s] for s in state]
    assert names == ["ok", "ok", "absent", "refilling", "ok", "invalid", "refilling", "ok",
                     "invalid", "refilling", "ok", "ok"]  # fmt: skip
    assert flags[5, 1] == FLAG_NOT_FINITE and flags[8, 0] == FLAG_OUT_OF_RANGE
    assert describe_quality(state[5], flags[5], ("CV", "X")) == "invalid: X"


def test_frozen_signal_and_saturation():
    rng = np.random.default_rng(0)
    values = rng.uniform(0.2, 0.8, (20, 2))
    values[5:12, 0] = values[5, 0]  # frozen for 7 samples
    values[14:20, 1] = 1.0  # saturated at the range's end: not frozen
    state, flags = assess_quality(values, np.zeros(20, bool), frozen_limits=[3, 3])
    frozen = (flags[:, 0] & FLAG_FROZEN) != 0
    assert np.flatnonzero(frozen).tolist() == list(range(7, 12))
    assert not (flags[:, 1] & FLAG_FROZEN).any()
    assert describe_quality(state[7], flags[7], ("X", "F")) == "frozen: X"
    # limit 0: never frozen
    _, flags = assess_quality(values, np.zeros(20, bool), frozen_limits=[0, 0])
    assert not (flags & FLAG_FROZEN).any()


def test_frozen_limits_learnt_from_fault_free_records():
    rng = np.random.default_rng(1)
    noisy = pd.DataFrame(rng.uniform(0.1, 0.9, (500, 3)), columns=["CV", "X", "F"])
    noisy.loc[10:13, "F"] = 0.3  # a run of 4 in the fault-free data
    still = noisy.copy()
    still["CV"] = 0.5  # a controller held still: never frozen
    limits = learn_frozen_limits([noisy, still], ["CV", "X", "F"])
    assert limits == [0, 2, 5]
    assert learn_frozen_limits([], ["CV"]) == [0]


signal_values = st.one_of(
    st.floats(0.0, 1.0),
    st.sampled_from([math.nan, math.inf, -0.5, 1.5, 0.25, 0.0, 1.0]),
)


@settings(max_examples=60, deadline=None)
@given(
    rows=st.lists(st.tuples(st.booleans(), signal_values, signal_values), min_size=1, max_size=40),
    refill=st.integers(0, 4),
    limits=st.lists(st.integers(0, 4), min_size=2, max_size=2),
    tolerance=st.sampled_from([0.0, 0.1]),
)
def test_streaming_quality_equals_batch(rows, refill, limits, tolerance):
    absent = np.array([r[0] for r in rows])
    values = np.array([[r[1], r[2]] for r in rows], dtype=np.float64)
    values[absent] = np.nan
    state, flags = assess_quality(values, absent, limits, refill, tolerance)
    tracker = QualityTracker(2, limits, refill, tolerance)
    for i, row in enumerate(values):
        s, f = tracker.absent() if absent[i] else tracker.update(row.tolist())
        assert s == state[i], i
        assert f == flags[i].tolist(), i
        if i == len(values) // 2:  # a restarted tracker goes on exactly
            resumed = QualityTracker(2, limits, refill, tolerance)
            resumed.load_state_dict(tracker.state_dict())
            tracker = resumed


def test_dropout_suspends_the_decision_until_the_regressors_refill(bank):
    record = make_record(400, seed=3)
    record.loc[250:252, "X"] = np.nan
    damaged = record.drop(index=range(150, 160)).reset_index(drop=True)
    diagnoser = Diagnoser(bank, frozen_limits={"X": 3, "F": 3})
    res = _diagnose(diagnoser, damaged)
    table = res.table
    assert len(table) == 400
    assert (table["quality"].iloc[150:160] == "absent").all()
    refill = bank.max_lag
    assert (table["quality"].iloc[160 : 160 + refill] == "refilling").all()
    assert table["quality"].iloc[160 + refill] == "ok"
    assert (table["quality"].iloc[250:253] == "invalid: X").all()
    assert np.isnan(res.residuals[table["quality"] != "ok"]).all()
    assert not table["detected"].any()
    episodes = res.quality_episodes()
    assert [(e["start"], e["samples"]) for e in episodes] == [
        (150.0, 10 + refill),
        (250.0, 3 + refill),
    ]
    assert res.to_dict()["quality"]["samples"]["absent"] == 10
    decisions = _stream(diagnoser, damaged)
    assert [d.quality for d in decisions] == list(table["quality"])
    assert [d.t for d in decisions] == list(table["t"])


def test_frozen_signal_is_a_data_quality_problem_not_a_fault(bank):
    record = make_record(400, seed=4)
    stuck = record.copy()
    stuck.loc[200:399, "F"] = stuck.loc[200, "F"]
    res = _diagnose(Diagnoser(bank, frozen_limits={"F": 2}), stuck)
    quality = res.table["quality"]
    assert (quality.iloc[201:] == "frozen: F").all()
    assert not res.table["detected"].any()
    # without the data-quality stage, the frozen F is seen as a fault
    assert _diagnose(Diagnoser(bank, frozen_limits=0), stuck).diagnosis.detected


def test_calibration_learns_the_frozen_limits(bank):
    limits = bank.calibration["fdi"]["frozen_limits"]
    assert set(limits) == set(COLUMNS)
    assert all(v >= 2 or v == 0 for v in limits.values())


def test_invalid_data_quality_parameters(bank):
    for kwargs, match in [
        ({"refill_samples": -1}, "refill_samples"),
        ({"frozen_limits": -2}, "frozen_limits"),
        ({"frozen_limits": {"X": 1.5}}, "frozen_limits"),
        ({"frozen_limits": {"Q": 3}}, "signal"),
    ]:
        with pytest.raises(ValueError, match=match):
            Diagnoser(bank, **kwargs).run(make_record(50))


def test_a_huge_time_gap_fills_only_enough_to_flush_the_windows(bank):
    from nnfdi.fdi._records import MAX_FILLED_SAMPLES

    record = make_record(200, seed=6)
    record.loc[100:, "t"] += 1e12  # a clock jump, or a plant stopped for ages
    diagnoser = Diagnoser(bank, frozen_limits={"X": 2, "F": 2})
    res = _diagnose(diagnoser, record)
    assert res.n_samples == 200 + MAX_FILLED_SAMPLES
    assert res.table["t"].iloc[100 + MAX_FILLED_SAMPLES] == 100 + 1e12
    assert not res.table["detected"].any()
    decisions = _stream(diagnoser, record)
    assert [d.t for d in decisions] == list(res.table["t"])
    assert [d.quality for d in decisions] == list(res.table["quality"])


def test_outside_the_training_envelope_suspends_the_decision(bank):
    from nnfdi.fdi import TrainingEnvelope

    envelope = TrainingEnvelope.from_dict(bank.calibration["fdi"]["envelope"])
    assert envelope.signals == ("P1", "P2", "T1") and envelope.n_samples_ > 0
    record = make_record(300, seed=7)
    record.loc[150:169, "P1"] = envelope.high_[0] + 0.05  # an operating point never trained on
    diagnoser = Diagnoser(bank, frozen_limits=0)
    res = _diagnose(diagnoser, record)
    quality = res.table["quality"]
    assert (quality.iloc[150:170] == "outside the training envelope: P1").all()
    assert (quality.iloc[170 : 170 + bank.max_lag] == "refilling").all()
    assert not res.table["detected"].any()
    assert [d.quality for d in _stream(diagnoser, record)] == list(quality)
    # the same record without the envelope: the decision runs on the extrapolation
    assert (_diagnose(Diagnoser(bank, frozen_limits=0, envelope=False), record).table["quality"]
            == "ok").all()  # fmt: skip


def test_envelope_novelty_round_trip_and_errors():
    from nnfdi.fdi import TrainingEnvelope

    rng = np.random.default_rng(3)
    u = rng.uniform(0, 1, 2000)
    frame = pd.DataFrame({"CV": u, "P1": u + 0.01 * rng.standard_normal(2000)})
    env = TrainingEnvelope(signals=("CV", "P1")).fit([frame])
    # each value within its range, the combination never seen
    novel = np.array([[0.9, 0.1], [0.5, 0.5]])
    assert env.outside(novel).tolist() == [[True, True], [False, False]]
    assert [env.outside_one(row) for row in novel.tolist()] == env.outside(novel).tolist()
    again = TrainingEnvelope.from_dict(env.to_dict())
    assert again.outside(novel).tolist() == env.outside(novel).tolist()
    with pytest.raises(ValueError, match="not a training envelope"):
        TrainingEnvelope.from_dict({"format": "x"})
    # a signal that a fault moves is left out, with the fault named
    frame["t"] = np.arange(2000.0)
    moved = frame.copy()
    moved.loc[1000:, "P1"] = 1.5
    kept = TrainingEnvelope(signals=("CV", "P1")).fit_excluding_fault_moved(
        [frame], {"f17": [(moved, 1000.0)], "f1": [(frame, 1000.0)]}
    )
    assert kept.signals == ("CV",) and kept.excluded_ == {"P1": ["f17"]}
    assert TrainingEnvelope.from_dict(kept.to_dict()).excluded_ == {"P1": ["f17"]}
    with pytest.raises(ValueError, match="lacks column"):
        TrainingEnvelope(signals=("Q",)).fit([frame])


def test_a_sample_without_any_value_is_absent_in_batch_and_streaming():
    values = np.full((6, 3), 0.5) + np.arange(6)[:, None] * 1e-3
    values[2] = np.nan  # a disconnected source: no value at all
    values[4, 1] = np.nan  # one signal missing: invalid
    state, flags = assess_quality(values, np.zeros(6, dtype=bool), refill_samples=0)
    names = [QUALITY_STATES[s] for s in state]
    assert names == ["ok", "ok", "absent", "ok", "invalid", "ok"]
    tracker = QualityTracker(3, refill_samples=0)
    assert [QUALITY_STATES[tracker.update(list(row))[0]] for row in values] == names
