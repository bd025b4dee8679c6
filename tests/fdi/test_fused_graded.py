"""The fused kernel of a strength-aware bank: models, size estimate and decision in one call."""

import warnings

import numpy as np
import pytest

from _banks import small_bank
from nnfdi.damadics import FaultProfile, simulate
from nnfdi.fdi import Diagnoser, FusableGradedStreamer

COLUMNS = ["t", "CV", "P1", "P2", "T1", "X", "F"]


@pytest.fixture(scope="module")
def record():
    """A noisy f7 record at 0.45 from 300 s, with missing values, a gap and a ramp of data."""
    rec = simulate(700.0, FaultProfile("f7", 0.45, onset_s=300.0), seed=23)[COLUMNS]
    rec = rec[rec.t >= 20].reset_index(drop=True)
    rec.loc[[60, 420], "F"] = np.nan
    rec.loc[[61], "P1"] = np.nan
    return rec.drop(index=[150, 151, 500]).reset_index(drop=True)


def _general(monitor):
    """The same monitor on the general path: the bank's streamer, then the size, then the
    decision, one compiled call each (what a streamer outside the protocol gets)."""
    monitor._start_streamer()
    monitor._fused, monitor._fused_graded = None, False
    return monitor


@pytest.mark.parametrize("mode", [None, "parallel"])
def test_the_fused_path_decides_as_the_general_one_sample_by_sample(record, mode):
    bank = small_bank("strength")
    diagnoser = Diagnoser(bank, mode=mode)
    fused = diagnoser.monitor()
    general = _general(diagnoser.monitor())
    rows = list(record.itertuples(index=False))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for row in rows:
            a, b = fused.update_all(row), general.update_all(row)
            assert [d.to_dict() for d in a] == [d.to_dict() for d in b], row.t
            np.testing.assert_array_equal(fused.reference_residuals, general.reference_residuals)
    assert isinstance(fused._streamer, FusableGradedStreamer) and fused._fused_graded
    assert fused.diagnosis == general.diagnosis
    assert fused.diagnosis.detected and fused.diagnosis.strength is not None


def test_a_fused_monitor_resumes_from_its_state(record, tmp_path):
    bank = small_bank("strength")
    diagnoser = Diagnoser(bank)
    whole = diagnoser.monitor()
    rows = list(record.itertuples(index=False))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        expected = [whole.update(row).to_dict() for row in rows]
        first = diagnoser.monitor()
        for row in rows[:350]:
            first.update(row)
        first.save_state(tmp_path / "state.npz")
        resumed = diagnoser.monitor()
        resumed.load_state(tmp_path / "state.npz")
        assert resumed._fused_graded
        rest = [resumed.update(row).to_dict() for row in rows[350:]]
    assert rest == expected[350:]
    assert resumed.diagnosis == whole.diagnosis
