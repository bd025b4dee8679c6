"""Excitation signals and the simulated records for the models."""

import numpy as np
import pytest

from nnfdi.damadics.excitation import BENCHMARK_RANGES, multisine_inputs, random_step_inputs
from nnfdi.damadics.records import (
    DEFAULT_EXCITATIONS,
    RecordSettings,
    fault_records,
    record_seed,
)


@pytest.mark.parametrize("make", [multisine_inputs, random_step_inputs])
def test_excitations_stay_in_the_benchmark_ranges_and_are_seeded(make):
    a = make(600.0, 5)
    b = make(600.0, 5)
    c = make(600.0, 6)
    assert np.array_equal(a.table_values, b.table_values)
    assert not np.array_equal(a.table_values, c.table_values)
    for j, name in enumerate(("CV", "P1", "P2", "T1")):
        low, high = BENCHMARK_RANGES[name]
        col = a.table_values[:, j]
        assert col.min() >= low - 1e-9 and col.max() <= high + 1e-9
        assert col.max() - col.min() > 0.3 * (high - low)  # it does excite
    assert a.end_s >= 600.0


def test_record_seeds_are_distinct_per_purpose_fault_and_index():
    seeds = {record_seed(0, f, p, i) for f in range(20) for p in ("train", "calibrate", "test")
             for i in range(3)}  # fmt: skip
    assert len(seeds) == 20 * 3 * 3
    with pytest.raises(ValueError, match="purpose"):
        record_seed(0, 1, "other", 0)


def test_fault_records_layout_and_fault_from_start():
    settings = RecordSettings(duration_s=120.0, excitations=("dgen", "steps"), noise=False)
    free = fault_records(0, settings)
    faulty = fault_records(18, settings)  # bypass opened: more flow
    assert len(free) == 2
    assert list(free[0].columns) == ["t", "CV", "P1", "P2", "T1", "X", "F", "Ps"]
    assert free[0]["t"].iloc[0] == settings.discard_s
    assert faulty[0]["F"].mean() > free[0]["F"].mean() + 0.05
    again = fault_records(18, settings)
    assert all(x.equals(y) for x, y in zip(faulty, again, strict=True))
    # f14 scales the chamber-pressure measurement Ps' only (DGen direction: gain 1 + 0.5)
    f14 = fault_records(14, settings, strength=0.5)
    assert np.allclose(f14[0]["Ps"], 1.5 * free[0]["Ps"]) and f14[0]["X"].equals(free[0]["X"])
    held_out = fault_records(0, settings, purpose="test")
    assert not np.allclose(held_out[1]["CV"], free[1]["CV"])


def test_default_excitations_and_two_noisy_records():
    # one DGen record by default (nnfdi.defaults); two noisy ones differ in their noise
    assert RecordSettings().excitations == DEFAULT_EXCITATIONS[True] == ("dgen",)
    assert RecordSettings(noise=False).excitations == DEFAULT_EXCITATIONS[False] == ("dgen",)
    settings = RecordSettings(duration_s=60.0, excitations=["dgen", "steps"])
    assert settings.excitations == ("dgen", "steps")
    assert RecordSettings(**settings.to_dict()) == settings
    noisy = fault_records(0, RecordSettings(duration_s=60.0, excitations=("dgen", "dgen")))
    assert len(noisy) == 2 and not np.allclose(noisy[0]["X"], noisy[1]["X"])
    assert noisy[0]["t"].equals(noisy[1]["t"])


def test_bad_record_settings():
    with pytest.raises(ValueError, match="excitations"):
        RecordSettings(excitations=("sine",))
    with pytest.raises(ValueError, match="string"):
        RecordSettings(excitations="dgen")
    with pytest.raises(ValueError, match="excitations"):
        RecordSettings(excitations=())
    with pytest.raises(ValueError, match="discard_s"):
        RecordSettings(duration_s=10.0, discard_s=20.0)
