"""Campaigns (nnfdi.campaign): the same results in-process and on Dask, retries, failures, cache."""

from __future__ import annotations

import dataclasses
import functools
import json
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


@pytest.fixture(scope="module")
def client():
    """One LocalCluster of 2 worker processes (1 thread each) for the tests of this module."""
    with open_client(jobs=2, announce=lambda line: None) as c:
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


def test_bank_training_on_dask_is_bit_identical_to_the_process_pool(client):
    from _banks import SHORT, SMALL
    from nnfdi.workflows import train_damadics_bank

    settings = dataclasses.replace(SMALL, fault_models="strength")
    labels = []
    pool = train_damadics_bank("f1,f7", settings, SHORT, jobs=2, random_state=5)
    dask = train_damadics_bank("f1,f7", settings, SHORT, jobs=2, random_state=5, scheduler=client,
                               progress=lambda d, t, label: labels.append(label))  # fmt: skip
    other = train_damadics_bank("f1", settings, SHORT, jobs=2, random_state=6, scheduler=client)
    assert sorted(labels) == sorted(pool.fault_labels)
    for a, b in zip(pool.models, dask.models, strict=True):
        assert a.data_settings == b.data_settings
        for na, nb in zip(a.model.networks_, b.model.networks_, strict=True):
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
