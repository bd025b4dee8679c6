"""Commands of the models: ``train``, ``bank-info``, ``select-structure``, ``residuals``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from nnfdi import defaults as D
from nnfdi.cli._app import (
    _json_default,
    _print_frame,
    _save_bank,
    _writable,
    app,
    handle_errors,
    load_bank,
    note,
    out,
    progress_bar,
)
from nnfdi.cli._options import (
    JobsOpt,
    MappingOpt,
    NoiseOpt,
    SchedulerOpt,
    SeedOpt,
    _campaign,
    _listed,
)

FaultModelsOpt = Annotated[
    str | None,
    typer.Option(
        "--fault-models",
        help="strength: each faulty model covers its fault's whole range and the diagnosis "
        "estimates the size; fixed: the paper's models at one strength. Default: the "
        "library's (strength).",
    ),
]


def _structure(text: str) -> tuple[int, ...]:
    sizes = _listed(text, int, "--structure", "integers")
    if not sizes or min(sizes) < 1:
        raise ValueError(f"--structure needs at least one positive layer size, got {text!r}")
    return sizes


@app.command()
@handle_errors
def train(
    out_path: Annotated[Path, typer.Option("--out", "-o", help="Directory to write the bank to.")],
    faults: Annotated[
        str, typer.Option("--faults", help="Faulty models: all, none or a list f1,f3,...")
    ] = "all",
    structure: Annotated[
        str | None,
        typer.Option(
            "--structure",
            help="Hidden units per layer (the paper's 6,3,2 is 6,3). "
            f"[default: {','.join(map(str, D.HIDDEN_LAYER_SIZES))}]",
        ),
    ] = None,
    noise: NoiseOpt = True,
    seed: SeedOpt = 0,
    jobs: JobsOpt = 1,
    scheduler: SchedulerOpt = "local",
    data: Annotated[
        Path | None,
        typer.Option("--data", "-d", help="Folder of records to train on instead of simulating."),
    ] = None,
    preset: Annotated[
        str,
        typer.Option(
            "--preset",
            help="fast (the defaults) or accurate (every model the mean of 5 networks per "
            "output on two records; about ten times slower). The options below override it.",
        ),
    ] = "fast",
    duration: Annotated[
        float | None,
        typer.Option(
            "--duration",
            help=f"Length of each simulated record [s]. [default: {D.RECORD_DURATION_S:g}]",
        ),
    ] = None,
    excitations: Annotated[
        str | None,
        typer.Option(
            "--excitations",
            help="Records per model: dgen, multisine, steps (a list). "
            f"[default: {','.join(D.EXCITATIONS)}]",
        ),
    ] = None,
    mode: Annotated[
        str | None, typer.Option("--mode", help="Residual mode: series-parallel or parallel.")
    ] = None,
    flow_from_position: Annotated[
        bool | None,
        typer.Option(
            "--flow-from-position/--no-flow-from-position",
            help="The flow network also takes the position X(t).",
        ),
    ] = None,
    pressure_taps: Annotated[
        int | None,
        typer.Option(
            "--pressure-taps",
            min=0,
            help="Past samples of the one-step predictors of P1, P2 (0: no predictors). "
            f"[default: {D.PRESSURE_TAPS}]",
        ),
    ] = None,
    restarts: Annotated[
        int | None,
        typer.Option(
            "--restarts",
            min=1,
            help=f"Networks trained per output (see --combine-restarts). [default: {D.N_RESTARTS}]",
        ),
    ] = None,
    combine_restarts: Annotated[
        str | None,
        typer.Option(
            "--combine-restarts",
            help="best: keep the lowest validation MSE; mean: average all restarts. "
            f"[default: {D.COMBINE_RESTARTS}]",
        ),
    ] = None,
    reference_restarts: Annotated[
        int | None,
        typer.Option(
            "--reference-restarts",
            min=1,
            help="Networks per output of NNFM(0), whose residuals set the thresholds, "
            f"averaged (at least --restarts). [default: {D.REFERENCE_N_RESTARTS}]",
        ),
    ] = None,
    reference_records: Annotated[
        int | None,
        typer.Option(
            "--reference-records",
            min=1,
            help="Noisy records of NNFM(0) per excitation, each with its own noise. "
            f"[default: {D.REFERENCE_RECORDS}]",
        ),
    ] = None,
    reference_pressure_taps: Annotated[
        int | None,
        typer.Option(
            "--reference-pressure-taps",
            min=0,
            help="Past samples of NNFM(0)'s pressure predictors on noisy records "
            f"(at least --pressure-taps). [default: {D.REFERENCE_PRESSURE_TAPS}]",
        ),
    ] = None,
    reference_ageing: Annotated[
        bool | None,
        typer.Option(
            "--reference-ageing/--no-reference-ageing",
            help="Also an age-aware NNFM(0), for the servomotor chamber that DABLib ages over "
            "long runs: the diagnosis estimates the age online, and the age-aware model takes "
            "over from NNFM(0) at --age-handover; simulated records only (a plant's records "
            f"train none). [default: {'on' if D.REFERENCE_AGEING else 'off'}]",
            show_default=False,
        ),
    ] = None,
    age_handover: Annotated[
        float | None,
        typer.Option(
            "--age-handover",
            min=0.0,
            max=1.0,
            help="Chamber age from which the age-aware NNFM(0) and its thresholds replace "
            "NNFM(0), trained on the young plant; 0: the age-aware model is NNFM(0) from the "
            f"start. [default: {D.AGE_HANDOVER:g}]",
        ),
    ] = None,
    fault_ageing: Annotated[
        bool | None,
        typer.Option(
            "--fault-ageing/--no-fault-ageing",
            help="With the age-aware NNFM(0) and strength-aware faulty models, an age-aware "
            "twin of each faulty model, which takes over with it; while a fault is present, "
            "the diagnosis estimates the chamber age from them. [default: "
            f"{'on' if D.FAULT_AGEING else 'off'}]",
            show_default=False,
        ),
    ] = None,
    fault_models: FaultModelsOpt = None,
    outputs: Annotated[
        str | None,
        typer.Option(
            "--outputs",
            help="Outputs the models estimate: X,F (the benchmark's) or X,F,Ps "
            "(adds the chamber-pressure transducer Ps', which f14 acts on).",
        ),
    ] = None,
    fault_effects: Annotated[
        Path | None,
        typer.Option(
            "--fault-effects",
            help="With --data (a plant's records, fault-free ones enough): a bank trained on "
            "the simulator whose fault effects the plant's own NNFM(0) takes on, "
            "r_i = r_0,plant + (r_i,sim - r_0,sim); faults with faulty records in --data get "
            "their own models. Writes a composed bank.",
        ),
    ] = None,
    mapping: MappingOpt = None,
    effect_reference: Annotated[
        str,
        typer.Option(
            "--effect-reference",
            help="With --fault-effects: what a fault's effect is taken against: zero-strength "
            "(the simulator's strength-aware faulty model at strength 0) or fault-free (the "
            "simulator's NNFM(0)).",
        ),
    ] = "zero-strength",
    holdout: Annotated[
        float | None,
        typer.Option(
            "--holdout",
            help="With --fault-effects: share of each fault-free record, at its end, that "
            "NNFM(0) is not trained on; its residuals there are reported. [default: "
            f"{D.PLANT_HOLDOUT:g}]",
        ),
    ] = None,
) -> None:
    """Train the model bank NNFM(0) and NNFM(i) (records simulated unless --data).

    The defaults are those of the library (nnfdi.defaults); --preset accurate is slower and
    more accurate on noisy records. With --data FOLDER --fault-effects SIMBANK, NNFM(0) is
    trained on the plant's fault-free records and the faulty models are composed with the
    simulator bank's fault effects (docs/plant-data-models.md).
    """
    from nnfdi.plant_bank import describe_held_out
    from nnfdi.workflows import (
        parse_faults,
        parse_outputs,
        train_damadics_bank,
        training_settings,
    )

    _writable(out_path, directory=True)
    if fault_effects is not None and data is None:
        raise ValueError("--fault-effects needs --data: the plant's records to train NNFM(0) on")
    if fault_effects is not None and out_path.resolve() == fault_effects.resolve():
        raise ValueError(
            f"--out {out_path} is the --fault-effects bank: write the plant's bank elsewhere"
        )
    if holdout is not None and fault_effects is None:
        raise ValueError("--holdout applies with --fault-effects (a plant's bank)")
    if mapping is not None and data is None:
        raise ValueError("--mapping applies to the files of --data")
    if data is not None and (reference_ageing or age_handover is not None or fault_ageing):
        raise ValueError(
            "--reference-ageing, --age-handover and --fault-ageing apply to simulated records: "
            "a plant's records train no age-aware models"
        )
    n_models = 1 + len(parse_faults(faults))
    model, records = training_settings(
        preset,
        noise=noise,
        random_state=seed,
        outputs=None if outputs is None else parse_outputs(outputs),
        hidden_layer_sizes=None if structure is None else _structure(structure),
        residual_mode=mode,
        flow_from_position=flow_from_position,
        pressure_taps=pressure_taps,
        n_restarts=restarts,
        combine_restarts=combine_restarts,
        reference_restarts=reference_restarts,
        reference_records=reference_records,
        reference_pressure_taps=reference_pressure_taps,
        reference_ageing=reference_ageing,
        age_handover=age_handover,
        fault_ageing=fault_ageing,
        fault_models=fault_models,
        duration_s=duration,
        excitations=None
        if excitations is None
        else tuple(e for e in excitations.replace(" ", "").split(",") if e),
    )
    if fault_effects is not None:
        n_models = 1  # at most: NNFM(0) and the faults of --data are trained, the rest composed
    with (
        _campaign(jobs, scheduler) as client,
        progress_bar(f"training {n_models} models") as update,
    ):
        bank = train_damadics_bank(
            faults, model, records, data=data, jobs=jobs, random_state=seed,
            progress=lambda done, total, label: update(done, total),
            fault_effects=fault_effects, mapping=mapping, effect_reference=effect_reference,
            scheduler=client, **({} if holdout is None else {"holdout": holdout}),
        )  # fmt: skip
    _save_bank(bank, out_path)
    if fault_effects is None:
        note(f"wrote a bank of {len(bank)} models to {escape(str(out_path))}")
        _print_frame(_bank_table(bank), "model bank", shared_caption="every model")
        return
    note(
        f"wrote a composed bank of {len(bank)} models to {escape(str(out_path))}: "
        f"{len(bank.plant_bank)} trained on {escape(str(data))}, "
        f"{len(bank.composed_faults)} composed with the fault effects of "
        f"{escape(str(fault_effects))}"
    )
    figures = bank.settings["plant"]["held_out_residuals"]
    if figures is not None:
        note(escape(describe_held_out(figures)))
    _print_composed(bank, str(out_path))


#: Shorter headers of the bank tables (``bank-info --json`` keeps ``bank_summary``'s names),
#: so that a bank with age-aware twins fits 160 columns, one line per model.
_BANK_HEADERS = {
    "pressure_taps": "taps",
    "combine_restarts": "combine",
    "strength_breaks": "breaks",
}


def _bank_table(bank):
    """``bank_summary(bank)`` with the headers of the printed table."""
    from nnfdi.workflows import bank_summary

    return bank_summary(bank).rename(columns=_BANK_HEADERS)


@app.command("bank-info")
@handle_errors
def bank_info(
    bank: Annotated[Path, typer.Argument(help="Bank directory.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Describe a bank: per model fault, strength, structure, epochs, stop reason, MSEs."""
    import json

    from nnfdi.nn import ComposedBank
    from nnfdi.workflows import bank_summary

    b = load_bank(bank)
    if isinstance(b, ComposedBank):
        if as_json:
            print(json.dumps(_composed_info(b), indent=2, default=_json_default))
            return
        _print_composed(b, str(bank))
        return
    df = bank_summary(b)
    if as_json:
        rows = json.loads(df.to_json(orient="records"))
        calibrated = "fdi" in b.calibration
        print(json.dumps({"residual_mode": b.residual_mode, "calibrated": calibrated,
                          "models": rows}, indent=2))  # fmt: skip
        return
    calibrated = "calibrated" if "fdi" in b.calibration else "not calibrated"
    _print_frame(df.rename(columns=_BANK_HEADERS), f"{bank} ({b.residual_mode}, {calibrated})",
                 shared_caption="every model")  # fmt: skip


