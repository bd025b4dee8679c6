"""Campaigns (nnfdi.campaign): the same results in-process and on Dask, retries, failures, cache."""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from nnfdi.campaign import (
    CampaignError,
    PlainDataError,
    ResultCache,
    Task,
    open_client,
    run_tasks,
)
from nnfdi.campaign._plain import decode, encode
from nnfdi.damadics import FaultProfile, SimulationConfig, simulate_many
from nnfdi.damadics.simulator import run_config

distributed = pytest.importorskip("distributed")


# --------------------------------------------------------------------------- task functions
# top-level functions: the workers import this module by name, as they would nnfdi's
def square(x: float) -> float:
    return x * x


def count_calls(x: int, log: str) -> int:
    """Return 10 x and append one line to ``log`` per call."""
    with open(log, "a") as fh:
        fh.write(f"{x}\n")
    return 10 * x


def fails_once(marker: str, value: int) -> int:
    """Fail on the first call (no ``marker`` file yet), then return ``value``."""
    path = Path(marker)
    if not path.exists():
        path.write_text("failed once")
        raise RuntimeError("transient failure")
    return value


def fails_for(x: int, bad: int) -> dict:
    if x == bad:
        raise ValueError(f"x = {x} is refused")
    return {"x": x, "values": np.arange(x, dtype=float)}


#: The lines open_client announced (the dashboard's link, or why there is none).
ANNOUNCED: list[str] = []
#: This process's pid, set by the fixture just before it starts the cluster.
_OPENED_BY: int | None = None


@pytest.fixture(scope="module")
def client():
    """One LocalCluster of 2 worker processes (1 thread each) for the tests of this module."""
    global _OPENED_BY
    _OPENED_BY = os.getpid()
    with open_client(jobs=2, announce=ANNOUNCED.append) as c:
        yield c


def _configs():
    return [
        SimulationConfig(200.0, (FaultProfile("f1", 0.5, onset_s=100.0),), seed=1, name="f1"),
        SimulationConfig(150.0, seed=2, name="free"),
        SimulationConfig(180.0, (FaultProfile("f7", 0.3, onset_s=60.0),), noise=False, name="f7"),
    ]


# --------------------------------------------------------------------------- same results
def test_local_cluster_simulates_the_same_records_as_threads_and_in_process(client):
    configs = _configs()
    threads = simulate_many(configs, n_jobs=2)
    on_dask = simulate_many(configs, n_jobs=2, scheduler=client)
    here = run_tasks([Task(run_config, {"config": c}) for c in configs], jobs=1)
    assert here.backend == "in-process"
    assert run_tasks([Task(square, {"x": 2.0})], scheduler=client).backend == (
        "LocalCluster (2 workers)"
    )
    for a, b, c in zip(threads, on_dask, here.results, strict=True):
        pd.testing.assert_frame_equal(a, b)
        pd.testing.assert_frame_equal(a, c)
        assert a.attrs == b.attrs


def test_simulate_many_on_a_local_cluster_of_threads_gives_the_same_records():
    configs = _configs()
    lines = []
    with open_client(jobs=2, announce=lines.append, processes=False) as threaded:
        assert threaded.cluster.processes is False
        assert len(threaded.scheduler_info()["workers"]) == 1
        assert run_tasks([Task(square, {"x": 3.0})], scheduler=threaded).backend == (
            "LocalCluster (1 worker, 2 threads)"
        )
    assert lines and lines[0].startswith("Dask LocalCluster of 1 worker of 2 threads")
    # "local": simulate_many starts a cluster of threads of its own; it runs the longest
    # first and gives the records back in the order of the configs (of different lengths)
    on_dask = simulate_many(configs, n_jobs=2, scheduler="local")
    for a, b in zip(simulate_many(configs, n_jobs=2), on_dask, strict=True):
        pd.testing.assert_frame_equal(a, b)
        assert a.attrs == b.attrs


