"""Strength-aware fault models: records, the strength input, the bank's grid, the diagnosis."""

import dataclasses
import json
import warnings

import numpy as np
import pandas as pd
import pytest

from nnfdi import defaults as D
from nnfdi.damadics import FaultProfile, simulate
from nnfdi.damadics.records import RecordSettings, graded_fault_records
from nnfdi.fdi import Diagnoser
from nnfdi.nn import INPUT_COLUMNS, OUTPUT_COLUMNS, MLPRegressorLM, ModelBank, NARXModel
from nnfdi.nn._estimator import fix_input
from nnfdi.workflows import (
    CalibrationSettings,
    ModelSettings,
    calibrate_damadics_bank,
    diagnose_record,
    train_damadics_bank,
)

SHORT = RecordSettings(duration_s=2200.0, excitations=("dgen",), noise=True, random_state=3)
SMALL = ModelSettings(hidden_layer_sizes=(4, 3), pressure_taps=2, n_restarts=1,
                      combine_restarts="best", epochs=200, reference_ageing=False)  # fmt: skip


@pytest.fixture(scope="module")
def records():
    return graded_fault_records(1, SHORT, strengths=(0.2, 0.5, 0.8))


@pytest.fixture(scope="module")
def bank():
    bank = train_damadics_bank("f1,f7", SMALL, SHORT, random_state=3)
    calibrate_damadics_bank(
        bank,
        CalibrationSettings(
            fault_free=RecordSettings(duration_s=700.0, excitations=("dgen",)),
            run_duration_s=500.0,
            onset_s=150.0,
            modes=False,
            strengths=(0.3, 0.7),
        ),
    )
    return bank


def _record(fault, strength, seed=11, duration=800.0, onset=300.0):
    rec = simulate(duration, FaultProfile(fault, strength, onset_s=onset), "dgen", seed=seed)
    # without the start-up transient, as the CLI's --start does
    return rec.loc[rec["t"] >= 20.0, ["t", *INPUT_COLUMNS, *OUTPUT_COLUMNS]].reset_index(drop=True)


def test_graded_records_cover_every_strength_and_a_ramp(records):
    assert len(records) == 4
    levels = [r["strength"].iloc[0] for r in records[:3]]
    assert levels == [0.2, 0.5, 0.8]
    assert all((r["strength"] == r["strength"].iloc[0]).all() for r in records[:3])
    ramp = records[3]["strength"].to_numpy()
    assert np.all(np.diff(ramp) > 0) and ramp[0] < 0.1 and ramp[-1] > 0.95
    assert records[0]["t"].iloc[0] == SHORT.discard_s
    # each segment has its own noise
    assert not np.allclose(records[0]["P1"].to_numpy(), records[1]["P1"].to_numpy())
    with pytest.raises(ValueError, match="too short for the 4 strength segments"):
        graded_fault_records(1, RecordSettings(duration_s=300.0), strengths=(0.2, 0.5, 0.8))
    with pytest.raises(ValueError, match=r"strengths must be .* in \(0, 1\]"):
        graded_fault_records(1, SHORT, strengths=(0.0, 0.5))


def test_the_training_ramp_reaches_full_strength_within_the_training_block():
    from nnfdi.nn._regressors import split_records

    share = D.FRACTIONS[0]
    ramp = graded_fault_records(1, SHORT, strengths=(0.2, 0.5, 0.8), ramp_share=share)[3]
    train, val, test = split_records([ramp])
    assert train[0]["strength"].max() == 1.0
    np.testing.assert_array_equal(val[0]["strength"].to_numpy(), 1.0)
    np.testing.assert_array_equal(test[0]["strength"].to_numpy(), 1.0)
    rising = train[0]["strength"].to_numpy()
    assert rising[0] < 0.1 and np.all(np.diff(rising[rising < 1.0]) > 0)
    with pytest.raises(ValueError, match=r"ramp_share must be in \(0, 1\]"):
        graded_fault_records(1, SHORT, strengths=(0.2,), ramp_share=0.0)


def test_a_bank_trains_on_the_ramp_of_its_own_split():
    from nnfdi.workflows._training import _damadics_arguments

    args = _damadics_arguments("f1", SMALL, SHORT, None, None, 3, None)
    assert args["records_for"].keywords["ramp_share"] == SMALL.fractions[0] == D.FRACTIONS[0]
    wide = dataclasses.replace(SMALL, fractions=(0.8, 0.1, 0.1))
    args = _damadics_arguments("f1", wide, SHORT, None, None, 3, None)
    assert args["records_for"].keywords["ramp_share"] == 0.8