def _composed_info(bank) -> dict:
    """``bank-info --json`` of a ComposedBank: the composition and both sub-banks."""
    import json

    from nnfdi.workflows import bank_summary

    def rows(frame):
        return json.loads(frame.to_json(orient="records"))

    plant = bank.settings.get("plant", {})
    effects = bank.settings.get("fault_effects", {})
    return {
        "kind": "composed",
        "residual_mode": bank.residual_mode,
        "calibrated": "fdi" in bank.calibration,
        "models": rows(bank_summary(bank)),
        "clip_inputs": bank.clip_inputs,
        "effect_input_range": {
            name: [float(lo), float(hi)]
            for name, lo, hi in zip(("CV", "P1", "P2", "T1"), *bank.effect_input_range, strict=True)
        },
        "plant": {"source": plant.get("source"), "models": rows(bank_summary(bank.plant_bank))},
        "fault_effects": {
            "source": effects.get("source"),
            "models": rows(bank_summary(bank.effect_bank)),
        },
        "held_out_residuals": plant.get("held_out_residuals"),
        "held_out_check": bank.calibration.get("held_out_check"),
    }


def _print_composed(bank, name: str) -> None:
    """The composition of a ComposedBank, its two banks and its held-out figures."""
    import numpy as np

    from nnfdi.plant_bank import describe_held_out, describe_held_out_check

    calibrated = "calibrated" if "fdi" in bank.calibration else "not calibrated"
    plant = bank.settings.get("plant", {})
    effects = bank.settings.get("fault_effects", {})
    every = "every model"
    _print_frame(_bank_table(bank), f"{name}: composed bank ({bank.residual_mode}, {calibrated})",
                 shared_caption=every)  # fmt: skip
    plant_title = f"plant bank, trained on {plant.get('source', '?')}"
    _print_frame(_bank_table(bank.plant_bank), plant_title, shared_caption=every)
    effects_title = f"fault-effect bank, from {effects.get('source', '?')}"
    _print_frame(_bank_table(bank.effect_bank), effects_title, shared_caption=every)
    lo, hi = bank.effect_input_range
    clipped = [
        f"{n} [{a:.4g}, {b:.4g}]"
        for n, a, b in zip(("CV", "P1", "P2", "T1"), lo, hi, strict=True)
        if np.isfinite(a) or np.isfinite(b)
    ]
    if clipped:
        out.print(
            escape("the simulator's models see the inputs clipped to " + ", ".join(clipped)),
            highlight=False,
            soft_wrap=True,
        )
    if plant.get("held_out_residuals"):
        out.print(
            escape(describe_held_out(plant["held_out_residuals"])), highlight=False, soft_wrap=True
        )
    if bank.calibration.get("held_out_check"):
        out.print(escape(describe_held_out_check(bank.calibration["held_out_check"])),
                  highlight=False, soft_wrap=True)  # fmt: skip


