"""Decision signals DD / PID / CID and the indices of both methods."""

import numpy as np
import pytest

from nnfdi.evaluation import decision_signals, method_indices

LABELS = ["fault-free", "f1", "f2", "f3"]


def _signals():
    nan = np.nan
    tau = np.array([nan, nan, 2.0, 2.0, 2.0])
    detection_time = np.array([nan, 1.0, 1.0, 1.0, 1.0])
    remaining = np.array(
        [
            [0, 0, 0, 0],
            [0, 0, 0, 0],
            [0, 1, 1, 1],
            [0, 1, 1, 0],
            [0, 0, 1, 0],
        ],
        dtype=bool,
    )
    most_probable = np.array(["fault-free", "f3", "f1", "f1", "f2"], dtype=object)
    return decision_signals(tau, detection_time, remaining, most_probable, LABELS, "f1")


def test_threshold_signals():
    sig = _signals()
    assert sig["DD_thr"].tolist() == [0, 0, 1, 1, 1]
    assert sig["PID_thr"].tolist() == [0, 0, 1, 1, 0]
    assert sig["CID_thr"].tolist() == [0, 0, 2, 1, 1]


def test_probability_signals():
    sig = _signals()
    assert sig["DD_p"].tolist() == [0, 1, 1, 1, 1]
    assert sig["PID_p"].tolist() == [0, 0, 1, 1, 0]
    assert sig["CID_p"].tolist() == [0, 1, 0, 0, 1]


def test_shape_is_checked():
    with pytest.raises(ValueError, match="remaining"):
        decision_signals(
            np.zeros(3), np.zeros(3), np.zeros((3, 2), bool), np.zeros(3), LABELS, "f1"
        )


def test_method_indices_closed_form():
    t = np.arange(0.0, 1500.0)
    fs = (t >= 900).astype(float)
    sig = decision_signals(
        np.where(t >= 930, 930.0, np.nan),
        np.where(t >= 910, 910.0, np.nan),
        np.tile((t >= 960)[:, None], (1, 4)) & np.array([False, True, False, False]),
        np.where(t >= 920, "f1", "fault-free").astype(object),
        LABELS,
        "f1",
    )
    idx = method_indices(t, fs, sig, t_on=300.0, t_hor=1500.0, t_from=900.0)
    thr, prob = idx["threshold"], idx["probability"]
    assert thr["t_dt"] == 30.0 and thr["r_fd"] == 0.0
    assert thr["t_it"] == 60.0 and thr["r_mi"] == 0.0 and thr["dacc"] == 1.0
    assert prob["t_dt"] == 10.0 and prob["t_it"] == 20.0
    # the last sample covers no time and "now" is the last sample (1499 s)
    assert prob["r_td"] == pytest.approx((1499 - 910) / (1499 - 900))


def test_false_detection_rate():
    t = np.arange(0.0, 1500.0)
    fs = (t >= 900).astype(float)
    on = np.where(t >= 600, 600.0, np.nan)
    sig = decision_signals(
        on, on, np.zeros((len(t), 4), bool), np.full(len(t), "f2", object), LABELS, "f1"
    )
    idx = method_indices(t, fs, sig, t_on=300.0, t_hor=1500.0, t_from=900.0)
    assert idx["threshold"]["r_fd"] == pytest.approx(0.5)
    assert idx["threshold"]["t_dt"] is None
    assert idx["probability"]["r_mi"] == pytest.approx(899 / 1200)  # 600 .. 1499 s


def test_ambiguous_set_signals():
    """The set holds the candidates with P at least AMBIGUITY_RATIO of the most probable's."""
    nan = np.nan
    tau = np.array([nan, 2.0, 2.0, 2.0, 2.0])
    detection_time = np.array([nan, 1.0, 1.0, 1.0, 1.0])
    probabilities = np.array(
        [
            [nan, nan, nan, nan],
            [0.1, 0.25, 0.3, 0.35],  # f1 named with f3 and f2 (0.25 >= 0.5 * 0.35)
            [0.1, 0.1, 0.8, 0.0],  # f1 too unlikely
            [0.1, 0.45, 0.45, nan],  # f1 and f2 tied, f3 not computed
            [0.0, 0.6, 0.4, 0.0],  # f1 is no candidate
        ]
    )
    candidates = np.ones((5, 4), bool)
    candidates[4, 1] = False
    most_probable = np.array(["fault-free", "f3", "f2", "f2", "f2"], dtype=object)
    sig = decision_signals(
        tau, detection_time, np.ones((5, 4), bool), most_probable, LABELS, "f1",
        probabilities, candidates,
    )  # fmt: skip
    assert sig["DD_set"].tolist() == [0, 1, 1, 1, 1]
    assert sig["PID_set"].tolist() == [0, 1, 0, 1, 0]
    assert sig["CID_set"].tolist() == [0, 2, 1, 1, 1]
    # the probability method is strict: f1 never most probable
    assert sig["PID_p"].sum() == 0
    t = np.arange(5.0)
    idx = method_indices(t, np.ones(5), sig, t_on=0.0, t_hor=5.0, t_from=0.0)
    assert set(idx) == {"threshold", "probability", "ambiguous-set"}
    with pytest.raises(ValueError, match="probabilities and candidates"):
        decision_signals(tau, detection_time, np.ones((5, 4), bool), most_probable, LABELS,
                         "f1", probabilities[:, :3], candidates)  # fmt: skip
