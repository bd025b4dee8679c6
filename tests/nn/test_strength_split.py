"""A strength-aware model split in two pieces where one side of the strengths is far louder."""

import numpy as np
import pandas as pd
import pytest

from nnfdi.nn import BankModel, ModelBank, NARXModel, _narx
from nnfdi.nn._narx import _quiet_side_gain, _strength_break
from nnfdi.workflows import bank_summary

from ._data import TOY, toy_record

STRENGTHS = tuple(round(0.1 * k, 1) for k in range(1, 11))
#: The position noise above a strength of 0.5 (a stick-slip-like range); 0.0005 below.
LOUD, QUIET = 0.05, 0.0005


def _graded(seed, loud_from=0.5, n=300):
    """One toy record per strength, its X and F noisier above ``loud_from``."""
    rng = np.random.default_rng(seed)
    out = []
    for k, s in enumerate(STRENGTHS):
        rec = toy_record(n, seed=seed * 100 + k, fault=s)
        sd = LOUD if s > loud_from else QUIET
        if s <= 0.5:
            # a constant input, which the networks of the lower piece then leave out
            rec["T1"] = 0.4
        rec["X"] += sd * rng.standard_normal(n)
        rec["F"] += sd * rng.standard_normal(n)
        rec["strength"] = s
        out.append(rec)
    return out


def _model(**params):
    return NARXModel(**{**TOY, "hidden_layer_sizes": (6,), "strength_input": True,
                        "epochs": 80, "random_state": 4, **params})  # fmt: skip


@pytest.fixture(scope="module")
def split():
    return _model().fit(_graded(1), _graded(2))


def _mse(model, records):
    y = np.concatenate([r[["X", "F"]].to_numpy() for r in records])
    est = np.concatenate([model.predict(r) for r in records])
    return float(np.nanmean((y - est) ** 2))


def test_a_loud_range_of_strengths_splits_the_model_at_its_edge(split):
    assert split.strength_breaks_ == (0.5,)
    assert len(split.pieces_) == 2
    low, high = (p.structure_[0][0] for p in split.pieces_)
    assert low < high  # the two pieces' networks read different columns
    mse = split.strength_mse_
    assert mse.shape == (10,) and np.nanmean(mse[5:]) > 10 * np.nanmean(mse[:5])
    # each strength is estimated by its own piece
    rec = toy_record(200, seed=77, fault=0.3)
    for s, k in ((0.1, 0), (0.5, 0), (0.51, 1), (1.0, 1)):
        np.testing.assert_array_equal(
            split.at_strength(s).predict(rec), split.pieces_[k].at_strength(s).predict(rec)
        )
    # the quiet strengths are fitted far better than by one model over the whole range
    whole = _model(strength_split=None).fit(_graded(1), _graded(2))
    assert whole.strength_breaks_ == () and whole.pieces_ == [] and whole.strength_mse_ is None
    quiet = [r for r in _graded(3) if r["strength"].iloc[0] <= 0.5]
    assert _mse(split, quiet) < 0.5 * _mse(whole, quiet)


def test_the_same_loudness_everywhere_keeps_one_piece():
    model = _model().fit(_graded(1, loud_from=1.0), _graded(2, loud_from=1.0))
    assert model.strength_breaks_ == () and model.pieces_ == []
    assert np.isfinite(model.strength_mse_).all()


def test_too_few_rows_a_tenth_keep_one_piece():
    model = _model().fit(_graded(1, n=90), _graded(2, n=90))
    assert model.strength_breaks_ == () and np.isnan(model.strength_mse_).all()


def test_a_split_that_does_not_pay_on_its_quiet_side_is_undone(monkeypatch):
    # the toy's split more than halves its quiet side's error (the test above); asked for more,
    # the model goes back to its one piece: the fit of a model that never splits, bit for bit
    monkeypatch.setattr(_narx, "_MIN_SPLIT_GAIN", 1e9)
    undone = _model().fit(_graded(1), _graded(2))
    whole = _model(strength_split=None).fit(_graded(1), _graded(2))
    assert undone.strength_breaks_ == () and undone.pieces_ == []
    assert np.nanmean(undone.strength_mse_[5:]) > 10 * np.nanmean(undone.strength_mse_[:5])
    rec = toy_record(200, seed=79, fault=0.3)
    for s in (0.2, 0.8):
        np.testing.assert_array_equal(
            undone.at_strength(s).predict(rec), whole.at_strength(s).predict(rec)
        )
    assert undone.n_epochs_ == whole.n_epochs_
    again = NARXModel.from_dict(undone.to_dict())
    assert again.strength_breaks_ == ()


def test_the_gain_of_a_split_is_taken_on_its_quieter_side():
    loud, quiet = [100.0] * 5, [1.0] * 5
    # the quiet side on the right (a valve that no longer moves) or on the left
    assert _quiet_side_gain(loud + quiet, [50.0] * 5 + [0.8] * 5, 0.5) == pytest.approx(1.25)
    assert _quiet_side_gain(quiet + loud, [0.25] * 5 + [100.0] * 5, 0.5) == pytest.approx(4.0)
    # the geometric mean, over the tenths with an MSE before and after
    before = [2.0, 8.0, np.nan, 1.0, 1000.0, 1000.0, 1000.0]
    after = [1.0, 1.0, 5.0, np.nan, 1000.0, 1000.0, 1000.0]
    assert _quiet_side_gain(before + [1000.0] * 3, after + [1.0] * 3, 0.4) == pytest.approx(4.0)
    assert _quiet_side_gain(quiet + loud, [np.nan] * 5 + loud, 0.5) == 0.0


