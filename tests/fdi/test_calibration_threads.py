"""Calibration on threads: the records side by side, the same calibration as one by one."""

import json
import threading

import pytest

from _banks import CALIBRATION, small_bank
from nnfdi.fdi._records import map_records
from nnfdi.workflows import calibrate


def test_map_records_keeps_the_order_and_runs_the_items_side_by_side():
    # every item waits for a second one: one item after the other would never pass it
    both = threading.Barrier(2, timeout=20)
    threads = set()

    def work(item):
        both.wait()
        threads.add(threading.get_ident())
        return item * item

    assert map_records(work, range(6), n_jobs=2) == [0, 1, 4, 9, 16, 25]
    assert len(threads) == 2
    assert map_records(lambda x: -x, [3, 1, 2]) == [-3, -1, -2]
    assert map_records(lambda x: x, [], n_jobs=4) == []


@pytest.mark.parametrize("n_jobs", [0, -1])
def test_map_records_refuses_a_number_of_threads_below_one(n_jobs):
    with pytest.raises(ValueError, match="n_jobs must be None or an int >= 1"):
        map_records(abs, [1, 2], n_jobs=n_jobs)


def test_the_record_kernels_release_the_gil():
    from nnfdi.fdi._kernels import _diagnose_record
    from nnfdi.fdi._strength import _strength_record
    from nnfdi.nn._narx_kernels import _narx_run

    for kernel in (_narx_run, _diagnose_record, _strength_record):
        assert kernel.targetoptions.get("nogil") is True, kernel.__name__


def test_calibration_on_two_threads_equals_the_calibration_on_one():
    bank = small_bank()
    one = calibrate(bank, CALIBRATION, jobs=1)
    two = calibrate(bank, CALIBRATION, jobs=2)
    assert json.dumps(one.calibration, sort_keys=True) == json.dumps(
        two.calibration, sort_keys=True
    )
    assert json.dumps(one.calibration, sort_keys=True) == json.dumps(
        bank.calibration, sort_keys=True
    )


def test_records_simulated_on_threads_are_those_simulated_one_by_one():
    from nnfdi.damadics.records import RecordSettings, fault_records

    settings = RecordSettings(duration_s=300.0, excitations=("dgen", "multisine", "steps"),
                              noise=True, random_state=2)  # fmt: skip
    one = fault_records(0, settings, purpose="calibrate")
    three = fault_records(0, settings, purpose="calibrate", n_jobs=3)
    assert len(one) == len(three) == 3
    for a, b in zip(one, three, strict=True):
        assert a.equals(b) and a.attrs == b.attrs
