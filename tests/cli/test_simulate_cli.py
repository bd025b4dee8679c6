"""The ``nnfdi simulate`` and ``nnfdi scenarios`` commands."""

import pandas as pd
import pytest
from typer.testing import CliRunner

from nnfdi.cli import app

runner = CliRunner()


def test_scenarios_lists_the_catalogue(tmp_path):
    path = tmp_path / "catalogue.csv"
    result = runner.invoke(app, ["scenarios", "--csv", str(path)])
    assert result.exit_code == 0, result.output
    table = pd.read_csv(path)
    assert len(table) == 44
    assert sorted(table["t_hor_s"].unique()) == [1500, 2400, 5100, 85500]
    assert "f13-incipient" in result.output
    assert "ramp [s]" in result.output  # units are text, not Rich markup


@pytest.mark.parametrize(
    ("command", "unit"),
    [("simulate", "Record length [s]"), ("diagnose", "Window T [s]"), ("monitor", "[s]")],
)
def test_help_keeps_the_units(command, unit):
    result = runner.invoke(app, [command, "--help"])
    assert result.exit_code == 0, result.output
    assert unit in " ".join(result.output.split())


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_simulate_writes_the_record(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    args = ["simulate", "--fault", "f18", "--mode", "abrupt-medium", "--onset", "20",
            "--duration", "60", "--seed", "4", "--out", str(path), "--extended"]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    df = pd.read_csv(path) if suffix == ".csv" else pd.read_parquet(path)
    assert len(df) == 60 and df["t"].iloc[-1] == 59
    assert {"X", "F", "f18", "Ps_Pa", "Fv3_m3h"} <= set(df.columns)
    assert df["f18"].iloc[-1] == 0.5


def test_simulate_scenario_and_no_noise_summary():
    result = runner.invoke(app, ["simulate", "--scenario", "1", "--no-noise", "--duration", "30"])
    assert result.exit_code == 0, result.output
    assert "f1-abrupt-small" in result.output and "noise off" in result.output


def test_simulate_with_a_user_input_file(tmp_path):
    t = list(range(0, 41))
    pd.DataFrame({"t": t, "CV": 0.4, "P1": 3.4e6, "P2": 2.5e6, "T1": 40.0}).to_csv(
        tmp_path / "in.csv", index=False
    )
    result = runner.invoke(
        app, ["simulate", "--inputs", str(tmp_path / "in.csv"), "--duration", "41"]
    )
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--fault", "f42"], "unknown fault"),
        (["--fault", "f1", "--strength", "2"], "strength must be in"),
        (["--duration", "-3"], "duration"),
        (["--fault", "f5", "--mode", "abrupt-big"], "not allowed"),
        (["--inputs", "missing.csv"], "not found"),
        (["--out", "x.txt"], "must end in"),
        (["--fault", "f1", "--strength", "-0.5"], "only the faults whose element may be"),
        (["--fault", "f12", "--strength", "-1.5"], "must be in [-1, 1]"),
        (["--fault", "f12", "--strength", "-0.5", "--direction", "1"], "direction +1 was given"),
        (["--fault", "f1", "--strength", "0.5", "--direction", "-1"], "not allowed"),
        (["--direction", "1"], "need --fault"),
    ],
)
def test_simulate_bad_input_fails_without_output(tmp_path, args, message):
    out = tmp_path / "out.csv"
    full = ["simulate", *args] + ([] if "--out" in args else ["--out", str(out)])
    result = runner.invoke(app, full)
    assert result.exit_code != 0
    assert message in result.output
    assert not out.exists()
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("args", "element"),
    [
        # a signed fault's negative strength is its element, as `nnfdi scenarios` prints it
        (["--fault", "f12", "--strength", "-0.25"], -0.25),
        # a strength in [0, 1] goes in DGen's direction, -1 for f12 ...
        (["--fault", "f12", "--strength", "0.25"], -0.25),
        # ... unless --direction says otherwise
        (["--fault", "f12", "--strength", "0.25", "--direction", "1"], 0.25),
        (["--fault", "f13", "--strength", "-0.4", "--mode", "abrupt-small"], -0.4),
        (["--fault", "f13", "--strength", "0.4"], 0.4),
    ],
)
def test_simulate_signed_strength_and_direction(tmp_path, args, element):
    path = tmp_path / "run.csv"
    common = ["--onset", "10", "--duration", "20", "--out", str(path)]
    result = runner.invoke(app, ["simulate", *args, *common])
    assert result.exit_code == 0, result.output
    fault = args[1]
    assert pd.read_csv(path)[fault].iloc[-1] == pytest.approx(element)
    assert f"{fault} strength {element:g} from 10 s" in " ".join(result.output.split())


def test_simulate_bad_input_file_columns_and_nan(tmp_path):
    bad = tmp_path / "bad.csv"
    pd.DataFrame({"t": [0, 1, 2], "CV": [0.5, 0.5, 0.5], "P1": [3.5e6] * 3}).to_csv(
        bad, index=False
    )
    out = tmp_path / "out.parquet"
    result = runner.invoke(app, ["simulate", "--inputs", str(bad), "--out", str(out)])
    assert result.exit_code != 0 and "missing column" in result.output
    nan = tmp_path / "nan.csv"
    pd.DataFrame({"t": [0, 1, 2], "CV": [0.5, None, 0.5], "P1": [3.5e6] * 3,
                  "P2": [2.6e6] * 3, "T1": [43.0] * 3}).to_csv(nan, index=False)  # fmt: skip
    result = runner.invoke(app, ["simulate", "--inputs", str(nan), "--out", str(out)])
    assert result.exit_code != 0 and "NaN" in result.output
    assert not out.exists()