def test_a_split_model_routes_varying_strengths_and_round_trips(split):
    rec = toy_record(300, seed=78, fault=0.5)
    rec["strength"] = np.where(np.arange(300) < 150, 0.3, 0.8)
    est = split.predict(rec)
    low = split.at_strength(0.3).predict(rec)
    high = split.at_strength(0.8).predict(rec)
    np.testing.assert_allclose(est[5:150], low[5:150], rtol=0, atol=1e-12)
    np.testing.assert_allclose(est[150:], high[150:], rtol=0, atol=1e-12)
    again = NARXModel.from_dict(split.to_dict())
    assert again.strength_breaks_ == (0.5,) and len(again.pieces_) == 2
    np.testing.assert_array_equal(again.predict(rec), est)
    np.testing.assert_array_equal(again.strength_mse_, split.strength_mse_)
    assert again.n_weights_ == split.n_weights_ == sum(p.n_weights_ for p in split.pieces_)


def test_a_bank_evaluates_each_grid_strength_with_its_piece(split, tmp_path):
    free = NARXModel(**{**TOY, "hidden_layer_sizes": (6,), "epochs": 40}).fit(
        [toy_record(300, seed=5)]
    )
    grid = [0.2, 0.5, 0.7, 1.0]
    bank = ModelBank([BankModel(0, free), BankModel(4, split)], strength_grid=grid)
    rec = toy_record(200, seed=79, fault=0.7)
    est = bank.grid_estimates(rec)
    for g, s in enumerate(grid):
        np.testing.assert_allclose(
            est[:, 1, g, :], split.at_strength(s).predict(rec), rtol=0, atol=1e-12
        )
    # one stream sample by sample gives the same residuals
    st = bank.streamer()
    U, Y = rec[["CV", "P1", "P2", "T1"]].to_numpy(), rec[["X", "F"]].to_numpy()
    streamed = np.array([st.update(u, v) for u, v in zip(U, Y, strict=True)])
    np.testing.assert_allclose(streamed, bank.grid_residuals(rec), rtol=0, atol=1e-12,
                               equal_nan=True)  # fmt: skip
    # every piece at every grid strength, so that the kernel's leaders all have as many
    # followers; the bank reads each strength's own piece
    assert len(bank._virtual) == 1 + 2 * len(grid)
    bank.save(tmp_path / "bank")
    again = ModelBank.load(tmp_path / "bank")
    np.testing.assert_array_equal(again.grid_estimates(rec), est)
    assert list(bank_summary(again)["strength_breaks"]) == ["", "0.5"]


def test_the_break_is_the_change_point_of_the_log_mse_three_tenths_a_side():
    assert _strength_break(np.array([1.0] * 5 + [20.0] * 5), 10.0) == 0.5
    # NNFM(4) of a noise-free bank, in sensor sigmas squared: the tenth up to 0.5 is twice as
    # loud as the four below it but 140 times quieter than the next; the ratio of arithmetic
    # means would be largest at 0.4 (98 against 96) and give 0.5 to the stick-slip piece
    f4 = [198.2, 138.2, 112.5, 138.6, 314.5, 43560.6, 19215.9, 11176.3, 7698.0, 4430.1]
    assert _strength_break(np.array(f4), 10.0) == 0.5
    # a loud last fifth: the break stays three tenths from the end, where the geometric means
    # differ 5.8 times
    assert _strength_break(np.array([1.0] * 8 + [14.0] * 2), 10.0) is None
    assert _strength_break(np.array([1.0] * 8 + [14.0] * 2), 5.0) == 0.7
    # the quiet side may be either; a tenth without rows does not count
    mse = np.array([30.0, np.nan, 30.0, 30.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    assert _strength_break(mse, 10.0) == 0.4
    assert _strength_break(np.ones(10), 10.0) is None


def test_a_damaged_split_model_file_is_refused(split):
    data = split.to_dict()
    meta = dict(data["meta"])
    meta["pieces"] = meta["pieces"][:1]
    with pytest.raises(ValueError, match="has 2 pieces"):
        NARXModel.from_dict({"meta": meta, "arrays": data["arrays"]})
    meta = dict(data["meta"], strength_breaks=[1.2])
    with pytest.raises(ValueError, match="strength_breaks must increase"):
        NARXModel.from_dict({"meta": meta, "arrays": data["arrays"]})
    with pytest.raises(ValueError, match="strength_split"):
        _model(strength_split=0.5).fit(_graded(1))


def test_pieces_need_a_strength_column():
    rec = pd.concat(_graded(1)[:2], ignore_index=True).drop(columns="strength")
    with pytest.raises(ValueError, match="strength"):
        _model().fit([rec])
