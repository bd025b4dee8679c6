"""Diagnoser: group tracking, threshold isolation, schemes, batch and streaming."""

import json
import tracemalloc

import numpy as np
import pytest

from nnfdi.fdi import (
    Diagnoser,
    MissingSampleWarning,
    SignatureTable,
    ThresholdDetector,
    fault_probabilities,
    write_calibration,
)

from ._fakes import OFFSETS, PrecomputedBank, calibrated_bank, make_record
from ._reference import isolation_vote

LABELS = ["fault-free", "f1", "f2", "f3"]
SIGNATURES = {"f1": [1, 0, 1, 0], "f2": [0, 0, 1, 0], "f3": [0, 0, 0, 1]}
#: The paper's detection rule (eq. (6)): one sample beyond a threshold detects. The
#: synthetic residuals below place single exceedances where the rule is to be seen.
PAPER_RULE = 1


def _bank(r, signatures=SIGNATURES, labels=LABELS):
    bank = PrecomputedBank(r, labels)
    det = ThresholdDetector.from_dict({"kappa": 10.0, "sigma": [0.1, 0.1], "thresholds": [1, 1]})
    write_calibration(bank, det, SignatureTable.from_signatures(signatures))
    return bank


@pytest.fixture(scope="module")
def fake():
    bank, summary = calibrated_bank()
    return bank


def test_online_candidates_follow_observed_entries():
    n = 30
    r = np.zeros((n, 4, 2))
    r[10, 0] = [0.0, 2.0]  # F+ at 10: f1 and f2
    r[15, 0] = [3.0, 0.0]  # X+ at 15: only f1 contains {F+, X+}
    res = Diagnoser(_bank(r), confirmation=PAPER_RULE, scheme="hierarchical").run_residuals(r)
    cand = res.candidate_labels()
    assert all(c == () for c in cand[:10])
    assert all(c == ("f1", "f2") for c in cand[10:15])
    assert all(c == ("f1",) for c in cand[15:])
    assert list(res.group[10:15]) == [""] * 5  # f1 and f2 are two groups
    assert list(res.group[15:]) == ["f1"] * 15
    assert res.diagnosis.candidates == ["f1"] and res.diagnosis.group == ["f1"]
    assert res.tau[10] == 10.0 and np.isnan(res.tau[9])
    assert not res.unknown_signature.any()


def test_unknown_signature_falls_back_to_largest_overlap():
    r = np.zeros((20, 4, 2))
    r[5, 0] = [0.0, 2.0]  # F+
    r[8, 0] = [0.0, -2.0]  # F-: no signature has both F+ and F-
    res = Diagnoser(_bank(r), confirmation=PAPER_RULE, scheme="hierarchical").run_residuals(r)
    assert not res.unknown_signature[:8].any() and res.unknown_signature[8:].all()
    assert res.candidate_labels()[-1] == ("f1", "f2", "f3")


def test_group_column_names_a_complete_group():
    sig = {"f1": [0, 0, 0, 1], "f2": [0, 0, 0, 1], "f3": [1, 1, 1, 1]}
    r = np.zeros((10, 4, 2))
    r[3, 0] = [0.0, -2.0]
    res = Diagnoser(_bank(r, sig), confirmation=PAPER_RULE, scheme="hierarchical").run_residuals(r)
    assert res.candidate_labels()[3] == ("f1", "f2", "f3")  # f3 contains F- too
    assert list(res.group[3:]) == [""] * 7  # candidates span G1 and f3
    assert res.diagnosis.group == ["f1", "f2", "f3"] and res.diagnosis.group_name is None
    sig["f3"] = [1, 1, 1, 0]
    res = Diagnoser(_bank(r, sig), confirmation=PAPER_RULE, scheme="hierarchical").run_residuals(r)
    assert list(res.group[3:]) == ["G1"] * 7
    assert res.diagnosis.group == ["f1", "f2"] and res.diagnosis.group_name == "G1"


