"""``nnfdi reproduce --quick``: the README's main job, end to end, and its cache."""

import json

import pytest
from typer.testing import CliRunner

from nnfdi.cli import app
from nnfdi.evaluation import SUMMARY_KEYS

runner = CliRunner()


@pytest.mark.slow  # about 2 minutes; CI runs it in its own step (.ci/run)
def test_quick_reproduction_and_cache(tmp_path):
    out = tmp_path / "quick"
    result = runner.invoke(app, ["reproduce", "--quick", "--out", str(out), "--jobs", "2"])
    assert result.exit_code == 0, result.output
    assert "Table 7 counts" in result.output
    # the paper names no ambiguous set, so that column has no paper figure beside ours
    assert "ours only" in result.output
    summary = json.loads((out / "summary.json").read_text())
    faults = {row["fault"] for row in summary}
    assert faults == {f"f{i}" for i in range(1, 20)}
    assert {row["noise"] for row in summary} == {True, False}
    for row in summary:
        assert set(SUMMARY_KEYS) <= set(row)
    html = (out / "report.html").read_text()
    assert "http://" not in html and "https://" not in html
    stamp = (out / "bank-noise-off" / "bank.json").stat().st_mtime_ns
    again = runner.invoke(app, ["reproduce", "--quick", "--out", str(out)])
    assert again.exit_code == 0, again.output
    assert (out / "bank-noise-off" / "bank.json").stat().st_mtime_ns == stamp


def test_reproduce_refuses_a_missing_bank(tmp_path):
    result = runner.invoke(app, ["reproduce", "--quick", "--out", str(tmp_path / "x"),
                                 "--bank", str(tmp_path / "nothing")])  # fmt: skip
    assert result.exit_code != 0