def test_bank_training_on_dask_is_bit_identical_to_the_process_pool(client):
    from _banks import SHORT, SMALL
    from nnfdi.workflows import train_damadics_bank

    # with the age-aware NNFM(0) that takes over from NNFM(0), and the faulty models' age-aware
    # twins: tasks of their own
    settings = dataclasses.replace(SMALL, fault_models="strength", reference_ageing=True)
    records = dataclasses.replace(SHORT, ageing_records=1)
    labels = []
    pool = train_damadics_bank("f1,f7", settings, records, jobs=2, random_state=5)
    dask = train_damadics_bank("f1,f7", settings, records, jobs=2, random_state=5,
                               scheduler=client,
                               progress=lambda d, t, label: labels.append(label))  # fmt: skip
    other = train_damadics_bank("f1", SMALL, SHORT, jobs=2, random_state=6, scheduler=client)
    assert sorted(labels) == sorted([*pool.fault_labels, "fault-free, age-aware",
                                     "f1, age-aware", "f7, age-aware"])  # fmt: skip
    assert sorted(pool.fault_ageing_models) == sorted(dask.fault_ageing_models) == [1, 7]
    assert pool.age_handover == dask.age_handover > 0
    pairs = [(a.model, b.model) for a, b in zip(pool.models, dask.models, strict=True)]
    for a, b in zip(pool.models, dask.models, strict=True):
        assert a.data_settings == b.data_settings
    assert pool.settings["ageing_model"] == dask.settings["ageing_model"]
    assert pool.settings["fault_ageing_models"] == dask.settings["fault_ageing_models"]
    twins = [(pool.fault_ageing_models[f], dask.fault_ageing_models[f]) for f in (1, 7)]
    for a, b in [*pairs, (pool.ageing_model, dask.ageing_model), *twins]:
        for na, nb in zip(a.networks_, b.networks_, strict=True):
            np.testing.assert_array_equal(na.weights_, nb.weights_)
    # another seed gives other weights: the comparison above can fail
    assert not np.array_equal(
        pool.models[0].model.networks_[0].weights_, other.models[0].model.networks_[0].weights_
    )


def test_a_bank_trained_again_from_its_cache_has_the_same_weights(tmp_path):
    from nn._data import toy_bank, toy_records_for

    records_for = functools.partial(toy_records_for, n=200)
    labels = []

    def train():
        return toy_bank(records_for, [0, 1, 3], lm_params={"epochs": 5}, random_state=2,
                        cache=tmp_path / "models", scheduler="in-process",
                        progress=lambda d, t, label: labels.append(label))  # fmt: skip

    first = train()
    files = sorted((tmp_path / "models").rglob("*.json"))
    stamps = [p.stat().st_mtime_ns for p in files]
    again = train()
    assert len(files) == 3 and [p.stat().st_mtime_ns for p in files] == stamps  # not retrained
    assert labels[:3] == labels[3:] == ["fault-free", "f1", "f3"]
    plain = toy_bank(records_for, [0, 1, 3], lm_params={"epochs": 5}, random_state=2)
    for a, b, c in zip(plain.models, first.models, again.models, strict=True):
        assert a.data_settings == b.data_settings == c.data_settings
        np.testing.assert_array_equal(a.model.networks_[0].weights_, b.model.networks_[0].weights_)
        np.testing.assert_array_equal(a.model.networks_[0].weights_, c.model.networks_[0].weights_)


def test_results_keep_the_order_of_the_tasks(client):
    tasks = [Task(square, {"x": float(x)}, label=f"x{x}") for x in range(7)]
    done = run_tasks(tasks, scheduler=client)
    assert done.ok and done.results == [float(x * x) for x in range(7)]
    assert sorted(done.computed) == list(range(7)) and not done.cached


# --------------------------------------------------------------------------- failures
@pytest.mark.parametrize("where", ["in-process", "dask"])
def test_a_task_that_fails_once_is_retried_and_succeeds(tmp_path, client, where):
    scheduler = client if where == "dask" else None
    tasks = [Task(fails_once, {"marker": str(tmp_path / "m"), "value": 7}, label="flaky")]
    done = run_tasks(tasks, scheduler=scheduler, retries=1)
    assert done.ok and done.results == [7]
    (tmp_path / "m").unlink()
    without = run_tasks(tasks, scheduler=scheduler, retries=0)
    assert without.results == [None] and without.missing == ["flaky"]
    assert "RuntimeError: transient failure" in without.failures[0].error


