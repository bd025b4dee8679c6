"""Tests of the pure-Python actuator reference (spec figures and fault directions)."""

import math

import numpy as np
import pytest

from nnfdi.damadics._reference import (
    REFERENCE_COLUMNS,
    REFERENCE_STATE_NAMES,
    reference_run,
)

H = 0.0025
COL = {name: j for j, name in enumerate(REFERENCE_COLUMNS)}
PRIMED = ["P1'", "P2'", "T1'", "X'", "F'", "Ps'", "Pz'", "CVI'"]
# Order of the output-noise columns expected by reference_run.
NOISE_ORDER = ["P1'", "P2'", "T1'", "X'", "F'", "CVI'", "Ps'", "Pz'"]


def constant_inputs(t):
    return (0.5, 3.5e6, 2.6e6, 43.0)


def dgen_inputs(t):
    return (
        0.5 + 0.25 * math.sin(2 * math.pi * 0.01 * t),
        3.5e6 + 1.75e5 * math.sin(2 * math.pi * 0.1 * t),
        2.6e6 + 2.6e4 * math.sin(2 * t),
        43.0,
    )


def no_fault(t):
    return [0.0] * 19


def fault_from(index, value, t_start):
    """Fault function with element f_{index+1} = value from t_start on."""

    def faults_at(t):
        f = [0.0] * 19
        if t >= t_start:
            f[index] = value
        return f

    return faults_at


def run(seconds, inputs_at=constant_inputs, faults_at=no_fault, steps_per_sample=400):
    n_steps = int(round(seconds / H)) + 1
    return reference_run(n_steps, steps_per_sample, inputs_at, faults_at, False, None, None)


def test_shape_and_time_column():
    out = reference_run(10, 3, constant_inputs, no_fault, False, None, None)
    assert out.shape == (4, len(REFERENCE_COLUMNS))
    np.testing.assert_allclose(out[:, COL["t"]], [0.0, 3 * H, 6 * H, 9 * H], rtol=0, atol=1e-15)
    assert len(REFERENCE_COLUMNS) == 16


def test_first_sample_is_the_initial_state():
    # Row 0 is computed before the first RK4 step: rod at 0, chamber at atmosphere.
    out = reference_run(1, 1, constant_inputs, no_fault, False, None, None)[0]
    assert out[COL["X"]] == 0.0
    assert out[COL["Ps"]] == 0.0
    assert out[COL["X'"]] == 0.0
    assert out[COL["CVI'"]] == pytest.approx(0.5)
    assert out[COL["Pz'"]] == pytest.approx(0.6)
    assert out[COL["P1'"]] == pytest.approx(3.5e6 / 4e6)
    assert out[COL["P2'"]] == pytest.approx(2.6e6 / 4e6)
    assert out[COL["T1'"]] == pytest.approx(43.0 / 200.0)
    # Fully open valve: Km = 1, no choking at 0.9 MPa, so Fvc = dP * pi d^2 / 4.
    assert out[COL["Fvc"]] == pytest.approx(0.9e6 * math.pi * 0.05**2 / 4, rel=1e-12)
    tc = 43.0
    rho0 = 1000 - ((tc - 4) ** 2 / 466700) * (tc + 273) * 1000 * (350 - tc) / (
        (tc + 67) * (365 - tc)
    )
    compressibility = 4.81e-10 + (tc - 20) / 30 * (4.69e-10 - 4.81e-10)
    rho = rho0 / (1 - compressibility * 3.5e6)
    fv = 120 * 100 * math.sqrt(0.9e6 * 1e-6 / rho) * rho / 1000
    assert out[COL["Fv"]] == pytest.approx(fv, rel=1e-12)
    assert out[COL["Fv3"]] == 0.0
    assert out[COL["F"]] == pytest.approx(fv, rel=1e-12)


def test_return_state():
    out, state = reference_run(
        400, 100, constant_inputs, no_fault, False, None, None, return_state=True
    )
    assert tuple(state) == REFERENCE_STATE_NAMES
    assert all(math.isfinite(v) for v in state.values())
    # After 1 s the set-point lags have moved towards CV = 0.5 but not reached it.
    assert 0.0 < state["s2"] < state["s1"] < 0.5
    assert state["p"] > 101325.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("fault", range(1, 20))
def test_every_fault_full_strength_stays_finite_and_normalised(fault, sign):
    out = run(2.0, dgen_inputs, fault_from(fault - 1, sign, 0.0), steps_per_sample=20)
    assert np.all(np.isfinite(out))
    primed = out[:, [COL[c] for c in PRIMED]]
    assert primed.min() >= 0.0
    assert primed.max() <= 1.0
    assert out[:, COL["X"]].min() >= 0.0
    assert out[:, COL["X"]].max() <= 1.1 * 0.0381 + 1e-12


def test_constant_operating_point():
    last = run(30.0)[-1]
    assert last[COL["X'"]] == pytest.approx(0.5004, abs=1e-3)
    assert last[COL["F"]] == pytest.approx(29.38, abs=0.05)
    assert last[COL["Ps"]] == pytest.approx(143.4e3, abs=300.0)


@pytest.mark.slow
def test_dgen_reference_numbers_at_100_s():
    last = run(100.0, dgen_inputs)[-1]
    assert last[COL["t"]] == pytest.approx(100.0)
    assert last[COL["X'"]] == pytest.approx(0.4834, abs=1e-3)
    assert last[COL["F'"]] == pytest.approx(0.8099, abs=1e-3)


@pytest.fixture(scope="module")
def settled_baseline():
    return run(14.0)[-1]


