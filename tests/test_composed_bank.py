"""A plant's bank from fault-free records: its own NNFM(0), the simulator's fault effects."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from _banks import CALIBRATION, SHORT, SMALL, small_bank
from nnfdi.cli import app
from nnfdi.damadics import FaultProfile, simulate
from nnfdi.damadics.records import RecordSettings, fault_records
from nnfdi.fdi import Diagnoser
from nnfdi.nn import BankFormatError, BankModel, ComposedBank, ModelBank, load_bank, record_arrays
from nnfdi.workflows import (
    calibrate_damadics_bank,
    held_out_residuals,
    synthetic_fault_runs,
    train_damadics_bank,
)

runner = CliRunner()
COLUMNS = ["t", "CV", "P1", "P2", "T1", "X", "F"]


@pytest.fixture(scope="module")
def sim():
    """The simulator's bank: NNFM(0), f1 and f7 (strength-aware), small."""
    return small_bank()


@pytest.fixture(scope="module")
def plant():
    """A 'plant' bank: NNFM(0) alone, trained on other simulated fault-free records."""
    return train_damadics_bank("none", SMALL, dataclasses.replace(SHORT, random_state=11),
                               random_state=11)  # fmt: skip


@pytest.fixture(scope="module")
def free_folder(tmp_path_factory):
    """Two fault-free 'plant' records (the simulator with other seeds), 1180 s each."""
    folder = tmp_path_factory.mktemp("plant") / "free"
    folder.mkdir()
    settings = RecordSettings(duration_s=1200.0, excitations=("dgen", "dgen"), random_state=21)
    for i, record in enumerate(fault_records(0, settings)):
        record[COLUMNS].to_csv(folder / f"free{i}.csv", index=False)
    return folder


@pytest.fixture(scope="module")
def record():
    rec = simulate(500, FaultProfile("f1", 0.6, onset_s=300), noise=True, seed=8)
    return rec.loc[rec["t"] >= 20, COLUMNS].reset_index(drop=True)


@pytest.fixture(scope="module")
def calibrated(plant, sim, free_folder):
    bank = ComposedBank(plant, sim)
    calibrate_damadics_bank(bank, CALIBRATION, data=free_folder)
    return bank


def _at_zero(sim):
    """The simulator's faulty models at strength 0 (the default reference), NNFM(0) first."""
    models = [sim.models[0]] + [BankModel(m.fault_number, m.model.at_strength(0.0))
                                for m in sim.models[1:]]  # fmt: skip
    return ModelBank(models)


@pytest.mark.parametrize("reference", ["fault-free", "zero-strength"])
def test_residuals_are_the_plant_s_plus_the_simulated_fault_effect(plant, sim, record, reference):
    bank = ComposedBank(plant, sim, clip_inputs=False, reference=reference)
    assert bank.fault_numbers == [0, 1, 7] and bank.fault_labels == ["fault-free", "f1", "f7"]
    assert bank.composed_faults == [1, 7] and len(bank) == 3
    assert bank.max_lag == max(plant.max_lag, sim.max_lag) and bank.outputs == ("X", "F")
    assert list(bank.graded) == [False, True, True]
    np.testing.assert_array_equal(bank.strength_grid, sim.strength_grid)
    grid = bank.grid_residuals(record)
    rp, rs = plant.grid_residuals(record), sim.grid_residuals(record)
    # the simulator's fault-free residual: its NNFM(0)'s, or each faulty model's at strength 0
    r0s = (
        rs[:, [0, 0, 0], :1] if reference == "fault-free" else _at_zero(sim).grid_residuals(record)
    )
    assert grid.shape == (len(record), 3, sim.strength_grid.size, 2)
    np.testing.assert_array_equal(grid[:, 0], np.broadcast_to(rp[:, :1, 0], grid[:, 0].shape))
    for j in (1, 2):  # r_i = r_0,plant + (r_i,sim - r_0,sim), at every strength
        expected = rp[:, 0, :1, :] + (rs[:, j] - r0s[:, j])
        np.testing.assert_allclose(grid[:, j], expected, rtol=0, atol=1e-15)
    # the fault effects: estimate_i,sim - estimate_0,sim, at a strength of the grid
    effects = bank.fault_effects(record, sim.strength_grid[4])
    np.testing.assert_allclose(effects, (grid[:, 0, 4] - grid[:, 1:, 4].transpose(1, 0, 2))
                               .transpose(1, 0, 2), atol=1e-12)  # fmt: skip
    # the batch residuals take the best strength of the grid, as a ModelBank's
    res = bank.residuals(record)
    best = np.argmin(np.nansum(grid**2, axis=(0, 3)), axis=1)
    np.testing.assert_array_equal(res, grid[:, np.arange(3), best])
    _, Y = record_arrays(record)
    np.testing.assert_allclose(bank.estimates(record), Y[:, None, :] - res, atol=1e-15)
    formula = bank.composition()[2]["formula"]
    assert formula.endswith("- sim NNFM(0)" if reference == "fault-free" else "at strength 0")


