"""The reproduction of the paper's evaluation: ``reproduce(out_dir, ...)``."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import pandas as pd

from nnfdi.defaults import AMBIGUITY_RATIO, DEFAULT_WINDOW_S
from nnfdi.fdi import read_calibration
from nnfdi.fdi._diagnoser import own_window

from . import _figures as F
from . import _tables as T
from ._decisions import INDEX_COLUMNS
from ._observability import ps_residual_analysis
from ._report import column_label, write_pages
from ._runs import (
    StageCache,
    bank_stage,
    calibration_stage,
    effects_of,
    read_record,
    records_stage,
    results_stage,
    run_specs,
    separability_stage,
    structure_stage,
    sweep_stage,
    write_json,
)
from ._settings import (
    NOISE_SETTINGS,
    ReproductionSettings,
    code_fingerprint,
    fingerprint,
    full_settings,
    quick_settings,
)

__all__ = ["ReproductionResult", "reproduce"]

#: Part of the figures' fingerprint; bumped when the figures change.
_FIGURES_VERSION = 2

#: Name of the fixed-strength comparison bank's stages (noise-on records).
FIXED = "noise-on-fixed"
#: Name of the bank with the chamber-pressure output Ps' (noise on) and of its results.
WITH_PS = "noise-on-ps"
_COUNT_KEYS = (
    "detection_threshold",
    "isolation_threshold",
    "fdi_probability",
    "fdi_probability_combined",
    "fdi_probability_named",
)


@dataclass
class ReproductionResult:
    """What :func:`reproduce` produced.

    Attributes
    ----------
    out_dir : Path
        Output folder.
    settings : ReproductionSettings
        The settings used.
    fingerprint : str
        Fingerprint of the settings.
    tables : dict of str to DataFrame
        Every table written as CSV (key = file stem).
    summary : list of dict
        The objects of ``summary.json``.
    counts : dict
        Noise setting -> Table 7 counts (ours and the paper's).
    timings : dict of str to float
        Seconds spent in each stage by this call.
    computed, reused : list of str
        Cached stages recomputed / reused by this call.
    figures : list of Path
        PNG files.
    report_md, report_html, summary_json : Path
    """

    out_dir: Path
    settings: ReproductionSettings
    fingerprint: str
    tables: dict = field(default_factory=dict)
    summary: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    computed: list = field(default_factory=list)
    reused: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    report_md: Path | None = None
    report_html: Path | None = None
    summary_json: Path | None = None


def _noop(stage: str, done: int, total: int) -> None:
    return None


def reproduce(
    out_dir: str | Path,
    quick: bool = False,
    jobs: int | None = None,
    bank=None,
    force: bool = False,
    progress: Callable[[str, int, int], None] | None = None,
    settings: ReproductionSettings | None = None,
    scheduler=None,
    records: str | Path | None = None,
) -> ReproductionResult:
    """Reproduce the paper's evaluation on the simulator: tables, figures, report.

    Parameters
    ----------
    out_dir : str or Path
        Output folder (created); holds the cache, CSV tables, figures,
        ``report.md``, ``report.html`` and ``summary.json``.
    quick : bool
        Use :func:`quick_settings` instead of :func:`full_settings`.
    jobs : int, optional
        Worker processes / threads (default ``settings.jobs``).
    bank : ModelBank or path, optional
        A trained bank to use instead of training one (it is recalibrated).
    force : bool
        Recompute every stage even when the cache is valid.
    progress : callable, optional
        ``progress(stage, done, total)``, called when a stage starts
        (``done = 0``) and as it advances; stage names are ``"structure"``,
        ``"train"``, ``"calibrate (noise-off)"``, ``"simulate (noise-on)"``,
        ``"diagnose (noise-off)"``, ``"observability"``, ``"tables"``,
        ``"figures"``, ``"report"``.
    settings : ReproductionSettings, optional
        Overrides the preset chosen by ``quick``.
    scheduler : None, "local", address or distributed.Client, optional
        Run the stages' tasks (training the models, simulating the records,
        diagnosing the runs) with :mod:`nnfdi.campaign`: ``"local"`` on one
        Dask ``LocalCluster`` of ``jobs`` processes for the whole call (in
        this process for ``jobs=1``), an address (``tcp://host:8786``) on an
        existing cluster whose workers see ``out_dir`` (docs/campaigns.md).
        None (default): the process pool and threads of each stage. The
        results are the same.
    records : folder or fsspec URL, optional
        Where the calibration runs' tasks write their records
        (``<records>/calibrate-<bank>/``, Parquet), which the calibration
        then reads from there; None: they come back from the simulations.
        The run records of the 44 scenarios are written to
        ``out_dir/records`` by their tasks in any case.

    Returns
    -------
    ReproductionResult

    Notes
    -----
    Stages are cached in ``out_dir`` (``bank-<noise>/`` trained on records
    of that noise setting, ``bank-<noise>-calibrated/``, ``records/<noise>/*.parquet``,
    ``results/<noise>/*.json``) with fingerprint markers in ``cache/``; a
    stage is recomputed when a setting it depends on or the code behind it
    changes (``STAGE_CODE``).
    """
    s = settings or (quick_settings() if quick else full_settings())
    jobs = int(jobs or s.jobs)
    if scheduler is not None and type(scheduler).__name__ != "Client":
        from nnfdi.campaign import open_client

        with open_client(jobs, scheduler) as client:  # one cluster for every stage
            return reproduce(out_dir, quick, jobs, bank, force, progress, s, scheduler=client,
                             records=records)  # fmt: skip
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    progress = progress or _noop
    cache = StageCache(out, force)
    fp = fingerprint(s.to_dict())
    write_json({"fingerprint": fp, "settings": s.to_dict()}, out / "settings.json")
    timings: dict[str, float] = {}

    @contextmanager
    def stage(name: str):
        t0 = time.perf_counter()
        yield
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0

    with stage("structure selection (Table 3)"):
        progress("structure", 0, 1)
        structure = structure_stage(out, s, cache, jobs, scheduler)
        progress("structure", 1, 1)
    specs = run_specs(s)
    banks, trained, cal_fps, cal_summaries, paths = {}, {}, {}, {}, {}
    for noise_name, noise in NOISE_SETTINGS:
        with stage(f"training the bank ({noise_name})"):
            trained[noise_name], bank_fp = bank_stage(
                out, s, bank, noise_name, noise, jobs, cache, progress, scheduler
            )
        with stage(f"calibration ({noise_name})"):
            banks[noise_name], cal_fps[noise_name], cal_summaries[noise_name] = calibration_stage(
                out, s, trained[noise_name], bank_fp, noise_name, noise, jobs, cache, progress,
                scheduler, records,
            )  # fmt: skip
        with stage(f"simulation ({noise_name})"):
            use = [sp for sp in specs if noise_name == "noise-off" or sp.kind != "reference"]
            paths[noise_name] = records_stage(
                out, use, noise_name, noise, jobs, cache, progress, scheduler
            )
    effects = effects_of(specs, paths["noise-off"])
    rows: list[dict] = []
    for noise_name, _ in NOISE_SETTINGS:
        with stage(f"diagnosis ({noise_name})"):
            rows += results_stage(
                out,
                s,
                banks[noise_name],
                cal_fps[noise_name],
                specs,
                paths[noise_name],
                effects,
                noise_name,
                cache,
                progress,
                jobs=jobs,
                scheduler=scheduler,
            )

    def noise_on_variant(variant, name, label):
        """Train, calibrate and diagnose a second bank on the noise-on records."""
        with stage(f"training the {label} bank (noise-on)"):
            trained_v, fp_v = bank_stage(
                out, variant, None, name, True, jobs, cache, progress, scheduler
            )
        with stage(f"calibration ({label}, noise-on)"):
            bank_v, cal_fp_v, _ = calibration_stage(
                out, variant, trained_v, fp_v, name, True, jobs, cache, progress, scheduler,
                records,
            )  # fmt: skip
        with stage(f"diagnosis ({label}, noise-on)"):
            rows_v = results_stage(
                out, variant, bank_v, cal_fp_v, specs, paths["noise-on"], effects, name, cache,
                progress, records_name="noise-on", jobs=jobs, scheduler=scheduler,
            )  # fmt: skip
        return bank_v, cal_fp_v, rows_v

    rows_fixed, fixed_bank, fixed_cal_fp = [], None, None
    if s.compare_fault_models and bank is None and s.model.fault_models == "strength":
        s_fixed = s.replace(model=replace(s.model, fault_models="fixed"))
        fixed_bank, fixed_cal_fp, rows_fixed = noise_on_variant(s_fixed, FIXED, "fixed-strength")
    rows_ps = []
    if s.pressure_output and bank is None and "Ps" not in s.model.outputs:
        s_ps = s.replace(model=replace(s.model, outputs=(*s.model.outputs, "Ps")))
        _, _, rows_ps = noise_on_variant(s_ps, WITH_PS, "Ps'")
    sweeps, separability = {}, None
    if s.sweep_seeds:
        with stage("isolation and size by strength (noise-on)"):
            separability = separability_stage(out, s, jobs, cache)
            sweeps[s.model.fault_models] = sweep_stage(
                out, s, s.model.fault_models, banks["noise-on"], cal_fps["noise-on"], jobs,
                cache, progress, scheduler, out / "bank-noise-on-calibrated",
            )  # fmt: skip
            if fixed_bank is not None:
                sweeps["fixed"] = sweep_stage(
                    out, s, "fixed", fixed_bank, fixed_cal_fp, jobs, cache, progress, scheduler,
                    out / f"bank-{FIXED}-calibrated",
                )  # fmt: skip
    with stage("observability of f14 (Ps')"):
        progress("observability", 0, 2)
        ps = {}
        for k, (noise_name, noise) in enumerate(NOISE_SETTINGS):
            name = f"observability-{noise_name}"
            ofp = fingerprint(
                name,
                code_fingerprint("observability"),
                s.calibration.kappa,
                s.discard_s,
                s.random_state,
            )
            target = out / "cache" / f"{name}-result.json"
            if not cache.valid(name, ofp, target):
                write_json(
                    ps_residual_analysis(
                        noise,
                        s.calibration.kappa,
                        discard_s=s.discard_s,
                        random_state=s.random_state,
                        jobs=jobs,
                    ),
                    target,
                )
                cache.mark(name, ofp)
            ps[noise_name] = json.loads(target.read_text())
            progress("observability", k + 1, 2)

    with stage("tables"):
        progress("tables", 0, 1)
        tables, counts, extra = _build_tables(out, s, structure, banks, cal_summaries, rows, ps)
        _strength_tables(tables, out, s, rows, rows_fixed, sweeps, separability)
        if rows_ps:
            _pressure_tables(tables, out, rows, rows_ps)
        progress("tables", 1, 1)
    with stage("figures"):
        fig_fp = fingerprint(
            "figures",
            _FIGURES_VERSION,
            code_fingerprint("figures"),
            sorted(cal_fps.items()),
            [cache.info(f"diagnose-{n}").get("runs") for n, _ in NOISE_SETTINGS],
            s.window_s,
            s.compare_scheme,
            s.validation_duration_s,
            s.discard_s,
        )
        files = [out / f for f in cache.info("figures").get("files", [])]
        if files and cache.valid("figures", fig_fp, *files):
            figures = files
        else:
            figures = _build_figures(
                out, s, trained["noise-off"], banks, rows, paths, tables, progress
            )
            cache.mark("figures", fig_fp, files=[_rel(f, out) for f in figures])
        if sweeps:
            path = out / "figures" / "strength_sweep.png"
            path.parent.mkdir(parents=True, exist_ok=True)
            F.strength_sweep_figure(next(iter(sweeps.values())), path)
            figures = [*figures, path]
    summary = T.summary_records(rows)
    summary_json = out / "summary.json"
    write_json(summary, summary_json)
    result = ReproductionResult(
        out_dir=out,
        settings=s,
        fingerprint=fp,
        tables=tables,
        summary=summary,
        counts=counts,
        timings=timings,
        computed=list(cache.computed),
        reused=list(cache.reused),
        figures=figures,
        summary_json=summary_json,
    )
    with stage("report"):
        progress("report", 0, 1)
        context = _report_context(result, cache, extra)
        result.report_md, result.report_html = write_pages(out, "report.j2", context)
        progress("report", 1, 1)
    write_json(
        {"timings": timings, "computed": cache.computed, "reused": cache.reused}, out / "run.json"
    )
    return result


# --------------------------------------------------------------------------- tables
def _write(tables: dict, out: Path, name: str, df: pd.DataFrame) -> None:
    tables[name] = df
    df.to_csv(out / f"{name}.csv", index=False)


def _build_tables(out, s, structure, banks, cal_summaries, rows, ps):
    tables: dict[str, pd.DataFrame] = {}
    extra: dict = {"signature_tables": {}, "delayed": {}}
    _write(tables, out, "table3_structure_selection", T.structure_comparison(structure))
    counts = {}
    undetectable = {}
    for noise_name, _ in NOISE_SETTINGS:
        table = read_calibration(banks[noise_name])[1]
        extra["signature_tables"][noise_name] = table
        undetectable[noise_name] = list(table.undetectable_faults)
        _write(
            tables, out, f"table4_signatures_{noise_name}", T.signature_comparison(table.to_frame())
        )
        nrows = [r for r in rows if r["noise_setting"] == noise_name]
        for number, (fault, paper) in zip(
            (5, 6), (("f3", T.PAPER_TABLE5), ("f15", T.PAPER_TABLE6)), strict=True
        ):
            show = [r for r in nrows if r["kind"] == "showcase" and r["fault"] == fault]
            if not show:
                continue
            group = list(table.group_of(fault).faults)
            df = T.delayed_table(show[0], group, paper)
            extra["delayed"][(number, noise_name)] = df
            _write(tables, out, f"table{number}_delayed_{fault}_{noise_name}", df)
        t7 = T.table7(rows, noise_name)
        _write(tables, out, f"table7_{noise_name}", t7)
        counts[noise_name] = T.counts(t7)
    indices = T.indices_table(rows)
    _write(tables, out, "indices_scenarios", indices)
    _write(tables, out, "false_detection", T.false_detection_table(indices))
    misses = T.miss_reasons(rows, undetectable)
    _write(tables, out, "misses", misses)
    for noise_name, _ in NOISE_SETTINGS:
        picked = set(tables[f"table7_{noise_name}"]["scenario"])
        sel = misses[(misses["noise"] == noise_name) & misses["scenario"].isin(picked)]
        _write(tables, out, f"table7_misses_{noise_name}", sel.reset_index(drop=True))
    showcase = pd.DataFrame(
        [
            {
                k: r[k]
                for k in (
                    "id",
                    "noise_setting",
                    "fault",
                    "t_from",
                    "detection_time",
                    "detection_method",
                    "detection_delay",
                    "group",
                    "group_members",
                    "isolated_threshold",
                    "isolation_time",
                    "most_probable",
                    "probability",
                    "confidence",
                    "p_one_time",
                )
            }
            for r in rows
            if r["kind"] == "showcase"
        ]
    )
    _write(tables, out, "showcase", showcase)
    big = pd.DataFrame(
        [
            {
                "fault": r["fault"],
                "noise": r["noise_setting"],
                "most_probable": r["most_probable"],
                "P": r["probability"],
                "CF": r["confidence"],
                "detection_delay": r["detection_delay"],
            }
            for r in rows
            if r["kind"] == "scenario" and r["mode"] == "abrupt-big"
        ]
    )
    _write(tables, out, "cf_big_abrupt", big)
    ps_rows = []
    for noise_name, res in ps.items():
        for mode, m in res["modes"].items():
            ps_rows.append(
                {
                    "noise": noise_name,
                    "mode": f"f14 {mode}",
                    "effect_X": m["effect_X"],
                    "effect_F": m["effect_F"],
                    "effect_Ps": m["effect_Ps_norm"],
                    "Ps_noise_std": res["noise_std_Ps"],
                    "S_Ps": res["threshold"],
                    "detected_with_Ps": m["detected"],
                    "delay_with_Ps": m["detection_delay"],
                    "alarms_before_onset": m["alarms_before_onset"],
                }
            )
    _write(tables, out, "f14_ps_observability", pd.DataFrame(ps_rows))
    cal = []
    for noise_name, summ in cal_summaries.items():
        th = summ["thresholds"]
        cal.append(
            {
                "noise": noise_name,
                "kappa": th.get("kappa"),
                "sigma_X": th["sigma"][0],
                "sigma_F": th["sigma"][1],
                "S_X0": th["thresholds"][0],
                "S_F0": th["thresholds"][1],
                "fault_free_alarms": summ["fault_free_alarms"],
                "fault_free_samples": summ["fault_free_samples"],
                "single_stage_ratio": summ.get("single_stage_ratio"),
                "outlier_tolerance": summ.get("outlier_tolerance"),
                "strength_interval_scale": summ.get("strength_interval_scale"),
            }
        )
    _write(tables, out, "thresholds", pd.DataFrame(cal))
    return tables, counts, extra


def _strength_tables(tables, out, s, rows, rows_fixed, sweeps, separability):
    """Tables of the strength sweep and of the fixed-strength comparison (in place)."""
    from ._strength_sweep import sweep_confusion, sweep_summary

    if rows_fixed:
        main = [r for r in rows if r["noise_setting"] == "noise-on"]
        comp = T.fault_model_comparison({s.model.fault_models: main, "fixed": rows_fixed})
        _write(tables, out, "fault_models_compared", comp)
    if not sweeps:
        return
    summary, by_strength = [], []
    for kind, df in sweeps.items():
        summary.append({"fault models": kind, **sweep_summary(df, separability)})
        grouped = df.groupby("strength")
        part = pd.DataFrame(
            {
                "right": grouped["right"].mean(),
                "median_size_error": grouped["size_error"].median(),
                "interval_coverage": grouped["in_interval"].mean(),
            }
        ).reset_index()
        part.insert(0, "fault models", kind)
        by_strength.append(part)
    _write(tables, out, "strength_sweep_summary", pd.DataFrame(summary))
    _write(tables, out, "strength_sweep_by_strength", pd.concat(by_strength, ignore_index=True))
    main = next(iter(sweeps))
    _write(tables, out, "strength_sweep_confusion", sweep_confusion(sweeps[main]).reset_index())
    runs = pd.concat([df.assign(fault_models=kind) for kind, df in sweeps.items()])
    _write(tables, out, "strength_sweep_runs", runs.reset_index(drop=True))


def _pressure_tables(tables, out, rows, rows_ps):
    """Table 7 of the bank with Ps' and the counts with and without it (in place)."""
    t7 = T.table7(rows_ps, WITH_PS)
    _write(tables, out, f"table7_{WITH_PS}", t7)
    without = T.counts(tables["table7_noise-on"])
    with_ps = T.counts(t7)
    rows_out = []
    for label, c in (("X, F", without), ("X, F, Ps'", with_ps)):
        row = {"outputs": label}
        for key, name in (
            ("detection_threshold", "detected (thresholds)"),
            ("isolation_threshold", "isolated (thresholds)"),
            ("fdi_probability", "found (probabilities)"),
        ):
            row[name] = f"{c[key]['count']}/{c['n_faults']}"
        rows_out.append(row)
    f14 = t7[t7["fault"] == "f14"]
    if len(f14):
        r = f14.iloc[0]
        rows_out[-1]["f14"] = f"{r['most_probable']} (P = {r['P']:.2f})" if r["P"] == r["P"] else ""
        base = tables["table7_noise-on"]
        b14 = base[base["fault"] == "f14"]
        if len(b14):
            rows_out[0]["f14"] = str(b14.iloc[0]["most_probable"])
    _write(tables, out, "table7_with_and_without_ps", pd.DataFrame(rows_out))


# --------------------------------------------------------------------------- figures
def _build_figures(out, s, bank0, banks, rows, paths, tables, progress):
    from nnfdi.workflows import residual_table

    figs = []
    fdir = out / "figures"
    show = [r for r in rows if r["kind"] == "showcase"]
    total = 2 + 3 * len(show)
    progress("figures", 0, total)
    record = read_record(paths["noise-off"]["validation"], s.discard_s)
    figs.append(
        F.validation_figure(residual_table(bank0, record), record, fdir / "fig02_validation.png")
    )
    done = 1
    for r in show:
        noise_name = r["noise_setting"]
        table = read_calibration(banks[noise_name])[1]
        group = list(table.group_of(r["fault"]).faults)
        paper = next((m for m in T.PAPER_GROUPS.values() if r["fault"] in m), ())
        labels = list(dict.fromkeys([*group, *[m for m in paper if m != "fault-free"]]))
        samples = pd.read_parquet(out / "results" / noise_name / f"{r['id']}-samples.parquet")
        stem = f"{r['id']}_{noise_name}"
        title = f"{r['id']} ({noise_name}); our group {', '.join(group)}"
        figs.append(
            F.residual_figure(
                samples,
                ["fault-free", *labels],
                r["thresholds"],
                "Residuals: " + title,
                fdir / f"residuals_{stem}.png",
                fault=r["fault"],
                winner=r["most_probable"],
            )
        )
        if r["fault"] in table.undetectable_faults:
            cmp = out / "results" / noise_name / f"{r['id']}-samples-compare.parquet"
            if cmp.exists():
                figs.append(
                    F.probability_figure(
                        pd.read_parquet(cmp),
                        ["fault-free", *labels],
                        r["fault"],
                        f"P and CF, {s.compare_scheme} scheme, T = {s.window_s:g} s: " + title,
                        fdir / f"probabilities-single-stage_{stem}.png",
                        winner=r.get("ss_most_probable"),
                    )
                )
        figs.append(
            F.probability_figure(
                samples,
                ["fault-free", *labels],
                r["fault"],
                f"P and CF, T = {s.window_s:g} s: " + title,
                fdir / f"probabilities_{stem}.png",
                winner=r["most_probable"],
            )
        )
        figs.append(
            F.trajectory_figure(
                samples,
                labels,
                r["fault"],
                f"(rho_1, rho_2), T = {s.window_s:g} s: " + title,
                fdir / f"trajectories_{stem}.png",
            )
        )
        done += 3
        progress("figures", done, total)
    figs.append(F.heatmap_figure(tables["indices_scenarios"], fdir / "scenarios_heatmap.png"))
    progress("figures", total, total)
    return figs


# --------------------------------------------------------------------------- report
def _flatten(d: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out += _flatten(v, f"{prefix}{k}.")
        else:
            out.append(f"{prefix}{k} = {v}")
    return out


def _rel(path: Path, out: Path) -> str:
    return Path(path).relative_to(out).as_posix()


def _headline(counts: dict) -> pd.DataFrame:
    """Table 7 counts, ours and the paper's, one row per noise setting."""
    head = []
    for noise_name, c in counts.items():
        n = c["n_faults"]
        ours = {
            f"{k} (ours)": f"{c[k]['count']}/{n} ({c[k]['percent']:.0f} %)"
            for k in _COUNT_KEYS
            if k in c
        }
        paper = {
            f"{k} (paper)": f"{c[k]['paper_count']}/{n} ({c[k]['paper_percent']:.0f} %)"
            for k in _COUNT_KEYS[:3]  # the paper has no combined scheme
        }
        head.append({"noise": noise_name, **ours, **paper})
    return pd.DataFrame(head)


def _indices_wide(ind: pd.DataFrame) -> pd.DataFrame | None:
    """The DAMADICS indices, one row per scenario and noise setting, a column per method."""
    if not len(ind):
        return None
    wide = ind.pivot_table(
        index=["scenario", "noise"],
        columns="method",
        values=list(INDEX_COLUMNS),
        aggfunc="first",
        dropna=False,
    )
    wide.columns = [f"{v} {m[:3]}" for v, m in wide.columns]
    return wide.reset_index()


def _measures_by_row(table: pd.DataFrame, key: str) -> pd.DataFrame:
    """A wide table with one row per ``key`` turned into one row per measure, in words."""

    def words(name: str) -> str:
        return " ".join(column_label(part) if "_" in part else part for part in name.split(" "))

    long = table.set_index(key).T
    long.index = [words(str(name)) for name in long.index]
    return long.rename_axis("measure").reset_index()


def _report_context(result: ReproductionResult, cache: StageCache, extra: dict) -> dict:
    """The variables of the report's template ``templates/report.j2`` (which holds the words)."""
    s, out, tables = result.settings, result.out_dir, result.tables
    noises = [noise_name for noise_name, _ in NOISE_SETTINGS]
    delayed = []
    for (number, noise_name), df in sorted(extra["delayed"].items()):
        cf, cfp = df.attrs.get("CF"), df.attrs.get("CF_paper_group")
        delayed.append(
            {
                "number": number,
                "noise": noise_name,
                "table": df,
                "t_end": df.attrs.get("t_end"),
                "tau": df.attrs.get("tau"),
                "cf": cf if cf is None else round(cf, 3),
                "cf_paper": cfp if cfp is None else round(cfp, 3),
            }
        )
    of_runs = ("residuals_", "probabilities", "trajectories_")  # the showcase runs' figures
    return {
        "title": "nnfdi reproduction",
        "preset": s.preset,
        "fingerprint": result.fingerprint,
        "noises": noises,
        "headline": _headline(result.counts),
        "tables": tables,
        "figures": {Path(p).name: _rel(p, out) for p in result.figures},
        "run_figures": [_rel(p, out) for p in result.figures if Path(p).name.startswith(of_runs)],
        "groups": {
            n: [
                f"{g.name} ({g.kind}): {', '.join(g.members)}"
                for g in extra["signature_tables"][n].groups_
            ]
            for n in noises
        },
        "delayed": delayed,
        "indices": _indices_wide(tables["indices_scenarios"]),
        "fault_models": (
            _measures_by_row(tables["fault_models_compared"], "fault models")
            if "fault_models_compared" in tables
            else None
        ),
        "sweep_strengths": s.sweep_strengths,
        "sweep_seeds": s.sweep_seeds,
        "ambiguity_ratio": f"{AMBIGUITY_RATIO:g}",
        "vote_window": f"{own_window(s.vote_window_s, s.window_s, DEFAULT_WINDOW_S):g}",
        "with_ps": WITH_PS,
        "settings": _flatten(s.to_dict()),
        "max_horizon_s": s.max_horizon_s,
        "timings": pd.DataFrame(
            [{"stage": k, "seconds (this call)": v} for k, v in result.timings.items()]
        ),
        "computed": list(cache.computed),
        "reused": list(cache.reused),
        "files": sorted(f"{k}.csv" for k in tables) + ["summary.json", "settings.json", "run.json"],
    }