@app.command("select-structure")
@handle_errors
def select_structure(
    structures: Annotated[
        list[str] | None,
        typer.Option("--structures", help="Candidates, e.g. --structures 6,3 --structures 10,8."),
    ] = None,
    extra: Annotated[
        list[str] | None, typer.Argument(help="More candidates (6,3 10,8 ...).")
    ] = None,
    out_path: Annotated[
        Path | None, typer.Option("--out", "-o", help="Write the table (CSV).")
    ] = None,
    noise: NoiseOpt = False,
    seed: SeedOpt = 0,
    duration: Annotated[float, typer.Option("--duration", help="Record length [s].")] = 2000.0,
    jobs: JobsOpt = 1,
    scheduler: SchedulerOpt = "local",
) -> None:
    """Train candidate structures of NNFM(0) and print our Table 3.

    One network per output and one DGen record, as `nnfdi train` trains the faulty models.
    """
    from nnfdi._io import write_table
    from nnfdi.damadics.records import RecordSettings
    from nnfdi.workflows import ModelSettings, structure_selection_table

    _writable(out_path)
    texts = [*(structures or []), *(extra or [])] or ["6,3", "10,8", "21,12", "26,26"]
    cands = [_structure(t) for t in texts]
    records = RecordSettings(
        duration_s=duration, excitations=("dgen",), noise=noise, random_state=seed
    )
    model = ModelSettings()  # as `nnfdi train` trains
    with _campaign(jobs, scheduler) as client, progress_bar("training structures") as update:
        result = structure_selection_table(cands, model, records, random_state=seed, jobs=1,
                                           scheduler=client, progress=update)  # fmt: skip
    table = result.table.drop(columns=["hidden_layer_sizes"], errors="ignore")
    if out_path is not None:
        write_table(table, out_path)
    _print_frame(table, f"structure selection (selected: {(*map(int, result.selected), 2)})")


