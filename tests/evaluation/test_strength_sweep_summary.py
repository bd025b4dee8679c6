"""The strength sweep's rates over pairs, visible and separable pairs, right and named."""

import pandas as pd
import pytest

from nnfdi.evaluation import sweep_summary


def _run(fault, strength, seed, most, ambiguous, error=0.02):
    right = most == fault
    return {
        "fault": fault,
        "strength": strength,
        "seed": seed,
        "most_probable": most,
        "right": right,
        "right_in_ambiguous": fault in ambiguous,
        "size_error": error if right else None,
        "in_interval": True if right else None,
        "isolation_rate": 1.0 if right else 0.0,
        "growth_reported": False,
    }


def test_rates_over_visible_and_separable_pairs():
    runs = []
    for seed in range(3):
        runs.append(_run("f1", 0.5, seed, "f1", ["f1"]))  # right
        runs.append(_run("f1", 1.0, seed, "f16", ["f16", "f1"]))  # named with its twin
        runs.append(_run("f2", 0.5, seed, "f2" if seed == 0 else "f5", ["f5"]))  # wrong
        runs.append(_run("f8", 0.5, seed, "fault-free", []))  # invisible
    separability = pd.DataFrame(
        {
            "fault": ["f1", "f1", "f2", "f8"],
            "strength": [0.5, 1.0, 0.5, 0.5],
            "visible": [True, True, True, False],
            "separable": [True, False, True, False],
        }
    )
    out = sweep_summary(pd.DataFrame(runs), separability)
    assert out["pairs"] == 4 and out["runs"] == 12
    assert out["right_pairs"] == pytest.approx(1 / 4)
    assert out["visible_pairs"] == 3 and out["separable_pairs"] == 2
    assert out["right_visible_pairs"] == pytest.approx(1 / 3)
    assert out["named_visible_pairs"] == pytest.approx(2 / 3)
    assert out["right_separable_pairs"] == pytest.approx(1 / 2)
    assert out["named_separable_pairs"] == pytest.approx(1 / 2)
    assert out["median_size_error"] == pytest.approx(0.02)
    # without the separability table, no pair flags
    assert "named_visible_pairs" not in sweep_summary(pd.DataFrame(runs))