@pytest.mark.parametrize("where", ["in-process", "dask"])
def test_a_task_that_always_fails_is_reported_with_its_settings(client, where):
    scheduler = client if where == "dask" else None
    tasks = [Task(fails_for, {"x": x, "bad": 2}, label=f"run {x}") for x in range(4)]
    done = run_tasks(tasks, scheduler=scheduler, retries=2)
    assert [r is None for r in done.results] == [False, False, True, False]
    np.testing.assert_array_equal(done.results[3]["values"], [0.0, 1.0, 2.0])
    (failure,) = done.failures
    assert failure.label == "run 2" and failure.index == 2 and failure.attempts == 3
    assert failure.error == "ValueError: x = 2 is refused"
    assert json.loads(failure.settings) == {"bad": 2, "x": 2}
    assert "missing 1: run 2" in done.report() and '"x": 2' in done.report()
    with pytest.raises(CampaignError, match=r"^1 of 4 runs failed \(run 2\): run 2: ValueError"):
        done.raise_for_failures("runs")


def test_an_unreachable_scheduler_is_a_one_line_error():
    with pytest.raises(CampaignError) as info:
        run_tasks([Task(square, {"x": 1.0})], scheduler="127.0.0.1:9", connect_timeout=1)
    message = str(info.value)
    assert message.startswith("cannot reach the Dask scheduler at tcp://127.0.0.1:9")
    assert "\n" not in message
    with pytest.raises(CampaignError, match="scheduler must be"):
        run_tasks([Task(square, {"x": 1.0})], scheduler="nowhere")


# --------------------------------------------------------------------------- cache
def test_a_rerun_is_served_from_the_cache(tmp_path, client):
    log = tmp_path / "calls.txt"
    cache = tmp_path / "cache"
    tasks = [Task(count_calls, {"x": x, "log": str(log)}, label=f"x{x}") for x in range(4)]
    first = run_tasks(tasks, scheduler=client, cache=cache)
    assert first.results == [0, 10, 20, 30] and len(log.read_text().split()) == 4
    again = run_tasks(tasks, jobs=1, cache=cache)
    assert again.results == first.results and sorted(again.cached) == [0, 1, 2, 3]
    assert len(log.read_text().split()) == 4  # nothing ran again
    changed = [*tasks[:3], Task(count_calls, {"x": 5, "log": str(log)})]
    third = run_tasks(changed, jobs=1, cache=str(cache))
    assert third.results == [0, 10, 20, 50] and third.computed == [3]
    assert log.read_text().split()[-1] == "5"


def test_cached_results_are_plain_json_and_bit_exact(tmp_path):
    value = {
        "a": np.array([[0.1, np.nan], [np.inf, -0.0]]),
        "n": np.int64(3),
        "t": (1, "two", None, float("nan")),
        1: [True, Path("x/y")],
        "frame": pd.DataFrame({"u": [0.1, 0.2], "v": ["p", "q"]}),
    }
    cache = ResultCache(tmp_path)
    cache.put("m:f", "k", value)
    (path,) = tmp_path.rglob("*.json")
    json.loads(path.read_text())  # strict JSON, no pickle
    found, back = cache.get("m:f", "k")
    assert found and set(back) == set(value)
    np.testing.assert_array_equal(back["a"], value["a"])
    assert np.signbit(back["a"][1, 1]) and back["n"] == 3 and back[1] == [True, Path("x/y")]
    assert back["t"][:3] == (1, "two", None) and np.isnan(back["t"][3])
    pd.testing.assert_frame_equal(back["frame"], value["frame"])
    assert decode(encode((1.5, [2]))) == (1.5, [2])
    assert cache.get("m:f", "other") == (False, None)