@app.command("train-banks")
@handle_errors
def train_banks(
    spec: Annotated[
        Path,
        typer.Option(
            "--banks",
            help="TOML file: [defaults] and one [banks.NAME] table per bank (docs/campaigns.md).",
        ),
    ],
    out_dir: Annotated[
        Path, typer.Option("--out", "-o", help="Folder of the banks' folders (and of the cache).")
    ],
    jobs: JobsOpt = 1,
    scheduler: SchedulerOpt = "local",
    cache: Annotated[
        str | None,
        typer.Option("--cache", help="Finished models: a folder or an fsspec URL [OUT/cache]."),
    ] = None,
    no_cache: Annotated[bool, typer.Option("--no-cache", help="Train every model again.")] = False,
    retries: Annotated[
        int, typer.Option("--retries", min=0, help="Further attempts of a failed model.")
    ] = 0,
) -> None:
    """Train several banks as one campaign: every model of every bank is a task."""
    from nnfdi.campaign import read_bank_specs
    from nnfdi.campaign import train_banks as run_campaign

    _writable(out_dir, directory=True)
    specs = read_bank_specs(spec)
    with _campaign(jobs, scheduler) as client, progress_bar("training banks") as update:
        result = run_campaign(specs, out_dir, jobs=1, scheduler=client, retries=retries,
                              cache=False if no_cache else cache, progress=update)  # fmt: skip
    note(escape(result.report()))
    if not result.ok:
        raise typer.Exit(code=1)


