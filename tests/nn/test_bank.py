import functools
import json

import numpy as np
import pytest

from nnfdi.nn import (
    INPUT_COLUMNS,
    OUTPUT_COLUMNS,
    BankFormatError,
    BankModel,
    ModelBank,
    split_records,
)

from ._data import toy_bank, toy_model, toy_record, toy_records_for

FAULTS = [0, 1, 3]
LM = {"epochs": 15}


@pytest.fixture(scope="module")
def bank():
    return toy_bank(toy_records_for, FAULTS, strengths={1: 0.75, 3: 1.0}, lm_params=LM)


def _stream(streamer, rec):
    U, Y = rec[list(INPUT_COLUMNS)].to_numpy(), rec[list(OUTPUT_COLUMNS)].to_numpy()
    return np.array([streamer.update(u, y) for u, y in zip(U, Y, strict=True)])


def test_bank_description(bank):
    assert len(bank) == 3
    assert bank.fault_numbers == [0, 1, 3]
    assert bank.fault_labels == ["fault-free", "f1", "f3"]
    assert bank.max_lag == 1
    assert [m.strength for m in bank.models] == [None, 0.75, 1.0]
    assert bank.models[1].data_settings["n_records"] == 2
    assert bank.settings["training"]["hidden_layer_sizes"] == [6, 3]


def test_residuals_are_measured_minus_estimates(bank):
    rec = toy_record(200, seed=77, fault=1)
    est = bank.estimates(rec)
    res = bank.residuals(rec)
    assert est.shape == res.shape == (200, 3, 2)
    assert np.isnan(res[0]).all() and not np.isnan(res[1:]).any()
    Y = rec[list(OUTPUT_COLUMNS)].to_numpy()
    np.testing.assert_array_equal(res, Y[:, None, :] - est)
    for i, bm in enumerate(bank.models):
        np.testing.assert_allclose(est[:, i], bm.model.predict(rec), atol=1e-15, equal_nan=True)
    # the model of the fault present fits best
    mse = np.nanmean(res**2, axis=(0, 2))
    assert np.argmin(mse) == 1


@pytest.mark.parametrize("mode", ["series-parallel", "parallel"])
def test_streaming_equals_batch_single_stream(bank, mode):
    rec = toy_record(150, seed=78, fault=3)
    batch = bank.residuals(rec, mode=mode)
    streamed = _stream(bank.streamer(mode), rec)
    assert streamed.shape == batch.shape
    np.testing.assert_array_equal(np.isnan(streamed), np.isnan(batch))
    np.testing.assert_allclose(streamed, batch, rtol=0, atol=1e-12, equal_nan=True)


def test_mode_none_uses_bank_residual_mode(bank):
    rec = toy_record(80, seed=79)
    par = ModelBank(bank.models, residual_mode="parallel")
    np.testing.assert_array_equal(par.residuals(rec), bank.residuals(rec, mode="parallel"))
    np.testing.assert_array_equal(bank.residuals(rec), bank.residuals(rec, "series-parallel"))
    assert not np.allclose(par.residuals(rec)[1:], bank.residuals(rec)[1:])


@pytest.mark.parametrize("mode", ["series-parallel", "parallel"])
def test_streaming_equals_batch_many_streams(bank, mode):
    recs = [toy_record(120, seed=80 + i, fault=f) for i, f in enumerate([0, 1, 3, 1])]
    batch = np.stack([bank.residuals(r, mode=mode) for r in recs], axis=1)  # (T, S, M, 2)
    st = bank.streamer(mode)
    U = np.stack([r[list(INPUT_COLUMNS)].to_numpy() for r in recs], axis=1)
    Y = np.stack([r[list(OUTPUT_COLUMNS)].to_numpy() for r in recs], axis=1)
    streamed = np.array([st.update(u, y) for u, y in zip(U, Y, strict=True)])
    assert streamed.shape == (120, 4, 3, 2)
    np.testing.assert_allclose(streamed, batch, rtol=0, atol=1e-12, equal_nan=True)
    with pytest.raises(ValueError, match="streams"):
        st.update(U[0, :2], Y[0, :2])
    st.reset()
    assert st.update(U[0, :2], Y[0, :2]).shape == (2, 3, 2)