# --------------------------------------------------------------------------- plain data
def test_tasks_take_top_level_functions_and_plain_data():
    from nnfdi.nn import ModelBank

    with pytest.raises(PlainDataError, match="not a top-level function"):
        Task(lambda x: x, {"x": 1})

    def inner(x):
        return x

    with pytest.raises(PlainDataError, match="not a top-level function"):
        Task(inner, {"x": 1})
    with pytest.raises(PlainDataError, match="as the path of its folder"):
        Task(square, {"x": ModelBank.__new__(ModelBank)})
    with pytest.raises(PlainDataError, match="not a top-level function"):
        Task(square, {"x": 1.0, "hook": lambda: None})
    task = Task(square, {"x": 2.0})
    assert task.key() == Task(square, {"x": 2.0}).key() != Task(square, {"x": 2.5}).key()
    assert task.name.endswith(":square") and task.label == "square"


def test_progress_reaches_the_total(client):
    calls = []
    run_tasks([Task(square, {"x": float(x)}) for x in range(3)], scheduler=client,
              progress=lambda done, total: calls.append((done, total)))  # fmt: skip
    assert calls[0] == (0, 3) and calls[-1] == (3, 3)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)


# --------------------------------------------------------------------------- many banks
def _tiny(**changes):
    """Model settings that train in a fraction of a second (not meant to be accurate)."""
    from nnfdi.workflows import ModelSettings

    base = {"hidden_layer_sizes": (3,), "epochs": 5, "pressure_taps": 0, "fault_models": "fixed",
            "reference_ageing": False}  # fmt: skip
    return ModelSettings(**{**base, **changes})


def _records(seed: int, **changes):
    from nnfdi.damadics.records import RecordSettings

    return RecordSettings(**{"duration_s": 300.0, "excitations": ("dgen",), "random_state": seed,
                             **changes})  # fmt: skip


def _assert_same_bank(a, b):
    """The same models bit for bit, with the same metadata and settings."""
    assert a.fault_numbers == b.fault_numbers and a.settings == b.settings
    assert a.residual_mode == b.residual_mode
    for ma, mb in zip(a.models, b.models, strict=True):
        assert ma.data_settings == mb.data_settings and ma.strength == mb.strength
        assert ma.model.outputs == mb.model.outputs
        for na, nb in zip(ma.model.networks_, mb.model.networks_, strict=True):
            np.testing.assert_array_equal(na.weights_, nb.weights_)


def test_many_banks_are_one_campaign_and_each_equals_the_bank_trained_alone(client, tmp_path):
    from nnfdi.campaign import train_banks
    from nnfdi.nn import ModelBank
    from nnfdi.workflows import train_damadics_bank

    banks = {
        "f1": {"faults": "f1", "model": _tiny(), "records": _records(3), "random_state": 3},
        "ps": {"faults": "f7", "model": _tiny(hidden_layer_sizes=(2, 2), outputs=("X", "F", "Ps")),
               "records": _records(4), "random_state": 4},
        "quiet": {"faults": "none", "model": _tiny(), "records": _records(5, noise=False),
                  "random_state": 6},
    }  # fmt: skip
    calls = []
    res = train_banks(banks, out=tmp_path, scheduler=client, cache=False,
                      progress=lambda done, total: calls.append((done, total)))  # fmt: skip
    assert res.ok and res.campaign.backend == "LocalCluster (2 workers)"
    assert [t.label for t in res.campaign.tasks] == [
        "f1/fault-free", "f1/f1", "ps/fault-free", "ps/f7", "quiet/fault-free"]  # fmt: skip
    assert calls[-1] == (5, 5)  # one campaign of the five models
    for name, settings in banks.items():
        alone = train_damadics_bank(**settings)
        assert res.paths[name] == tmp_path / name
        _assert_same_bank(alone, res.banks[name])
        _assert_same_bank(alone, ModelBank.load(tmp_path / name))
    assert not list(tmp_path.rglob("*.pkl")) and not (tmp_path / "cache").exists()


