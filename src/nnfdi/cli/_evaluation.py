"""Commands of the evaluation: ``sweep``, ``reproduce``, ``real-data``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from nnfdi.cli._app import (
    _fail,
    _print_frame,
    _save_bank,
    _writable,
    app,
    handle_errors,
    note,
    out,
    progress_bar,
    stage_progress,
)
from nnfdi.cli._options import (
    CalibratedBankOpt,
    JobsOpt,
    RecordsOpt,
    SchedulerOpt,
    SeedOpt,
    StartOpt,
    VoteWindowOpt,
    WindowOpt,
    _campaign,
    _check_window,
)
from nnfdi.defaults import DEFAULT_START_S, DEFAULT_WINDOW_S


def _shares(overview):
    """:func:`~nnfdi.evaluation.sweep.sweep_overview` as printed: shares in %."""
    shown = overview.copy()
    for column in ("detected", "right", "named", "in interval", "not decided"):
        shown[column] = [f"{100 * v:.0f} %" if v == v else "" for v in overview[column]]
    shown["size error"] = [f"{v:.3f}" if v == v else "" for v in overview["size error"]]
    return shown


@app.command()
@handle_errors
def sweep(
    bank: CalibratedBankOpt,
    out_dir: Annotated[
        Path, typer.Option("--out", "-o", help="Output folder (runs.parquet, summary, figures).")
    ],
    faults: Annotated[
        str, typer.Option("--faults", help="Faults to run: all (the bank's) or a list f1,f7,...")
    ] = "all",
    strengths: Annotated[
        str,
        typer.Option("--strengths", help="Fault strengths: a list 0.2,0.5 or start:stop:step."),
    ] = "0.1:1:0.1",
    onsets: Annotated[
        str, typer.Option("--onsets", help="Abrupt fault onsets (s): a list or start:stop:step.")
    ] = "900",
    seeds: Annotated[
        int, typer.Option("--seeds", min=1, help="Noise seeds per grid point (the intervals).")
    ] = 3,
    noise: Annotated[str, typer.Option("--noise", help="Transducer noise: on, off or both.")] = (
        "on"
    ),
    after: Annotated[
        float, typer.Option("--after", help="Length of each run after its onset (s).")
    ] = 600.0,
    window: WindowOpt = DEFAULT_WINDOW_S,
    vote_window: VoteWindowOpt = None,
    start: StartOpt = DEFAULT_START_S,
    jobs: JobsOpt = 1,
    scheduler: SchedulerOpt = "local",
    cache: Annotated[
        str | None,
        typer.Option(
            "--cache", help="Finished runs: a folder or an fsspec URL (default OUT/cache)."
        ),
    ] = None,
    no_cache: Annotated[bool, typer.Option("--no-cache", help="Run every run again.")] = False,
    retries: Annotated[
        int, typer.Option("--retries", min=0, help="Further attempts of a failed run.")
    ] = 1,
    seed: SeedOpt = 0,
) -> None:
    """Evaluate a calibrated bank on a grid of faults x strengths x onsets x seeds x noise.

    Writes OUT/runs.parquet (one row per run: detection, isolation, delays, the size
    estimate, the DAMADICS indices), a summary with confidence intervals over seeds, and
    figures. A rerun reuses the finished runs; a failed run is retried, then reported.
    """
    from nnfdi.evaluation.sweep import run_sweep, sweep_overview

    _check_window(window)
    _writable(out_dir, directory=True)
    with _campaign(jobs, scheduler) as client, progress_bar("sweep") as update:
        res = run_sweep(
            bank, faults, strengths, onsets, seeds, noise, out_dir, jobs=1, scheduler=client,
            cache=False if no_cache else cache, after_s=after, window_s=window, start_s=start,
            retries=retries, random_state=seed, progress=update, vote_window=vote_window,
        )  # fmt: skip
    note(escape(res.campaign.report()))
    if len(res.table):
        _print_frame(_shares(sweep_overview(res.table)), "what the sweep found, by fault")
    figures = ", ".join(p.name for p in res.figures)
    out.print(escape(f"runs: {res.paths['runs']}; summary: {res.paths['summary_csv']}; "
                     f"figures: {figures}"), highlight=False)  # fmt: skip
    if res.failures:
        raise typer.Exit(code=1)


@app.command()
@handle_errors
def reproduce(
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="Output folder (cache and report).")],
    quick: Annotated[
        bool, typer.Option("--quick", help="Smaller records, fewer epochs, same code path.")
    ] = False,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", help="Worker processes.", min=1)
    ] = None,
    bank: Annotated[
        Path | None, typer.Option("--bank", "-b", help="Use this trained bank instead of training.")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Recompute every cached stage.")] = False,
    scheduler: SchedulerOpt = "local",
    records: RecordsOpt = None,
) -> None:
    """Reproduce the seed paper on our simulator and models; score the 44 scenarios."""
    from nnfdi.evaluation import full_settings, quick_settings
    from nnfdi.evaluation import reproduce as run_reproduction

    _writable(out_dir, directory=True)
    jobs = jobs or (quick_settings() if quick else full_settings()).jobs
    with _campaign(jobs, scheduler) as client, stage_progress() as update:
        result = run_reproduction(out_dir, quick=quick, jobs=jobs, bank=bank, force=force,
                                  progress=update, scheduler=client, records=records)  # fmt: skip
    out.print(escape(f"report: {result.report_html} (and {result.report_md.name}, "
                     f"{result.summary_json.name})"), highlight=False)  # fmt: skip
    table = Table("noise", "detected (thresholds)", "isolated (thresholds)",
                  "found (probabilities)", "named (ambiguous set; ours only)",
                  title="Table 7 counts: ours (paper)")  # fmt: skip

    def cell(c: dict, paper: bool = True) -> str:
        ours = f"{c['count']}/{n} ({c['percent']:.0f} %)"
        return f"{ours} ({c['paper_percent']:.0f} %)" if paper else ours

    for noise, counts in result.counts.items():
        n = counts["n_faults"]
        table.add_row(
            escape(str(noise)),
            cell(counts["detection_threshold"]),
            cell(counts["isolation_threshold"]),
            cell(counts["fdi_probability"]),
            # the paper names no ambiguous set: ours alone
            cell(counts["fdi_probability_named"], paper=False)
            if "fdi_probability_named" in counts
            else "",
        )
    out.print(table)
    stages = ", ".join(f"{k} {v:.0f} s" for k, v in result.timings.items())
    note(f"stages: {escape(stages)}")


@app.command("real-data")
@handle_errors
def real_data(
    data: Annotated[Path, typer.Option("--data", "-d", help="The DAMADICS reference data folder.")],
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="Output folder (report).")],
    fault_effects: Annotated[
        Path | None, typer.Option("--fault-effects", help="Simulator bank (nnfdi train).")
    ] = None,
    train_effects: Annotated[
        bool, typer.Option("--train-effects", help="Train one with the defaults into OUT/effects.")
    ] = False,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Workers to train.", min=1)] = 2,
    seed: SeedOpt = 0,
) -> None:
    """Evaluate on the real Lublin data of actuator 3 (report in OUT/real_data.md)."""
    from nnfdi.evaluation.real_data import evaluate_lublin, summary_table

    if fault_effects is None and not train_effects:
        _fail("no simulator bank: give --fault-effects BANK (nnfdi train) or --train-effects")
    _writable(out_dir, directory=True)
    if fault_effects is None:
        import nnfdi

        fault_effects = out_dir / "effects"
        _save_bank(nnfdi.train("all", jobs=jobs), fault_effects)
    with stage_progress() as update:
        result = evaluate_lublin(data, fault_effects, out=out_dir, random_state=seed,
                                 progress=update)  # fmt: skip
    _print_frame(summary_table(result), title="Lublin actuator 3: ours (published)")
    for t in result["targets"]:
        note(escape(f"{'met' if t['met'] else 'NOT met'}: {t['target']} ({t['figure']})"))
    note(escape(f"report: {out_dir / 'real_data.md'}"))
