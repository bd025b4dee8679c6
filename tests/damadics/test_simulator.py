"""Behaviour of the simulator: faults, noise, seeds, outputs and bad input."""

import math

import numpy as np
import pandas as pd
import pytest

from nnfdi.damadics import (
    FAULTS,
    FaultProfile,
    FaultSpecError,
    InputError,
    constant_inputs,
    profile_for_mode,
    series_inputs,
    simulate,
    simulate_many,
)
from nnfdi.damadics.simulator import SimulationConfig, plan_simulation

OUTPUTS = ["CV", "P1", "P2", "T1", "X", "F"]


@pytest.fixture(scope="module")
def steady_fault_free():
    df = simulate(200, None, "constant", noise=False, extended=True)
    return df.iloc[150:].mean(numeric_only=True)


def _steady_shift(fault, steady_fault_free):
    strength = FAULTS[fault].training_strength
    df = simulate(200, FaultProfile(fault, strength, onset_s=60), "constant", noise=False,
                  extended=True)  # fmt: skip
    return df.iloc[150:].mean(numeric_only=True) - steady_fault_free


def test_constant_operating_point(steady_fault_free):
    # Spec §2.10: CV 0.5, P1 3.5 MPa, P2 2.6 MPa, T1 43 degC.
    assert steady_fault_free["X"] == pytest.approx(0.5004, abs=5e-4)
    assert steady_fault_free["F_tph"] == pytest.approx(29.38, abs=0.05)
    assert steady_fault_free["Ps_Pa"] == pytest.approx(143.4e3, abs=300)


@pytest.mark.parametrize(
    ("fault", "column", "sign"),
    [
        ("f1", "X", -1),
        ("f2", "F", -1),
        ("f3", "F", +1),
        ("f5", "F", -1),
        ("f6", "F", +1),
        ("f7", "T1", +1),
        ("f7", "Ps_Pa", +1),
        ("f10", "Ps_Pa", +1),
        ("f11", "Ps_Pa", -1),
        ("f13", "F", +1),
        ("f17", "P2", -1),
        ("f18", "F", +1),
        ("f19", "F", +1),
    ],
)
def test_steady_state_direction_of_each_fault(fault, column, sign, steady_fault_free):
    shift = _steady_shift(fault, steady_fault_free)
    scale = 1000.0 if column == "Ps_Pa" else 0.01
    assert sign * shift[column] > scale, f"{fault} moved {column} by {shift[column]:g}"


def test_f14_reaches_only_the_chamber_pressure_measurement(steady_fault_free):
    shift = _steady_shift("f14", steady_fault_free)
    assert shift["Ps_norm"] > 0.05
    assert np.allclose(shift[OUTPUTS + ["Ps_Pa"]].to_numpy(), 0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("fault", "min_rms"),
    [("f4", 5e-3), ("f8", 1e-4), ("f12", 5e-3), ("f15", 5e-3), ("f16", 5e-3)],
)
def test_dynamic_faults_change_how_x_follows_the_sinusoid(fault, min_rms):
    base = simulate(500, None, noise=False)
    strength = FAULTS[fault].training_strength
    df = simulate(500, FaultProfile(fault, strength, onset_s=100), noise=False)
    before = (df["X"] - base["X"]).to_numpy()[:100]
    after = (df["X"] - base["X"]).to_numpy()[150:]
    assert np.all(before == 0.0)
    assert np.sqrt(np.mean(after**2)) > min_rms


@pytest.mark.parametrize("fault", list(FAULTS))
def test_every_fault_keeps_outputs_finite_and_in_range(fault):
    info = FAULTS[fault]
    for direction in (1, -1) if info.signed else (1,):
        df = simulate(150, FaultProfile(fault, 1.0, onset_s=50, direction=direction),
                      extended=True, seed=3)  # fmt: skip
        assert np.isfinite(df.to_numpy()).all()
        values = df[OUTPUTS].to_numpy()
        assert values.min() >= 0.0 and values.max() <= 1.0


def test_extreme_friction_does_not_break_the_chamber():
    # Spec §5 item 9: f4 held at 0.75 under DGen inputs empties the chamber in
    # a naive port; the guards must keep every signal finite.
    df = simulate(1200, FaultProfile("f4", 0.75, onset_s=0), noise=False, extended=True)
    assert np.isfinite(df.to_numpy()).all()
    assert df["Ps_Pa"].max() <= 600000.0


def test_fault_columns_hold_the_signed_element():
    df = simulate(20, [profile_for_mode("f19", "abrupt-big", onset_s=10)], noise=False)
    assert list(df.columns) == ["t", *OUTPUTS, "f19"]
    assert df["f19"].iloc[10] == 0.0  # FGen: full strength one step after onset
    assert df["f19"].iloc[11] == -0.75


def test_same_seed_same_numbers_other_seed_other_numbers():
    a = simulate(60, seed=7)
    b = simulate(60, seed=7)
    c = simulate(60, seed=8)
    pd.testing.assert_frame_equal(a, b)
    assert not np.allclose(a["X"], c["X"])


def test_one_second_noise_sigma():
    quiet = simulate(1500, None, "constant", noise=False)
    noisy = simulate(1500, None, "constant", noise=True, seed=11)
    for column in ("P1", "P2", "T1"):
        sigma = float(np.std(noisy[column] - quiet[column]))
        assert sigma == pytest.approx(1.4142e-3, rel=0.10), column