def test_a_failed_model_names_its_bank_and_a_rerun_takes_the_rest_from_the_cache(tmp_path):
    from nnfdi.campaign import train_banks

    good = {"faults": "f1", "model": _tiny(), "records": _records(3), "random_state": 3}
    bad = {"faults": "none", "model": _tiny(),
           "records": _records(3, duration_s=24.0, reference_records=1)}  # fmt: skip
    banks = [("good", good), ("short", bad)]  # 4 s of one record: nothing to learn from
    first = train_banks(banks, out=tmp_path, retries=1)
    assert not first.ok and first.missing == ["short"] and list(first.paths) == ["good"]
    (failure,) = first.failures
    assert failure.label == "short/fault-free" and failure.attempts == 2
    assert "constant" in failure.error and '"duration_s": 24.0' in first.report()
    assert (tmp_path / "good" / "bank.json").is_file() and not (tmp_path / "short").exists()
    with pytest.raises(CampaignError, match=r"short/fault-free"):
        first.raise_for_failures()
    files = sorted((tmp_path / "cache").rglob("*.json"))
    stamps = [f.stat().st_mtime_ns for f in files]
    again = train_banks(banks, out=tmp_path)
    assert sorted(again.campaign.cached) == [0, 1] and again.missing == ["short"]
    assert [f.stat().st_mtime_ns for f in files] == stamps  # nothing trained again
    _assert_same_bank(first.banks["good"], again.banks["good"])
    with pytest.raises(ValueError, match="bank good: unknown setting"):
        train_banks([("good", {**good, "jobs": 2})], out=tmp_path)
    with pytest.raises(ValueError, match="share the folder"):
        train_banks([("a", good), (tmp_path / "a", good)], out=tmp_path)


def test_banks_are_read_from_a_toml_file(tmp_path):
    from nnfdi.campaign import read_bank_specs
    from nnfdi.workflows import training_settings

    spec = tmp_path / "banks.toml"
    spec.write_text(
        '[defaults]\nfaults = "f1,f7"\nseed = 2\nduration_s = 300.0\n\n'
        '[banks.noise-on]\nhidden_layer_sizes = [6, 3]\noutputs = "X,F,Ps"\n\n'
        '[banks.noise-off]\nnoise = false\nseed = 3\nfault_models = "fixed"\n'
        "[banks.noise-off.strengths]\nf7 = 0.5\n\n"
        '[banks.plant]\ndata = "records"\nfault_effects = "/banks/sim"\nfaults = "all"\n'
    )
    (on, a), (off, b), (plant, c) = read_bank_specs(spec)
    assert (on, off, plant) == ("noise-on", "noise-off", "plant")
    assert (a["model"], a["records"]) == training_settings(
        noise=True, random_state=2, duration_s=300.0, hidden_layer_sizes=(6, 3),
        outputs=("X", "F", "Ps"))  # fmt: skip
    assert a["faults"] == "f1,f7" and a["random_state"] == 2
    assert not b["records"].noise and b["random_state"] == 3 and b["strengths"] == {7: 0.5}
    assert c["data"] == tmp_path / "records" and c["fault_effects"] == Path("/banks/sim")
    with pytest.raises(ValueError, match="bank x: unknown settings"):
        read_bank_specs({"banks": {"x": {"hidden": 3}}})


def test_a_plant_bank_trains_as_tasks_with_the_same_models(client, tmp_path):
    from nnfdi.damadics import FaultProfile, simulate
    from nnfdi.damadics.records import fault_records
    from nnfdi.nn import ComposedBank, plan_bank
    from nnfdi.plant_bank import _plant_plan, train_plant_bank
    from nnfdi.workflows import train_damadics_bank

    sim = train_damadics_bank("f1,f7", _tiny(), _records(2), random_state=2)
    data = tmp_path / "plant"
    data.mkdir()
    free = fault_records(0, _records(21, duration_s=400.0, excitations=("dgen", "dgen")))
    for i, record in enumerate(free):
        record[["t", "CV", "P1", "P2", "T1", "X", "F"]].to_csv(data / f"free{i}.csv", index=False)
    simulate(400, FaultProfile("f7", 0.5, onset_s=100), seed=9).to_csv(data / "f7.csv",
                                                                        index=False)  # fmt: skip
    today = train_plant_bank(data, sim, "all", _tiny(), holdout=0.2, random_state=3)
    tasks = train_plant_bank(data, sim, "all", _tiny(), holdout=0.2, random_state=3,
                             scheduler=client)  # fmt: skip
    assert isinstance(tasks, ComposedBank) and tasks.composed_faults == today.composed_faults == [1]
    assert tasks.settings == today.settings  # with the held-out residual figures
    _assert_same_bank(today.plant_bank, tasks.plant_bank)
    # each model's task carries its own records only: NNFM(0) the fault-free ones, NNFM(7) f7's
    arguments, _ = _plant_plan(data, sim, "all", _tiny(), 0.2, 3, None, "zero-strength")
    carried = [set(t.kwargs["records_for"].keywords["table"])
               for t in plan_bank(**arguments).campaign_tasks()]  # fmt: skip
    assert carried == [{0}, {7}]


