"""A monitor's saved state: resumed exactly, written atomically, refused when foreign."""

import json

import numpy as np
import pytest

from _banks import small_bank
from nnfdi.damadics import FaultProfile, simulate
from nnfdi.fdi import Diagnoser, MonitorStateError
from nnfdi.fdi._monitor import STATE_VERSION


@pytest.fixture(scope="module", params=["strength", "fixed"])
def bank(request):
    # "strength": the strength stage and the bank streamer; "fixed": the fused kernel
    return small_bank(request.param)


@pytest.fixture(scope="module")
def record():
    rec = simulate(500, FaultProfile("f1", 0.6, onset_s=300), noise=True, seed=8)
    rec = rec.loc[rec["t"] >= 20, ["t", "CV", "P1", "P2", "T1", "X", "F"]].reset_index(drop=True)
    rec.loc[100:104, "X"] = np.nan  # data quality is part of the state
    return rec.drop(index=range(150, 158)).reset_index(drop=True)


def _run(monitor, rows):
    return [d for row in rows for d in monitor.update_all(tuple(row))]


def test_a_resumed_monitor_goes_on_exactly(bank, record, tmp_path):
    rows = list(record.itertuples(index=False))
    diagnoser = Diagnoser(bank)
    uninterrupted = diagnoser.monitor()
    whole = _run(uninterrupted, rows)
    for cut in (1, 90, 147, 300, len(rows) - 1):
        first = diagnoser.monitor()
        before = _run(first, rows[:cut])
        path = first.save_state(tmp_path / "state.npz", extra={"alarms": {"n": cut}})
        resumed = diagnoser.monitor()
        assert resumed.load_state(path) == {"alarms": {"n": cut}}
        assert resumed.n_samples == first.n_samples and resumed.last_t == first.last_t
        after = _run(resumed, rows[cut:])
        assert before + after == whole, cut
        assert resumed.diagnosis == uninterrupted.diagnosis
    assert any(d.detected for d in whole)
    assert {d.quality for d in whole} >= {"ok", "absent", "invalid: X", "refilling"}


def test_a_state_with_the_earlier_kernel_scratch_is_resumed(bank, record, tmp_path):
    # states written before the bank kernel's scratch left the stream's state carried it after
    # the state: they resume as well
    rows = list(record.itertuples(index=False))
    diagnoser = Diagnoser(bank)
    whole = _run(diagnoser.monitor(), rows)
    first = diagnoser.monitor()
    before = _run(first, rows[:200])
    path = first.save_state(tmp_path / "state.npz")
    with np.load(path) as saved:
        arrays = dict(saved)
    if "fused_state" not in arrays:
        pytest.skip("this bank streams through the general path")
    arrays["fused_state"] = np.concatenate([arrays["fused_state"], np.full(5000, 7.0)])
    np.savez(path, **arrays)
    resumed = diagnoser.monitor()
    resumed.load_state(path)
    assert before + _run(resumed, rows[200:]) == whole


def test_the_state_is_written_atomically(bank, record, tmp_path, monkeypatch):
    monitor = Diagnoser(bank).monitor()
    _run(monitor, list(record.itertuples(index=False))[:50])
    path = monitor.save_state(tmp_path / "state.npz")
    good = path.read_bytes()

    def fail(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", fail)
    with pytest.raises(OSError, match="disk full"):
        monitor.save_state(path)
    assert path.read_bytes() == good  # the old state is intact
    assert [p.name for p in tmp_path.iterdir()] == ["state.npz"]  # no temporary left


def test_foreign_damaged_and_other_bank_states_are_refused(bank, record, tmp_path):
    monitor = Diagnoser(bank).monitor()
    _run(monitor, list(record.itertuples(index=False))[:30])
    path = monitor.save_state(tmp_path / "state.npz")
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file at all")
    with pytest.raises(MonitorStateError, match="garbage.npz: not a monitor state") as info:
        Diagnoser(bank).monitor().load_state(garbage)
    # numpy's advice to unpickle the file is not passed on: a state is never pickled
    assert str(info.value).endswith("(not an .npz archive)") and "pickle" not in str(info.value)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(MonitorStateError, match="truncated.npz"):
        Diagnoser(bank).monitor().load_state(truncated)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, header=np.frombuffer(json.dumps({"format": "x"}).encode(), np.uint8))
    with pytest.raises(MonitorStateError, match="not a monitor state"):
        Diagnoser(bank).monitor().load_state(foreign)
    # another configuration (window) or another calibration: refused, not misread
    with pytest.raises(MonitorStateError, match="another bank or configuration"):
        Diagnoser(bank, window=20.0).monitor().load_state(path)
    other = Diagnoser(bank, frozen_limits=0).monitor()
    with pytest.raises(MonitorStateError, match="another bank or configuration"):
        other.load_state(path)
    assert other.n_samples == 0  # left fresh


def test_a_state_of_an_earlier_format_version_is_refused(bank, record, tmp_path):
    # version 2 states hold the strength estimator's sums without the neighbour products
    monitor = Diagnoser(bank).monitor()
    _run(monitor, list(record.itertuples(index=False))[:30])
    path = monitor.save_state(tmp_path / "state.npz")
    with np.load(path) as saved:
        arrays = dict(saved)
    header = json.loads(bytes(arrays["header"]).decode())
    header["version"] = STATE_VERSION - 1
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    np.savez(path, **arrays)
    with pytest.raises(MonitorStateError, match=f"monitor state version {STATE_VERSION - 1}"):
        Diagnoser(bank).monitor().load_state(path)
