"""Age-aware faulty models: each strength-aware NNFM(i) has a twin that also takes the chamber
age, which takes over with the age-aware NNFM(0); while a fault is present, the age estimate
goes on from them (docs/reliability.md). Small banks on short records: the mechanics (the
records, the model, the bank's parameters at an age, the estimate's rule, batch against
stream across the handover and restarts), not the accuracy, which the reproduction measures.
"""

import json
import warnings
from dataclasses import replace

import numpy as np
import pytest

from nnfdi import defaults as D
from nnfdi.damadics import FaultProfile, simulate
from nnfdi.damadics.records import RecordSettings, graded_fault_records, record_frame
from nnfdi.fdi import Diagnoser, ThresholdDetector, write_calibration
from nnfdi.fdi._ageing import ChamberAgeTracker
from nnfdi.fdi._calibration import _aged_thresholds
from nnfdi.nn import ModelBank, NARXModel
from nnfdi.nn._bank_training import AGEING, BankPlan, fault_ageing_key
from nnfdi.nn._regressors import record_arrays
from nnfdi.workflows import ModelSettings, bank_summary, train_damadics_bank

from .test_ageing import _stopped_and_resumed

SMALL = ModelSettings(
    hidden_layer_sizes=(4, 3),
    pressure_taps=2,
    n_restarts=1,
    combine_restarts="best",
    reference_restarts=1,
    reference_pressure_taps=2,
    epochs=40,
    reference_ageing=True,
    age_handover=2 * D.AGE_MAX_STEP,
)
RECORDS = RecordSettings(
    duration_s=1500.0,
    excitations=("dgen",),
    noise=True,
    random_state=5,
    reference_records=1,
    ageing_records=1,
)
HANDOVER = SMALL.age_handover


@pytest.fixture(scope="module")
def bank():
    """f3 and f13 with their age-aware twins, calibrated (the aged thresholds too)."""
    bank = train_damadics_bank("f3,f13", SMALL, RECORDS, random_state=5)
    calibration = record_frame(simulate(1500, seed=7), outputs=("X", "F")).iloc[20:]
    detector = ThresholdDetector().fit(bank.residuals(calibration)[:, 0, :])
    write_calibration(bank, detector)
    aged = _aged_thresholds(bank, [calibration], detector, 1.0, None, True, 0.0)
    bank.calibration["fdi"]["aged_thresholds"] = aged.to_dict()
    return bank


def _faulty_record(duration_s=6000, onset_s=2500.0):
    df = simulate(duration_s, [FaultProfile("f3", 0.6, onset_s=onset_s)], seed=8)
    return record_frame(df, outputs=("X", "F"))


def test_aged_records_hold_one_age_per_segment_with_the_young_inputs():
    settings = RecordSettings(duration_s=1200.0, random_state=2)
    young = graded_fault_records(3, settings)
    aged = graded_fault_records(3, settings, aged=True)
    ages = [r["chamber_age"].iloc[0] for r in aged]
    np.testing.assert_allclose(sorted(ages), np.linspace(0.0, D.AGEING_MAX_AGE, len(aged)))
    assert ages != sorted(ages)  # dealt in a seeded order
    for y, a, age in zip(young, aged, ages, strict=True):
        assert (a["chamber_age"] == age).all() and a.attrs["chamber_age"] == age
        np.testing.assert_array_equal(
            y[["CV", "P1", "P2", "T1", "strength"]].to_numpy(),
            a[["CV", "P1", "P2", "T1", "strength"]].to_numpy(),
        )
        assert age == 0.0 or not np.array_equal(y["X"].to_numpy(), a["X"].to_numpy())
    again = graded_fault_records(3, settings, aged=True)
    np.testing.assert_array_equal(again[4].to_numpy(), aged[4].to_numpy())