def test_structure_candidates_are_tasks_with_the_serial_table(client):
    from nnfdi.workflows import structure_selection_table

    args = ([(2,), (3, 2), (2,)], _tiny(epochs=8), _records(7), 0.05, 1)
    serial = structure_selection_table(*args)
    tasks = structure_selection_table(*args, scheduler=client)
    pd.testing.assert_frame_equal(serial.table, tasks.table)
    assert serial.selected == tasks.selected and list(tasks.models) == [(2,), (3, 2)]
    for c, model in serial.models.items():
        for na, nb in zip(model.networks_, tasks.models[c].networks_, strict=True):
            np.testing.assert_array_equal(na.weights_, nb.weights_)


# --------------------------------------------------------------------------- records in a store
def test_records_written_to_a_store_are_the_simulated_records(client, tmp_path):
    import uuid

    from nnfdi.campaign import read_record, simulate_records

    configs = _configs()
    frames = simulate_many(configs, n_jobs=2)
    memory = simulate_records(configs, f"memory://nnfdi-test-{uuid.uuid4().hex}/runs")  # here
    shared = simulate_records(configs, f"{tmp_path.as_uri()}/runs", scheduler=client)
    assert all(url.startswith("memory://") for url in memory)
    assert [Path(u).name for u in memory] == [Path(u).name for u in shared]
    assert Path(shared[0]).name.startswith("f1-") and shared[0].endswith(".parquet")
    for frame, a, b in zip(frames, memory, shared, strict=True):
        for back in (read_record(a), read_record(b)):
            pd.testing.assert_frame_equal(frame, back)
            assert back.attrs == frame.attrs
    assert len(list((tmp_path / "runs").glob("*.parquet"))) == 3  # no temporary files left


def test_a_calibration_that_reads_its_runs_from_a_store_is_the_same(tmp_path):
    import warnings

    from nnfdi.workflows import CalibrationSettings, calibrate, train_damadics_bank

    bank = train_damadics_bank("f1,f7", _tiny(), _records(2), random_state=2)
    settings = CalibrationSettings(fault_free=_records(8, duration_s=400.0), run_duration_s=300.0,
                                   onset_s=100.0, modes=False, strengths=(0.5,))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        returned = calibrate(bank, settings, jobs=1)
        stored = calibrate(bank, settings, jobs=1, records=tmp_path / "records")
    returned.save(tmp_path / "a")
    stored.save(tmp_path / "b")
    # bank.json holds the SHA-256 of every array: equal text, equal calibration
    assert (tmp_path / "a" / "bank.json").read_text() == (tmp_path / "b" / "bank.json").read_text()
    assert len(list((tmp_path / "records").glob("f*-run0-*.parquet"))) == 2


# --------------------------------------------------------------------------- dashboard
def test_the_announced_line_links_the_dashboard_or_says_why_not(client):
    import importlib.util

    from nnfdi.campaign._runner import dashboard_problem

    line = next(x for x in ANNOUNCED if x.startswith("Dask LocalCluster of 2 workers; "))
    if importlib.util.find_spec("bokeh") is not None:
        assert "; dashboard: http://" in line and line.endswith("/status")
    else:
        assert "dashboard unavailable: bokeh is not installed where the scheduler runs" in line
    assert dashboard_problem("3.9.2") is None
    assert "nnfdi[dashboard]" in dashboard_problem(None)
    assert dashboard_problem("2.4.3").startswith("the scheduler has bokeh 2.4.3; the dashboard")