def test_the_simulator_s_models_see_inputs_clipped_to_their_range(plant, sim, record):
    bank = ComposedBank(plant, sim, reference="fault-free")
    lo, hi = bank.effect_input_range
    assert np.all(lo < hi) and lo[0] == pytest.approx(0.25) and hi[0] == pytest.approx(0.75)
    shifted = record.assign(T1=0.5)  # the Lublin actuator's T1, far above DGen's
    seen = bank.effect_record(shifted)
    assert seen["T1"].max() == pytest.approx(hi[3])
    inside = bank.effect_record(seen)
    assert inside is seen  # a record within the range is given as it is
    rs = sim.grid_residuals(seen)
    expected = plant.grid_residuals(shifted)[:, 0, :1, :] + (rs[:, 1] - rs[:, 0, :1])
    np.testing.assert_allclose(bank.grid_residuals(shifted)[:, 1], expected, rtol=0, atol=1e-15)


def test_a_plant_model_of_a_fault_is_used_as_it_is(plant, sim, record):
    own = ModelBank([plant.models[0], BankModel(7, sim.models[2].model)],
                    strength_grid=sim.strength_grid)  # fmt: skip
    bank = ComposedBank(own, sim)
    assert bank.composed_faults == [1]
    assert [row["source"] for row in bank.composition()] == ["plant", "composed", "plant"]
    np.testing.assert_array_equal(
        bank.grid_residuals(record)[:, 2], own.grid_residuals(record)[:, 1]
    )
    with pytest.raises(ValueError, match="f7: the plant bank has its own model"):
        ComposedBank(own, sim, faults=["f7"])
    with pytest.raises(ValueError, match="no model of f3"):
        ComposedBank(plant, sim, faults=[3])


@pytest.mark.parametrize("reference", ["fault-free", "zero-strength"])
def test_batch_equals_streaming(plant, sim, record, reference):
    bank = ComposedBank(plant, sim, reference=reference)
    expected = bank.grid_residuals(record.assign(T1=0.5))
    U, Y = record_arrays(record.assign(T1=0.5))
    streamer = bank.streamer()
    streamed = np.array([streamer.update(U[i], Y[i]) for i in range(len(U))])
    np.testing.assert_array_equal(streamed, expected)
    assert streamer.n_samples_seen == len(U)
    # two streams at once, and after a reset
    streamer.reset()
    both = np.array([streamer.update(np.stack([U[i], U[i]]), np.stack([Y[i], Y[i]]))
                     for i in range(len(U))])  # fmt: skip
    np.testing.assert_array_equal(both[:, 1], expected)
    # a bank of fixed-strength models streams (n_models, n_outputs)
    fixed = ComposedBank(plant, small_bank("fixed"))
    assert fixed.strength_grid is None
    U, Y = record_arrays(record)
    s = fixed.streamer()
    np.testing.assert_array_equal(np.array([s.update(U[i], Y[i]) for i in range(len(U))]),
                                  fixed.residuals(record))  # fmt: skip


