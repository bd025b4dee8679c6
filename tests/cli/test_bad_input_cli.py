"""Bad input never gives a traceback or a false alarm (issue 16): one-line errors or notes."""

import errno
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
from tests.nn._data import toy_bank, toy_record, toy_records_for
from typer.testing import CliRunner

from nnfdi.cli import app

runner = CliRunner()
ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


@pytest.fixture(scope="module")
def bank(tmp_path_factory):
    """A calibrated toy bank on disk (about a second), quiet on fault-free toy records."""
    from nnfdi.fdi import calibrate

    b = toy_bank(toy_records_for, [0, 1, 3], strengths={1: 0.75, 3: 1.0}, lm_params={"epochs": 15})

    def faulty(fault, seed):
        record = toy_record(600, seed=seed)
        shifted = toy_record(600, seed=seed, fault=fault)
        record.loc[300:, ["X", "F"]] = shifted.loc[300:, ["X", "F"]].to_numpy()
        return [(record, 300.0)]

    free = [toy_record(600, seed=50), toy_record(600, seed=51)]
    calibrate(b, free, {"f1": faulty(1, 60), "f3": faulty(3, 61)})
    path = tmp_path_factory.mktemp("bank") / "bank"
    b.save(path)
    return path


@pytest.fixture(scope="module")
def lines():
    """A fault-free record as CSV lines (with their line ends): header, t = 0 .. 399."""
    text = toy_record(400, seed=70).drop(columns="Ps").to_csv(index=False)
    return text.splitlines(keepends=True)


def write(path, lines):
    path.write_text("".join(lines))
    return path


def monitor(bank, *args, **kwargs):
    return runner.invoke(app, ["monitor", "--bank", str(bank), *args], **kwargs)


def diagnose(bank, data, *args):
    return runner.invoke(app, ["diagnose", "--bank", str(bank), "--data", str(data), *args])


def one_line_error(result, *words):
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    errors = [line for line in result.stderr.splitlines() if line.startswith("Error:")]
    assert len(errors) == 1, result.stderr
    for word in words:
        assert word in errors[0], errors[0]
    return errors[0]


# --------------------------------------------------------------------------- OS errors
def test_input_that_cannot_be_read(bank, tmp_path):
    one_line_error(monitor(bank, "--input", str(tmp_path)), f"cannot read {tmp_path}", "folder")
    one_line_error(diagnose(bank, tmp_path), f"cannot read {tmp_path}", "folder")
    missing = tmp_path / "nope.csv"
    one_line_error(monitor(bank, "--input", str(missing)), "cannot read", "no such file")
    one_line_error(diagnose(bank, missing), "not found", str(missing))


@pytest.mark.skipif(ROOT, reason="running as root: chmod does not stop root from reading")
def test_unreadable_input(bank, tmp_path, lines):
    path = write(tmp_path / "r.csv", lines)
    path.chmod(0)
    try:
        one_line_error(monitor(bank, "--input", str(path)), "cannot read", "permission denied")
        one_line_error(diagnose(bank, path), "cannot read", "permission denied")
    finally:
        path.chmod(0o600)


def test_outputs_that_cannot_be_written(bank, tmp_path, lines):
    record = write(tmp_path / "r.csv", lines)
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a folder")
    under = blocker / "out.csv"
    commands = [
        ["diagnose", "--bank", str(bank), "--data", str(record), "--out", str(under)],
        ["residuals", "--bank", str(bank), "--data", str(record), "--out", str(under)],
        ["simulate", "--duration", "30", "--out", str(under)],
        ["scenarios", "--csv", str(under)],
        ["signatures", str(bank), "--csv", str(under)],
        # refused before any training or simulation
        ["train", "--out", str(blocker / "bank")],
        ["select-structure", "--out", str(under)],
        ["reproduce", "--quick", "--out", str(blocker / "run")],
        ["calibrate", "--bank", str(blocker)],
    ]
    for args in commands:
        result = runner.invoke(app, args)
        if args[0] == "calibrate":  # the bank itself cannot be read
            one_line_error(result, "file.txt")
            continue
        one_line_error(result, f"cannot write {blocker}/", "file.txt is a file, not a folder")
    assert not (tmp_path / "out.csv").exists() and blocker.read_text() == "not a folder"


@pytest.mark.skipif(ROOT, reason="running as root: chmod does not stop root from writing")
def test_read_only_folder(bank, tmp_path, lines):
    record = write(tmp_path / "r.csv", lines)
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        for args in (["diagnose", "--bank", str(bank), "--data", str(record)],
                     ["train"], ["simulate", "--duration", "30"]):  # fmt: skip
            result = runner.invoke(app, [*args, "--out", str(folder / "out.csv")])
            one_line_error(result, "cannot write", "permission denied")
    finally:
        folder.chmod(0o700)