def _isolation_residuals():
    n = 40
    r = np.zeros((n, 4, 2))
    r[10, 0] = [0.0, 2.0]  # F+: candidates f1, f2
    r[12, 1] = [0.0, 5.0]  # model f1 exceeds once (an outlier)
    r[20:22, 1] = [5.0, 0.0]  # then twice more
    return r


def test_threshold_isolation_without_tolerance():
    r = _isolation_residuals()
    res = Diagnoser(
        _bank(r), confirmation=PAPER_RULE, scheme="hierarchical", outlier_tolerance=0
    ).run_residuals(r)
    assert list(res.isolated[10:12]) == ["", ""]
    assert list(res.isolated[12:]) == ["f2"] * 28
    assert res.remaining[12:, 2].all() and not res.remaining[12:, 1].any()
    assert res.candidates[12:, 1].all()  # eliminated but still a candidate for P
    d = res.diagnosis
    assert d.isolated_threshold == "f2" and d.isolation_time == 12.0
    assert d.remaining == ["f2"]


def test_threshold_isolation_with_tolerance():
    r = _isolation_residuals()
    res1 = Diagnoser(
        _bank(r), confirmation=PAPER_RULE, scheme="hierarchical", outlier_tolerance=1
    ).run_residuals(r)
    assert list(res1.isolated[12:20]) == [""] * 8
    assert res1.diagnosis.isolated_threshold == "f2" and res1.diagnosis.isolation_time == 20.0
    res3 = Diagnoser(
        _bank(r), confirmation=PAPER_RULE, scheme="hierarchical", outlier_tolerance=3
    ).run_residuals(r)
    assert res3.diagnosis.isolated_threshold is None
    assert res3.diagnosis.remaining == ["f1", "f2"]


def test_exceedances_before_tau_do_not_eliminate():
    r = _isolation_residuals()
    r[5, 2] = [9.0, 9.0]  # model f2 far off before the detection
    res = Diagnoser(_bank(r), confirmation=PAPER_RULE, scheme="hierarchical").run_residuals(r)
    assert res.diagnosis.isolated_threshold == "f2"


def test_probabilities_within_candidates_from_tau():
    n = 60
    rng = np.random.default_rng(2)
    r = rng.normal(0, 0.05, (n, 4, 2))
    r[20, 0] = [0.0, -3.0]  # F-: only f3
    r[20:, 3] *= 0.1
    res = Diagnoser(
        _bank(r), confirmation=PAPER_RULE, scheme="hierarchical", window=10.0
    ).run_residuals(r)
    assert np.isnan(res.probabilities[:20]).all()
    assert (res.most_probable[:20] == "fault-free").all()
    assert np.isnan(res.probabilities[20:, :3]).all()
    np.testing.assert_allclose(res.probabilities[20:, 3], 1.0)
    np.testing.assert_allclose(res.confidence[20:], 1.0)
    r[20, 0] = [0.0, 3.0]  # F+: f1, f2
    res = Diagnoser(
        _bank(r), confirmation=PAPER_RULE, scheme="hierarchical", window=10.0
    ).run_residuals(r)
    p = res.probabilities[20:, 1:3]
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    np.testing.assert_allclose(p, fault_probabilities(res.distances[20:, 1:3]))


def _flickering_residuals(n=300, onset=20, seed=21):
    """F+ on R_0 from ``onset`` (candidates f1, f2); after it, f1 or f2 fits each sample
    best at random (f1 in about 60 % of them), the other one off by a little."""
    rng = np.random.default_rng(seed)
    r = np.zeros((n, 4, 2))
    r[onset:, 0] = [0.0, 2.0]
    r[:, 3] = [5.0, 5.0]
    f1_best = rng.random(n) < 0.6
    r[:, 1, 0] = np.where(f1_best, 0.1, 0.3)
    r[:, 2, 0] = np.where(f1_best, 0.3, 0.1)
    return r


