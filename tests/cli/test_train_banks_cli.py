"""``nnfdi train-banks``: several banks of one TOML file trained as one campaign."""

from typer.testing import CliRunner

from nnfdi.cli import app
from nnfdi.nn import load_bank

runner = CliRunner()

#: Two small banks that train in a few seconds (not meant to be accurate).
BANKS = """
[defaults]
faults = "f1"
duration_s = 300.0
hidden_layer_sizes = [3]
epochs = 5
pressure_taps = 0
fault_models = "fixed"
reference_ageing = false

[banks.noisy]
seed = 1

[banks.quiet]
noise = false
seed = 2
"""


def test_two_banks_in_one_campaign_then_a_rerun_from_the_cache(tmp_path):
    spec = tmp_path / "banks.toml"
    spec.write_text(BANKS)
    out = tmp_path / "banks"
    first = runner.invoke(app, ["train-banks", "--banks", str(spec), "--out", str(out)])
    assert first.exit_code == 0, first.output
    assert "4/4 tasks finished (0 from the cache)" in first.output
    noisy, quiet = load_bank(out / "noisy"), load_bank(out / "quiet")
    assert noisy.fault_labels == quiet.fault_labels == ["fault-free", "f1"]
    assert noisy.settings != quiet.settings  # their own seeds and noise
    again = runner.invoke(app, ["train-banks", "--banks", str(spec), "--out", str(out)])
    assert again.exit_code == 0, again.output
    assert "(4 from the cache)" in again.output
    assert load_bank(out / "noisy").settings == noisy.settings


def test_an_unknown_setting_is_one_line(tmp_path):
    spec = tmp_path / "banks.toml"
    spec.write_text("[banks.x]\nhidden = 3\n")
    result = runner.invoke(app, ["train-banks", "--banks", str(spec), "--out", str(tmp_path)])
    assert result.exit_code == 2
    assert "bank x: unknown settings" in result.output and "Traceback" not in result.output