def test_save_and_load_round_trip(plant, sim, record, tmp_path):
    bank = ComposedBank(plant, sim, calibration={"x": np.arange(3.0), "y": [1, "a"]},
                        settings={"note": "plant"}, reference="fault-free")  # fmt: skip
    bank.save(tmp_path / "b")
    loaded = ComposedBank.load(tmp_path / "b")
    assert loaded.fault_numbers == bank.fault_numbers and loaded.settings == {"note": "plant"}
    assert loaded.reference == "fault-free" and loaded.clip_inputs
    np.testing.assert_array_equal(loaded.calibration["x"], np.arange(3.0))
    assert loaded.calibration["y"] == [1, "a"]
    np.testing.assert_array_equal(loaded.grid_residuals(record), bank.grid_residuals(record))
    assert loaded.streamer().fingerprint() == bank.streamer().fingerprint()
    # the CLI loads either kind
    assert isinstance(load_bank(tmp_path / "b"), ComposedBank)
    sim.save(tmp_path / "m")
    assert isinstance(load_bank(tmp_path / "m"), ModelBank)


def test_damaged_or_foreign_folders_raise_one_line(plant, sim, tmp_path):
    bank = ComposedBank(plant, sim)
    path = tmp_path / "b"
    bank.save(path)
    manifest = path / "composed.json"
    good = manifest.read_text()
    cases = {
        "{not json": "not valid JSON",
        json.dumps({"format": "something-else"}): "not an nnfdi composed bank",
        json.dumps({**json.loads(good), "format_version": 99}): "unsupported format_version 99",
        json.dumps({k: v for k, v in json.loads(good).items() if k != "plant"}): "invalid content",
    }
    for text, message in cases.items():
        manifest.write_text(text)
        with pytest.raises(BankFormatError, match=message) as info:
            ComposedBank.load(path)
        assert "\n" not in str(info.value) and "composed.json" in str(info.value)
    manifest.write_text(good)
    sub = path / "plant" / "bank.json"
    sub.write_text(sub.read_text().replace('"residual_mode"', ' "residual_mode"'))
    with pytest.raises(BankFormatError, match="changed since composed.json was written"):
        ComposedBank.load(path)
    (path / "calibration.npz").write_bytes(b"garbage")
    with pytest.raises(BankFormatError, match="cannot read|changed|damaged"):
        ComposedBank.load(path)
    result = runner.invoke(app, ["bank-info", str(path)])
    assert result.exit_code == 2 and result.output.startswith("Error:")
    assert len(result.output.strip().splitlines()) == 1
    with pytest.raises(BankFormatError, match="cannot read"):
        ComposedBank.load(tmp_path / "nowhere")


def test_calibration_on_fault_free_records(calibrated):
    section = calibrated.calibration["fdi"]
    assert section["signatures"]["faults"] == ["f1", "f7"]
    settings = calibrated.calibration["settings"]
    assert settings["faulty_runs"] == {"f1": "synthetic", "f7": "synthetic"}
    assert settings["envelope_training_records"] == 1  # the plant bank's, simulated again
    check = calibrated.calibration["held_out_check"]
    assert check["samples"] == 2 * 295 and check["threshold_alarms"] == 0
    assert check["decision_detected"] == 0


def test_synthetic_runs_shift_the_outputs_from_the_onset(calibrated, free_folder):
    record = pd.read_csv(free_folder / "free0.csv")
    runs, constant = synthetic_fault_runs(calibrated, [record], strengths=(0.5, 1.0),
                                          run_duration_s=400, onset_s=150)  # fmt: skip
    assert sorted(runs) == ["f1", "f7"] and len(constant) == 4
    run, onset = runs["f1"][1]
    before = run["t"] < onset
    original = record.set_index("t").loc[run["t"]]
    np.testing.assert_array_equal(run.loc[before, "X"], original["X"].to_numpy()[before])
    assert np.abs(run.loc[~before, "X"].to_numpy() - original["X"].to_numpy()[~before]).max() > 0.01
    assert run[["X", "F"]].to_numpy().min() >= 0 and run[["X", "F"]].to_numpy().max() <= 1