def test_an_age_aware_model_folds_its_age_exactly():
    records = []
    for k, (age, strength) in enumerate(((0.0, 0.2), (0.3, 0.6), (0.6, 1.0))):
        df = simulate(300, seed=k).iloc[20:].reset_index(drop=True)
        df["strength"], df["chamber_age"] = strength, age
        records.append(df)
    model = NARXModel(
        hidden_layer_sizes=(3,), strength_input=True, age_input=True, epochs=5, pressure_taps=0
    ).fit(records)
    at_age = model.at_age(0.3)
    assert at_age.strength_input and not at_age.age_input
    assert [s[0] for s in at_age.structure_] == [s[0] - 1 for s in model.structure_]
    np.testing.assert_array_equal(
        model.predict(records[1]), at_age.at_strength(0.6).predict(records[1])
    )
    saved = model.to_dict()
    loaded = NARXModel.from_dict(
        {"meta": json.loads(json.dumps(saved["meta"])), "arrays": saved["arrays"]}
    )
    np.testing.assert_array_equal(loaded.predict(records[1]), model.predict(records[1]))
    assert not np.array_equal(
        model.at_age(0.0).at_strength(0.6).predict(records[1]),
        at_age.at_strength(0.6).predict(records[1]),
        equal_nan=True,
    )
    with pytest.raises(ValueError, match="needs its age first"):
        model.at_strength(0.5)
    with pytest.raises(ValueError, match="one chamber age"):
        model.predict(records[0].assign(chamber_age=np.linspace(0, 0.5, len(records[0]))))
    with pytest.raises(ValueError, match="needs an age-aware model"):
        at_age.at_age(0.1)
    with pytest.raises(ValueError, match="age_input=True needs strength_input=True"):
        NARXModel(age_input=True).fit(records)
    with pytest.raises(ValueError, match="'chamber_age'"):
        NARXModel(
            hidden_layer_sizes=(3,), strength_input=True, age_input=True, epochs=2, pressure_taps=0
        ).fit([r.drop(columns="chamber_age") for r in records])


def test_the_bank_takes_its_faulty_models_to_the_age(bank, tmp_path):
    assert sorted(bank.fault_ageing_models) == [3, 13]
    assert bank.settings["training"]["fault_ageing"] is True
    for f, twin in bank.fault_ageing_models.items():
        young = bank.models[bank.index_of(f)].model
        assert twin.age_input and not young.age_input
        assert {k: v for k, v in twin.get_params().items() if k != "age_input"} == {
            k: v for k, v in young.get_params().items() if k != "age_input"
        }
        # the same inputs as the young model's records: the same pressure predictors
        np.testing.assert_array_equal(twin.pressure_predictor_, young.pressure_predictor_)
    rows = bank_summary(bank)
    assert list(rows["strength"]).count(f"0.1-1, age-aware from age {HANDOVER:g}") == 2
    record = _faulty_record(900)
    assert bank.at_age(HANDOVER / 2) is bank
    for age in (HANDOVER / 2, HANDOVER, 0.4):
        fc = bank._evaluator.fc.copy()
        positions, values = bank.age_parameters(age)
        fc[positions] = values
        # the parameters at an age on the line between ages 0 and 1: those of at_age, which
        # folds the age in, up to rounding
        np.testing.assert_allclose(fc, bank.at_age(age)._evaluator.fc, rtol=1e-12, atol=1e-14)
        if age < HANDOVER:
            np.testing.assert_array_equal(fc, bank._evaluator.fc)
    old = bank.at_age(0.4)
    i3 = bank.index_of(3)
    expected = bank.fault_ageing_models[3].at_age(0.4).at_strength(float(bank.strength_grid[2]))
    # in the bank's kernel, beside the other models: the same up to rounding
    np.testing.assert_allclose(
        old.grid_residuals(record)[:, i3, 2],
        record[["X", "F"]].to_numpy() - expected.predict(record),
        rtol=1e-12,
        atol=1e-14,
    )
    assert not np.array_equal(
        old.grid_residuals(record)[:, i3], bank.grid_residuals(record)[:, i3], equal_nan=True
    )
    bank.save(tmp_path / "bank")
    assert json.loads((tmp_path / "bank" / "bank.json").read_text())["format_version"] == 6
    loaded = ModelBank.load(tmp_path / "bank")
    assert sorted(loaded.fault_ageing_models) == [3, 13]
    np.testing.assert_array_equal(
        loaded.at_age(0.4).grid_residuals(record), old.grid_residuals(record)
    )