def test_direction_f16_without_supply_the_chamber_never_fills():
    healthy = run(6.0, steps_per_sample=40)
    faulty = run(6.0, faults_at=fault_from(15, 1.0, 0.0), steps_per_sample=40)
    assert np.all(faulty[:, COL["Pz'"]] == 0.0)
    # Supply below 120 kPa delivers no air, so Ps never rises and the valve stays open.
    assert np.abs(faulty[:, COL["Ps"]]).max() < 1.0
    assert np.all(faulty[:, COL["X"]] == 0.0)
    assert healthy[-1, COL["X'"]] > 0.4
    assert faulty[-1, COL["F"]] > healthy[-1, COL["F"]]


def test_direction_f1_clogging_caps_the_travel(settled_baseline):
    faulty = run(14.0, faults_at=fault_from(0, 0.75, 10.0))[-1]
    # Hb = 0.25 L, below the healthy position near 0.5 L.
    assert faulty[COL["X"]] == pytest.approx(0.25 * 0.0381, rel=1e-12)
    assert faulty[COL["X'"]] == pytest.approx(0.25, abs=1e-9)
    assert faulty[COL["F"]] > settled_baseline[COL["F"]]


def test_direction_f13_sensor_gain_drives_true_position_down(settled_baseline):
    # A sensor reading 1.625x too high makes the positioner lower the true X,
    # while the measured X' stays at the set point.
    # The rod needs about 8 s to settle at X = L/1.625; the baseline is settled by 14 s.
    faulty = run(20.0, faults_at=fault_from(12, 0.5, 10.0))[-1]
    assert faulty[COL["X"]] == pytest.approx(settled_baseline[COL["X"]] / 1.625, rel=0.02)
    assert faulty[COL["X'"]] == pytest.approx(settled_baseline[COL["X'"]], abs=0.01)
    assert faulty[COL["F"]] > settled_baseline[COL["F"]]


def test_direction_f17_outlet_pressure_drop(settled_baseline):
    faulty = run(14.0, faults_at=fault_from(16, 0.5, 10.0))[-1]
    assert faulty[COL["P2'"]] == pytest.approx(0.5 * settled_baseline[COL["P2'"]], rel=1e-9)
    assert faulty[COL["P1'"]] == pytest.approx(settled_baseline[COL["P1'"]], rel=1e-9)
    assert faulty[COL["Fvc"]] > settled_baseline[COL["Fvc"]]
    assert faulty[COL["F"]] > settled_baseline[COL["F"]]


def test_f19_scales_only_the_flow_measurement(settled_baseline):
    faulty = run(14.0, faults_at=fault_from(18, 0.5, 0.0))[-1]
    assert faulty[COL["F'"]] == pytest.approx(0.5 * settled_baseline[COL["F'"]], rel=1e-12)
    assert faulty[COL["F"]] == settled_baseline[COL["F"]]


def test_output_noise_adds_to_measurements_only():
    n_steps, sps = 200, 8
    n_samples = math.ceil(n_steps / sps)
    cv_noise = np.zeros(n_steps)
    quiet = np.zeros((n_samples, 8))
    offset = np.full((n_samples, 8), 0.01)
    a = reference_run(n_steps, sps, constant_inputs, no_fault, True, cv_noise, quiet)
    b = reference_run(n_steps, sps, constant_inputs, no_fault, True, cv_noise, offset)
    for name in ["t", "CV", "Ps", "X", "Fv", "Fv3", "F", "Fvc"]:
        np.testing.assert_array_equal(a[:, COL[name]], b[:, COL[name]])
    for name in NOISE_ORDER:
        expected = np.clip(a[:, COL[name]] + 0.01, 0.0, 1.0)
        # At t = 8k*h the 50 Hz sine is zero, so only the offset separates the runs.
        np.testing.assert_allclose(b[:, COL[name]], expected, atol=1e-12)


def test_cv_noise_changes_dynamics_and_noise_off_ignores_arrays():
    n_steps = 2000
    n_samples = math.ceil(n_steps / 100)
    rng = np.random.default_rng(0)
    cv_noise = rng.normal(0.0, 1.4142e-3, n_steps)
    out_noise = rng.normal(0.0, 1.4142e-3, (n_samples, 8))
    clean = reference_run(n_steps, 100, constant_inputs, no_fault, False, None, None)
    ignored = reference_run(n_steps, 100, constant_inputs, no_fault, False, cv_noise, out_noise)
    noisy = reference_run(n_steps, 100, constant_inputs, no_fault, True, cv_noise, out_noise)
    np.testing.assert_array_equal(clean, ignored)
    assert not np.array_equal(clean[:, COL["Ps"]], noisy[:, COL["Ps"]])
    assert np.abs(clean[:, COL["Ps"]] - noisy[:, COL["Ps"]]).max() < 5e3


def test_argument_errors():
    with pytest.raises(ValueError, match="n_steps"):
        reference_run(0, 1, constant_inputs, no_fault, False, None, None)
    with pytest.raises(ValueError, match="steps_per_sample"):
        reference_run(10, 0, constant_inputs, no_fault, False, None, None)
    with pytest.raises(ValueError, match="19"):
        reference_run(10, 1, constant_inputs, lambda t: [0.0] * 18, False, None, None)
    with pytest.raises(ValueError, match="cv_noise"):
        reference_run(10, 1, constant_inputs, no_fault, True, np.zeros(9), np.zeros((10, 8)))
    with pytest.raises(ValueError, match="out_noise"):
        reference_run(10, 1, constant_inputs, no_fault, True, np.zeros(10), np.zeros((10, 7)))