@pytest.mark.parametrize("vote_window", [0.0, 4.0, 9.0, 40.0])
def test_isolation_vote_names_the_candidate_that_led_most_often(vote_window):
    r = _flickering_residuals()
    res = Diagnoser(_bank(r), confirmation=PAPER_RULE, scheme="hierarchical", window=0.0,
                    vote_window=vote_window).run_residuals(r)  # fmt: skip
    labels = np.array(res.fault_labels + ["fault-free"], dtype=object)
    index = {lab: m for m, lab in enumerate(res.fault_labels)}
    leader = np.array([index.get(lab, -1) for lab in res.probability_leader])
    # with T = 0 the leader is the sample's own least distance
    after = res.detected
    assert (leader[after] == np.argmin(res.distances[after][:, 1:3], axis=1) + 1).all()
    assert {"f1", "f2"} == set(res.probability_leader[after])
    expected = isolation_vote(leader, res.detected, res.candidates, int(vote_window) + 1)
    assert list(res.most_probable) == list(labels[expected])
    overruled = res.most_probable != res.probability_leader
    assert (res.confidence[overruled] == 0.0).all()
    kept = after & ~overruled
    np.testing.assert_array_equal(res.confidence[kept], 1.0 - 0.1 / 0.3)
    if vote_window == 0.0:
        assert not overruled.any()
    if vote_window == 40.0:
        # a 41-sample vote of a 60/40 race names f1 far more often than the leader does
        assert (res.probability_leader[40:] == "f1").mean() < 0.7
        assert (res.most_probable[40:] == "f1").mean() > 0.85
        assert res.diagnosis.most_probable == "f1"
    changes = int(np.sum(res.most_probable[1:] != res.most_probable[:-1]))
    leader_changes = int(np.sum(res.probability_leader[1:] != res.probability_leader[:-1]))
    assert changes <= leader_changes
    mon = Diagnoser(_bank(r), confirmation=PAPER_RULE, scheme="hierarchical", window=0.0,
                    vote_window=vote_window).monitor()  # fmt: skip
    _decisions_equal(res, [mon.update_residuals(x) for x in r], range(len(r)))
    assert mon.diagnosis == res.diagnosis
    d = res.diagnosis
    assert d.probability_leader == res.probability_leader[-1]
    assert d.ambiguous[0] == d.most_probable == res.most_probable[-1]


def test_a_resumed_monitor_keeps_its_isolation_vote(tmp_path):
    r = _flickering_residuals(n=200)
    diagnoser = Diagnoser(_bank(r), confirmation=PAPER_RULE, scheme="hierarchical", window=0.0,
                          vote_window=30.0)  # fmt: skip
    uninterrupted = diagnoser.monitor()
    whole = [uninterrupted.update_residuals(x) for x in r]
    assert sum(d.most_probable != max(d.probabilities, key=d.probabilities.get)
               for d in whole if d.detected) > 10  # fmt: skip
    for cut in (25, 60, 137):
        first = diagnoser.monitor()
        before = [first.update_residuals(x) for x in r[:cut]]
        path = first.save_state(tmp_path / "state.npz")
        resumed = diagnoser.monitor()
        resumed.load_state(path)
        assert before + [resumed.update_residuals(x) for x in r[cut:]] == whole, cut


def test_isolation_vote_goes_to_a_current_candidate():
    # f2 leads from the detection at 20 s on; at 40 s R_0 turns X+ as well, which f2's
    # signature lacks: the candidates become f1 and f3, and f3 leads
    r = _flickering_residuals(n=80)
    r[20:40, 1, 0], r[20:40, 2, 0] = 0.3, 0.1
    r[40:, 1, 0], r[40:, 2, 0] = 0.3, 0.1
    sig = {"f1": [1, 0, 1, 0], "f2": [0, 0, 1, 0], "f3": [1, 0, 1, 0]}
    r[40:, 0] = [2.0, 2.0]  # X+ and F+: candidates f1 and f3
    r[40:, 3] = [0.2, 0.2]
    res = Diagnoser(_bank(r, signatures=sig), confirmation=PAPER_RULE, scheme="hierarchical",
                    window=0.0, vote_window=30.0).run_residuals(r)  # fmt: skip
    assert (res.most_probable[25:40] == "f2").all()
    assert not res.candidates[40:, 2].any()
    # f2 still has most votes in the window, but is no candidate: among f1 and f3, f3
    assert res.most_probable[40] == res.probability_leader[40] == "f3"
    assert set(res.most_probable[40:]) <= {"f1", "f3"}