@pytest.mark.parametrize("column", [0, 2, 3])
def test_fix_input_is_exact(column):
    rng = np.random.default_rng(column)
    X = rng.uniform(size=(200, 4))
    X[:, 3] = 0.25  # a constant column, which the network does not use
    y = np.column_stack([np.sin(X @ [1.0, 2.0, 3.0, 0.0]), X[:, 1] ** 2])
    net = MLPRegressorLM(hidden_layer_sizes=(5, 3), epochs=10).fit(X, y)
    held = fix_input(net, column, 0.3)
    X_at = X.copy()
    X_at[:, column] = 0.3
    np.testing.assert_allclose(
        held.predict(np.delete(X, column, axis=1)), net.predict(X_at), rtol=0, atol=1e-13
    )
    assert held.n_features_in_ == 3
    with pytest.raises(ValueError, match="column must index"):
        fix_input(net, 4, 0.3)


def test_strength_input_model(records):
    model = NARXModel(hidden_layer_sizes=(4, 3), input_lags=(0, 1), separate_outputs=True,
                      flow_from_position=True, pressure_taps=2, strength_input=True,
                      epochs=30).fit(records)  # fmt: skip
    # the strength after the regressors, then X(t) for the flow network
    d = model.n_regressors_
    assert [n.n_features_in_ for n in model.networks_] == [d + 1, d + 2]
    rec = records[1]
    fixed = model.at_strength(0.5)
    assert not fixed.strength_input
    np.testing.assert_allclose(fixed.predict(rec), model.predict(rec), rtol=0, atol=1e-12)
    # the strength matters, and the right one fits better
    wrong = model.at_strength(0.9).predict(rec)
    y = rec[list(OUTPUT_COLUMNS)].to_numpy()
    assert np.nanmean((y - model.predict(rec)) ** 2) < np.nanmean((y - wrong) ** 2)
    # a varying strength (the ramp) goes through the regressors, series-parallel
    ramp = records[3]
    est = model.predict(ramp)
    assert np.isfinite(est[model.max_lag_ :]).all()
    with pytest.raises(ValueError, match="series-parallel only"):
        model.predict(ramp, mode="parallel")
    with pytest.raises(ValueError, match="strength"):
        model.predict(rec.drop(columns="strength"))
    with pytest.raises(ValueError, match="at_strength"):
        model.evaluator()
    with pytest.raises(ValueError, match=r"strength must be in \[0, 1\]"):
        model.at_strength(1.5)
    with pytest.raises(ValueError, match="strength-aware"):
        fixed.at_strength(0.5)
    again = NARXModel.from_dict(model.to_dict())
    assert again.strength_input
    np.testing.assert_array_equal(again.predict(rec), model.predict(rec))


def test_bank_grid_residuals_batch_streaming_and_files(bank, tmp_path):
    grid = bank.strength_grid
    assert list(bank.graded) == [False, True, True] and grid[0] > 0 and grid[-1] == 1.0
    rec = _record("f1", 0.4)
    res = bank.grid_residuals(rec)
    assert res.shape == (len(rec), 3, grid.size, 2)
    y = rec[list(OUTPUT_COLUMNS)].to_numpy()
    # NNFM(0) has 60 pressure taps on noisy records, the faulty models 2: the bank's residuals
    # start at its largest lag, and from there equal each model's own
    lag = bank.max_lag
    assert [m.model.pressure_taps_ for m in bank.models] == [D.REFERENCE_PRESSURE_TAPS, 2, 2]
    assert np.isnan(res[:lag]).all()
    for g in (0, 4, grid.size - 1):
        at = bank.models[1].model.at_strength(grid[g]).predict(rec)
        np.testing.assert_allclose(res[lag:, 1, g], (y - at)[lag:], rtol=0, atol=1e-12)
    # NNFM(0) is not strength-aware: the same residual at every strength
    np.testing.assert_array_equal(res[:, 0, 0], res[:, 0, -1])
    st = bank.streamer()
    U, Y = rec[list(INPUT_COLUMNS)].to_numpy(), rec[list(OUTPUT_COLUMNS)].to_numpy()
    streamed = np.array([st.update(u, v) for u, v in zip(U, Y, strict=True)])
    np.testing.assert_allclose(streamed, res, rtol=0, atol=1e-12, equal_nan=True)
    assert bank.residuals(rec).shape == (len(rec), 3, 2)
    bank.save(tmp_path / "b")
    doc = json.loads((tmp_path / "b" / "bank.json").read_text())
    assert doc["strength_grid"] == [float(g) for g in grid]
    loaded = ModelBank.load(tmp_path / "b")
    np.testing.assert_array_equal(loaded.grid_residuals(rec), res)
    with pytest.raises(ValueError, match="strength_grid"):
        ModelBank(bank.models)
    with pytest.raises(ValueError, match="increase strictly"):
        ModelBank(bank.models, strength_grid=[0.5, 0.2])


