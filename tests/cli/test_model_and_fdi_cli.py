"""train, bank-info, residuals, select-structure, calibrate, signatures, diagnose, monitor."""

import json

import pandas as pd
import pytest
from typer.testing import CliRunner

from nnfdi import defaults as D
from nnfdi.cli import app
from nnfdi.damadics import profile_for_mode, simulate
from nnfdi.nn import ModelBank

runner = CliRunner()


@pytest.fixture(scope="module")
def bank_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("bank") / "bank"
    # short pressure predictors, NNFM(0)'s too: the first estimate comes at t = 4 s, inside
    # the start-up transient that test_start_leaves_out_the_start_up_transient needs
    args = ["train", "--out", str(path), "--faults", "f1,f18", "--duration", "1200",
            "--seed", "1", "--jobs", "1", "--pressure-taps", "2",
            "--reference-pressure-taps", "2", "--no-reference-ageing"]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return path


@pytest.fixture(scope="module")
def calibrated(bank_dir, tmp_path_factory):
    result = runner.invoke(app, ["calibrate", "--bank", str(bank_dir), "--kappa", "10"])
    assert result.exit_code == 0, result.output
    assert "S_X0" in result.output
    return bank_dir


@pytest.fixture(scope="module")
def faulty_record(tmp_path_factory):
    df = simulate(700, profile_for_mode("f18", "abrupt-big", onset_s=400), seed=12)
    path = tmp_path_factory.mktemp("rec") / "f18.csv"
    df[df["t"] >= 20].to_csv(path, index=False)
    return path


def test_an_uncalibrated_bank_names_the_command_that_calibrates_it(bank_dir, tmp_path):
    bank = ModelBank.load(bank_dir)
    bank.calibration = {}  # the module's bank may be calibrated already
    bank.save(tmp_path / "bank")
    record = tmp_path / "r.csv"
    simulate(60, seed=3).to_csv(record, index=False)
    args = ["diagnose", "--bank", str(tmp_path / "bank"), "--data", str(record)]
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and "no detection thresholds" in result.output
    assert "nnfdi calibrate --bank BANK" in result.output and "Traceback" not in result.output