@app.command()
@handle_errors
def residuals(
    bank: Annotated[Path, typer.Option("--bank", "-b", help="Bank directory.")],
    data: Annotated[Path, typer.Option("--data", "-d", help="Record (.csv or .parquet).")],
    out_path: Annotated[Path, typer.Option("--out", "-o", help="Output table (.csv or .parquet).")],
    mode: Annotated[
        str | None, typer.Option("--mode", help="series-parallel or parallel (default: bank's).")
    ] = None,
) -> None:
    """Estimates X_hat_i, F_hat_i and residuals rX_i, rF_i of every model over a record."""
    from nnfdi._io import write_table
    from nnfdi.damadics.inputs import read_table
    from nnfdi.damadics.records import record_columns
    from nnfdi.workflows import residual_table

    if mode is not None and mode not in ("series-parallel", "parallel"):
        raise ValueError(f"--mode must be series-parallel or parallel, got {mode!r}")
    _writable(out_path)
    b = load_bank(bank)
    record = read_table(data, record=True)
    missing = [c for c in record_columns(b.outputs) if c not in record.columns]
    if missing:
        raise ValueError(f"{data}: missing column(s) {', '.join(missing)}")
    table = residual_table(b, record, mode)
    write_table(table, out_path)
    note(f"wrote residuals of {len(b)} models over {len(table)} samples to {escape(str(out_path))}")
