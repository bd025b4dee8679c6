"""`nnfdi serve`: a configured plant replayed end to end, the demo, and one-line errors."""

import json
import subprocess
import sys
import urllib.request

import pytest
from typer.testing import CliRunner

import nnfdi
from _banks import small_bank
from nnfdi.cli import app

runner = CliRunner()
COLUMNS = ["t", "CV", "P1", "P2", "T1", "X", "F"]


@pytest.fixture(scope="module")
def plant_folder(tmp_path_factory):
    """A bank, two replayed valves (V2 with f1 from 300 s) and their configuration."""
    folder = tmp_path_factory.mktemp("plant")
    small_bank().save(folder / "bank")
    # the simulator's 20 s start-up transient is left out, as `nnfdi monitor --start` does
    free = nnfdi.simulate(620, (), seed=70)
    free[free["t"] >= 20][COLUMNS].to_csv(folder / "v1.csv", index=False)
    faulty = nnfdi.simulate(620, nnfdi.FaultProfile("f1", 1.0, onset_s=300.0), seed=71)
    faulty[faulty["t"] >= 20][COLUMNS].to_csv(folder / "v2.csv", index=False)
    (folder / "plant.toml").write_text(
        '[service]\nevents = "events.sqlite"\nport = 0\n\n[banks]\ndefault = "bank"\n\n'
        '[sources.replay]\nkind = "csv"\n\n'
        '[[valves]]\nname = "V1"\nfile = "v1.csv"\n\n[[valves]]\nname = "V2"\nfile = "v2.csv"\n'
    )
    return folder


def test_serve_replays_a_configured_plant_and_prints_its_alarms(plant_folder):
    result = runner.invoke(app, ["serve", "--config", str(plant_folder / "plant.toml"),
                                 "--speed", "0"])  # fmt: skip
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert any("V2: f1 alarm raised" in line for line in lines)
    assert not any("V1:" in line for line in lines)
    assert "stopped: 600 cycles, 0 late" in result.stderr
    from nnfdi.service import EventStore

    with EventStore(plant_folder / "events.sqlite", read_only=True) as store:
        assert {e.valve for e in store.events()} == {"V2"}


def test_serve_needs_a_config_or_a_demo_and_says_so_in_one_line(tmp_path):
    result = runner.invoke(app, ["serve"])
    assert result.exit_code == 2
    assert "give a plant configuration (--config) or a demo size (--demo)" in result.stderr
    bad = tmp_path / "plant.toml"
    bad.write_text('[banks]\ndefault = "nowhere"\n[sources.r]\nkind = "csv"\n'
                   '[[valves]]\nname = "V1"\nfile = "v.csv"\n')  # fmt: skip
    result = runner.invoke(app, ["serve", "--config", str(bad)])
    assert result.exit_code == 2
    assert "Traceback" not in result.output and len(result.stderr.strip().splitlines()) == 1
    assert "banks.default" in result.stderr


def test_serve_demo_answers_health_and_metrics_while_it_runs(tmp_path):
    small_bank().save(tmp_path / "bank")
    proc = subprocess.Popen(
        [sys.executable, "-m", "nnfdi", "serve", "--demo", "3", "--bank", str(tmp_path / "bank"),
         "--port", "0", "--speed", "20", "--events", str(tmp_path / "ev.sqlite")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        line = proc.stderr.readline()
        while line and "serving" not in line:
            line = proc.stderr.readline()
        assert "serving 3 valves at http://127.0.0.1:" in line, line
        url = line.split(" at ")[1].split()[0]
        with urllib.request.urlopen(url + "healthz", timeout=10) as r:
            assert json.loads(r.read())["valves"] == 3
        with urllib.request.urlopen(url + "metrics", timeout=10) as r:
            text = r.read().decode()
        assert "nnfdi_valves_monitored 3.0" in text and "nnfdi_cycle_seconds_count" in text
    finally:
        proc.terminate()
        out, errs = proc.communicate(timeout=30)
    assert proc.returncode == 0, errs
    assert "stopped:" in errs
