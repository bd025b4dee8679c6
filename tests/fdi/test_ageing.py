"""The age-aware NNFM(0) and the online estimate of the chamber's age (docs/reliability.md).

DABLib's chamber ages over long runs; a bank with an age-aware NNFM(0), which takes the
chamber age as an input (``ModelBank.ageing_model``), follows it with an age estimated from
the data (``ChamberAgeTracker``): as NNFM(0) from the start (``age_handover`` 0), or taking
over from the young plant's NNFM(0) at ``age_handover``, with thresholds of its own. These
tests use small banks trained on short records: they check the mechanics (batch and stream
agree bit for bit, restarts, the handover, the file format, the rules of the estimate), not
the accuracy, which ``benchmarks/bench_long_run.py`` measures.
"""

import json
import warnings
from dataclasses import replace

import numpy as np
import pytest

from nnfdi import defaults as D
from nnfdi.damadics import FaultProfile, simulate
from nnfdi.damadics.records import RecordSettings, ageing_records, record_frame
from nnfdi.damadics.simulator import chamber_age, gas_ratio_at_age
from nnfdi.fdi import Diagnoser, NotCalibratedError, ThresholdDetector, write_calibration
from nnfdi.fdi._ageing import ChamberAgeTracker
from nnfdi.fdi._calibration import _aged_thresholds
from nnfdi.nn import BankFormatError, ModelBank
from nnfdi.workflows import ModelSettings, bank_summary, train_damadics_bank

SMALL = ModelSettings(hidden_layer_sizes=(4, 3), pressure_taps=2, n_restarts=1,
                      combine_restarts="best", reference_restarts=1, reference_pressure_taps=2,
                      epochs=60, reference_ageing=True, age_handover=0.0)  # fmt: skip
RECORDS = RecordSettings(duration_s=3000.0, excitations=("dgen",), noise=True, random_state=5,
                         reference_records=2, ageing_records=2)  # fmt: skip
#: Early, so that a short record crosses it: two periods of the estimate's fastest growth.
HANDOVER = 0.012
assert HANDOVER == 2 * D.AGE_MAX_STEP


def _calibration_record():
    return record_frame(simulate(1500, seed=7), outputs=("X", "F")).iloc[20:]


@pytest.fixture(scope="module")
def ageing_bank():
    bank = train_damadics_bank("none", SMALL, RECORDS, random_state=5)
    calibration = _calibration_record()
    write_calibration(bank, ThresholdDetector().fit(bank.residuals(calibration)[:, 0, :]))
    return bank


@pytest.fixture(scope="module")
def handover_bank():
    """NNFM(0) of the young plant, and the age-aware one from HANDOVER on, calibrated."""
    bank = train_damadics_bank("none", replace(SMALL, age_handover=HANDOVER), RECORDS,
                               random_state=5)  # fmt: skip
    calibration = _calibration_record()
    detector = ThresholdDetector().fit(bank.residuals(calibration)[:, 0, :])
    write_calibration(bank, detector)
    aged = _aged_thresholds(bank, [calibration], detector, 1.0, None, True, 0.0)
    bank.calibration["fdi"]["aged_thresholds"] = aged.to_dict()
    return bank


def _record(duration_s, held=None, seed=8, faults=None):
    df = simulate(duration_s, faults, seed=seed, held_gas_ratio=held)
    return record_frame(df, outputs=("X", "F"))


def _stopped_and_resumed(diagnoser, rows, stop, path):
    """A monitor given ``rows[:stop]`` and saved, and a new one resumed from its state."""
    first = diagnoser.monitor()
    for row in rows[:stop]:
        first.update_all(row)
    first.save_state(path)
    resumed = diagnoser.monitor()
    resumed.load_state(path)
    return first, resumed


def _run(bank, record):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return Diagnoser(bank, scheme="single-stage").run(record)


def test_held_gas_ratio_changes_the_plant_and_checks_its_input():
    free = simulate(1200, noise=False)
    young = simulate(1200, noise=False, held_gas_ratio=1.0)
    old = simulate(1200, noise=False, held_gas_ratio=0.5)
    # in 1200 s DABLib's own chamber ages by about 0.4 %: a plant held young is nearly it
    assert np.abs(young["X"] - free["X"]).max() < 0.01
    assert np.abs(old["X"] - free["X"]).max() > 0.05
    assert young.attrs["held_gas_ratio"] == [[0.0, 1.0]]
    switched = simulate(1200, noise=False, held_gas_ratio=[(0, 1.0), (600, 0.5)])
    np.testing.assert_array_equal(switched["X"][:600], young["X"][:600])
    assert not np.array_equal(switched["X"][700:], young["X"][700:])
    for bad, words in (
        (0.0, "in (0, 1]"),
        (1.2, "in (0, 1]"),
        (True, "a ratio or a sequence"),
        ([(10, 0.5)], "begin at 0"),
        ([(0, 0.9), (0, 0.8)], "increase"),
    ):
        with pytest.raises(ValueError, match=words.replace("(", r"\(").replace("]", r"\]")):
            simulate(10, held_gas_ratio=bad)