def test_parallel_start_and_resync(bank):
    rec = toy_record(150, seed=90, fault=1)
    batch = bank.residuals(rec, mode="parallel", start=60)
    assert np.isnan(batch[:60]).all() and not np.isnan(batch[60:]).any()
    st = bank.streamer("parallel")
    U, Y = rec[list(INPUT_COLUMNS)].to_numpy(), rec[list(OUTPUT_COLUMNS)].to_numpy()
    out = []
    for t in range(150):
        if t == 60:
            st.resync()
        out.append(st.update(U[t], Y[t]))
    np.testing.assert_allclose(np.array(out)[60:], batch[60:], rtol=0, atol=1e-12)


def test_mixed_structures_stream_equals_batch():
    recs = toy_records_for(0)
    train, val, _ = split_records(recs)
    m1 = toy_model((4, 2), epochs=5, random_state=1).fit(train, val)
    m2 = toy_model((3,), separate_outputs=True, epochs=5, random_state=2).fit(train, val)
    m3 = toy_model((4, 2), epochs=5, random_state=3).fit(train, val)
    b = ModelBank([BankModel(0, m1), BankModel(2, m2), BankModel(5, m3)])
    rec = toy_record(100, seed=5)
    for mode in ("series-parallel", "parallel"):
        batch = b.residuals(rec, mode)
        np.testing.assert_allclose(
            b.estimates(rec, mode)[:, 1], m2.predict(rec, mode), atol=1e-15, equal_nan=True
        )
        np.testing.assert_allclose(
            _stream(b.streamer(mode), rec), batch, rtol=0, atol=1e-12, equal_nan=True
        )


def test_bank_rejects_duplicates_and_mixed_lags(bank):
    with pytest.raises(ValueError, match="distinct"):
        ModelBank([bank.models[0], bank.models[0]])
    other = toy_model((2,), output_lags=(1, 2), epochs=2).fit(toy_record(50))
    with pytest.raises(ValueError, match="lags"):
        ModelBank([bank.models[0], BankModel(4, other)])


CALIBRATION = {
    "thresholds": np.array([7.0e-5, 1.1e-4]),
    "kappa": 10,
    "signatures": {"f1": [1, 0, 0, 1], "f3": np.array([[True, False], [False, True]])},
    "groups": [["f1", "f3"], ["fault-free"]],
    "labels": np.array(["f1", "f3"]),
    "missing": None,
    "sigma_inf": float("inf"),
}


def _equal(a, b):
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, list) and len(a) == len(b) and all(map(_equal, a, b))
    return type(a) is type(b) and a == b


def test_save_load_exact_round_trip(bank, tmp_path):
    b = ModelBank(bank.models, "parallel", calibration=CALIBRATION, settings={"note": "x"})
    b.save(tmp_path / "bank")
    doc = json.loads((tmp_path / "bank" / "bank.json").read_text())
    assert doc["format"] == "nnfdi-model-bank" and doc["format_version"] == 3
    assert all(len(v["sha256"]) == 64 for v in doc["arrays"].values())
    b2 = ModelBank.load(tmp_path / "bank")
    assert b2.fault_numbers == b.fault_numbers and b2.residual_mode == "parallel"
    assert b2.settings == b.settings
    assert _equal(CALIBRATION, b2.calibration)
    for m, m2 in zip(b.models, b2.models, strict=True):
        assert (m.strength, m.data_settings) == (m2.strength, m2.data_settings)
        for n, n2 in zip(m.model.networks_, m2.model.networks_, strict=True):
            np.testing.assert_array_equal(n.weights_, n2.weights_)
            np.testing.assert_array_equal(n.record_.perf, n2.record_.perf)
            assert n.stop_reason_ == n2.stop_reason_
    rec = toy_record(100, seed=3)
    np.testing.assert_array_equal(b.residuals(rec), b2.residuals(rec))
    b2.save(tmp_path / "again")
    assert (tmp_path / "again" / "bank.json").read_bytes() == (
        tmp_path / "bank" / "bank.json"
    ).read_bytes()