def test_disk_full(tmp_path, monkeypatch):
    def full(self, path, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(pd.DataFrame, "to_csv", full)
    out = tmp_path / "sim.csv"
    result = runner.invoke(app, ["simulate", "--duration", "30", "--out", str(out)])
    one_line_error(result, f"cannot write {out}: no space left on the device (disk full)")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- --window
def test_window_below_the_minimum_is_refused(bank, tmp_path, lines):
    record = write(tmp_path / "r.csv", lines)
    for window in ("0", "5", "nan", "-1"):
        one_line_error(diagnose(bank, record, "--window", window), "--window must be at least 20 s")
        result = monitor(bank, "--input", str(record), "--window", window)
        one_line_error(result, "--window must be at least 20 s")
    for window in ("20", "inf"):
        assert diagnose(bank, record, "--window", window).exit_code == 0
    assert "at least 20 s" in " ".join(runner.invoke(app, ["monitor", "--help"]).output.split())


# --------------------------------------------------------------------------- incomplete lines
def test_an_incomplete_last_line_is_ignored(bank, tmp_path, lines):
    complete = write(tmp_path / "complete.csv", lines[:301])
    # the record being written: the last F cut short, 0 for 0.297 (read as data: a fault)
    cut = lines[301][: lines[301].rindex(",") + 2]
    partial = write(tmp_path / "partial.csv", [*lines[:301], cut])
    want = diagnose(bank, complete, "--json")
    got = diagnose(bank, partial, "--json")
    assert got.exit_code == 0, got.output
    assert got.stdout == want.stdout and '"detected": false' in got.stdout
    assert "warning: " in got.stderr and "line 302: the last line has no newline" in got.stderr
    want = monitor(bank, "--input", str(complete))
    got = monitor(bank, "--input", str(partial))
    assert got.exit_code == 0 and got.stdout == want.stdout
    assert "line 302: the last line has no newline at its end; ignored" in got.stderr
    got = monitor(bank, input="".join([*lines[:301], cut]))
    assert got.stdout == want.stdout and "line 302: the last line" in got.stderr


def test_train_notes_an_incomplete_record(tmp_path):
    folder = tmp_path / "records"
    folder.mkdir()
    text = toy_record(120, seed=3).drop(columns="Ps").to_csv(index=False)
    (folder / "free.csv").write_text(text[:-5])
    result = runner.invoke(app, ["train", "--data", str(folder), "--faults", "none",
                                 "--out", str(tmp_path / "b"), "--structure", "2",
                                 "--pressure-taps", "0", "--duration", "100"])  # fmt: skip
    assert "warning: " in result.stderr and "free.csv: line 121: the last line" in result.stderr


# --------------------------------------------------------------------------- monitor input
def test_monitor_accepts_a_bom_header(bank, tmp_path, lines):
    plain = monitor(bank, "--input", str(write(tmp_path / "plain.csv", lines)))
    bom = write(tmp_path / "bom.csv", ["\ufeff" + lines[0], *lines[1:]])
    assert monitor(bank, "--input", str(bom)).stdout == plain.stdout
    assert monitor(bank, input=bom.read_bytes()).stdout == plain.stdout
    assert diagnose(bank, bom).exit_code == 0


def test_monitor_skips_garbage_lines_and_goes_on(bank, tmp_path, lines):
    clean = monitor(bank, "--input", str(write(tmp_path / "clean.csv", lines)))
    assert clean.exit_code == 0 and "fault detected at" not in clean.stdout
    bad = list(lines)
    fields = lines[101].rstrip("\n").split(",")
    bad[51] = "garbage\n"  # line 52
    bad[61] = ",".join(fields[:3]) + "\n"  # line 62: too few fields
    bad[71] = "71,0.5,zz,0.3,0.4,0.2,0.1\n"  # line 72: not a number
    bad[81] = "nan," + ",".join(fields[1:]) + "\n"  # line 82: NaN time
    bad[91] = "inf," + ",".join(fields[1:]) + "\n"  # line 92
    bad[101] = lines[100]  # line 102: t does not increase
    bad[111] = "109.5," + ",".join(fields[1:]) + "\n"  # line 112: off the 1 s grid
    bad[121] = bad[121].replace(",", ";")  # line 122
    bad[131] = b"\xff\xfe\n".decode("latin-1")  # line 132: not UTF-8 once encoded below
    path = tmp_path / "bad.csv"
    path.write_bytes("".join(bad).encode("utf-8").replace("ÿþ".encode(), b"\xff\xfe"))
    result = monitor(bank, "--input", str(path))
    assert result.exit_code == 0, result.output
    assert "Traceback" not in result.output and "fault detected at" not in result.stdout
    notes = [line for line in result.stderr.splitlines() if line.startswith("warning: ")]
    expected = {52: "field", 62: "3 field(s); expected 7", 72: "P1 is not a number ('zz')",
                82: "time t is not a number", 92: "time t is infinite",
                102: "does not increase", 112: "off the 1 s grid", 122: "1 field(s)",
                132: "field"}  # fmt: skip
    assert len(notes) == len(expected)
    for note, (number, words) in zip(notes, expected.items(), strict=True):
        assert note.startswith(f"warning: line {number}: ") and words in note, note
    summary = result.stderr.splitlines()[-1]
    assert summary.startswith("monitor: end of input after line 401: ")
    # after each skipped line the next sample refills the models' regressors: not decided
    diagnosed = "371 samples diagnosed up to t = 399 s (9 not decided: data quality)"
    assert f"{diagnosed}, 9 lines skipped" in summary
    assert "0 alarms raised; final decision: no fault detected" in summary
    # the same through stdin, with --quiet: notes and summary are still there
    quiet = runner.invoke(app, ["-q", "monitor", "--bank", str(bank)], input=path.read_bytes())
    assert quiet.exit_code == 0 and quiet.stdout == result.stdout
    assert quiet.stderr == result.stderr


def test_monitor_header_errors_are_one_line(bank):
    one_line_error(monitor(bank, input=""), "no CSV header", "expected a first line naming t")
    one_line_error(monitor(bank, input="t,CV,P1\n1,2,3\n"), "line 1", "lacks column(s) P2, T1")


def test_monitor_summary_on_ctrl_c(bank, monkeypatch):
    import nnfdi.workflows

    def interrupted(bank, lines, *args, summary, **kwargs):
        summary.lines, summary.samples, summary.last_t = 12, 10, 9.0
        yield "t=0 s: no fault detected"
        raise KeyboardInterrupt

    monkeypatch.setattr(nnfdi.workflows, "monitor_stream", interrupted)
    result = monitor(bank, input="t\n")
    assert result.exit_code == 130 and result.stdout == "t=0 s: no fault detected\n"
    assert result.stderr.startswith("monitor: interrupted after line 12: 10 samples diagnosed")


def test_monitor_sigint_in_a_real_process(bank, lines):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    # a run started in the background by a shell inherits SIGINT ignored, and Python then
    # keeps it so (as a background job should); the monitor here is in the foreground
    proc = subprocess.Popen(
        [sys.executable, "-m", "nnfdi", "monitor", "--bank", str(bank)], env=env, text=True,
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        proc.stdin.write("".join(lines[:100]))
        proc.stdin.flush()
        assert proc.stdout.readline().startswith("t=20 s: no fault detected")
        time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert err.splitlines()[-1].startswith("monitor: interrupted after line 100: 79 samples")


# --------------------------------------------------------------------------- simulate
def test_simulate_onset_beyond_the_record():
    result = runner.invoke(app, ["simulate", "--fault", "f1", "--duration", "100"])
    assert result.exit_code == 0
    warnings = [line for line in result.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1
    assert "starts at t = 900 s, after the record's last sample" in warnings[0]
    short = ["simulate", "--fault", "f1", "--duration", "100"]
    result = runner.invoke(app, [*short, "--onset", "150"])
    one_line_error(result, "--onset 150 s lies beyond the record", "t = 99 s")
    result = runner.invoke(app, [*short, "--onset", "50"])
    assert result.exit_code == 0 and "warning" not in result.stderr


# --------------------------------------------------------------------------- messages
def test_messages_are_plain_and_paths_printed_as_given(bank, tmp_path, lines):
    record = toy_record(200, seed=70).drop(columns="Ps")
    record.loc[100, "t"] = 100.5
    off_grid = tmp_path / "grid.csv"
    record.to_csv(off_grid, index=False)
    text = one_line_error(diagnose(bank, off_grid), "1.5 s")
    assert "np." not in text
    for name in ("[bold]nope.csv", "[x]nope.csv"):
        one_line_error(diagnose(bank, tmp_path / name), f"not found: {tmp_path / name}")
    marked = tmp_path / "[red]r.csv"
    write(marked, lines)
    result = runner.invoke(app, ["residuals", "--bank", str(bank), "--data", str(marked),
                                 "--out", str(tmp_path / "[x]out.csv")])  # fmt: skip
    assert result.exit_code == 0 and f"to {tmp_path / '[x]out.csv'}" in result.stderr
    one_line_error(diagnose(bank, marked, "--scheme", 'it\'s "x"'), "not 'it\\'s \"x\"'")


def test_a_nan_time_is_an_error_in_diagnose_and_a_skipped_line_in_monitor(bank, tmp_path, lines):
    bad = list(lines)
    bad[101] = "nan" + lines[101][lines[101].index(",") :]
    path = write(tmp_path / "nan.csv", bad)
    one_line_error(diagnose(bank, path), f"{path}: line 102: time t is not a number")
    result = monitor(bank, "--input", str(path))
    assert result.exit_code == 0 and "warning: line 102: time t is not a number" in result.stderr
