"""The port against genuine DABLib output and the real Lublin plant."""

import numpy as np
import pytest

from nnfdi.damadics import (
    load_dablib_f13_incipient,
    load_lublin_actuator3,
    lublin_actuator3_inputs,
    profile_for_mode,
    simulate,
)

ZONES = [(20, 900), (900, 1300), (1300, 1725)]


@pytest.fixture(scope="module")
def dablib_pair(damadics_data):
    ref = load_dablib_f13_incipient(damadics_data / "dablib_dgen_f13_incipient.csv")
    sim = simulate(len(ref), profile_for_mode("f13", "incipient", onset_s=900.0), noise=False)
    return ref, sim


def test_dablib_record_layout(dablib_pair):
    ref, sim = dablib_pair
    assert np.array_equal(ref["t"].to_numpy(), sim["t"].to_numpy())
    # The fault column follows FGen exactly: 0 up to 900 s, then 1/900 per second.
    assert np.allclose(sim["f13"].to_numpy(), ref["f13"].to_numpy(), atol=1e-9)
    assert np.allclose(sim["CV"].to_numpy(), ref["CV"].to_numpy(), atol=1e-9)


@pytest.mark.parametrize("zone", ZONES, ids=[f"{a}-{b}s" for a, b in ZONES])
@pytest.mark.parametrize("column", ["X", "F"])
def test_rms_error_per_zone_within_noise_level(dablib_pair, zone, column):
    ref, sim = dablib_pair
    mask = (ref["t"] >= zone[0]) & (ref["t"] < zone[1])
    error = sim.loc[mask, column].to_numpy() - ref.loc[mask, column].to_numpy()
    rms = float(np.sqrt(np.mean(error**2)))
    # DABLib's own sensor noise in the file is 1.41e-3; the port must not add more
    # than the bound on top of it.
    assert rms <= 0.0025, f"{column} RMS error {rms:.5f} in zone {zone}"
    assert abs(error.mean()) < 1e-3


@pytest.mark.parametrize("column", ["P1", "P2", "T1"])
def test_input_transducers_match_to_noise(dablib_pair, column):
    ref, sim = dablib_pair
    error = sim[column].to_numpy()[20:] - ref[column].to_numpy()[20:]
    assert np.sqrt(np.mean(error**2)) < 1.6e-3  # the file's noise only


def test_real_plant_hour_rod_position(damadics_data):
    path = damadics_data / "lublin_actuator3_2001-10-11_1h.csv"
    real = load_lublin_actuator3(path)
    sim = simulate(len(real), None, lublin_actuator3_inputs(path), noise=False)
    error_pct = 100.0 * (sim["X"].to_numpy() - real["X"].to_numpy())[300:]
    # Loose bounds: DABLib's authors quote errors of up to 7.5 % on this hour.
    assert np.std(error_pct) < 5.0
    assert abs(np.mean(error_pct)) < 5.0