def test_bank_info_json(bank_dir):
    result = runner.invoke(app, ["bank-info", str(bank_dir), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.output)
    assert [m["fault"] for m in info["models"]] == ["fault-free", "f1", "f18"]
    assert info["models"][1]["strength"] == "0.1-1"  # a strength-aware model (the default)
    assert all(m["structure"] == "(10, 8, 2)" and m["epochs"] >= 1 for m in info["models"])
    assert all(m["flow_from_position"] is True for m in info["models"])
    assert info["calibrated"] in (False, True)


def test_bank_info_text_puts_what_every_model_shares_under_the_table(bank_dir):
    result = runner.invoke(app, ["bank-info", str(bank_dir)], terminal_width=200)
    assert result.exit_code == 0, result.output
    header = next(line for line in result.output.splitlines() if "model" in line and "┃" in line)
    assert "fault" in header and "epochs" in header and "val_mse" in header
    # the three models share outputs and structure: said once, not in a column of their own
    assert "outputs" not in header and "structure" not in header
    shared = next(line for line in result.output.splitlines() if "every model:" in line)
    assert "outputs X,F" in shared and "structure (10, 8, 2)" in shared


def test_bank_table_of_age_aware_twins_has_one_line_per_model(bank_dir):
    """A bank with an age-aware twin per faulty model, at the width of a piped command (160
    columns): each model is one line, its strength not wrapped."""
    from nnfdi.cli import _app, _models
    from nnfdi.nn import ModelBank
    from nnfdi.workflows import bank_summary

    young = bank_summary(ModelBank.load(bank_dir))
    twins = young[young["fault"] != "fault-free"].assign(strength="0.1-1, age-aware from age 0.06")
    aged = young.iloc[:1].assign(strength="age-aware, from age 0.06")
    summary = pd.concat([young, aged, twins], ignore_index=True)
    summary = pd.concat([summary] * 7, ignore_index=True)  # about the default bank's 40 rows
    with _app.out.capture() as captured:
        _app._print_frame(summary.rename(columns=_models._BANK_HEADERS), "bank",
                          shared_caption="every model")  # fmt: skip
    rows = [line for line in captured.get().splitlines() if line.startswith("│")]
    assert len(rows) == len(summary)
    assert sum("0.1-1, age-aware from age 0.06" in line for line in rows) == 7 * len(twins)
    assert max(len(line) for line in captured.get().splitlines()) <= 160


def test_residuals_table(bank_dir, faulty_record, tmp_path):
    out = tmp_path / "res.parquet"
    result = runner.invoke(app, ["residuals", "--bank", str(bank_dir), "--data",
                                 str(faulty_record), "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    table = pd.read_parquet(out)
    for i in (0, 1, 18):
        assert {f"X_hat_{i}", f"F_hat_{i}", f"rX_{i}", f"rF_{i}"} <= set(table.columns)
    rec = pd.read_csv(faulty_record)
    assert (table["rF_0"] + table["F_hat_0"] - rec["F"]).abs().max() < 1e-12


def test_calibrate_signatures_and_diagnose(calibrated, faulty_record, tmp_path):
    csv = tmp_path / "table4.csv"
    result = runner.invoke(app, ["signatures", str(calibrated), "--csv", str(csv)])
    assert result.exit_code == 0, result.output
    assert "f18" in result.output and csv.exists()
    result = runner.invoke(app, ["diagnose", "--bank", str(calibrated), "--data",
                                 str(faulty_record), "--json"])  # fmt: skip
    assert result.exit_code == 0, result.output
    d = json.loads(result.output)
    for key in ("detected", "detection_time", "group", "most_probable", "probability",
                "confidence"):  # fmt: skip
        assert key in d
    assert d["detected"] and d["detection_time"] >= 400
    assert d["most_probable"] == "f18"
    # the default bank's faulty models are strength-aware: the size comes with the diagnosis
    assert d["strength_low"] <= d["strength"] <= d["strength_high"]
    assert "growth_per_hour" in d and d["ambiguous"][0] == "f18"
    text = runner.invoke(app, ["diagnose", "--bank", str(calibrated), "--data",
                               str(faulty_record)])  # fmt: skip
    assert "estimated strength:" in text.output


def test_vote_window_chooses_the_isolation_rule(calibrated, faulty_record, tmp_path):
    base = ["diagnose", "--bank", str(calibrated), "--data", str(faulty_record)]
    tables = {}
    for vote in ("0", "50", None):
        out = tmp_path / f"vote-{vote}.csv"
        option = [] if vote is None else ["--vote-window", vote]
        args = [*base, "--out", str(out), "--json", *option]
        result = runner.invoke(app, args)
        assert result.exit_code == 0, result.output
        tables[vote] = pd.read_csv(out, keep_default_na=False)
        final = json.loads(result.output)
        assert final["most_probable"] == tables[vote]["most_probable"].iloc[-1]
        assert final["probability_leader"] == tables[vote]["probability_leader"].iloc[-1]
    paper = tables["0"]
    assert (paper["most_probable"] == paper["probability_leader"]).all()
    # the default vote is the decision window's (50 s)
    pd.testing.assert_frame_equal(tables[None], tables["50"])
    voted = tables[None]
    assert (voted["probability_leader"] == paper["probability_leader"]).all()
    overruled = voted["most_probable"] != voted["probability_leader"]
    assert (voted.loc[overruled, "CF"].astype(float) == 0.0).all()
    bad = runner.invoke(app, [*base, "--vote-window", "-5"])
    assert bad.exit_code == 2 and "--vote-window" in bad.output and "Traceback" not in bad.output
    result = runner.invoke(app, ["monitor", "--bank", str(calibrated), "--input",
                                 str(faulty_record), "--vote-window", "0"])  # fmt: skip
    assert result.exit_code == 0, result.output


def test_start_leaves_out_the_start_up_transient(calibrated, tmp_path):
    df = simulate(700, profile_for_mode("f18", "abrupt-big", onset_s=400), seed=12)
    path = tmp_path / "from0.csv"
    df.to_csv(path, index=False)  # begins at t = 0, with the rod at rest
    base = ["diagnose", "--bank", str(calibrated), "--data", str(path), "--json"]
    d = json.loads(runner.invoke(app, base).output)
    assert d["detected"] and d["detection_time"] >= 400
    d0 = json.loads(runner.invoke(app, [*base, "--start", "0"]).output)
    assert d0["detected"] and d0["detection_time"] < 20
    late = runner.invoke(app, [*base, "--start", "1e6"])
    assert late.exit_code != 0 and "no sample at or after" in late.output
    result = runner.invoke(app, ["monitor", "--bank", str(calibrated), "--input", str(path)])
    assert result.exit_code == 0, result.output
    lines = result.output.strip().splitlines()
    assert lines[0].startswith("t=20 s: no fault detected")
    assert int(lines[1].split("fault detected at ")[1].split(" s")[0]) >= 400


def test_monitor_reads_stdin(calibrated, faulty_record):
    text = faulty_record.read_text()
    result = runner.invoke(app, ["monitor", "--bank", str(calibrated)], input=text)
    assert result.exit_code == 0, result.output
    lines = result.output.strip().splitlines()
    assert lines[0].startswith("t=20 s: no fault detected")
    assert any("fault detected" in line for line in lines[1:])


def test_diagnose_refuses_uncalibrated_bank_and_bad_records(bank_dir, tmp_path):
    bad = tmp_path / "bad.csv"
    pd.DataFrame({"t": [0, 1], "CV": [0.5, 0.5]}).to_csv(bad, index=False)
    uncal = tmp_path / "uncal"
    import shutil

    shutil.copytree(bank_dir, uncal)
    from nnfdi.nn import ModelBank

    b = ModelBank.load(uncal)
    b.calibration.clear()
    b.save(uncal)
    rec = simulate(60, seed=1)
    good = tmp_path / "good.csv"
    rec[rec["t"] >= 20].to_csv(good, index=False)
    result = runner.invoke(app, ["diagnose", "--bank", str(uncal), "--data", str(good)])
    assert result.exit_code != 0 and "calibrat" in result.output
    result = runner.invoke(app, ["diagnose", "--bank", str(bank_dir), "--data", str(bad)])
    assert result.exit_code != 0
    result = runner.invoke(app, ["bank-info", str(tmp_path / "nowhere")])
    assert result.exit_code != 0


def test_train_from_a_folder_of_records(tmp_path):
    folder = tmp_path / "records"
    folder.mkdir()
    simulate(300, None, seed=2).iloc[20:].to_csv(folder / "free.csv", index=False)
    df = simulate(300, profile_for_mode("f1", "abrupt-big", onset_s=100), seed=3)
    df.iloc[20:].to_parquet(folder / "f1.parquet")
    out = tmp_path / "bank"
    result = runner.invoke(app, ["train", "--out", str(out), "--faults", "f1", "--data",
                                 str(folder)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert all(m.model.flow_from_position for m in ModelBank.load(out).models)
    plain = tmp_path / "plain"
    result = runner.invoke(app, ["train", "--out", str(plain), "--faults", "none", "--data",
                                 str(folder), "--no-flow-from-position"])  # fmt: skip
    assert result.exit_code == 0, result.output
    (model,) = ModelBank.load(plain).models
    # plant records are noisy: NNFM(0) has the longer predictors
    assert not model.model.flow_from_position
    assert model.model.pressure_taps_ == D.REFERENCE_PRESSURE_TAPS
    # inputs at lags 0-2, X and F at t-1, predicted P1 and P2 at lags 0-2
    assert [n.n_features_in_ for n in model.model.networks_] == [20, 20]
    result = runner.invoke(app, ["train", "--out", str(plain), "--faults", "none", "--data",
                                 str(folder), "--pressure-taps", "0", "--reference-restarts", "1",
                                 "--restarts", "2", "--combine-restarts", "mean"])  # fmt: skip
    assert result.exit_code == 0, result.output
    (model,) = ModelBank.load(plain).models
    assert model.model.pressure_predictor_ is None
    assert [n.n_features_in_ for n in model.model.networks_] == [14, 15]
    assert model.model.n_restarts == 2 and [len(s) for s in model.model.restart_mse_] == [2, 2]
    # the two restarts of each output are kept as one network of twice the width
    assert model.model.combine_restarts == "mean"
    assert [s[1:] for s in model.model.structure_] == [(20, 16, 1), (20, 16, 1)]
    result = runner.invoke(app, ["train", "--out", str(tmp_path / "bm"), "--faults", "none",
                                 "--data", str(folder),
                                 "--combine-restarts", "median"])  # fmt: skip
    assert result.exit_code != 0 and "combine_restarts" in result.output
    assert not (tmp_path / "bm").exists()
    result = runner.invoke(app, ["train", "--out", str(tmp_path / "b0"), "--faults", "none",
                                 "--data", str(folder), "--restarts", "0"])  # fmt: skip
    assert result.exit_code != 0 and "--restarts" in result.output
    result = runner.invoke(app, ["train", "--out", str(tmp_path / "b2"), "--faults", "f2",
                                 "--data", str(folder)])  # fmt: skip
    assert result.exit_code != 0 and "no records for f2" in result.output
    assert not (tmp_path / "b2").exists()


def test_select_structure_table(tmp_path):
    out = tmp_path / "table3.csv"
    result = runner.invoke(app, ["select-structure", "--structures", "2,2", "4,2", "--out",
                                 str(out), "--duration", "600"])  # fmt: skip
    assert result.exit_code == 0, result.output
    table = pd.read_csv(out)
    assert list(table["structure"]) == ["(2, 2, 2)", "(4, 2, 2)"]
    assert {"train_mse", "val_mse", "test_mse", "epochs", "stop_reason"} <= set(table.columns)
    assert (table["val_mse"] > 0).all()


def test_train_simulate_and_diagnose_with_ps(tmp_path):
    # --outputs X,F,Ps: f14, which only Ps' sees, is detected and named
    bank = tmp_path / "bank-ps"
    # NNFM(0) trained as the faulty model, at a fraction of the time of its defaults' care
    args = ["train", "--out", str(bank), "--faults", "f14", "--duration", "2000",
            "--outputs", "X,F,Ps", "--excitations", "dgen", "--reference-restarts", "1",
            "--reference-records", "1", "--reference-pressure-taps", "0",
            "--no-reference-ageing"]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    info = json.loads(runner.invoke(app, ["bank-info", str(bank), "--json"]).output)
    assert all(m["outputs"] == "X,F,Ps" and m["structure"] == "(10, 8, 3)" for m in info["models"])
    result = runner.invoke(app, ["calibrate", "--bank", str(bank)])
    assert result.exit_code == 0 and "S_Ps0" in result.output, result.output
    record = tmp_path / "f14.csv"
    args = ["simulate", "--fault", "f14", "--mode", "abrupt-big", "--onset", "400",
            "--duration", "900", "--outputs", "X,F,Ps", "--out", str(record)]  # fmt: skip
    assert runner.invoke(app, args).exit_code == 0
    assert list(pd.read_csv(record).columns) == ["t", "CV", "P1", "P2", "T1", "X", "F", "Ps", "f14"]
    result = runner.invoke(app, ["diagnose", "--bank", str(bank), "--data", str(record), "--json"])
    assert result.exit_code == 0, result.output
    d = json.loads(result.output)
    assert d["detected"] and d["most_probable"] == "f14"
    no_ps = tmp_path / "no-ps.csv"
    pd.read_csv(record).drop(columns="Ps").to_csv(no_ps, index=False)
    result = runner.invoke(app, ["diagnose", "--bank", str(bank), "--data", str(no_ps)])
    assert result.exit_code == 2 and "Ps" in result.output
    result = runner.invoke(app, ["train", "--out", str(tmp_path / "b"), "--outputs", "X,Pz"])
    assert result.exit_code == 2 and "unknown output" in result.output


def test_train_with_reference_ageing_and_diagnose_shows_the_age(tmp_path):
    path = tmp_path / "aged"
    args = ["train", "--out", str(path), "--faults", "f18", "--duration", "1200", "--seed", "2",
            "--jobs", "1", "--structure", "4,3", "--pressure-taps", "2",
            "--reference-pressure-taps", "2", "--reference-ageing"]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert ModelBank.load(path).ageing_model is not None
    info = json.loads(runner.invoke(app, ["bank-info", str(path), "--json"]).output)
    # NNFM(0) of the young plant, and the age-aware one that takes over from it; f18's model
    # and its age-aware twin
    assert [m["strength"] for m in info["models"]] == [
        None, "age-aware, from age 0.06", "0.1-1", "0.1-1, age-aware from age 0.06"]  # fmt: skip
    assert sorted(ModelBank.load(path).fault_ageing_models) == [18]
    plain = tmp_path / "plain"
    result = runner.invoke(app, [*args[:2], str(plain), *args[3:], "--no-fault-ageing"])
    assert result.exit_code == 0, result.output
    loaded = ModelBank.load(plain)
    assert loaded.ageing_model is not None and not loaded.fault_ageing_models
    result = runner.invoke(app, ["calibrate", "--bank", str(path)])
    assert result.exit_code == 0, result.output
    assert "thresholds of the age-aware NNFM(0): S_X0 = " in result.output
    assert "aged_thresholds" in ModelBank.load(path).calibration["fdi"]
    df = simulate(2400, seed=13, held_gas_ratio=0.9)
    record = tmp_path / "aged.csv"
    df[df["t"] >= 20].to_csv(record, index=False)
    base = ["diagnose", "--bank", str(path), "--data", str(record)]
    result = runner.invoke(app, [*base, "--json", "--out", str(tmp_path / "table.csv")])
    assert result.exit_code == 0, result.output
    d = json.loads(result.output)
    assert 0.0 <= d["chamber_age"] <= 2 * D.AGE_MAX_STEP  # two periods of the fastest growth
    assert d["age_aware_since"] is None  # below the handover at 0.06
    table = pd.read_csv(tmp_path / "table.csv")
    assert table["chamber_age"].iloc[-1] == d["chamber_age"]
    text = runner.invoke(app, base).output
    assert "estimated chamber age at the end" in text and "young plant's NNFM(0) decided" in text
    # a plant known to be older: the age-aware NNFM(0) decides from the first sample
    older = json.loads(runner.invoke(app, [*base, "--json", "--chamber-age", "0.3"]).output)
    assert older["chamber_age"] >= 0.3 and older["age_aware_since"] == 20.0
    assert "decided from t = 20 s" in runner.invoke(app, [*base, "--chamber-age", "0.3"]).output
    data = tmp_path / "plant"
    data.mkdir()
    df[df["t"] >= 20].to_csv(data / "normal.csv", index=False)
    refused = runner.invoke(app, ["train", "--out", str(tmp_path / "p"), "--faults", "none",
                                  "--data", str(data), "--reference-ageing"])  # fmt: skip
    assert refused.exit_code != 0 and "simulated records" in refused.output
    refused = runner.invoke(app, ["train", "--out", str(tmp_path / "p"), "--faults", "none",
                                  "--data", str(data), "--fault-ageing"])  # fmt: skip
    assert refused.exit_code != 0 and "simulated records" in refused.output