def test_end_to_end_group_and_most_probable(fake):
    rec = make_record(700, fault="f6", onset=400, seed=11)
    res = Diagnoser(fake).run(rec)
    d = res.diagnosis
    assert d.detected and d.detection_method == "threshold"
    assert 400.0 <= d.detection_time <= 405.0
    assert d.group_name == "G1" and d.group == ["f3", "f6", "f9"]
    assert d.most_probable == "f6" and d.probability > 0.8 and d.confidence > 0.8
    assert d.isolated_threshold == "f6"
    tab = res.to_pandas()
    assert len(tab) == 700
    late = tab[tab.t >= 460]
    assert (late.most_probable == "f6").all()
    assert (late.group == "G1").all()
    np.testing.assert_allclose(late[["P_f3", "P_f6", "P_f9"]].sum(axis=1), 1.0)
    assert late[["P_fault-free", "P_f1", "P_f2", "P_f5", "P_f14"]].isna().all().all()


def test_end_to_end_fault_free_record(fake):
    res = Diagnoser(fake).run(make_record(700, seed=12))
    d = res.diagnosis
    assert not d.detected and d.most_probable == "fault-free"
    assert d.group == [] and d.candidates == []
    assert not res.alarm.any()
    # the single stage keeps the fault-free model most probable
    assert (res.most_probable[60:] == "fault-free").all()


def test_combined_scheme_finds_undetectable_fault_with_probabilities(fake):
    rec = make_record(700, fault="f5", onset=300, seed=13)
    comb = Diagnoser(fake, scheme="combined").run(rec)
    hier = Diagnoser(fake, scheme="hierarchical").run(rec)
    assert not hier.diagnosis.detected and not hier.alarm.any()
    d = comb.diagnosis
    assert d.detected and d.detection_method == "probability"
    assert 300.0 <= d.detection_time < 360.0
    assert d.group == ["fault-free", "f5", "f14"] and d.group_name == "G0"
    assert d.most_probable == "f5"
    tab = comb.to_pandas()
    before = tab[(tab.t > 60) & (tab.t < 300)]
    assert (before.most_probable == "fault-free").all()
    assert (before.P_f5 < before["P_fault-free"]).all()


def test_single_stage_scheme_uses_all_models_from_t0(fake):
    rec = make_record(500, fault="f9", onset=200, seed=14)
    d = Diagnoser(fake, scheme="single-stage", single_stage_faults=["f3", "f6", "f9"]).run(rec)
    assert d.diagnosis.detection_method == "probability"
    assert d.diagnosis.most_probable == "f9"
    assert d.diagnosis.candidates == ["fault-free", "f3", "f6", "f9"]
    assert not np.isnan(d.probabilities[100:, 0]).any()


def _decisions_equal(res, decisions, rows):
    labels = res.fault_labels
    for dec, i in zip(decisions, rows, strict=True):
        assert dec.t == res.timepts[i]
        assert dec.detected == res.detected[i] and dec.alarm == res.alarm[i]
        assert dec.missing == res.missing[i]
        assert dec.most_probable == res.most_probable[i]
        assert dec.group == res.group[i] and dec.isolated == res.isolated[i]
        assert dec.candidates == tuple(np.array(labels)[res.candidates[i]])
        p = np.array([dec.probabilities.get(lab, np.nan) for lab in labels])
        assert np.array_equal(p, res.probabilities[i], equal_nan=True)
        assert np.array_equal(dec.confidence, res.confidence[i], equal_nan=True)
        expected_t = None if np.isnan(res.detection_time[i]) else res.detection_time[i]
        assert dec.detection_time == expected_t