def test_chamber_age_and_gas_ratio_are_inverse():
    ages = np.linspace(0, 1, 11)
    np.testing.assert_allclose(chamber_age(gas_ratio_at_age(ages)), ages, atol=1e-15)
    assert chamber_age(1.2) == 0.0 and chamber_age(0.1) == 1.0
    with pytest.raises(ValueError, match="in \\[0, 1\\]"):
        gas_ratio_at_age(1.5)


def test_ageing_records_hold_one_age_per_segment():
    settings = RecordSettings(duration_s=1400.0, excitations=("dgen", "dgen"), random_state=2)
    records = ageing_records(settings)
    assert len(records) == 2
    ages = np.concatenate([r.attrs["ages"] for r in records])
    # the segments' ages are evenly spaced over [0, AGEING_MAX_AGE], each used once
    np.testing.assert_allclose(np.sort(ages), np.linspace(0.0, 0.85, 12))
    for r in records:
        assert "strength" in r.columns and r["t"].iloc[0] == 20.0
        seg = np.minimum((r["t"].to_numpy() // 200).astype(int), 5)  # the last runs to the end
        np.testing.assert_array_equal(r["strength"], np.asarray(r.attrs["ages"])[seg])
    again = ageing_records(settings)
    np.testing.assert_array_equal(again[1].to_numpy(), records[1].to_numpy())


def test_the_bank_keeps_its_ageing_model(ageing_bank, tmp_path):
    bank = ageing_bank
    assert bank.ageing_model.strength_input
    assert bank.settings["training"]["reference_ageing"] is True
    assert bank.at_age(0.0) is bank
    record = _record(600, held=0.6)
    old = bank.at_age(0.4)
    # at_age changes NNFM(0) alone, and age_parameters says exactly how
    r_young, r_old = bank.residuals(record), old.residuals(record)
    assert not np.array_equal(r_young[:, 0], r_old[:, 0])
    positions, values = bank.age_parameters(0.4)
    np.testing.assert_array_equal(old._evaluator.fc[positions], values)
    fc = bank._evaluator.fc.copy()
    fc[positions] = values
    np.testing.assert_array_equal(fc, old._evaluator.fc)
    bank.save(tmp_path / "bank")
    doc = json.loads((tmp_path / "bank" / "bank.json").read_text())
    assert doc["format_version"] == 4 and doc["ageing_model"]["array_prefix"] == "ageing/"
    loaded = ModelBank.load(tmp_path / "bank")
    np.testing.assert_array_equal(loaded.at_age(0.4).residuals(record), r_old)
    with pytest.raises(ValueError, match="age must be a real in \\[0, 1\\]"):
        bank.at_age(1.5)
    with pytest.raises(ValueError, match="strength_input=True"):
        ModelBank(bank.models, ageing_model=bank.models[0].model)


def test_a_bank_without_an_ageing_model_is_written_as_version_3(ageing_bank, tmp_path):
    plain = ModelBank(ageing_bank.models)
    plain.save(tmp_path / "plain")
    assert json.loads((tmp_path / "plain" / "bank.json").read_text())["format_version"] == 3
    with pytest.raises(ValueError, match="needs a bank with an ageing_model"):
        plain.at_age(0.2)
    # a damaged ageing model is a damaged bank
    ageing_bank.save(tmp_path / "bank")
    path = tmp_path / "bank" / "bank.json"
    doc = json.loads(path.read_text())
    doc["ageing_model"]["model"]["class"] = "Other"
    path.write_text(json.dumps(doc))
    with pytest.raises(BankFormatError, match="bank.json: invalid content"):
        ModelBank.load(tmp_path / "bank")


def test_the_estimate_follows_an_aged_plant_within_its_rules(ageing_bank):
    true_age = float(chamber_age(0.96))  # the estimate can reach it in 10 periods
    result = _run(ageing_bank, _record(12000, held=0.96))
    ages = result.chamber_age
    assert ages[:1000].max() == 0.0  # the first estimate comes after one period
    steps = np.diff(ages[::1000])
    assert np.all(steps >= 0) and np.all(steps <= D.AGE_MAX_STEP + 1e-12)  # grows, boundedly
    assert abs(ages[-1] - true_age) < 0.03
    assert "chamber_age" in result.to_pandas().columns
    assert result.to_dict()["chamber_age"] == ages[-1]
    assert result.age_aware_since == 0.0  # the age-aware model is NNFM(0) from the start
    # a young plant stays younger than the estimate's fastest growth (11 periods)
    assert _run(ageing_bank, _record(12000, held=1.0)).chamber_age[-1] < 11 * D.AGE_MAX_STEP


def test_residuals_beyond_their_thresholds_freeze_the_estimate(ageing_bank):
    fault = FaultProfile("f18", 1.0, onset_s=2500.0)
    record = _record(8000, held=0.9, faults=[fault]).iloc[20:]  # no start-up transient
    result = _run(ageing_bank, record.reset_index(drop=True))
    thresholds = Diagnoser(ageing_bank, scheme="single-stage").monitor().thresholds
    beyond = np.abs(result.residuals[:, 0]) > thresholds
    periods = [(b, bool(beyond[b - 1000 : b].any())) for b in range(1000, 8000, 1000)]
    frozen = [b for b, over in periods if over]
    assert frozen and frozen[0] == 3000  # the fault's first period, and every one after
    for b, over in periods:
        if over:
            assert result.chamber_age[b] == result.chamber_age[b - 1]
    assert result.chamber_age[2000] > 0.0  # before the fault the estimate moved


def test_monitor_equals_batch_with_a_gap_and_across_a_restart(ageing_bank, tmp_path):
    record = _record(4500, held=0.8).drop(index=[2100, 2101, 2102]).reset_index(drop=True)
    diagnoser = Diagnoser(ageing_bank, scheme="single-stage")
    fc_before = ageing_bank._evaluator.fc.copy()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batch = diagnoser.run(record)
    assert batch.chamber_age[-1] > 0.0
    rows = record.to_numpy()
    monitor = diagnoser.monitor()
    streamed = []
    for k, row in enumerate(rows):
        for decision in monitor.update_all(row):
            streamed.append(decision)
        if k == 2099:
            gap_end = len(streamed)
        np.testing.assert_array_equal(monitor._last_r[0], batch.residuals[len(streamed) - 1, 0])
    assert gap_end == 2100 and len(streamed) == len(batch.timepts)
    assert monitor.chamber_age == batch.chamber_age[-1]
    # the bank itself is not changed by the monitor's estimate
    np.testing.assert_array_equal(ageing_bank._evaluator.fc, fc_before)
    first, resumed = _stopped_and_resumed(diagnoser, rows, 3000, tmp_path / "state.npz")
    assert resumed.chamber_age == first.chamber_age
    for row in rows[3000:]:
        resumed.update_all(row)
    np.testing.assert_array_equal(resumed._last_r[0], batch.residuals[-1, 0])
    assert resumed.chamber_age == batch.chamber_age[-1]


def test_tracker_checks_its_settings(ageing_bank):
    with pytest.raises(ValueError, match="needs a bank with an ageing_model"):
        ChamberAgeTracker(ModelBank(ageing_bank.models), [0.02, 0.02])
    with pytest.raises(ValueError, match="positive finite thresholds"):
        ChamberAgeTracker(ageing_bank, [0.0, 0.02])
    with pytest.raises(ValueError, match="max_step"):
        ChamberAgeTracker(ageing_bank, [0.02, 0.02], max_step=0.0)
    tracker = ChamberAgeTracker(ageing_bank, [0.02, 0.02], max_step=0.02)
    np.testing.assert_allclose(tracker.candidates(0.3), [0.3, 0.31, 0.32])
    np.testing.assert_allclose(tracker.candidates(0.995), [0.995, 1.0])  # never beyond 1
    # the steps are rounded, so that their sum meets a handover age exactly
    steps = ChamberAgeTracker(ageing_bank, [0.02, 0.02], max_step=0.006)
    age = 0.0
    for _ in range(10):
        age = steps.candidates(age)[-1]
    assert age == 0.06


def test_a_plants_records_train_no_age_aware_model(tmp_path):
    _record(300).to_csv(tmp_path / "normal.csv", index=False)  # a plant's fault-free record
    bank = train_damadics_bank("none", replace(SMALL, age_handover=HANDOVER), data=tmp_path)
    assert bank.ageing_model is None and "reference_ageing" not in bank.settings["training"]


def test_the_handover_bank_keeps_the_young_nnfm0_until_the_handover(
    handover_bank, ageing_bank, tmp_path
):
    bank = handover_bank
    assert bank.age_handover == HANDOVER and bank.settings["training"]["age_handover"] == HANDOVER
    # the age-aware model is trained with NNFM(0)'s settings, seed and records as when it is
    # NNFM(0) from the start
    own, alone = bank.ageing_model.to_dict()["arrays"], ageing_bank.ageing_model.to_dict()["arrays"]
    assert own.keys() == alone.keys()
    assert all(np.array_equal(own[k], alone[k]) for k in own)
    assert not np.array_equal(bank._evaluator.fc, ageing_bank._evaluator.fc)
    assert bank.at_age(HANDOVER - 0.01) is bank and not bank.aged(HANDOVER - 0.01)
    record = _record(600, held=0.6)
    for age in (HANDOVER - 0.01, HANDOVER, 0.4):
        fc = bank._evaluator.fc.copy()
        positions, values = bank.age_parameters(age)
        fc[positions] = values
        np.testing.assert_array_equal(fc, bank.at_age(age)._evaluator.fc)
    np.testing.assert_array_equal(
        bank.at_age(0.4).residuals(record), ageing_bank.at_age(0.4).residuals(record)
    )
    rows = bank_summary(bank)
    assert list(rows["model"][:2]) == ["NNFM(0)", "NNFM(0)"] and rows["restarts"][1] == 1
    assert rows["strength"][1] == f"age-aware, from age {HANDOVER:g}"
    assert rows["train_mse"][1] == bank.settings["ageing_model"]["train_mse"]
    bank.save(tmp_path / "bank")
    doc = json.loads((tmp_path / "bank" / "bank.json").read_text())
    assert doc["format_version"] == 5 and doc["ageing_model"]["age_handover"] == HANDOVER
    loaded = ModelBank.load(tmp_path / "bank")
    assert loaded.age_handover == HANDOVER
    np.testing.assert_array_equal(loaded.residuals(record), bank.residuals(record))
    np.testing.assert_array_equal(loaded.at_age(0.4).residuals(record),
                                  bank.at_age(0.4).residuals(record))  # fmt: skip
    # the handover writes the age-aware model over NNFM(0): it must have its structure
    other = replace(SMALL, hidden_layer_sizes=(3, 2), age_handover=0.0)
    narrow = train_damadics_bank("none", replace(other, epochs=2), RECORDS, random_state=5)
    with pytest.raises(ValueError, match="NNFM\\(0\\)'s structure"):
        ModelBank(bank.models, ageing_model=narrow.ageing_model, age_handover=HANDOVER)
    with pytest.raises(ValueError, match="age_handover must be a real in \\[0, 1\\]"):
        ModelBank(bank.models, ageing_model=bank.ageing_model, age_handover=1.5)


def test_monitor_equals_batch_across_the_handover_and_restarts(handover_bank, tmp_path):
    bank = handover_bank
    record = _record(4800, held=0.8)
    diagnoser = Diagnoser(bank, scheme="single-stage")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batch = diagnoser.run(record)
    ages = batch.chamber_age
    handover = int(np.flatnonzero(ages >= HANDOVER)[0])
    assert handover % 1000 == 0 and handover < len(ages) - 1000
    assert batch.age_aware_since == record["t"].iloc[handover] == batch.to_dict()["age_aware_since"]
    young = np.array(bank.calibration["fdi"]["thresholds"]["thresholds"])
    aged = np.array(bank.calibration["fdi"]["aged_thresholds"]["thresholds"])
    assert not np.array_equal(young, aged)
    # before the handover NNFM(0)'s residuals are the young plant's model's, after it the
    # age-aware model's at the estimate
    np.testing.assert_array_equal(
        batch.residuals[:handover, 0], bank.residuals(record)[:handover, 0]
    )
    r_aged = bank.at_age(float(ages[handover])).residuals(record)[handover : handover + 1000, 0]
    np.testing.assert_array_equal(batch.residuals[handover : handover + 1000, 0], r_aged)
    # the thresholds change with NNFM(0): the decision is that of the aged thresholds
    alarm = np.any(np.abs(batch.residuals[:, 0]) > np.where(
        np.arange(len(ages))[:, None] < handover, young, aged), axis=1)  # fmt: skip
    np.testing.assert_array_equal(batch.alarm, alarm)
    rows = record.to_numpy()
    monitor = diagnoser.monitor()
    streamed = []
    for k, row in enumerate(rows):
        streamed.extend(monitor.update_all(row))
        np.testing.assert_array_equal(monitor._last_r[0], batch.residuals[k, 0])
        assert monitor.chamber_age == ages[min(k + 1, len(ages) - 1)] or k == len(rows) - 1
        np.testing.assert_array_equal(monitor.thresholds, young if k < handover - 1 else aged)
    assert [d.alarm for d in streamed] == list(batch.alarm)
    np.testing.assert_array_equal([d.confidence for d in streamed], batch.confidence)
    assert [d.detected for d in streamed] == list(batch.detected)
    for stop in (handover - 500, handover + 500):
        first, resumed = _stopped_and_resumed(diagnoser, rows, stop, tmp_path / "state.npz")
        np.testing.assert_array_equal(resumed.thresholds, first.thresholds)
        for row in rows[stop:]:
            resumed.update_all(row)
        np.testing.assert_array_equal(resumed._last_r[0], batch.residuals[-1, 0])
        assert resumed.chamber_age == ages[-1]
        np.testing.assert_array_equal(resumed.thresholds, aged)


def test_a_handover_bank_needs_the_thresholds_of_its_age_aware_model(handover_bank):
    bank = ModelBank(handover_bank.models, ageing_model=handover_bank.ageing_model,
                     age_handover=HANDOVER, residual_mode=handover_bank.residual_mode)  # fmt: skip
    write_calibration(bank, ThresholdDetector().fit(bank.residuals(_calibration_record())[:, 0, :]))
    with pytest.raises(NotCalibratedError, match="run nnfdi calibrate again"):
        Diagnoser(bank, scheme="single-stage").run(_record(300))


def test_an_initial_chamber_age_starts_the_estimate_there(handover_bank, ageing_bank):
    bank = handover_bank
    record = _record(2500, held=float(gas_ratio_at_age(0.3)))
    diagnoser = Diagnoser(bank, scheme="single-stage", initial_chamber_age=0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batch = diagnoser.run(record)
    assert np.all(batch.chamber_age[:1000] == 0.3) and batch.chamber_age[-1] >= 0.3
    # past the handover from the first sample: the age-aware model and its thresholds decide
    assert batch.age_aware_since == record["t"].iloc[0]
    np.testing.assert_array_equal(
        batch.residuals[:1000, 0], bank.at_age(0.3).residuals(record)[:1000, 0]
    )
    monitor = diagnoser.monitor()
    aged = np.array(bank.calibration["fdi"]["aged_thresholds"]["thresholds"])
    np.testing.assert_array_equal(monitor.thresholds, aged)
    for k, row in enumerate(record.to_numpy()):
        monitor.update_all(row)
        np.testing.assert_array_equal(monitor._last_r[0], batch.residuals[k, 0])
    assert monitor.chamber_age == batch.chamber_age[-1]
    # the same for a bank whose age-aware model is NNFM(0) from the start
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alone = Diagnoser(ageing_bank, scheme="single-stage", initial_chamber_age=0.3).run(record)
    np.testing.assert_array_equal(
        alone.residuals[:1000, 0], ageing_bank.at_age(0.3).residuals(record)[:1000, 0]
    )
    for bad, words in ((1.5, "in \\[0, 1\\]"), (-0.1, ">= 0")):
        with pytest.raises(ValueError, match=words):
            Diagnoser(bank, initial_chamber_age=bad).run(record)
    with pytest.raises(ValueError, match="needs a bank with an age-aware NNFM\\(0\\)"):
        Diagnoser(ModelBank(bank.models), initial_chamber_age=0.2).run(record)


def test_monitor_stream_says_when_the_age_aware_model_takes_over(handover_bank):
    from nnfdi.workflows import MonitorSummary, monitor_stream

    record = _record(3500, held=0.8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batch = Diagnoser(handover_bank, scheme="single-stage").run(record)
    handover = int(np.flatnonzero(batch.chamber_age >= HANDOVER)[0])
    text = record.to_csv(index=False, lineterminator="\n").splitlines(keepends=True)
    summary = MonitorSummary()
    lines = list(monitor_stream(handover_bank, text, scheme="single-stage", start_s=None,
                                summary=summary))  # fmt: skip
    said = [line for line in lines if "age-aware NNFM(0) decides" in line]
    assert said == [
        f"t={record['t'].iloc[handover - 1]:g} s: the age-aware NNFM(0) decides from the next "
        f"sample on, at an estimated chamber age of {batch.chamber_age[handover]:.3g}, with its "
        "thresholds"
    ]
    assert summary.chamber_age == batch.chamber_age[-1]
    assert f"estimated chamber age {summary.chamber_age:.3g}" in summary.describe()
