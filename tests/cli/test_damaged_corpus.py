"""A corpus of damaged fault-free files: never a traceback, never a fault alarm (issue 16)."""

import json

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from _banks import small_bank
from nnfdi.cli import app
from nnfdi.damadics import simulate

COLUMNS = ["t", "CV", "P1", "P2", "T1", "X", "F"]
runner = CliRunner()


@pytest.fixture(scope="module")
def bank_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("corpus") / "bank"
    small_bank("strength").save(path)
    return path


@pytest.fixture(scope="module")
def lines():
    """A fault-free noisy record (the small bank raises nothing on it) as CSV lines."""
    rec = simulate(700, (), noise=True, seed=44)[COLUMNS]
    return rec.to_csv(index=False).splitlines(keepends=True)


def _frozen_value(body, part):
    """The value an ``F frozen`` damage holds F at: the first intact row's."""
    return next((r.split(",")[6] for r in body[part] if r.count(",") == 6), "0.5\n")


def _at_range_end(value):
    # F held at exactly 0 or 1 reads as saturation, not as a frozen sensor: the decision sees
    # the signal, and a stuck transmitter there is a fault of the loop (docs/reliability.md)
    try:
        return float(value) in (0.0, 1.0)
    except ValueError:  # a field emptied by an earlier damage
        return False


def _damaged(lines, kind, at, length):
    """One damage of the corpus, at data line ``at`` (1-based after the header)."""
    head, body = lines[:1], list(lines[1:])
    part = slice(at, at + length)

    def each(change):
        # a row already damaged into something else is left as it is
        body[part] = [change(r.split(",")) if r.count(",") == 6 else r for r in body[part]]

    if kind == "rows deleted":
        del body[part]
    elif kind == "rows empty":
        body[part] = ["\n"] * len(body[part])
    elif kind == "fields empty":
        each(lambda f: ",".join([f[0]] + [""] * 6) + "\n")
    elif kind == "X NaN":
        each(lambda f: ",".join(f[:5] + ["nan", f[6]]))
    elif kind == "garbage":
        body[part] = ["\x00\xff garbage ,,, \n"] * len(body[part])
    elif kind == "text in F":
        each(lambda f: ",".join(f[:6] + ["n/a\n"]))
    elif kind == "F frozen":
        frozen = _frozen_value(body, part)
        each(lambda f: ",".join(f[:6] + [frozen]))
    elif kind == "time back":
        each(lambda f: ",".join(["1"] + f[1:]))
    elif kind == "time off grid":
        each(lambda f: ",".join([f[0] + ".5"] + f[1:]))
    elif kind == "header repeated":
        body[at:at] = head
    elif kind == "huge values":
        each(lambda f: ",".join(f[:5] + ["1e300", f[6]]))
    elif kind == "CRLF":
        body = [r.replace("\n", "\r\n") for r in body]
    text = "".join(head + body)
    if kind == "truncated":
        text = text[: -length - 3]
    return text


KINDS = ("rows deleted", "rows empty", "fields empty", "X NaN", "garbage", "text in F",
         "F frozen", "time back", "time off grid", "header repeated", "huge values", "CRLF",
         "truncated")  # fmt: skip


@pytest.mark.parametrize("kind", KINDS)
def test_damaged_file_gives_no_traceback_and_no_alarm(bank_dir, lines, tmp_path, kind):
    path = tmp_path / "damaged.csv"
    path.write_bytes(_damaged(lines, kind, 300, 40).encode("utf-8", "surrogateescape"))
    for command in ("monitor", "diagnose"):
        args = ["--input", str(path)] if command == "monitor" else ["--data", str(path), "--json"]
        result = runner.invoke(app, [command, "--bank", str(bank_dir), *args])
        assert result.exception is None or isinstance(result.exception, SystemExit), (
            kind,
            command,
            result.exception,
        )
        assert "Traceback" not in result.output
        assert result.exit_code in (0, 2), (kind, command, result.output)
        if result.exit_code == 0 and command == "monitor":
            assert "fault detected at" not in result.output, (kind, result.output)
            assert "0 alarms raised" in result.output
        elif result.exit_code == 0:
            verdict = json.loads(result.stdout)
            assert not verdict["detected"], (kind, verdict)


@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    kinds=st.lists(st.sampled_from(KINDS[:-1]), min_size=1, max_size=3),
    at=st.integers(30, 600),
    length=st.integers(1, 60),
)
def test_random_damage_never_raises_a_fault_in_the_monitor(bank_dir, lines, kinds, at, length):
    from nnfdi.nn import ModelBank
    from nnfdi.workflows import MonitorSummary, monitor_stream

    text = "".join(lines)
    for kind in kinds:
        body = text.splitlines(keepends=True)
        if kind == "F frozen":
            assume(not _at_range_end(_frozen_value(body[1:], slice(at, at + length))))
        text = _damaged(body, kind, at, length)
    bank = ModelBank.load(bank_dir)
    summary = MonitorSummary()
    out = list(monitor_stream(bank, text.splitlines(keepends=True), on_problem=lambda m: None,
                              summary=summary))  # fmt: skip
    assert not any("fault detected at" in line for line in out), (kinds, at, length)
    assert summary.alarms == 0
    assert summary.samples > 0  # the damage leaves samples to diagnose


def test_samples_that_data_quality_kept_from_the_decision_are_counted(bank_dir, lines, tmp_path):
    """A frozen F is no fault, and the output says how many samples were not decided, and why,
    so that "no fault detected" is not read as a verdict on samples nobody decided."""
    path = tmp_path / "frozen.csv"
    path.write_text(_damaged(lines, "F frozen", 300, 40))
    base = ["diagnose", "--bank", str(bank_dir), "--data", str(path)]
    verdict = json.loads(runner.invoke(app, [*base, "--json"]).stdout)
    assert not verdict["detected"] and verdict["samples"] == 680
    reasons = verdict["undecided_by_quality"]
    assert reasons.get("frozen: F", 0) > 20 and verdict["undecided"] == sum(reasons.values())
    states = verdict["quality"]["samples"]
    assert states["frozen"] == reasons["frozen: F"] and sum(states.values()) == 680
    assert verdict["quality"]["episodes"][0]["quality"] == "frozen: F"
    text = runner.invoke(app, base).stdout
    assert f"not decided (data quality): {verdict['undecided']} of 680 samples (" in text
    assert f"frozen: F {reasons['frozen: F']}" in text
    watched = runner.invoke(app, ["monitor", "--bank", str(bank_dir), "--input", str(path)])
    summary = watched.stderr.splitlines()[-1]
    assert f"({verdict['undecided']} not decided: data quality)" in summary, summary
    clean = tmp_path / "clean.csv"
    clean.write_text("".join(lines))
    verdict = json.loads(runner.invoke(app, [*base[:-1], str(clean), "--json"]).stdout)
    assert verdict["undecided"] == 0 and verdict["undecided_by_quality"] == {}
    assert "not decided" not in runner.invoke(app, [*base[:-1], str(clean)]).stdout