def opened_by():
    """The pid the module's fixture stored before it opened the cluster (None in a fresh import)."""
    return _OPENED_BY


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers are forked on Linux only")
def test_local_workers_are_forked_on_linux_unless_the_user_sets_a_method(client, monkeypatch):
    import dask

    from nnfdi.campaign._runner import _start_method

    monkeypatch.delenv("DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD", raising=False)
    assert _start_method() == "fork"
    monkeypatch.setenv("DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD", "spawn")
    assert _start_method() == "spawn"
    monkeypatch.delenv("DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD")
    with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}):
        assert _start_method() == "forkserver"
    # a forked worker holds this process's state of the moment it started, which a spawned
    # worker, importing this module anew, would not
    assert set(client.run(opened_by).values()) == {os.getpid()}


def bookkeeping_intervals():
    """A worker's configured bookkeeping intervals (runs on the workers)."""
    import dask

    from nnfdi.campaign import BOOKKEEPING

    return {key: dask.config.get(key) for key in BOOKKEEPING}


def tick_milliseconds(dask_scheduler=None, dask_worker=None):
    """The period of a server's event-loop tick (runs on the scheduler or a worker)."""
    server = dask_scheduler if dask_scheduler is not None else dask_worker
    return server.periodic_callbacks["tick"].callback_time


def test_the_local_cluster_relaxes_dasks_bookkeeping_unless_the_user_set_it(client, monkeypatch):
    import dask

    from nnfdi.campaign import BOOKKEEPING
    from nnfdi.campaign._runner import _bookkeeping

    relaxed = _bookkeeping()  # every interval, unless this machine's Dask configuration sets one
    for seen in client.run(bookkeeping_intervals).values():
        assert {key: seen[key] for key in relaxed} == relaxed
    # the servers read the intervals as they started: the scheduler and the workers tick at 1 s
    tick = "distributed.admin.tick.interval"
    if tick in relaxed:
        assert client.run_on_scheduler(tick_milliseconds) == 1000
        assert set(client.run(tick_milliseconds).values()) == {1000}
    # this process's configuration is left as it was
    here = bookkeeping_intervals()
    assert {key: here[key] for key in relaxed} == {key: BOOKKEEPING[key][0] for key in relaxed}
    with dask.config.set({tick: "50ms"}):
        assert set(_bookkeeping()) == set(relaxed) - {tick}
    monkeypatch.setenv("DASK_DISTRIBUTED__WORKER__MEMORY__MONITOR_INTERVAL", "100ms")
    assert "distributed.worker.memory.monitor-interval" not in _bookkeeping()


# --------------------------------------------------------------------------- reproduction
@pytest.mark.slow
def test_a_reproduction_on_a_local_cluster_matches_the_pool(tmp_path):
    """About 2 minutes on 2 cores: CI's slow step."""
    from nnfdi.evaluation import reproduce, smoke_settings

    pool = reproduce(tmp_path / "pool", jobs=2, settings=smoke_settings())
    dask = reproduce(tmp_path / "dask", jobs=2, settings=smoke_settings(), scheduler="local")
    assert pool.summary == dask.summary and pool.tables.keys() == dask.tables.keys()
    for name, table in pool.tables.items():
        pd.testing.assert_frame_equal(table, dask.tables[name], obj=name)
    for path in sorted((tmp_path / "pool" / "records").rglob("*.parquet")):
        other = tmp_path / "dask" / path.relative_to(tmp_path / "pool")
        pd.testing.assert_frame_equal(pd.read_parquet(path), pd.read_parquet(other))
    for path in sorted((tmp_path / "pool" / "results").rglob("*.json")):
        other = tmp_path / "dask" / path.relative_to(tmp_path / "pool")
        assert json.loads(path.read_text()) == json.loads(other.read_text()), path.name
