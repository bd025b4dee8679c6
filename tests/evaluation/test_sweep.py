"""nnfdi.evaluation.sweep: the grid's table, its summary and figures, the cache, on Dask."""

from __future__ import annotations

import copy
import json

import numpy as np
import pandas as pd
import pytest

from _banks import small_bank
from nnfdi.evaluation import sweep as sweep_module
from nnfdi.evaluation.sweep import (
    SWEEP_COLUMNS,
    run_seed,
    run_sweep,
    sweep_overview,
    sweep_run,
    sweep_tasks,
)

GRID = dict(faults="f1,f7", strengths=[0.4, 0.9], onsets=[200.0], seeds=2, noise=[True, False],
            after_s=250.0)  # fmt: skip


def breaks_on_f7(**kwargs):
    """``sweep_run``, but every run of f7 fails (a top-level function: it can be a task)."""
    if kwargs["fault"] == "f7":
        raise RuntimeError("simulated worker failure")
    return sweep_run(**kwargs)


@pytest.fixture(scope="module")
def bank_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "bank"
    small_bank().save(path)
    return path


@pytest.fixture(scope="module")
def first(bank_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep-out")
    return out, run_sweep(bank_path, out=out, jobs=1, **GRID)


def test_the_sweep_writes_one_tidy_row_per_run(first):
    out, res = first
    table = pd.read_parquet(out / "runs.parquet")
    assert tuple(table.columns) == SWEEP_COLUMNS
    assert len(table) == 2 * 2 * 1 * 2 * 2
    grid = table[["fault", "strength", "onset_s", "seed", "noise"]]
    assert not grid.duplicated().any()
    assert set(table["fault"]) == {"f1", "f7"} and set(table["noise"]) == {True, False}
    for col in ("detected", "isolated_threshold_correct", "right", "growth_reported"):
        assert table[col].dtype == bool, col
    for col in ("threshold_r_td", "probability_t_dt", "probability_dacc", "strength_estimate"):
        assert pd.api.types.is_float_dtype(table[col]), col
    # runs with noise on and off share their fault and seed
    on, off = (table[table["noise"] == v].reset_index(drop=True) for v in (True, False))
    assert on["run_seed"].tolist() == off["run_seed"].tolist()
    assert table["run_seed"].nunique() == len(table) // 2
    # the big faults are found and sized by this bank: the figures mean something
    big = table[(table["strength"] == 0.9) & table["noise"]]
    assert big["detected"].all() and big["right"].mean() >= 0.5
    assert (big["detection_delay"] >= 0).all()
    right = table[table["right"]]
    assert right["size_error"].notna().all()
    assert (right["strength_low"] <= right["strength_estimate"]).all()
    pd.testing.assert_frame_equal(res.table, table)


def test_the_overview_says_what_the_sweep_found_by_fault(first):
    _, res = first
    table = res.table
    overview = sweep_overview(table)
    # one row per fault and noise setting, then all runs
    assert overview[["fault", "noise"]].values.tolist() == [
        ["f1", "on"], ["f1", "off"], ["f7", "on"], ["f7", "off"], ["all", ""]]  # fmt: skip
    assert overview["runs"].tolist() == [4, 4, 4, 4, 16]
    every = overview.iloc[-1]
    assert every["detected"] == table["detected"].mean() and every["right"] == table["right"].mean()
    assert every["right"] <= every["named"] <= 1
    assert every["size error"] == table.loc[table["right"], "size_error"].median()
    assert every["false detections"] == table["false_detection"].sum()
    assert 0 <= table["undecided_share"].min() and table["undecided_share"].max() <= 1
    assert every["not decided"] == pytest.approx(table["undecided_share"].mean())
    one_noise = sweep_overview(table[table["noise"]])
    assert "noise" not in one_noise.columns and one_noise["fault"].tolist() == ["f1", "f7", "all"]
    assert sweep_overview(table.iloc[:0]).empty


def test_the_summary_has_intervals_over_seeds(first):
    out, res = first
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 2 * 2 * 2 and (summary["runs"] == 2).all()
    for rate in ("detected", "isolated_threshold", "right", "in_interval"):
        ok = summary[rate].notna()
        assert (summary.loc[ok, f"{rate}_low"] <= summary.loc[ok, rate] + 1e-12).all()
        assert (summary.loc[ok, rate] <= summary.loc[ok, f"{rate}_high"] + 1e-12).all()
    for mean in ("detection_delay", "size_error", "probability"):
        assert {f"{mean}_low", f"{mean}_high", f"{mean}_n"} <= set(summary.columns)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "summary.parquet"), res.summary)
    assert [p.name for p in res.figures] == ["rates.png", "size-noise-on.png",
                                             "size-noise-off.png"]  # fmt: skip
    assert all(p.stat().st_size > 1000 for p in res.figures)
    assert not (out / "failures.json").exists() and not res.failures


