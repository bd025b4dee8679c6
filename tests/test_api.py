"""``import nnfdi``: the main chain in a few lines, with the CLI's defaults."""

import subprocess
import sys

import pytest
from typer.testing import CliRunner

import nnfdi
from nnfdi.cli import app
from nnfdi.defaults import DEFAULT_START_S


def test_import_is_light_and_exports_the_chain():
    code = "import sys, nnfdi; print('pandas' in sys.modules, 'numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
    for name in nnfdi.__all__:
        assert getattr(nnfdi, name) is not None
    with pytest.raises(AttributeError, match="no attribute"):
        nnfdi.not_a_name  # noqa: B018


@pytest.fixture(scope="module")
def chain():
    bank = nnfdi.train(
        "f18",
        nnfdi.ModelSettings(
            hidden_layer_sizes=(6, 3), pressure_taps=20, n_restarts=1, reference_ageing=False
        ),
        nnfdi.RecordSettings(duration_s=1500.0, excitations=("dgen",)),
    )
    calibrated = nnfdi.calibrate(
        bank,
        nnfdi.CalibrationSettings(
            run_duration_s=500.0, onset_s=200.0, modes=False, strengths=(0.5, 1.0),
            fault_free=nnfdi.RecordSettings(duration_s=900.0, excitations=("dgen",)),
        ),
    )  # fmt: skip
    return bank, calibrated


def test_calibrate_returns_a_calibrated_copy(chain):
    bank, calibrated = chain
    assert "fdi" not in bank.calibration and "fdi" in calibrated.calibration
    with pytest.raises(TypeError, match="ModelBank"):
        nnfdi.calibrate("bank")


def test_diagnose_a_frame_or_a_file_and_monitor_the_same(chain, tmp_path):
    _, bank = chain
    record = nnfdi.simulate(900, nnfdi.FaultProfile("f18", 0.8, onset_s=500), seed=9)
    path = tmp_path / "f18.parquet"
    record.to_parquet(path)
    from_frame = nnfdi.diagnose(bank, record).diagnosis
    from_file = nnfdi.diagnose(bank, path).diagnosis
    assert from_frame.to_dict() == from_file.to_dict()
    assert from_frame.detected and from_frame.most_probable == "f18"
    monitor = nnfdi.monitor(bank)
    for row in record[record["t"] >= DEFAULT_START_S].to_dict("records"):
        last = monitor.update(row)
    assert last.most_probable == from_frame.most_probable


def test_cli_version_quiet_and_short_options(tmp_path):
    runner = CliRunner()
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and result.output.strip() == f"nnfdi {nnfdi.__version__}"
    loud = runner.invoke(app, ["simulate", "--duration", "5", "-o", str(tmp_path / "a.csv")])
    assert loud.exit_code == 0 and "wrote 5 samples" in loud.output
    quiet = runner.invoke(app, ["-q", "simulate", "--duration", "5", "-o", str(tmp_path / "b.csv")])
    assert quiet.exit_code == 0 and "wrote" not in quiet.output
    assert (tmp_path / "b.csv").is_file()


def test_cli_errors_keep_their_quotes(tmp_path):
    # a message that ends in a quoted name keeps its closing quote
    runner = CliRunner()
    args = ["train", "-o", str(tmp_path / "b"), "--fault-models", "bogus"]
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    assert result.output.replace("\n", "").rstrip().endswith("'bogus'"), result.output
