"""Calibration of a bank: thresholds, signatures and the decision's tolerances.

Holds ``CalibrationSettings``, ``calibration_runs`` (the simulated faulty runs),
``calibrate_damadics_bank`` (in place, with its summary), ``calibrate`` (a calibrated copy,
``nnfdi.calibrate``) and ``training_records`` (NNFM(0)'s training records, had again for the
training envelope).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

from nnfdi import defaults as D
from nnfdi.damadics.faults import FaultProfile, fault_info, profile_for_mode
from nnfdi.damadics.records import (
    RecordSettings,
    fault_records,
    record_columns,
    record_frame,
    record_seed,
)
from nnfdi.damadics.simulator import SimulationConfig, simulate_many
from nnfdi.fdi.base import bank_outputs
from nnfdi.workflows._settings import PLANT_HOLDOUT, SYNTHETIC_STRENGTHS
from nnfdi.workflows._training import _records_from_table, read_records


@dataclass(frozen=True)
class CalibrationSettings:
    """Records simulated for thresholds and signatures (never the training seeds).

    Parameters
    ----------
    kappa : float
        Thresholds S_k0 = kappa * sigma_k.
    confirmation : int
        Detection confirmation of the diagnoses that learn the decision's tolerances (the
        one the bank will be diagnosed with; ``nnfdi.fdi.Diagnoser``).
    fault_free : RecordSettings
        Fault-free records for sigma_k (purpose "calibrate").
    run_duration_s, onset_s : float
        Length of each faulty run and its fault onset [s], DGen inputs.
    modes : bool
        Besides the training strength, also run the fault's benchmark modes
        (abrupt small/medium/big, incipient).
    strengths : tuple of float
        For a bank of strength-aware models, the constant strengths of the
        faulty runs (instead of the training strength): a fault's signature
        is learnt over its whole range, so that threshold isolation never
        drops it because its size differs.
    incipient_ramp_s : float
        Development time used for incipient runs: DGen's 86400 s ramps are
        compressed so that the run sees the fault grow to full strength.
    noise : bool or None
        Noise of the faulty runs; None takes the bank's training setting.
    min_count : int
        Exceeding samples needed for a signature entry.
    single_stage_window_s, single_stage_margin : float
        Window and margin of :func:`learn_single_stage_ratio`.
    random_state : int
    """

    kappa: float = D.THRESHOLD_KAPPA
    confirmation: int = D.DETECTION_CONFIRMATION
    fault_free: RecordSettings = field(
        default_factory=lambda: RecordSettings(duration_s=1500.0, excitations=("dgen", "dgen"))
    )
    run_duration_s: float = 900.0
    onset_s: float = 300.0
    modes: bool = True
    strengths: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    incipient_ramp_s: float = 500.0
    noise: bool | None = None
    min_count: int = 1
    single_stage_window_s: float = 50.0
    single_stage_margin: float = 1.5
    random_state: int = 0


def calibration_runs(
    fault_numbers: Iterable[int], strengths: dict[int, float], settings: CalibrationSettings,
    noise: bool, graded: bool = False,
) -> list[tuple[str, SimulationConfig]]:  # fmt: skip
    """The faulty runs of :func:`calibrate_damadics_bank`: (fault label, config) pairs.

    Each fault runs at its training strength (``strengths``, default 0.75 or
    1.0), or with ``graded`` at every strength of ``settings.strengths``;
    then, with ``settings.modes``, in each of its benchmark modes.
    """
    runs = []
    for number in fault_numbers:
        info = fault_info(number)
        if graded:
            levels = [float(v) for v in settings.strengths]
        else:
            levels = [strengths.get(number) or info.training_strength]
        profiles = [FaultProfile(info.label, v, onset_s=settings.onset_s) for v in levels]
        if settings.modes:
            for mode in info.modes:
                ramp = settings.incipient_ramp_s if mode == "incipient" else None
                profiles.append(profile_for_mode(info.label, mode, settings.onset_s, ramp))
        for index, profile in enumerate(profiles):
            seed = record_seed(settings.random_state, number, "calibrate", 10 + index)
            runs.append(
                (info.label, SimulationConfig(settings.run_duration_s, (profile,), None, noise,
                                              seed, extended=True, name=f"{info.label}-run{index}"))
            )  # fmt: skip
    return runs


def calibrate_damadics_bank(
    bank,
    settings: CalibrationSettings | None = None,
    data: str | Path | None = None,
    jobs: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    holdout: float = PLANT_HOLDOUT,
    synthetic_strengths: Iterable[float] = SYNTHETIC_STRENGTHS,
    mapping=None,
    scheduler=None,
    records: str | Path | None = None,
):
    """Learn thresholds and the signature table of a bank and store them in it.

    Parameters
    ----------
    bank : ModelBank or ComposedBank
        Trained bank; ``bank.calibration`` is updated in place.
    settings : CalibrationSettings, optional
        kappa and the records to simulate.
    data : path, optional
        A folder of records (see :func:`read_records`) instead of simulating:
        fault-free ones for the thresholds, faulty ones (with their ``fN``
        column) for the signatures. A :class:`~nnfdi.nn.ComposedBank` needs it
        and takes fault-free records only (:func:`calibrate_plant_bank`).
    jobs : int, optional
        Simulation threads (default all cores), and the threads of this process
        that diagnose the calibration records.
    progress : callable, optional
        ``progress(done, total)`` while simulating.
    holdout, synthetic_strengths
        For a ComposedBank, see :func:`calibrate_plant_bank`.
    mapping : path or PlantMapping, optional
        The files of ``data`` are the plant's own (see :func:`read_records`).
    scheduler : None, "local", address or distributed.Client, optional
        Simulate the faulty runs as Dask tasks (``simulate_many``'s
        ``scheduler``; ``jobs`` then counts worker processes). None: threads.
    records : folder or fsspec URL, optional
        The tasks write the faulty runs' records there as Parquet
        (:func:`nnfdi.campaign.simulate_records`) and return their
        addresses; they are read back from there. A folder the workers share,
        or an object store (``s3://bucket/prefix``). The runs are then tasks
        (``scheduler``; None: in this process, or a local cluster of ``jobs``
        processes). None: the records come back from the simulations.
        The calibration is the same either way.

    Returns
    -------
    CalibrationSummary

    Notes
    -----
    The training envelope (``nnfdi.fdi.TrainingEnvelope``) is fitted on the
    NNFM(0) training records (simulated again from the bank's settings, or read
    again from the folder it was trained on when that is still there) and the
    fault-free calibration records.
    """
    from nnfdi.nn import ComposedBank

    settings = settings or CalibrationSettings()
    if isinstance(bank, ComposedBank):
        if data is None:
            raise ValueError(
                "a composed plant bank is calibrated on the plant's fault-free records, not on "
                "the simulator's: give them (data; nnfdi calibrate --data FOLDER)"
            )
        from nnfdi.plant_bank import calibrate_plant_bank

        return calibrate_plant_bank(bank, data, settings, holdout=holdout,
                                    strengths=synthetic_strengths, mapping=mapping,
                                    jobs=jobs)  # fmt: skip
    faulty_numbers = [f for f in bank.fault_numbers if f != 0]
    columns = record_columns(bank_outputs(bank))
    # the records diagnosed, and those simulated here, on threads of this process, whatever
    # runs the faulty runs' simulations
    threads = calibration_threads(jobs)
    if data is not None:
        table = read_records(data, bank_outputs(bank), mapping=mapping)
        free = [r[columns] for r, _ in table.get(0, [])]
        if not free:
            raise ValueError(f"{data}: no fault-free record for the thresholds")
        faulty = {
            f"f{f}": [(r[columns], onset) for r, onset in table[f]]
            for f in faulty_numbers
            if f in table
        }
        if faulty_numbers and not faulty:
            raise ValueError(
                f"{data}: fault-free records only; the signature table needs faulty runs. "
                "A bank whose NNFM(0) comes from these plant records and whose faulty models "
                "take a simulator bank's fault effects (nnfdi train --data FOLDER "
                "--fault-effects SIMBANK) calibrates on them"
            )
    else:
        trained_noise = bank.settings.get("data", {}).get("noise", True)
        noise = trained_noise if settings.noise is None else settings.noise
        free_settings = RecordSettings(**{**settings.fault_free.to_dict(), "noise": noise,
                                          "excitations": tuple(settings.fault_free.excitations),
                                          "random_state": settings.random_state})  # fmt: skip
        free = fault_records(0, free_settings, purpose="calibrate", n_jobs=threads)
        strengths = {m.fault_number: m.strength for m in bank.models if m.fault_number}
        graded = getattr(bank, "strength_grid", None) is not None
        runs = calibration_runs(faulty_numbers, strengths, settings, noise, graded)
        configs = [cfg for _, cfg in runs]
        if records is None:
            frames = simulate_many(configs, n_jobs=jobs, progress=progress, scheduler=scheduler)
        else:
            from nnfdi.campaign import read_record, simulate_records

            urls = simulate_records(configs, records, jobs=jobs, scheduler=scheduler,
                                    progress=progress)  # fmt: skip
            frames = [read_record(url) for url in urls]
        faulty: dict[str, list] = {}
        constant = []  # runs at one known strength, for the size intervals
        for (label, cfg), rec in zip(runs, frames, strict=True):
            rec = record_frame(rec, bank_outputs(bank))
            faulty.setdefault(label, []).append((rec, cfg.faults[0].onset_s))
            if cfg.faults[0].ramp_s == 0:
                constant.append((label, rec, cfg.faults[0].strength, cfg.faults[0].onset_s))
    training = training_records(bank, n_jobs=threads)
    summary = _calibrate_with(
        bank, free, faulty, settings, training,
        strength_runs=constant if data is None else None,
        # a noise-free simulation holds a blocked rod's X exactly: no signal is frozen there
        frozen_signals=noise if data is None else True,
        n_jobs=threads,
    )  # fmt: skip
    bank.calibration["settings"] = {
        "kappa": settings.kappa,
        "source": str(data) if data is not None else "simulator",
        "run_duration_s": settings.run_duration_s,
        "onset_s": settings.onset_s,
        "modes": settings.modes,
        "strengths": list(settings.strengths),
        "incipient_ramp_s": settings.incipient_ramp_s,
        "random_state": settings.random_state,
        "envelope_training_records": len(training),
    }
    return summary


def calibration_threads(jobs: int | None) -> int:
    """Threads of this process that a calibration diagnoses on: ``jobs``, or all cores."""
    return (os.cpu_count() or 1) if jobs is None else int(jobs)


def _calibrate_with(bank, free, faulty, settings, training, strength_runs, frozen_signals,
                    n_jobs=None):  # fmt: skip
    """``nnfdi.fdi.calibrate`` with the settings' kappa, counts and single stage; the
    envelope over the NNFM(0) training records and the fault-free ones."""
    from nnfdi.fdi import calibrate

    columns = record_columns(bank_outputs(bank))
    return calibrate(
        bank,
        free,
        faulty,
        kappa=settings.kappa,
        min_count=settings.min_count,
        confirmation=settings.confirmation,
        write=True,
        window=settings.single_stage_window_s,
        single_stage_margin=settings.single_stage_margin,
        strength_runs=strength_runs,
        frozen_signals=frozen_signals,
        envelope_records=[r[columns] for r in training] + list(free),
        n_jobs=n_jobs,
    )


def training_records(bank, n_jobs: int | None = None) -> list:
    """The records NNFM(0) of a bank was trained on, as far as they can be had again.

    Simulated records are simulated again from the bank's settings (the same seeds give
    the same records); records read from a folder are read again when the folder is
    still there, cut at the holdout of a plant bank. A ComposedBank gives its plant
    bank's. Returns an empty list when they cannot be had (unknown settings, a folder
    gone). ``n_jobs`` threads simulate them (``fault_records``).
    """
    from nnfdi.nn import ComposedBank

    if isinstance(bank, ComposedBank):
        bank = bank.plant_bank
    data = (getattr(bank, "settings", None) or {}).get("data") or {}
    outputs = bank_outputs(bank)
    source = data.get("source")
    if source == "simulator":
        names = set(RecordSettings.__dataclass_fields__)
        try:
            settings = RecordSettings(**{k: v for k, v in data.items() if k in names})
            if "reference_records" not in data:  # a bank from before NNFM(0) had records of its own
                settings = replace(settings, reference_records=1)
            return fault_records(0, settings.for_reference(), n_jobs=n_jobs)
        except (TypeError, ValueError):
            return []
    if source is None or not Path(source).exists():
        return []
    try:
        mapping = None
        if data.get("mapping") is not None:
            import tempfile

            from nnfdi.plant_records import PlantMapping

            with tempfile.TemporaryDirectory() as folder:
                toml = Path(folder) / "mapping.toml"
                toml.write_text(data["mapping"], encoding="utf-8")
                mapping = PlantMapping.from_toml(toml)
        table = read_records(source, outputs, mapping=mapping)
    except (OSError, ValueError):
        return []
    records = _records_from_table(0, table, outputs=outputs)
    holdout = float(data.get("holdout") or 0.0)
    if not holdout:
        return records
    from nnfdi.plant_bank import split_holdout

    return [split_holdout(r, holdout)[0] for r in records]


def calibrate(bank, settings: CalibrationSettings | None = None, data: str | Path | None = None,
              jobs: int | None = None, mapping=None, scheduler=None,
              records: str | Path | None = None):  # fmt: skip
    """A calibrated copy of a bank: thresholds, signatures and tolerances (``nnfdi calibrate``).

    Parameters
    ----------
    bank : ModelBank or ComposedBank
        A trained bank; it is not changed.
    settings : CalibrationSettings, optional
        The simulated calibration records (ignored with ``data``).
    data : path, optional
        A folder of records to calibrate on instead of simulating (needed by a
        ComposedBank, whose fault-free plant records are enough:
        :func:`calibrate_plant_bank`).
    jobs : int, optional
        Simulation threads (default all cores), and the threads that diagnose
        the calibration records.
    mapping : path or PlantMapping, optional
        The files of ``data`` are the plant's own (see :func:`read_records`).
    scheduler : None, "local", address or distributed.Client, optional
        Where the calibration runs are simulated (:func:`calibrate_damadics_bank`).
    records : folder or fsspec URL, optional
        Where those runs' tasks write their records (:func:`calibrate_damadics_bank`).

    Returns
    -------
    ModelBank
        The calibrated copy; ``bank.calibration["fdi"]`` holds what was learnt
        (:func:`nnfdi.fdi.read_calibration` reads it back). Use
        :func:`calibrate_damadics_bank` to calibrate in place and get the
        summary.
    """
    import copy

    from nnfdi.nn import ComposedBank, ModelBank

    if not isinstance(bank, ModelBank | ComposedBank):
        raise TypeError(f"calibrate needs a ModelBank or ComposedBank, got {type(bank).__name__}")
    calibrated = copy.deepcopy(bank)
    calibrate_damadics_bank(calibrated, settings, data=data, jobs=jobs, mapping=mapping,
                            scheduler=scheduler, records=records)  # fmt: skip
    return calibrated
