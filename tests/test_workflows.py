"""Helpers of nnfdi.workflows: fault lists and folders of records."""

import dataclasses

import pandas as pd
import pytest

from nnfdi.damadics import FaultSpecError, profile_for_mode, simulate
from nnfdi.nn import NARXModel
from nnfdi.workflows import (
    CalibrationSettings,
    ModelSettings,
    calibration_runs,
    parse_faults,
    read_records,
)


def test_parse_faults():
    assert parse_faults("all") == list(range(1, 20))
    assert parse_faults(None) == list(range(1, 20))
    assert parse_faults("f3, f1") == [1, 3]
    assert parse_faults(["f2", 5]) == [2, 5]
    assert parse_faults("none") == []
    with pytest.raises(FaultSpecError):
        parse_faults("f1,f77")
    with pytest.raises(ValueError, match="twice"):
        parse_faults("f1,1")


def test_read_records_sorts_by_fault_column(tmp_path):
    simulate(30, seed=1).to_csv(tmp_path / "a.csv", index=False)
    simulate(30, profile_for_mode("f7", "abrupt-small", onset_s=12), seed=1).to_parquet(
        tmp_path / "b.parquet"
    )
    table = read_records(tmp_path)
    assert sorted(table) == [0, 7]
    record, onset = table[7][0]
    assert onset == 13.0  # FGen: the element becomes non-zero one step after From
    assert table[0][0][1] is None


def test_read_records_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_records(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="no .csv"):
        read_records(tmp_path)
    pd.DataFrame({"t": [0.0], "CV": [0.5]}).to_csv(tmp_path / "x.csv", index=False)
    with pytest.raises(ValueError, match="missing column"):
        read_records(tmp_path)


def test_calibration_runs_cover_training_strength_and_modes():
    runs = calibration_runs([1, 3], {1: 0.75, 3: 1.0}, CalibrationSettings(), noise=True)
    labels = [label for label, _ in runs]
    assert labels.count("f1") == 4  # training strength + small, medium, big
    assert labels.count("f3") == 2  # training strength + incipient
    seeds = [cfg.seed for _, cfg in runs]
    assert len(set(seeds)) == len(seeds)


def test_model_settings_give_the_narx_parameters():
    settings = ModelSettings(pressure_taps=3, n_restarts=2, combine_restarts="best", max_fail=9)
    params = settings.narx_params()
    model = NARXModel(**params)
    assert {k: getattr(model, k) for k in params} == params
    assert params["pressure_taps"] == 3 and params["n_restarts"] == 2 and params["max_fail"] == 9
    assert params["combine_restarts"] == "best"
    # one source of defaults: ModelSettings, NARXModel and train_bank agree
    assert {k: getattr(NARXModel(), k) for k in params} == {
        **ModelSettings().narx_params(),
        "feedback_outputs": None,
    }
    with pytest.raises(ValueError, match="combine_restarts"):
        ModelSettings(combine_restarts="median")


def test_nnfm0_is_trained_with_more_care_than_the_faulty_models():
    from nnfdi import defaults as D
    from nnfdi.damadics.records import RecordSettings

    model = ModelSettings()
    assert model.reference_params() == {
        "n_restarts": D.REFERENCE_N_RESTARTS,
        "combine_restarts": D.REFERENCE_COMBINE_RESTARTS,
        "pressure_taps": D.REFERENCE_PRESSURE_TAPS,
    }
    assert D.REFERENCE_PRESSURE_TAPS > D.PRESSURE_TAPS > 0
    plain = {"reference_restarts": 1, "reference_pressure_taps": 0}
    # at least reference_restarts and reference_pressure_taps: more restarts or taps of
    # every model give NNFM(0) as many
    same = {"n_restarts": 5, "combine_restarts": "mean", "pressure_taps": 80}
    assert ModelSettings(**same).reference_params() == {}
    assert ModelSettings(n_restarts=5, reference_pressure_taps=0).reference_params() == {
        "n_restarts": 5,
        "combine_restarts": "mean",
    }
    assert ModelSettings(**plain).reference_params() == {}
    assert ModelSettings(reference_restarts=1).reference_params() == {
        "pressure_taps": D.REFERENCE_PRESSURE_TAPS
    }
    # the models of a bank have pressure predictors or none
    assert ModelSettings(reference_restarts=1, pressure_taps=0).reference_params() == {}
    for bad, match in [
        ({"reference_restarts": 0}, "reference_restarts"),
        ({"reference_pressure_taps": -1}, "reference_pressure_taps"),
        ({"pressure_taps": 2.5}, "pressure_taps"),
    ]:
        with pytest.raises(ValueError, match=match):
            ModelSettings(**bad)
    with pytest.raises(ValueError, match="reference_combine_restarts"):
        ModelSettings(reference_combine_restarts="median")
    records = RecordSettings(excitations=("dgen", "multisine"), reference_records=2)
    assert records.for_reference().excitations == ("dgen", "dgen", "multisine", "multisine")
    # noise-free records of one excitation would repeat each other
    quiet = RecordSettings(noise=False, reference_records=3)
    assert quiet.for_reference() is quiet
    with pytest.raises(ValueError, match="reference_records"):
        RecordSettings(reference_records=0)


def test_the_bank_gives_nnfm0_its_own_records_and_restarts():
    from nnfdi.damadics.records import RecordSettings
    from nnfdi.workflows import train_damadics_bank

    model = ModelSettings(hidden_layer_sizes=(2,), epochs=2, pressure_taps=5, fault_models="fixed",
                          reference_restarts=2, reference_pressure_taps=8,
                          reference_ageing=False)  # fmt: skip
    records = RecordSettings(duration_s=200.0, noise=True, reference_records=2)
    bank = train_damadics_bank("f7", model, records, random_state=3)
    reference, faulty = (m.model for m in bank.models)
    assert bank.models[0].data_settings["n_records"] == 2
    assert bank.models[1].data_settings["n_records"] == 1
    assert (reference.n_restarts, reference.combine_restarts) == (2, "mean")
    assert (reference.pressure_taps_, faulty.pressure_taps_) == (8, 5)
    assert bank.max_lag == reference.max_lag_
    assert faulty.n_restarts == 1
    overrides = bank.settings["training"]["overrides"]
    assert overrides == {"0": {"n_restarts": 2, "combine_restarts": "mean", "pressure_taps": 8}}
    assert bank.settings["data"]["reference_records"] == 2
    # noise-free: the mean of restarts brings nothing, and a second record would repeat the first
    quiet = dataclasses.replace(records, noise=False)
    bank = train_damadics_bank("f7", model, quiet, random_state=3)
    assert [m.model.n_restarts for m in bank.models] == [1, 1]
    assert [m.model.pressure_taps_ for m in bank.models] == [5, 5]
    assert bank.models[0].data_settings["n_records"] == 1
    assert bank.settings["training"]["overrides"] == {}


def test_presets_change_the_defaults_and_refuse_unknown_names():
    from nnfdi.workflows import PRESETS, training_settings

    model, records = training_settings()
    assert model == ModelSettings() and records.excitations == ("dgen",)
    model, records = training_settings("accurate", noise=True, random_state=4, pressure_taps=30)
    assert model.n_restarts == 5 and model.combine_restarts == "mean" and model.pressure_taps == 30
    assert records.excitations == ("dgen", "dgen") and records.random_state == 4
    assert set(PRESETS) == {"fast", "accurate"}
    with pytest.raises(ValueError, match="unknown preset"):
        training_settings("slow")
    with pytest.raises(ValueError, match="unknown settings"):
        training_settings(epoch=3)