def test_the_vote_window_reaches_every_run(bank_path, first):
    grid = (bank_path, ["f1"], [0.9], [200.0], [0], [True])
    assert sweep_tasks(*grid)[0].kwargs["vote_window"] is None
    paper = sweep_tasks(*grid, after_s=250.0, vote_window=0)[0]
    assert paper.kwargs["vote_window"] == 0.0
    row = sweep_run(**paper.kwargs)
    _, res = first
    same = res.table[(res.table["fault"] == "f1") & (res.table["strength"] == 0.9)
                     & (res.table["seed"] == 0) & res.table["noise"]].iloc[0]  # fmt: skip
    assert row["run_seed"] == same["run_seed"] and row["detected"] == same["detected"]


def test_a_rerun_is_served_from_the_cache(first, bank_path):
    out, res = first
    again = run_sweep(bank_path, out=out, jobs=1, **GRID)
    assert len(again.campaign.cached) == len(res.table) and not again.campaign.computed
    pd.testing.assert_frame_equal(again.table, res.table)


def test_failed_runs_are_named_and_the_others_kept(bank_path, tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_module, "sweep_run", breaks_on_f7)
    res = run_sweep(bank_path, out=tmp_path, jobs=1, retries=1, cache=False,
                    **{**GRID, "noise": [True]})  # fmt: skip
    assert set(res.table["fault"]) == {"f1"} and len(res.table) == 4
    doc = json.loads((tmp_path / "failures.json").read_text())
    assert sorted(doc["missing"]) == sorted(f"f7@{s}+200#{k}" for s in (0.4, 0.9) for k in (0, 1))
    (one, *_) = doc["failures"]
    assert one["attempts"] == 2 and "simulated worker failure" in one["error"]
    assert json.loads(one["settings"])["fault"] == "f7"


def test_a_local_cluster_gives_the_rows_of_the_in_process_path(first, bank_path, tmp_path):
    _, res = first
    grid = {**GRID, "strengths": [0.9], "seeds": [1]}
    dask = run_sweep(bank_path, out=tmp_path, jobs=2, cache=False, figures=False,
                     announce=lambda line: None, **grid)  # fmt: skip
    assert dask.campaign.backend == "LocalCluster (2 workers)"
    here = res.table[(res.table["strength"] == 0.9) & (res.table["seed"] == 1)]
    pd.testing.assert_frame_equal(dask.table, here.reset_index(drop=True))


def test_seeds_do_not_depend_on_the_rest_of_the_grid():
    assert run_seed(0, "f1", 0.4, 200.0, 1) == run_seed(0, "f1", 0.4, 200.0, 1)
    seeds = {run_seed(0, f, s, o, k) for f in ("f1", "f7") for s in (0.4, 0.9)
             for o in (200.0, 900.0) for k in range(3)}  # fmt: skip
    assert len(seeds) == 24


def test_bad_grids_are_refused_before_any_run(bank_path, tmp_path):
    with pytest.raises(ValueError, match="no model of f3"):
        run_sweep(bank_path, faults="f3", out=tmp_path)
    with pytest.raises(ValueError, match="strengths must not be empty"):
        run_sweep(bank_path, strengths=[], out=tmp_path)
    with pytest.raises(ValueError, match="onsets must be finite"):
        run_sweep(bank_path, onsets=[np.inf], out=tmp_path)
    raw = copy.deepcopy(small_bank())
    raw.calibration = {}
    raw.save(tmp_path / "raw")
    with pytest.raises(ValueError, match="calibrat"):
        run_sweep(tmp_path / "raw", out=tmp_path)


def test_the_sweep_command_prints_the_dashboard_line_as_text(bank_path, tmp_path):
    """The line naming the cluster is printed as it is: Rich markup in it ("[dashboard]",
    the name of the extra) is not interpreted."""
    from typer.testing import CliRunner

    from nnfdi.campaign._runner import dashboard_problem
    from nnfdi.cli import app

    args = ["sweep", "--bank", str(bank_path), "--out", str(tmp_path / "out"), "--faults", "f1",
            "--strengths", "0.9", "--onsets", "200", "--after", "100", "--seeds", "1",
            "--jobs", "2", "--no-cache"]  # fmt: skip
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    line = next(x for x in result.output.splitlines() if x.startswith("Dask LocalCluster of 2"))
    assert line.endswith("/status") or line.endswith(dashboard_problem(None))
    assert "[dashboard]" in dashboard_problem(None)