@pytest.fixture()
def saved(bank, tmp_path):
    path = tmp_path / "bank"
    bank.save(path)
    return path


def _expect_error(path, filename, match):
    with pytest.raises(BankFormatError, match=match) as info:
        ModelBank.load(path)
    assert filename in str(info.value)


def test_truncated_npz_is_refused(saved):
    p = saved / "arrays.npz"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    _expect_error(saved, "arrays.npz", "damaged")


def test_corrupted_array_bytes_fail_checksum(saved):
    p = saved / "arrays.npz"
    data = bytearray(p.read_bytes())
    doc = json.loads((saved / "bank.json").read_text())
    w = np.load(p)["model1/net0/weights"]
    pos = bytes(data).find(w.tobytes())
    assert pos > 0
    data[pos + 3] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(BankFormatError) as info:
        ModelBank.load(saved)
    msg = str(info.value)
    assert "arrays.npz" in msg and ("checksum" in msg or "damaged" in msg)
    assert "model1/net0/weights" in doc["arrays"]


def test_rewritten_array_fails_checksum(saved):
    p = saved / "arrays.npz"
    with np.load(p, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["model0/net0/weights"] = arrays["model0/net0/weights"] + 1e-12
    np.savez(p, **arrays)
    _expect_error(saved, "arrays.npz", "checksum mismatch for array 'model0/net0/weights'")


def test_wrong_shape_is_refused(saved):
    p = saved / "arrays.npz"
    with np.load(p, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["model0/net0/weights"] = arrays["model0/net0/weights"][:-1]
    np.savez(p, **arrays)
    _expect_error(saved, "arrays.npz", "expected")


def test_truncated_json_is_refused(saved):
    p = saved / "bank.json"
    p.write_bytes(p.read_bytes()[:100])
    _expect_error(saved, "bank.json", "not valid JSON")


def test_foreign_files_are_refused(saved):
    (saved / "bank.json").write_text(json.dumps({"format": "something-else"}))
    _expect_error(saved, "bank.json", "not an nnfdi model bank")
    (saved / "bank.json").write_text("[1, 2, 3]")
    _expect_error(saved, "bank.json", "not an nnfdi model bank")


def test_foreign_npz_is_refused(bank, saved):
    np.savez(saved / "arrays.npz", x=np.arange(3))
    _expect_error(saved, "arrays.npz", "missing arrays")
    (saved / "arrays.npz").write_bytes(b"PK\x03\x04 not really a zip file")
    _expect_error(saved, "arrays.npz", "damaged")


def test_future_version_and_missing_files_are_refused(saved):
    doc = json.loads((saved / "bank.json").read_text())
    doc["format_version"] = 99
    (saved / "bank.json").write_text(json.dumps(doc))
    _expect_error(saved, "bank.json", "format_version")
    _expect_error(saved / "nowhere", "bank.json", "cannot read")
    _expect_error(saved / "bank.json", "bank.json", "a file, not a bank; expected the folder")
    (saved / "arrays.npz").unlink()
    doc["format_version"] = 1
    (saved / "bank.json").write_text(json.dumps(doc))
    _expect_error(saved, "arrays.npz", "cannot read")


def test_tampered_metadata_is_refused(saved):
    doc = json.loads((saved / "bank.json").read_text())
    del doc["models"][0]["model"]["networks"][0]["layer_sizes"]
    (saved / "bank.json").write_text(json.dumps(doc))
    _expect_error(saved, "bank.json", "invalid content")


def test_training_does_not_depend_on_jobs(bank):
    progress = []
    records_for = functools.partial(toy_records_for, n=300)
    b2 = toy_bank(
        records_for,
        FAULTS,
        strengths={1: 0.75, 3: 1.0},
        lm_params=LM,
        jobs=2,
        progress=lambda d, t, label: progress.append((d, t, label)),
    )
    assert sorted(p[2] for p in progress) == sorted(bank.fault_labels)
    assert [p[0] for p in progress] == [1, 2, 3] and all(p[1] == 3 for p in progress)
    for m1, m2 in zip(bank.models, b2.models, strict=True):
        np.testing.assert_array_equal(
            m1.model.networks_[0].weights_, m2.model.networks_[0].weights_
        )
        assert m1.data_settings == m2.data_settings
    assert not np.array_equal(
        bank.models[0].model.networks_[0].weights_[:10],
        bank.models[1].model.networks_[0].weights_[:10],
    )


def test_train_bank_with_pressure_predictors_saves_and_loads(tmp_path):
    records_for = functools.partial(toy_records_for, n=200)
    b = toy_bank(records_for, [0, 1], lm_params=LM, pressure_taps=np.int64(3))
    assert b.settings["training"]["pressure_taps"] == 3
    assert all(m.model.pressure_taps_ == 3 for m in b.models)
    b.save(tmp_path / "bank")
    loaded = ModelBank.load(tmp_path / "bank")
    rec = toy_record(80, seed=91)
    np.testing.assert_array_equal(loaded.residuals(rec), b.residuals(rec))
    assert np.isnan(b.residuals(rec)[:3]).all()
    with pytest.raises(ValueError, match="pressure_taps"):
        toy_bank(records_for, [0], lm_params=LM, pressure_taps=-1)


def test_train_bank_passes_restarts_to_every_model(tmp_path):
    records_for = functools.partial(toy_records_for, n=200)
    b = toy_bank(records_for, [0, 2], lm_params=LM, n_restarts=np.int64(2))
    assert b.settings["training"]["n_restarts"] == 2
    assert all([len(s) for s in m.model.restart_mse_] == [2] for m in b.models)
    b.save(tmp_path / "bank")
    loaded = ModelBank.load(tmp_path / "bank")
    assert [m.model.restart_mse_ for m in loaded.models] == [m.model.restart_mse_ for m in b.models]
    with pytest.raises(ValueError, match="n_restarts"):
        toy_bank(records_for, [0], lm_params=LM, n_restarts=0)
    mean = toy_bank(records_for, [0, 2], lm_params=LM, n_restarts=2, combine_restarts="mean")
    assert mean.settings["training"]["combine_restarts"] == "mean"
    assert all(m.model.combine_restarts == "mean" for m in mean.models)
    # the same restarts, averaged instead of chosen among
    assert [m.model.restart_mse_ for m in mean.models] == [m.model.restart_mse_ for m in b.models]
    mean.save(tmp_path / "mean")
    rec = records_for(0)[0]
    np.testing.assert_array_equal(
        ModelBank.load(tmp_path / "mean").estimates(rec), mean.estimates(rec)
    )
    with pytest.raises(ValueError, match="combine_restarts"):
        toy_bank(records_for, [0], lm_params=LM, combine_restarts="median")


def test_one_model_trains_with_settings_of_its_own(tmp_path):
    records_for = functools.partial(toy_records_for, n=200)
    overrides = {0: {"n_restarts": 2, "combine_restarts": "mean"}}
    b = toy_bank(records_for, [0, 2], lm_params=LM, overrides=overrides)
    assert b.settings["training"]["overrides"] == {
        "0": {"n_restarts": 2, "combine_restarts": "mean"}
    }
    reference, faulty = (m.model for m in b.models)
    assert (reference.n_restarts, reference.combine_restarts) == (2, "mean")
    assert [len(s) for s in reference.restart_mse_] == [2]
    assert (faulty.n_restarts, faulty.combine_restarts) == (1, "best")
    # the faulty model is the one a bank without overrides trains, bit for bit
    plain = toy_bank(records_for, [0, 2], lm_params=LM)
    np.testing.assert_array_equal(
        faulty.networks_[0].weights_, plain.models[1].model.networks_[0].weights_
    )
    b.save(tmp_path / "bank")
    rec = records_for(0)[0]
    np.testing.assert_array_equal(
        ModelBank.load(tmp_path / "bank").estimates(rec), b.estimates(rec)
    )
    # a setting equal to the bank's is no override
    same = toy_bank(records_for, [0], lm_params=LM, overrides={0: {"n_restarts": 1}})
    assert same.settings["training"]["overrides"] == {}
    # NNFM(0) with longer pressure predictors than the faulty model, in one kernel
    taps = toy_bank(records_for, [0, 2], lm_params=LM, pressure_taps=2,
                    overrides={0: {"pressure_taps": 4}})  # fmt: skip
    assert [m.model.pressure_taps_ for m in taps.models] == [4, 2]
    est = taps.estimates(rec)
    for i, m in enumerate(taps.models):
        Phi, T, idx = m.model.regressors(rec)
        kept = idx[:, 1] >= taps.max_lag
        ref = m.model.predict_regressors(Phi, position=T[:, 0])
        np.testing.assert_allclose(est[idx[kept, 1], i], ref[kept], rtol=0, atol=1e-13)
    taps.save(tmp_path / "taps")
    np.testing.assert_array_equal(ModelBank.load(tmp_path / "taps").estimates(rec), est)
    for bad, match in [
        ({5: {"n_restarts": 2}}, "not among"),
        ({0: {"pressure_taps": 3}}, "pressure predictors or none"),
        ({0: {"hidden_layer_sizes": (2,)}}, "cannot differ between models"),
        ({0: {"n_restarts": 0}}, "n_restarts"),
        ([0], "dict by fault number"),
    ]:
        with pytest.raises(ValueError, match=match):
            toy_bank(records_for, [0], lm_params=LM, overrides=bad)


def test_bank_of_three_outputs_streams_saves_and_refuses_mixed_outputs(tmp_path):
    records_for = functools.partial(toy_records_for, n=200)
    outputs = ("X", "F", "Ps")
    b = toy_bank(
        records_for, [0, 1], lm_params=LM, outputs=outputs, feedback_outputs=("X", "F"),
        separate_outputs=True,
    )  # fmt: skip
    assert b.outputs == outputs and b.settings["training"]["outputs"] == list(outputs)
    rec = toy_record(90, seed=92)
    res = b.residuals(rec)
    assert res.shape == (90, 2, 3)
    U, Y = rec[list(INPUT_COLUMNS)].to_numpy(), rec[list(outputs)].to_numpy()
    streamer = b.streamer()
    np.testing.assert_array_equal(
        np.array([streamer.update(u, y) for u, y in zip(U, Y, strict=True)]), res
    )
    with pytest.raises(ValueError, match=r"y \(3,\)"):
        b.streamer().update(U[:2], Y[:2, :2])
    b.save(tmp_path / "bank")
    np.testing.assert_array_equal(ModelBank.load(tmp_path / "bank").residuals(rec), res)
    two = toy_model((3,), epochs=3).fit(records_for(0))
    with pytest.raises(ValueError, match="outputs"):
        ModelBank([b.models[0], BankModel(2, two)])
    with pytest.raises(ValueError, match="missing columns"):
        b.residuals(rec.drop(columns="Ps"))


def test_version_2_files_without_outputs_still_load(bank, tmp_path):
    bank.save(tmp_path / "b")
    doc = json.loads((tmp_path / "b" / "bank.json").read_text())
    doc["format_version"] = 2
    for m in doc["models"]:
        del m["model"]["params"]["outputs"], m["model"]["params"]["feedback_outputs"]
    (tmp_path / "b" / "bank.json").write_text(json.dumps(doc))
    old = ModelBank.load(tmp_path / "b")
    assert old.outputs == ("X", "F")
    rec = toy_record(60, seed=93)
    np.testing.assert_array_equal(old.residuals(rec), bank.residuals(rec))