@pytest.mark.parametrize(
    ("scheme", "window", "fault", "t0"),
    [
        ("combined", 50.0, "f3", 0.0),
        ("combined", 50.0, "f5", 1000.3),
        ("hierarchical", None, "f1", 0.1),
        ("single-stage", 0.0, "f14", 0.0),
    ],
)
def test_batch_equals_streaming(fake, scheme, window, fault, t0):
    rec = make_record(500, fault=fault, onset=250, seed=15, t0=t0)
    rec.loc[[40, 260, 261], "F"] = np.nan
    rec = rec.drop(index=[100, 101, 300])  # time gaps, filled as missing samples
    diagnoser = Diagnoser(fake, scheme=scheme, window=window)
    with pytest.warns(MissingSampleWarning):
        res = diagnoser.run(rec)
    assert res.n_samples == 500 and res.missing[[40, 100, 101, 260, 261, 300]].all()
    monitor = diagnoser.monitor()
    decisions = [monitor.update(row) for row in rec.itertuples(index=False)]
    rows = np.searchsorted(res.timepts, rec.t.to_numpy())
    _decisions_equal(res, decisions, rows)
    assert monitor.diagnosis == res.diagnosis
    assert monitor.n_samples == 500
    # a reset monitor repeats itself; dict samples work too
    monitor.reset()
    again = [monitor.update(row._asdict()) for row in rec.itertuples(index=False)]
    _decisions_equal(res, again, rows)


def test_update_residuals_equals_run_residuals():
    rng = np.random.default_rng(16)
    r = rng.normal(0, 0.4, (120, 4, 2))
    d = Diagnoser(_bank(r), confirmation=PAPER_RULE, window=9.0)
    res = d.run_residuals(r)
    mon = d.monitor()
    _decisions_equal(res, [mon.update_residuals(x) for x in r], range(120))


def test_monitor_memory_does_not_grow(fake):
    diagnoser = Diagnoser(fake, window=50.0)
    monitor = diagnoser.monitor()
    rec = make_record(6000, fault="f6", onset=1000, seed=17)
    rows = [tuple(row) for row in rec.itertuples(index=False)]
    for row in rows[:1200]:  # past the onset: every candidate set seen once
        monitor.update(row)
    tracemalloc.start()
    for row in rows[1200:2000]:
        monitor.update(row)
    after_short, _ = tracemalloc.get_traced_memory()
    for row in rows[2000:]:
        monitor.update(row)
    after_long, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert after_long - after_short < 1024  # 4000 more samples, no growth
    assert monitor.diagnosis.most_probable == "f6"


def test_result_exports_are_json_able(fake):
    res = Diagnoser(fake).run(make_record(400, fault="f2", onset=200, seed=18))
    data = json.loads(json.dumps(res.to_dict()))
    assert data["diagnosis"]["most_probable"] == "f2"
    assert data["settings"]["window_samples"] == 51
    assert json.loads(json.dumps(res.diagnosis.to_dict()))["detected"] is True
    cols = list(res.to_pandas().columns)
    assert cols[:10] == [
        "t",
        "alarm",
        "detected",
        "tau",
        "missing",
        "quality",
        "candidates",
        "group",
        "isolated",
        "unknown_signature",
    ]
    assert data["quality"]["samples"]["ok"] == 400
    assert cols[10:] == [f"P_{lab}" for lab in ["fault-free", *OFFSETS]] + [
        "CF",
        "most_probable",
        "probability_leader",
    ]
    assert "most_probable='f2'" in repr(res)