def test_the_bank_checks_its_age_aware_faulty_models(bank):
    twin = bank.fault_ageing_models[3]
    with pytest.raises(ValueError, match="need an ageing_model"):
        ModelBank(bank.models, strength_grid=bank.strength_grid, fault_ageing_models={3: twin})
    base = {
        "strength_grid": bank.strength_grid,
        "ageing_model": bank.ageing_model,
        "age_handover": HANDOVER,
    }
    with pytest.raises(ValueError, match="f7 is not a strength-aware faulty model"):
        ModelBank(bank.models, fault_ageing_models={7: twin}, **base)
    with pytest.raises(ValueError, match="age_input=True"):
        ModelBank(bank.models, fault_ageing_models={3: twin.at_age(0.1)}, **base)
    other = train_damadics_bank(
        "f3", replace(SMALL, hidden_layer_sizes=(3, 2), epochs=2), RECORDS, random_state=5
    )
    with pytest.raises(ValueError, match="structure of the bank's model"):
        ModelBank(bank.models, fault_ageing_models={3: other.fault_ageing_models[3]}, **base)
    # a twin in two pieces where its faulty model is one (NARXModel(strength_split=...))
    split = NARXModel(**twin.get_params())._set_pieces([twin, twin], (0.5,))
    with pytest.raises(ValueError, match=r"changes piece at the strengths \[0.5\]"):
        ModelBank(bank.models, fault_ageing_models={3: split}, **base)


def test_a_split_model_and_its_split_twin_go_to_the_age_piece_by_piece(bank):
    # f3 and its twin split at 0.5, each piece a copy of the model (the pieces' own fits do not
    # matter here, only how the bank lays them out and takes them to an age)
    young, twin = bank.models[bank.index_of(3)].model, bank.fault_ageing_models[3]
    split_young = NARXModel(**young.get_params())._set_pieces([young, young], (0.5,))
    split_twin = NARXModel(**twin.get_params())._set_pieces([twin, twin], (0.5,))
    models = [replace(m, model=split_young) if m.fault_number == 3 else m for m in bank.models]
    split = ModelBank(models, strength_grid=bank.strength_grid, ageing_model=bank.ageing_model,
                      age_handover=HANDOVER, calibration=bank.calibration,
                      fault_ageing_models={**bank.fault_ageing_models, 3: split_twin})  # fmt: skip
    record = _faulty_record(900)
    for age in (HANDOVER / 2, 0.4):
        fc = split._evaluator.fc.copy()
        positions, values = split.age_parameters(age)
        fc[positions] = values
        np.testing.assert_allclose(fc, split.at_age(age)._evaluator.fc, rtol=1e-12, atol=1e-14)
    # with pieces that are copies, the bank computes what the unsplit bank does
    np.testing.assert_allclose(split.at_age(0.4).grid_residuals(record),
                               bank.at_age(0.4).grid_residuals(record), rtol=1e-12, atol=1e-14,
                               equal_nan=True)  # fmt: skip


def test_a_twin_split_elsewhere_than_its_faulty_model_is_left_out(bank):
    twin = bank.fault_ageing_models[3]
    split = NARXModel(**twin.get_params())._set_pieces([twin, twin], (0.5,))
    young = {m.fault_number: m.model for m in bank.models}
    results = [
        (0, young[0].to_dict(), {}),
        (AGEING, bank.ageing_model.to_dict(), {}),
        (3, young[3].to_dict(), {}),
        (13, young[13].to_dict(), {}),
        (fault_ageing_key(3), split.to_dict(), {}),
        (fault_ageing_key(13), bank.fault_ageing_models[13].to_dict(), {}),
    ]
    plan = BankPlan(records_for=None, fault_numbers=[0, 3, 13], strengths=[None] * 3,
                    models=[(r[0], {}, ()) for r in results], settings={},
                    residual_mode="series-parallel", strength_grid=bank.strength_grid,
                    ageing_records=None, age_handover=HANDOVER)  # fmt: skip
    again = plan.assemble(results)
    assert sorted(again.fault_ageing_models) == [13]
    assert again.settings["fault_ageing_left_out"] == {"3": {"model": [], "twin": [0.5]}}