def test_noise_streams_are_independent_per_transducer():
    quiet = simulate(1000, None, "constant", noise=False)
    noisy = simulate(1000, None, "constant", noise=True, seed=2)
    n1 = (noisy["P1"] - quiet["P1"]).to_numpy()
    n2 = (noisy["P2"] - quiet["P2"]).to_numpy()
    assert abs(np.corrcoef(n1, n2)[0, 1]) < 0.15


def test_series_inputs_reproduce_the_analytic_source():
    t = np.arange(0.0, 300.0, 0.0025 * 8)
    table = pd.DataFrame({"t": t, "CV": 0.5 + 0.25 * np.sin(2 * math.pi * 0.01 * t),
                          "P1": 3.5e6, "P2": 2.6e6, "T1": 43.0})  # fmt: skip
    a = simulate(250, None, series_inputs(table), noise=False)
    b = simulate(250, None, constant_inputs(), noise=False)
    b_sine = simulate(250, None, _cv_sine_only(), noise=False)
    assert np.max(np.abs(a["X"] - b_sine["X"])) < 2e-3
    assert not np.allclose(a["X"], b["X"])


def _cv_sine_only():
    from nnfdi.damadics.inputs import InputSignals

    sine = np.array([[0.5, 0.25, 0.01], [3.5e6, 0, 0], [2.6e6, 0, 0], [43.0, 0, 0]])
    return InputSignals(kind="dgen", sine=sine, description="CV sine")


def test_simulate_many_matches_serial_runs():
    configs = [
        SimulationConfig(duration_s=120, faults=(profile_for_mode("f1", "abrupt-big", 60),)),
        SimulationConfig(duration_s=80, seed=3),
        SimulationConfig(duration_s=100, faults=(FaultProfile("f18", 0.5, 30),), noise=False),
    ]
    parallel = simulate_many(configs, n_jobs=2)
    for cfg, df in zip(configs, parallel, strict=True):
        serial = simulate(cfg.duration_s, cfg.faults, noise=cfg.noise, seed=cfg.seed)
        pd.testing.assert_frame_equal(df, serial)


def test_plan_defaults():
    cfg = plan_simulation(fault="f3")
    assert cfg.faults[0].ramp_s == 86400.0 and cfg.duration_s == 900 + 84000 + 600
    cfg = plan_simulation(fault="f7")
    assert cfg.faults[0].strength == 0.75 and cfg.duration_s == 1500
    cfg = plan_simulation(scenario="f13-incipient")
    assert cfg.duration_s == 2400 and cfg.faults[0].ramp_s == 900
    cfg = plan_simulation(fault="f12", strength=0.3)
    assert cfg.faults[0].direction == -1 and cfg.faults[0].ramp_s == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fault": "f20"}, "unknown fault"),
        ({"fault": "fx"}, "unknown fault"),
        ({"fault": "f1", "strength": 1.2}, "strength must be in"),
        ({"fault": "f1", "strength": -0.1}, "strength must be in"),
        ({"fault": "f3", "mode": "abrupt-small"}, "not allowed"),
        ({"fault": "f1", "mode": "sudden"}, "unknown mode"),
        ({"mode": "incipient"}, "need --fault"),
        ({"scenario": "f99-big"}, "unknown scenario"),
        ({"scenario": "f1-abrupt-big", "fault": "f2"}, "not both"),
    ],
)
def test_bad_fault_specifications(kwargs, message):
    with pytest.raises(FaultSpecError, match=message):
        plan_simulation(**kwargs)


def test_bad_profiles_and_durations():
    with pytest.raises(FaultSpecError, match="direction -1"):
        FaultProfile("f1", 0.5, direction=-1)
    with pytest.raises(FaultSpecError, match="more than one"):
        simulate(10, [FaultProfile("f1", 0.5), FaultProfile("f1", 0.2)])
    with pytest.raises(FaultSpecError, match="after onset"):
        FaultProfile("f2", 0.5, onset_s=100, end_s=50)
    for duration in (-5, 0, math.nan, 10.5):
        with pytest.raises(ValueError, match="duration"):
            simulate(duration)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (pd.DataFrame({"t": [0, 1], "CV": [0.5, 0.5], "P1": [3.5e6] * 2, "P2": [2.6e6] * 2}),
         "missing column"),
        (pd.DataFrame({"t": [0, 1, 2], "CV": [0.5, np.nan, 0.5], "P1": [3.5e6] * 3,
                       "P2": [2.6e6] * 3, "T1": [43.0] * 3}), "NaN"),
        (pd.DataFrame({"t": [0, 2, 1], "CV": [0.5] * 3, "P1": [3.5e6] * 3,
                       "P2": [2.6e6] * 3, "T1": [43.0] * 3}), "not strictly increasing"),
        (pd.DataFrame({"t": [0, 1], "CV": [0.5] * 2, "P1": [3.5e6] * 2,
                       "P2": [2.6e9] * 2, "T1": [43.0] * 2}), "outside"),
        (pd.DataFrame({"t": [0, 1], "CV": [0.5] * 2, "P1": [3500.0] * 2,
                       "P2": [2600.0] * 2, "T1": [43.0] * 2}), "looks like kPa"),
    ],
)  # fmt: skip
def test_bad_input_series(table, message):
    with pytest.raises(InputError, match=message):
        series_inputs(table)


def test_series_too_short_for_the_record():
    table = pd.DataFrame({"t": [0.0, 10.0], "CV": [0.5] * 2, "P1": [3.5e6] * 2,
                          "P2": [2.6e6] * 2, "T1": [43.0] * 2})  # fmt: skip
    with pytest.raises(InputError, match="ends at 10"):
        simulate(20, None, table)
    assert len(simulate(11, None, table, noise=False)) == 11