def test_invalid_parameters(fake):
    for kwargs, match in [
        ({"scheme": "two-stage"}, "scheme"),
        ({"window": -1.0}, "window"),
        ({"confirmation": 0}, "confirmation"),
        ({"outlier_tolerance": -1}, "outlier_tolerance"),
        ({"single_stage_ratio": 0.0}, "single_stage_ratio"),
        ({"dt": 0.0}, "dt"),
        ({"single_stage_faults": ["f4"]}, "single_stage_faults"),
    ]:
        with pytest.raises(ValueError, match=match):
            Diagnoser(fake, **kwargs).run(make_record(20))
    with pytest.raises(ValueError, match="shape"):
        Diagnoser(fake).run_residuals(np.zeros((5, 3, 2)))


@pytest.fixture(scope="module")
def narx_bank():
    """A real bank of small NARX models (trained on the synthetic records) and
    calibrated: the monitor evaluates it inside its fused kernel."""
    from nnfdi.fdi import calibrate
    from nnfdi.nn import BankModel, ModelBank, NARXModel

    from ._fakes import OFFSETS

    models = []
    for number, label in [(0, None), *((int(lab[1:]), lab) for lab in OFFSETS)]:
        rec = make_record(400, fault=label, onset=0, seed=300 + number)
        narx = NARXModel(
            (3,), input_lags=(0, 1), separate_outputs=True, flow_from_position=True,
            epochs=30, random_state=number,
        ).fit(rec.iloc[:300], rec.iloc[300:])  # fmt: skip
        models.append(BankModel(number, narx))
    bank = ModelBank(models)
    free = [make_record(600, seed=400), make_record(600, seed=401)]
    faulty = {
        lab: [(make_record(400, fault=lab, onset=200, seed=410 + i), 200.0)]
        for i, lab in enumerate(OFFSETS)
    }
    calibrate(bank, free, faulty)
    return bank


@pytest.mark.parametrize(
    ("scheme", "mode"),
    [
        ("combined", None),
        ("hierarchical", None),
        ("single-stage", None),
        ("combined", "parallel"),
    ],
)
def test_batch_equals_streaming_with_a_narx_bank(narx_bank, scheme, mode):
    rec = make_record(400, fault="f2", onset=200, seed=16)
    rec.loc[[40, 260], "F"] = np.nan
    rec.loc[[41], "P1"] = np.nan
    rec = rec.drop(index=[100, 101, 300])
    diagnoser = Diagnoser(narx_bank, scheme=scheme, mode=mode)
    with pytest.warns(MissingSampleWarning):
        res = diagnoser.run(rec)
    monitor = diagnoser.monitor()
    decisions = [monitor.update(row) for row in rec.itertuples(index=False)]
    assert monitor._fused is not None  # the compiled bank path, not the generic streamer
    _decisions_equal(res, decisions, np.searchsorted(res.timepts, rec.t.to_numpy()))
    assert monitor.diagnosis == res.diagnosis
    monitor.reset()
    again = [monitor.update(row) for row in rec.itertuples(index=False)]
    _decisions_equal(res, again, np.searchsorted(res.timepts, rec.t.to_numpy()))


def test_default_detection_needs_two_consecutive_samples_beyond_a_threshold():
    from nnfdi.defaults import DETECTION_CONFIRMATION

    assert Diagnoser(_bank(np.zeros((3, 4, 2)))).confirmation == DETECTION_CONFIRMATION == 2
    n = 40
    r = np.zeros((n, 4, 2))
    r[10, 0] = [0.0, 2.0]  # one sample beyond S_F: a stick-slip spike, not a fault
    r[20, 0] = [2.0, 0.0]  # X at 20, F at 21: no output beyond its threshold twice in a row
    r[21, 0] = [0.0, 2.0]
    assert not Diagnoser(_bank(r), scheme="hierarchical").run_residuals(r).diagnosis.detected
    r[31:33, 0] = [0.0, 2.0]  # F+ at 31 and 32: detected at the second
    res = Diagnoser(_bank(r), scheme="hierarchical").run_residuals(r)
    assert res.diagnosis.detection_time == 32.0
    paper = Diagnoser(_bank(r), confirmation=PAPER_RULE, scheme="hierarchical").run_residuals(r)
    assert paper.diagnosis.detection_time == 10.0