def test_a_faulty_period_moves_the_estimate_to_the_best_faulty_fit(bank):
    record = _faulty_record(3500, onset_s=200.0)
    U, Y = record_arrays(record, bank.outputs)
    thresholds = np.array(bank.calibration["fdi"]["aged_thresholds"]["thresholds"])
    tracker = ChamberAgeTracker(bank, thresholds)
    lo, hi = 1000, 2000
    grid = bank.grid_residuals(record)
    r0 = grid[lo:hi, 0, 0]
    assert np.any(np.abs(r0) > tracker.young_scale)  # a faulty period
    fits = tracker.period_fits(grid[lo:hi], r0)
    np.testing.assert_allclose(
        fits, np.mean(np.sum((grid[lo:hi] / thresholds) ** 2, axis=-1), axis=0), rtol=1e-12
    )
    age = 0.1
    window = slice(lo - tracker.history, hi)
    ages = tracker.candidates(age)

    def twin_costs(fault):
        twin = bank.fault_ageing_models[fault]
        out = []
        for a in ages:
            costs = []
            for g in bank.strength_grid:
                r = (Y - twin.at_age(float(a)).at_strength(float(g)).predict(record))[lo:hi]
                costs.append(np.mean(np.sum((r / thresholds) ** 2, axis=1)))
            out.append(min(costs))
        return np.array(out)

    costs = {f: twin_costs(f) for f in (3, 13)}
    best = np.minimum(costs[3], costs[13])
    assert len(set(np.round(best, 12))) == len(best)  # the candidates differ
    chosen = tracker.next_age(age, U[window], Y[window], r0, fits)
    assert chosen == ages[int(np.argmin(best))]
    # only the best fitting fault's twin scores the candidates
    tracker.n_scored = 1
    first = min((3, 13), key=lambda f: fits[bank.index_of(f)].min())
    chosen = tracker.next_age(age, U[window], Y[window], r0, lambda: fits)
    assert chosen == ages[int(np.argmin(costs[first]))]
    # without the fits, or without age-aware faulty models, a faulty period leaves the estimate
    assert tracker.next_age(age, U[window], Y[window], r0) == age
    plain = ModelBank(
        bank.models,
        strength_grid=bank.strength_grid,
        ageing_model=bank.ageing_model,
        age_handover=HANDOVER,
    )
    frozen = ChamberAgeTracker(plain, tracker.scale)
    assert frozen.next_age(age, U[window], Y[window], r0, fits) == age


def test_monitor_equals_batch_with_a_fault_across_the_handover_and_restarts(bank, tmp_path):
    record = _faulty_record()
    diagnoser = Diagnoser(bank, scheme="single-stage")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batch = diagnoser.run(record)
    ages = batch.chamber_age
    handover = int(np.flatnonzero(ages >= HANDOVER)[0])
    assert handover < 2500 and ages[-1] > ages[handover]  # the estimate goes on in the fault
    # every model's residuals are those of the bank at the estimate from the handover on
    aged = {float(a): bank.at_age(float(a)).grid_residuals(record) for a in np.unique(ages)}
    tracker = ChamberAgeTracker(
        bank, np.array(bank.calibration["fdi"]["aged_thresholds"]["thresholds"])
    )
    U, Y = record_arrays(record, bank.outputs)
    rows = record.to_numpy()
    monitor = diagnoser.monitor()
    streamed = []
    for k, row in enumerate(rows):
        streamed.extend(monitor.update_all(row))
        if k > bank.max_lag:
            np.testing.assert_allclose(
                monitor._last_r, aged[float(ages[k])][k], rtol=1e-9, atol=1e-13
            )
        if k >= handover and k % 700 == 0:
            # bit for bit those of the batch decision
            own = tracker.bank_residuals_at(float(ages[k]), U, Y, k, k + 1)[0]
            np.testing.assert_array_equal(monitor._last_r, own)
    assert [d.most_probable for d in streamed] == list(batch.most_probable)
    np.testing.assert_array_equal([d.confidence for d in streamed], batch.confidence)
    assert [d.detected for d in streamed] == list(batch.detected)
    for stop in (handover - 500, handover + 1500):
        _, resumed = _stopped_and_resumed(diagnoser, rows, stop, tmp_path / "state.npz")
        for row in rows[stop:]:
            resumed.update_all(row)
        np.testing.assert_array_equal(resumed._last_r, monitor._last_r)
        assert resumed.chamber_age == monitor.chamber_age
