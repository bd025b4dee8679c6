"""The compiled kernel against the readable pure-Python reference, step for step."""

import numpy as np
import pytest

from nnfdi.damadics import FAULTS, FaultProfile, dgen_inputs
from nnfdi.damadics._params import NOISE_SIGMA
from nnfdi.damadics._reference import REFERENCE_COLUMNS, reference_run
from nnfdi.damadics.faults import fault_vector
from nnfdi.damadics.simulator import KERNEL_COLUMNS, _run

N_STEPS = 2400  # 6 s of simulated time, sampled at every RK4 step
ONSET_S = 3.5  # the rod starts moving at about 3 s


def _compare(profiles, inputs, noise, seed=0, n_steps=N_STEPS):
    rng = np.random.default_rng(seed)
    cv_noise = NOISE_SIGMA * rng.standard_normal(n_steps)
    out_noise = NOISE_SIGMA * rng.standard_normal((n_steps, 8))
    if not noise:
        cv_noise[:] = 0.0
        out_noise[:] = 0.0
    kernel = _run(inputs, profiles, n_steps, 1, noise, seed, None, cv_noise, out_noise)
    reference = reference_run(
        n_steps,
        1,
        lambda t: tuple(inputs.at(t)),
        lambda t: fault_vector(t, profiles),
        noise,
        cv_noise,
        out_noise,
    )
    return kernel, reference


def test_columns_agree():
    assert len(KERNEL_COLUMNS) == len(REFERENCE_COLUMNS)


# One fault of each DABLib component (valve, servomotor, positioner, external) in the default
# suite; the other faults and signs in CI's slow step, since the readable reference takes about
# 1.5 s per fault
DEFAULT_SUITE_CASES = {("f1", 1), ("f10", 1), ("f12", -1), ("f16", 1)}


def _faults_and_signs():
    for label, info in FAULTS.items():
        for direction in (1, -1) if info.signed else (1,):
            marks = () if (label, direction) in DEFAULT_SUITE_CASES else pytest.mark.slow
            yield pytest.param(label, direction, marks=marks, id=f"{label}-{direction}")


@pytest.mark.parametrize(("fault", "direction"), list(_faults_and_signs()))
def test_kernel_equals_reference_for_every_fault(fault, direction):
    profiles = [FaultProfile(fault, 0.6, onset_s=ONSET_S, direction=direction)]
    kernel, reference = _compare(profiles, dgen_inputs(), noise=True, seed=FAULTS[fault].number)
    scale = np.maximum(1.0, np.abs(reference).max(axis=0))
    diff = np.abs(kernel - reference) / scale
    worst = np.unravel_index(np.argmax(diff), diff.shape)
    assert diff.max() <= 1e-9, (
        f"{fault}: column {KERNEL_COLUMNS[worst[1]]} differs by {diff.max():.3g} at step {worst[0]}"
    )


def test_kernel_equals_reference_fault_free_noise_off():
    kernel, reference = _compare([], dgen_inputs(), noise=False)
    scale = np.maximum(1.0, np.abs(reference).max(axis=0))
    assert (np.abs(kernel - reference) / scale).max() <= 1e-9


def test_the_compared_window_exercises_the_mechanics():
    # Guard against a comparison that only sees the start-up (rod at rest).
    kernel, _ = _compare([], dgen_inputs(), noise=False)
    x = kernel[:, KERNEL_COLUMNS.index("X")]
    assert x[: 400 * 2].max() == 0.0 and x.max() > 0.3