def test_a_resumed_monitor_goes_on_exactly(calibrated, record, tmp_path):
    rows = list(record.itertuples(index=False))
    diagnoser = Diagnoser(calibrated)
    whole = [diagnoser.monitor()]
    decisions = [whole[0].update(row) for row in rows]
    first = diagnoser.monitor()
    before = [first.update(row) for row in rows[:200]]
    path = first.save_state(tmp_path / "state.npz")
    resumed = diagnoser.monitor()
    resumed.load_state(path)
    after = [resumed.update(row) for row in rows[200:]]
    assert before + after == decisions
    assert decisions[-1].detected and decisions[-1].most_probable == "f1"
    # the batch decision agrees
    assert diagnoser.run(record).diagnosis.most_probable == "f1"


def test_held_out_figures(plant, free_folder):
    records = [pd.read_csv(p) for p in sorted(free_folder.iterdir())]
    figures = held_out_residuals(plant, records, 0.25)
    assert figures["held_out"]["samples"] == 2 * 295
    assert all(0.5 < r < 2 for r in figures["std_ratio"] + figures["rms_ratio"])
    assert figures["outputs"] == ["X", "F"] and len(figures["records"]) == 2


def test_cli_train_calibrate_diagnose(sim, free_folder, tmp_path):
    sim.save(tmp_path / "sim")
    plant = tmp_path / "plant"
    result = runner.invoke(app, ["train", "--out", str(plant), "--data", str(free_folder),
                                 "--fault-effects", str(tmp_path / "sim"), "--structure", "4,3",
                                 "--pressure-taps", "2"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "NNFM(0) on the held-out last 25% of 2 records (590 samples): rX std" in result.output
    assert "plant NNFM(0) + sim NNFM(7) - sim NNFM(7) at strength 0" in result.output
    info = json.loads(runner.invoke(app, ["bank-info", str(plant), "--json"]).output)
    assert info["kind"] == "composed" and not info["calibrated"]
    assert [m["source"] for m in info["models"]] == ["plant", "composed", "composed"]
    assert info["held_out_residuals"]["held_out"]["samples"] == 590
    result = runner.invoke(app, ["calibrate", "--bank", str(plant), "--data", str(free_folder)])
    assert result.exit_code == 0, result.output
    assert "false-alarm check on the held-out last 25% of 2 records (590 samples)" in result.output
    assert "thresholds exceeded at 0 samples (largest |r_0| " in result.output
    assert "decision: no fault detected" in result.output
    faulty = simulate(700, FaultProfile("f1", 0.6, onset_s=400), seed=12)
    faulty[COLUMNS].to_csv(tmp_path / "f1.csv", index=False)
    result = runner.invoke(app, ["diagnose", "--bank", str(plant), "--data",
                                 str(tmp_path / "f1.csv"), "--json"])  # fmt: skip
    assert result.exit_code == 0, result.output
    diagnosis = json.loads(result.output)
    assert diagnosis["detected"] and diagnosis["most_probable"] == "f1"
    result = runner.invoke(app, ["bank-info", str(plant)])
    assert result.exit_code == 0 and "fault-effect bank" in result.output
    assert "false-alarm check" in result.output
    assert json.loads(runner.invoke(app, ["bank-info", str(plant), "--json"]).output)["calibrated"]
    # a plain model bank written over it replaces it
    sim.save(plant)
    assert isinstance(load_bank(plant), ComposedBank)  # the library leaves the manifest ...
    args = ["train", "--out", str(plant), "--faults", "none", "--data", str(free_folder),
            "--structure", "3", "--pressure-taps", "0"]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert isinstance(load_bank(plant), ModelBank)  # ... the CLI removes it


def test_cli_errors_are_one_line(free_folder, calibrated, tmp_path):
    result = runner.invoke(app, ["train", "--out", str(tmp_path / "b"), "--data", str(free_folder)])
    assert result.exit_code == 2
    assert result.output.startswith("Error:") and len(result.output.strip().splitlines()) == 1
    assert "no records for f1" in result.output and "--fault-effects SIMBANK" in result.output
    calibrated.save(tmp_path / "c")
    result = runner.invoke(app, ["calibrate", "--bank", str(tmp_path / "c")])
    assert result.exit_code == 2 and "plant's fault-free records" in result.output
    result = runner.invoke(app, ["train", "--out", str(tmp_path / "d"),
                                 "--fault-effects", str(tmp_path / "c"), "--data",
                                 str(free_folder)])  # fmt: skip
    assert result.exit_code == 2 and "a composed plant bank" in result.output
    result = runner.invoke(app, ["train", "--out", str(tmp_path / "c"), "--fault-effects",
                                 str(tmp_path / "c"), "--data", str(free_folder)])  # fmt: skip
    assert result.exit_code == 2 and "is the --fault-effects bank" in result.output


MAPPING = """
name = "test plant"
[signals]
CV = { column = "LC_CV", unit = "%" }
P1 = { column = "P_IN", unit = "kPa" }
P2 = { column = "P_OUT", unit = "kPa" }
T1 = { column = "T_IN", unit = "degC" }
X = { column = "LC_X", unit = "%" }
F = { column = "FLOW", unit = "t/h" }
"""


def _in_plant_units(record):
    return pd.DataFrame({"t": record["t"], "LC_CV": record["CV"] * 100,
                         "P_IN": record["P1"] * 4000, "P_OUT": record["P2"] * 4000,
                         "T_IN": record["T1"] * 200, "LC_X": record["X"] * 100,
                         "FLOW": record["F"] * 40})  # fmt: skip


def test_cli_mapping_reads_the_plant_s_own_files(sim, free_folder, tmp_path):
    mapping = tmp_path / "plant.toml"
    mapping.write_text(MAPPING)
    raw = tmp_path / "raw"
    raw.mkdir()
    for path in sorted(free_folder.iterdir()):
        _in_plant_units(pd.read_csv(path)).to_csv(raw / path.name, index=False)
    sim.save(tmp_path / "sim")
    plant = tmp_path / "plant"
    common = ["--data", str(raw), "--mapping", str(mapping)]
    result = runner.invoke(app, ["train", "--out", str(plant), "--fault-effects",
                                 str(tmp_path / "sim"), "--structure", "4,3", "--pressure-taps",
                                 "2", *common])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "held-out last 25% of 2 records (590 samples)" in result.output
    assert "test plant" in load_bank(plant).plant_bank.settings["data"]["mapping"]
    result = runner.invoke(app, ["calibrate", "--bank", str(plant), *common])
    assert result.exit_code == 0, result.output
    faulty = simulate(700, FaultProfile("f1", 0.6, onset_s=400), seed=12)
    _in_plant_units(faulty).to_csv(tmp_path / "f1.csv", index=False)
    args = ["diagnose", "--bank", str(plant), "--data", str(tmp_path / "f1.csv"),
            "--mapping", str(mapping), "--json"]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["most_probable"] == "f1"
    # without the mapping the plant's columns are not a record
    result = runner.invoke(app, ["calibrate", "--bank", str(plant), "--data", str(raw)])
    assert result.exit_code == 2 and "missing column(s)" in result.output


def test_a_composed_bank_calibrated_on_two_threads_equals_one_calibrated_on_one(
    plant, sim, free_folder, calibrated
):
    from nnfdi.plant_bank import calibrate_plant_bank

    one, two = ComposedBank(plant, sim), ComposedBank(plant, sim)
    calibrate_plant_bank(one, free_folder, CALIBRATION, jobs=1)
    calibrate_plant_bank(two, free_folder, CALIBRATION, jobs=2)
    as_json = [json.dumps(b.calibration, sort_keys=True) for b in (one, two, calibrated)]
    assert as_json[0] == as_json[1] == as_json[2]