def test_diagnosis_estimates_the_size_batch_equals_streaming(bank):
    rec = _record("f7", 0.45, seed=21)
    diagnoser = Diagnoser(bank, window=50.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = diagnoser.run(rec)
    d = result.diagnosis
    # learnt on the calibration runs, so that the intervals cover the models' errors
    assert bank.calibration["fdi"]["strength_interval_scale"] >= 1.0
    tolerance = bank.calibration["fdi"]["outlier_tolerance"]
    assert isinstance(tolerance, int) and tolerance >= 0
    assert result.to_dict()["settings"]["outlier_tolerance"] == tolerance
    assert d.detected and d.detection_time >= 300
    assert d.most_probable == "f7"
    assert d.strength_low <= d.strength <= d.strength_high
    assert abs(d.strength - 0.45) < 0.05
    table = result.to_pandas()
    for col in ("strength_f1", "strength_f7", "strength", "strength_low", "strength_high",
                "growth_per_hour"):  # fmt: skip
        assert col in table.columns
    assert table["strength"].iloc[:250].isna().all()  # nothing before detection
    assert table["growth_per_hour"].isna().all()  # an abrupt fault does not grow
    monitor = diagnoser.monitor()
    decisions = [monitor.update(row) for row in rec.itertuples(index=False)]
    last = decisions[-1]
    assert last.most_probable == "f7"
    assert last.strength == pytest.approx(table["strength"].iloc[-1], abs=1e-12)
    assert last.strength_low == pytest.approx(table["strength_low"].iloc[-1], abs=1e-12)
    streamed = np.array([x.strength for x in decisions], dtype=float)
    np.testing.assert_allclose(streamed, table["strength"].to_numpy(), atol=1e-12, equal_nan=True)
    assert monitor.diagnosis.strength == pytest.approx(d.strength, abs=1e-12)
    assert len(last.candidate_strengths) == len(last.candidates)
    as_dict = last.to_dict()
    json.dumps(as_dict)
    assert set(as_dict) >= {"strength", "strength_low", "strength_high", "growth_per_hour"}
    json.dumps(d.to_dict())


def test_a_fault_free_record_raises_no_alarm_and_no_size(bank):
    rec = simulate(800.0, None, "dgen", seed=31)[["t", *INPUT_COLUMNS, *OUTPUT_COLUMNS]]
    d = diagnose_record(bank, rec, start_s=20.0).diagnosis
    assert not d.detected and d.strength is None and d.ambiguous == []


def test_grid_residuals_are_required_for_a_strength_bank(bank):
    diagnoser = Diagnoser(bank)
    with pytest.raises(ValueError, match="per strength of its grid"):
        diagnoser.run_residuals(np.zeros((10, 3, 2)))
    with pytest.raises(ValueError, match="strength_window"):
        Diagnoser(bank, strength_window=0.0).run_residuals(np.zeros((10, 3, 10, 2)))


def test_fixed_strength_models_stay_available():
    bank = train_damadics_bank("f1", dataclasses.replace(SMALL, fault_models="fixed"), SHORT)
    assert bank.strength_grid is None and not bank.graded.any()
    assert bank.models[1].strength == 0.75
    with pytest.raises(ValueError, match="fault_models must be one of"):
        ModelSettings(fault_models="family")
    with pytest.raises(ValueError, match="fixed-strength"):
        train_damadics_bank("f1", SMALL, SHORT, strengths={1: 0.5})


def test_bank_summary_names_the_range(bank):
    from nnfdi.workflows import bank_summary

    df = bank_summary(bank)
    assert pd.isna(df["strength"][0]) and list(df["strength"][1:]) == ["0.1-1", "0.1-1"]
