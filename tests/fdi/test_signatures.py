"""Signature table: learning, groups, candidates, exports and round trips."""

import io
import json

import numpy as np
import pandas as pd
import pytest

from nnfdi.fdi import CalibrationError, NotCalibratedError, SignatureTable

S = np.array([1.0, 1.0])


def _run(n, onset, x=0.0, f=0.0, noise=0.1, seed=0):
    r = np.random.default_rng(seed).normal(0, noise, (n, 2))
    r[onset:] += [x, f]
    return r


@pytest.fixture
def table():
    runs = {
        "f1": [(_run(100, 50, x=3.0, f=3.0), 50), (_run(100, 50, x=-3.0, f=-3.0, seed=1), 50)],
        "f2": (_run(100, 50, f=3.0), 50),
        "f3": [(_run(100, 50, f=-3.0), 50)],
        "f6": [(_run(100, 60, f=-2.0), 60)],
        "f9": [(_run(100, 40, f=-5.0), 40)],
        "f5": [(_run(100, 50, x=0.5), 50)],
        "f13": [(_run(100, 50, x=-3.0, f=-3.0), 50)],
    }
    return SignatureTable().fit(runs, S)


def test_signatures_learnt_from_sign_of_exceedances(table):
    assert table.faults_ == ["f1", "f2", "f3", "f5", "f6", "f9", "f13"]
    assert table.entries_ == ["X+", "X-", "F+", "F-"]
    assert table.signature("f1") == (1, 1, 1, 1)  # union of both runs
    assert table.signature("f2") == (0, 0, 1, 0)
    assert table.signature("f3") == (0, 0, 0, 1)
    assert table.signature("f5") == (0, 0, 0, 0)
    assert table.signature("f13") == (0, 1, 0, 1)
    assert table.signature("fault-free") == (0, 0, 0, 0)
    assert table.counts_[table.faults_.index("f6")].tolist() == [0, 0, 0, 40]


def test_samples_before_onset_do_not_count():
    r = _run(100, 50, f=-3.0)
    r[10] = [5.0, 0.0]  # exceedance before the onset
    assert SignatureTable().fit({"f3": [(r, 50)]}, S).signature("f3") == (0, 0, 0, 1)
    assert SignatureTable().fit({"f3": [(r, 5)]}, S).signature("f3") == (1, 0, 0, 1)


def test_min_count_setting():
    r = _run(100, 50, f=-3.0)
    r[70:73, 0] = 4.0  # three isolated X+ samples
    assert SignatureTable(min_count=1).fit({"f3": [(r, 50)]}, S).signature("f3") == (1, 0, 0, 1)
    assert SignatureTable(min_count=3).fit({"f3": [(r, 50)]}, S).signature("f3") == (1, 0, 0, 1)
    assert SignatureTable(min_count=4).fit({"f3": [(r, 50)]}, S).signature("f3") == (0, 0, 0, 1)


def test_groups(table):
    groups = {g.name: g for g in table.groups_}
    assert groups["G0"].kind == "undetectable"
    assert groups["G0"].members == ("fault-free", "f5")
    assert groups["G0"].faults == ("f5",)
    assert groups["G1"].members == ("f3", "f6", "f9") and groups["G1"].kind == "group"
    assert table.isolated_faults == ["f1", "f2", "f13"]
    assert table.undetectable_faults == ["f5"]
    assert table.group_of("f6").name == "G1"
    assert table.group_of("fault-free").name == "G0"
    with pytest.raises(KeyError):
        table.group_of("f4")


def test_candidates_contain_every_observed_entry(table):
    assert table.candidates([]) == table.faults_
    assert table.candidates(["F-"]) == ["f1", "f3", "f6", "f9", "f13"]
    assert table.candidates(["F-", "X-"]) == ["f1", "f13"]
    assert table.candidates([0, 0, 1, 0]) == ["f1", "f2"]
    assert table.candidates(["X+", "F-", "F+", "X-"]) == ["f1"]
    with pytest.raises(KeyError):
        table.candidates(["Z+"])


def test_exports(table):
    frame = table.to_frame()
    assert list(frame.columns) == ["X+", "X-", "F+", "F-", "group"]
    assert frame.index[0] == "fault-free"
    assert frame.loc["f13", "group"] == "isolated"
    assert frame.loc["f9", "group"] == "G1"
    text = table.to_text()
    assert "r_X>0" in text and "r_F<0" in text
    assert text.splitlines()[2].split() == ["fault-free", "0", "0", "0", "0", "G0"]
    csv = table.to_csv()
    back = SignatureTable.from_frame(pd.read_csv(io.StringIO(csv), index_col="fault"))
    assert back.faults_ == table.faults_
    np.testing.assert_array_equal(back.signatures_, table.signatures_)


def test_json_round_trip(table):
    data = json.loads(json.dumps(table.to_dict()))
    back = SignatureTable.from_dict(data)
    assert back.faults_ == table.faults_
    np.testing.assert_array_equal(back.signatures_, table.signatures_)
    np.testing.assert_array_equal(back.counts_, table.counts_)
    assert back.groups_ == table.groups_
    assert data["groups"][0] == {
        "name": "G0",
        "kind": "undetectable",
        "members": ["fault-free", "f5"],
        "signature": [0, 0, 0, 0],
    }


def test_bad_inputs():
    with pytest.raises(NotCalibratedError):
        SignatureTable().to_frame()
    with pytest.raises(ValueError, match="onset"):
        SignatureTable().fit({"f1": [(np.zeros((10, 2)), 10)]}, S)
    with pytest.raises(ValueError, match="shape"):
        SignatureTable().fit({"f1": [(np.zeros((10, 3)), 0)]}, S)
    with pytest.raises(ValueError, match="min_count"):
        SignatureTable(min_count=0).fit({"f1": [(np.zeros((10, 2)), 0)]}, S)
    with pytest.raises(ValueError, match="fault-free"):
        SignatureTable().fit({"fault-free": [(np.zeros((10, 2)), 0)]}, S)
    with pytest.raises(CalibrationError):
        SignatureTable.from_signatures({"f1": [1, 0, 2, 0]})
    with pytest.raises(CalibrationError):
        SignatureTable.from_dict({"faults": ["f1"]})
