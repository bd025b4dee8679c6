"""Commands of the decision: ``calibrate``, ``signatures``, ``diagnose``, ``monitor``."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from nnfdi import defaults as D
from nnfdi.cli._app import (
    _json_default,
    _plain,
    _save_bank,
    _writable,
    app,
    err,
    handle_errors,
    load_bank,
    out,
    progress_bar,
    warn,
)
from nnfdi.cli._options import (
    CalibratedBankOpt,
    ChamberAgeOpt,
    ConfirmationOpt,
    MappingOpt,
    SeedOpt,
    StartOpt,
    VoteWindowOpt,
    WindowOpt,
    _check_window,
    _listed,
)
from nnfdi.defaults import DEFAULT_SCHEME, DEFAULT_START_S, DEFAULT_WINDOW_S


@app.command()
@handle_errors
def calibrate(
    bank: Annotated[Path, typer.Option("--bank", "-b", help="Bank directory (updated in place).")],
    kappa: Annotated[
        float, typer.Option("--kappa", help="Thresholds S = kappa * sigma.")
    ] = D.THRESHOLD_KAPPA,
    data: Annotated[
        Path | None,
        typer.Option("--data", "-d", help="Folder of records instead of simulating (fN columns)."),
    ] = None,
    seed: SeedOpt = 0,
    jobs: Annotated[
        int | None,
        typer.Option(
            "--jobs",
            "-j",
            help="Threads that simulate and diagnose the records [all cores].",
            min=1,
        ),
    ] = None,
    mapping: MappingOpt = None,
    holdout: Annotated[
        float | None,
        typer.Option(
            "--holdout",
            help="Composed bank: share of each fault-free record, at its end, kept out of the "
            "calibration for a false-alarm check. [default: "
            f"{D.PLANT_HOLDOUT:g}]",
        ),
    ] = None,
    synthetic_strengths: Annotated[
        str | None,
        typer.Option(
            "--synthetic-strengths",
            help="Composed bank: strengths of the synthetic faulty runs (fault-free records "
            "shifted by the simulator's fault effects), e.g. 0.25,0.5,0.75,1. [default: "
            f"{','.join(f'{v:g}' for v in D.SYNTHETIC_STRENGTHS)}]",
        ),
    ] = None,
) -> None:
    """Learn thresholds and the signature table (Table 4) and store them in the bank.

    A composed bank (nnfdi train --fault-effects) is calibrated on --data alone, whose
    fault-free records are enough: thresholds from their first part, signatures and
    tolerances from synthetic faulty runs, and a false-alarm check on their held-out end.
    """
    from nnfdi.nn import ComposedBank
    from nnfdi.plant_bank import describe_held_out_check
    from nnfdi.workflows import CalibrationSettings, calibrate_damadics_bank

    if not kappa > 0:
        raise ValueError(f"--kappa must be positive, got {kappa:g}")
    b = load_bank(bank)
    composed = isinstance(b, ComposedBank)
    if not composed and (holdout is not None or synthetic_strengths is not None):
        raise ValueError("--holdout and --synthetic-strengths apply to a composed bank")
    if mapping is not None and data is None:
        raise ValueError("--mapping applies to the files of --data")
    _writable(bank, directory=True)
    settings = CalibrationSettings(kappa=kappa, random_state=seed)
    options = {} if mapping is None else {"mapping": mapping}
    if holdout is not None:
        options["holdout"] = holdout
    if synthetic_strengths is not None:
        options["synthetic_strengths"] = _strengths(synthetic_strengths)
    with progress_bar("simulating calibration runs", enabled=not composed) as update:
        summary = calibrate_damadics_bank(b, settings, data=data, jobs=jobs, progress=update,
                                          **options)  # fmt: skip
    _save_bank(b, bank)
    out.print(escape(str(summary)), highlight=False)
    check = b.calibration.get("held_out_check") if composed else None
    if check:
        out.print(escape(describe_held_out_check(check)), highlight=False, soft_wrap=True)


def _strengths(text: str) -> tuple[float, ...]:
    return _listed(text, float, "--synthetic-strengths", "numbers")


@app.command()
@handle_errors
def signatures(
    bank: Annotated[Path, typer.Argument(help="Calibrated bank directory.")],
    csv: Annotated[Path | None, typer.Option("--csv", help="Also write Table 4 as CSV.")] = None,
) -> None:
    """Print the signature table (Table 4) and the groups of faults."""
    from nnfdi._io import write_table
    from nnfdi.fdi import read_calibration

    _writable(csv)
    detector, table, _ = read_calibration(load_bank(bank))
    if table is None:
        raise ValueError(f"{bank} has no signature table: run `nnfdi calibrate --bank {bank}`")
    out.print(
        f"thresholds (kappa {detector.kappa:g}): "
        + ", ".join(f"S_{k}0 = {s:.4g}" for k, s in zip(detector.outputs, detector.thresholds_,
                                                         strict=True)),
        highlight=False,
    )  # fmt: skip
    out.print(escape(table.to_text()), highlight=False)
    if csv is not None:
        write_table(table.to_frame().reset_index(), csv)


@app.command()
@handle_errors
def diagnose(
    bank: CalibratedBankOpt,
    data: Annotated[
        Path, typer.Option("--data", "-d", help="Record (.csv or .parquet), 1 s samples.")
    ],
    window: WindowOpt = DEFAULT_WINDOW_S,
    scheme: Annotated[
        str, typer.Option("--scheme", help="hierarchical, single-stage or combined.")
    ] = DEFAULT_SCHEME,
    confirmation: ConfirmationOpt = D.DETECTION_CONFIRMATION,
    out_path: Annotated[
        Path | None, typer.Option("--out", "-o", help="Write the per-sample table (.csv/.parquet).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    start: StartOpt = DEFAULT_START_S,
    mapping: Annotated[
        Path | None,
        typer.Option(
            "--mapping",
            help="TOML plant mapping (docs/plant-data.md): --data is the plant's own table.",
        ),
    ] = None,
    chamber_age: ChamberAgeOpt = 0.0,
    vote_window: VoteWindowOpt = None,
) -> None:
    """Detect and isolate faults in a record; print the diagnosis."""
    import json

    from nnfdi._io import write_table
    from nnfdi.damadics.inputs import read_table
    from nnfdi.workflows import diagnose_record

    if scheme not in ("hierarchical", "single-stage", "combined"):
        raise ValueError(f"--scheme must be hierarchical, single-stage or combined, not {scheme!r}")
    _check_window(window)
    _writable(out_path)
    b = load_bank(bank)
    if mapping is None:
        record = read_table(data, record=True)
    else:
        from nnfdi.plant_records import read_plant_record

        record = read_plant_record(data, mapping)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = diagnose_record(
            b, record, window=window, scheme=scheme, start_s=start, confirmation=confirmation,
            initial_chamber_age=chamber_age, vote_window=vote_window,
        )  # fmt: skip
    for w in caught:
        warn(str(w.message))
    if out_path is not None:
        write_table(result.table, out_path)
    d = result.diagnosis.to_dict()
    undecided = result.undecided()
    d["samples"] = int(result.n_samples)
    d["undecided"] = int(sum(undecided.values()))
    d["undecided_by_quality"] = undecided
    d["quality"] = result.to_dict()["quality"]  # the samples in each state, and the stretches
    if result.chamber_age is not None and len(result.chamber_age):
        d["chamber_age"] = float(result.chamber_age[-1])
        d["age_aware_since"] = result.age_aware_since
    if as_json:
        print(json.dumps(d, default=_json_default))
        return
    if d["detected"]:
        out.print(
            escape(
                f"fault detected at t = {d['detection_time']:g} s ({d['detection_method']}); "
                f"group {d.get('group_name') or ''} {{{', '.join(d['group'])}}}; "
                f"candidates {{{', '.join(d['candidates'])}}}"
            ),
            highlight=False,
        )
        iso = d["isolated_threshold"]
        since = f" (since {d['isolation_time']:g} s)" if iso else ""
        out.print(escape(f"isolated by thresholds: {iso or 'no'}{since}"), highlight=False)
        prob = d["probability"]
        conf = d["confidence"]
        leader = d["probability_leader"]
        kept = ""
        if leader not in (None, d["most_probable"]):
            kept = (f" (kept by the isolation vote: it led most often over the vote window; "
                    f"{leader} has the largest P at the last sample)")  # fmt: skip
        out.print(
            escape(
                f"most probable fault: {d['most_probable']}"
                + (f", P = {prob:.3f}" if prob is not None else "")
                + (f", CF = {conf:.3f}" if conf is not None else "")
                + kept
            ),
            highlight=False,
        )
        if d["strength"] is not None:
            growth = d["growth_per_hour"]
            out.print(
                escape(
                    f"estimated strength: {d['strength']:.2f} "
                    f"[{d['strength_low']:.2f}, {d['strength_high']:.2f}]"
                    + (f", growing {growth:+.3f} per hour" if growth is not None else "")
                ),
                highlight=False,
            )
        if len(d["ambiguous"]) > 1:
            named = ", ".join(
                f"{f} (P = {q:.3f})"
                for f, q in zip(d["ambiguous"], d["ambiguous_probabilities"], strict=True)
            )
            out.print(escape(f"cannot be told apart: {named}; CF below 0.5"), highlight=False)
    else:
        out.print("no fault detected (most probable: fault-free)")
    if d["undecided"]:
        reasons = "; ".join(f"{why} {n}" for why, n in undecided.items())
        out.print(escape(f"not decided (data quality): {d['undecided']} of {d['samples']} "
                         f"samples ({reasons})"), highlight=False)  # fmt: skip
    if "chamber_age" in d:
        since = d["age_aware_since"]
        deciding = (
            "the young plant's NNFM(0) decided throughout"
            if since is None
            else f"the age-aware NNFM(0) decided from t = {since:g} s"
        )
        out.print(f"estimated chamber age at the end: {d['chamber_age']:.2f}; {deciding}",
                  highlight=False)  # fmt: skip


@app.command()
@handle_errors
def monitor(
    bank: CalibratedBankOpt,
    input_path: Annotated[
        str, typer.Option("--input", help="CSV with a header (t,CV,P1,P2,T1,X,F); - for stdin.")
    ] = "-",
    window: WindowOpt = DEFAULT_WINDOW_S,
    scheme: Annotated[str, typer.Option("--scheme", help="Decision scheme.")] = DEFAULT_SCHEME,
    confirmation: ConfirmationOpt = D.DETECTION_CONFIRMATION,
    start: StartOpt = DEFAULT_START_S,
    valve: Annotated[str, typer.Option("--valve", help="Name of the valve in the events.")] = (
        "valve"
    ),
    events: Annotated[
        Path | None, typer.Option("--events", help="SQLite file of the alarm events (ISA-18.2).")
    ] = None,
    state: Annotated[
        Path | None,
        typer.Option(
            "--state",
            help="State file: resumed from when it exists (samples already done are skipped, "
            "so give the same input again after a crash), saved every --checkpoint-every "
            "samples and at the end.",
        ),
    ] = None,
    checkpoint_every: Annotated[
        int, typer.Option("--checkpoint-every", min=1, help="Samples between saves of --state.")
    ] = D.CHECKPOINT_EVERY,
    on_delay: Annotated[
        float | None, typer.Option("--on-delay", help="Seconds a condition holds before its alarm.")
    ] = None,
    off_delay: Annotated[
        float | None, typer.Option("--off-delay", help="Seconds clear before an alarm returns.")
    ] = None,
    chamber_age: ChamberAgeOpt = 0.0,
    vote_window: VoteWindowOpt = None,
) -> None:
    """Diagnose CSV rows as they arrive; print a line whenever the decision or an alarm changes.

    stdout has the decision lines, the alarm events (``t=... s: alarm: ...``) and, for a
    bank with an age-aware NNFM(0), the line of its handover, only;
    with --events the events also go to an SQLite file, with --state the monitor can be
    killed and restarted without losing or repeating an event. A line that cannot be a
    sample (wrong number of fields, not a number, a time that is not finite, does not
    increase or is off the 1 s grid) is skipped with a warning on stderr naming it, and
    the run goes on; the decision engine takes its time as an absent sample. A last line
    without a newline at its end is incomplete and ignored. At the end of the input, on
    Ctrl-C or SIGTERM the state is saved and a summary line goes to stderr; the exit code
    is 0 at the end of the input, 130 on Ctrl-C or SIGTERM.
    """
    import signal

    from nnfdi.workflows import MonitorSummary, monitor_stream

    _check_window(window)
    alarm_settings = {
        name: value
        for name, value in (("on_delay_s", on_delay), ("off_delay_s", off_delay))
        if value is not None
    }
    stream, close = _open_input(input_path)
    summary = MonitorSummary()

    def stop(signum, frame):  # a service manager's SIGTERM: save the state, then exit
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        lines = monitor_stream(
            load_bank(bank), stream, window=window, scheme=scheme, start_s=start,
            confirmation=confirmation, on_problem=warn, summary=summary, valve=valve,
            events=events, state=state, checkpoint_every=checkpoint_every,
            alarm_settings=alarm_settings or None, initial_chamber_age=chamber_age,
            vote_window=vote_window,
        )  # fmt: skip
        for line in lines:
            print(line, flush=True)
    except KeyboardInterrupt:
        err.print(_plain(summary.describe("interrupted")), highlight=False)
        raise typer.Exit(code=130) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
        close()
    err.print(_plain(summary.describe("end of input")), highlight=False)


def _open_input(path: str):
    """The monitor's input as text (UTF-8, a byte-order mark dropped, bad bytes replaced).

    Returns the stream and a function that closes it (stdin is left open).
    """
    import io

    from nnfdi._io import file_operation

    if path == "-":
        buffer = getattr(sys.stdin, "buffer", None)
        if buffer is None:  # a text-only stdin (an embedding program)
            return sys.stdin, lambda: None
        stream = io.TextIOWrapper(buffer, encoding="utf-8-sig", errors="replace")
        return stream, stream.detach
    with file_operation("read", path):
        if Path(path).is_dir():
            raise IsADirectoryError(21, "Is a directory", path)
        stream = open(path, encoding="utf-8-sig", errors="replace")  # noqa: SIM115
    return stream, stream.close
