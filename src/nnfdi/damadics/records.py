"""Simulated records for training and calibrating the models of behaviour.

NNFM(0) learns from fault-free records and NNFM(i) from records in which
fault f_i acts from t = 0 at its training strength (paper §3.3-3.4). Each
record is driven by one excitation: the DGen sinusoids, random-phase
multisines or random CV steps (:mod:`nnfdi.damadics.excitation`). Seeds are
derived from a base seed, the fault, the purpose and the record index, so
that training, calibration and test records never share noise or inputs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np
import pandas as pd

from nnfdi import defaults as D
from nnfdi import schema
from nnfdi.damadics.excitation import multisine_inputs, random_step_inputs
from nnfdi.damadics.faults import STRENGTH_GRID, FaultProfile, fault_info
from nnfdi.damadics.inputs import InputSignals, dgen_inputs
from nnfdi.damadics.simulator import simulate
from nnfdi.schema import (
    CHAMBER_AGE_COLUMN,
    KNOWN_OUTPUTS,
    OUTPUT_COLUMNS,
    PRESSURE_COLUMN,
    STRENGTH_COLUMN,
)

__all__ = [
    "DEFAULT_EXCITATIONS",
    "ageing_records",
    "EXCITATIONS",
    "PURPOSES",
    "RecordSettings",
    "fault_records",
    "graded_fault_records",
    "record_columns",
    "record_frame",
    "record_seed",
    "with_pressure",
]

EXCITATIONS = ("dgen", "multisine", "steps")
#: Records per model when ``RecordSettings.excitations`` is None, by noise on/off: the
#: project's default (``nnfdi.defaults.EXCITATIONS``) for both.
DEFAULT_EXCITATIONS = {True: D.EXCITATIONS, False: D.EXCITATIONS}
PURPOSES = ("train", "calibrate", "test")
#: Outputs a model of the actuator may estimate: X, F and the chamber-pressure Ps'.
OUTPUTS = KNOWN_OUTPUTS
#: Shortest kept part of a strength segment [s]: below it lags and taps leave almost no row.
MIN_SEGMENT_S = 60.0


@dataclass(frozen=True)
class RecordSettings:
    """How the records of one model are generated.

    Parameters
    ----------
    duration_s : float
        Length of each record [s] before the start-up is discarded; longer
        noisy records lower NNFM(0)'s residual at a proportional training
        time (docs/models.md).
    excitations : tuple of str or None
        One record per entry, from ``"dgen"``, ``"multisine"``, ``"steps"``.
        None (the default) gives ``DEFAULT_EXCITATIONS[noise]``: one DGen
        record. Noisy records of the same excitation differ in their noise
        (noise-free DGen records would repeat each other). The DGen sinusoids
        are the conditions the benchmark's FDI runs in; a second noisy DGen
        record (the ``accurate`` preset) lowers NNFM(0)'s flow residual on
        fresh noise at about three times the training time (twice the
        samples, and early stopping comes later). Adding multisines makes the
        models general over the operating range at 2-3 times the training
        time and a little accuracy on DGen (figures in docs/models.md).
    noise : bool
        Transducer noise on or off.
    discard_s : float
        Start-up transient dropped from each record [s] (the rod is at rest
        for the first seconds).
    random_state : int
        Base seed.
    reference_records : int
        Records of NNFM(0) per entry of ``excitations`` when ``noise`` is on,
        each with its own noise (:meth:`for_reference`); the faulty models get
        one. NNFM(0)'s residuals set the thresholds: a second noisy record
        lowers its flow residual on fresh noise (docs/models.md). Noise-free
        records of one excitation would repeat each other, so without noise
        NNFM(0) gets one too.
    ageing_records : int
        The same for the records of the age-aware NNFM(0)
        (:meth:`for_ageing`, :func:`ageing_records`), which has every age of
        the chamber to learn.
    """

    duration_s: float = D.RECORD_DURATION_S
    excitations: tuple[str, ...] | None = None
    noise: bool = True
    discard_s: float = 20.0
    random_state: int = 0
    reference_records: int = D.REFERENCE_RECORDS
    ageing_records: int = D.AGEING_RECORDS

    def __post_init__(self) -> None:
        if self.excitations is None:
            object.__setattr__(self, "excitations", DEFAULT_EXCITATIONS[bool(self.noise)])
        elif isinstance(self.excitations, str):
            raise ValueError(
                f"excitations must be a sequence of names, got the string {self.excitations!r}"
            )
        else:
            object.__setattr__(self, "excitations", tuple(self.excitations))
        unknown = [e for e in self.excitations if e not in EXCITATIONS]
        if unknown or not self.excitations:
            raise ValueError(
                f"excitations must be a non-empty subset of {EXCITATIONS}, got {self.excitations}"
            )
        if not self.duration_s > self.discard_s >= 0:
            raise ValueError(
                f"need duration_s > discard_s >= 0, got {self.duration_s} and {self.discard_s}"
            )
        for name in ("reference_records", "ageing_records"):
            n = getattr(self, name)
            if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
                raise ValueError(f"{name} must be an int >= 1, got {n!r}")
            object.__setattr__(self, name, int(n))

    def to_dict(self) -> dict:
        """Plain-data form (for the model bank's data settings)."""
        d = asdict(self)
        d["excitations"] = list(self.excitations)
        return d

    def for_reference(self) -> RecordSettings:
        """The settings of NNFM(0)'s records: each excitation ``reference_records`` times.

        With noise off, or ``reference_records`` 1, these settings themselves.
        """
        if not self.noise or self.reference_records == 1:
            return self
        repeated = tuple(e for e in self.excitations for _ in range(self.reference_records))
        return replace(self, excitations=repeated, reference_records=1)

    def for_ageing(self) -> RecordSettings:
        """The settings of the age-aware NNFM(0)'s records: each excitation
        ``ageing_records`` times (noise-free: once)."""
        return replace(self, reference_records=self.ageing_records).for_reference()


def record_columns(outputs=OUTPUT_COLUMNS) -> list[str]:
    """Columns of a record for models of the outputs ``outputs``: t, CV, P1, P2, T1, outputs."""
    return list(schema.record_columns(outputs))


def record_frame(simulated: pd.DataFrame, outputs=OUTPUTS) -> pd.DataFrame:
    """A record from a simulation: t, CV, P1, P2, T1 and ``outputs``.

    Parameters
    ----------
    simulated : DataFrame
        Output of ``simulate``; for Ps' it must be ``extended`` (its column
        ``Ps_norm`` becomes ``Ps``).
    outputs : sequence of str, default ("X", "F", "Ps")

    Returns
    -------
    DataFrame
    """
    df = simulated.rename(columns={"Ps_norm": PRESSURE_COLUMN})
    columns = record_columns(outputs)
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(
            f"the simulation lacks column(s) {missing} (Ps' needs simulate(..., extended=True))"
        )
    return df[columns]


def with_pressure(simulated: pd.DataFrame, extended: bool = False) -> pd.DataFrame:
    """A simulation with the record column ``Ps`` (Ps') after F.

    Parameters
    ----------
    simulated : DataFrame
        Output of ``simulate(..., extended=True)``.
    extended : bool, default False
        Keep the other internal signals (else only the record and fault columns).

    Returns
    -------
    DataFrame
    """
    if "Ps_norm" not in simulated.columns:
        raise ValueError("Ps' needs simulate(..., extended=True)")
    from .simulator import EXTENDED_COLUMNS

    df = simulated.copy()
    df.insert(list(df.columns).index("F") + 1, PRESSURE_COLUMN, df["Ps_norm"].to_numpy())
    if not extended:
        df = df.drop(columns=[c for c in EXTENDED_COLUMNS if c in df.columns])
    return df


def record_seed(random_state: int, fault_number: int, purpose: str, index: int) -> int:
    """Seed of one record, distinct for every (base seed, fault, purpose, index)."""
    if purpose not in PURPOSES:
        raise ValueError(f"purpose must be one of {PURPOSES}, got {purpose!r}")
    seq = np.random.SeedSequence([int(random_state), int(fault_number), PURPOSES.index(purpose),
                                  int(index)])  # fmt: skip
    return int(seq.generate_state(1)[0])


def _excitation(kind: str, duration_s: float, seed: int) -> InputSignals:
    if kind == "dgen":
        return dgen_inputs()
    if kind == "multisine":
        return multisine_inputs(duration_s, seed)
    return random_step_inputs(duration_s, seed)


def fault_records(
    fault_number: int,
    settings: RecordSettings | None = None,
    strength: float | None = None,
    purpose: str = "train",
    n_jobs: int | None = None,
) -> list[pd.DataFrame]:
    """Records for the model of fault ``fault_number`` (0 = fault-free).

    Parameters
    ----------
    fault_number : int
        0 for the fault-free behaviour, i for fault f_i (active from t = 0).
    settings : RecordSettings, optional
        Durations, excitations, noise and base seed.
    strength : float, optional
        Fault strength (default: the fault's training strength, 0.75 where it
        has abrupt modes and 1.0 otherwise), in the DGen direction.
    purpose : {"train", "calibrate", "test"}
        Selects disjoint seeds.
    n_jobs : int or None
        Threads that simulate the records side by side (the simulator's kernel
        releases the GIL); None or 1: one after the other. Same records.

    Returns
    -------
    list of DataFrame
        One per excitation, columns ``t, CV, P1, P2, T1, X, F, Ps``, the
        start-up dropped.
    """
    settings = settings or RecordSettings()
    profiles = []
    if fault_number != 0:
        info = fault_info(fault_number)
        s = info.training_strength if strength is None else strength
        profiles = [FaultProfile(info.label, s, onset_s=0.0)]

    def one(index: int) -> pd.DataFrame:
        kind = settings.excitations[index]
        seed = record_seed(settings.random_state, fault_number, purpose, index)
        df = _record(settings, kind, settings.duration_s, profiles, seed)
        df.attrs.update({"excitation": kind, "fault_number": fault_number, "seed": seed})
        return df

    indices = range(len(settings.excitations))
    threads = min(int(n_jobs or 1), len(indices))
    if threads <= 1:
        return [one(i) for i in indices]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=threads) as pool:
        return list(pool.map(one, indices))


def _record(settings, kind, duration_s, profiles, seed, held_gas_ratio=None):
    """One simulated record of ``settings``' noise, the start-up dropped."""
    df = simulate(
        duration_s,
        profiles,
        _excitation(kind, duration_s, seed),
        noise=settings.noise,
        seed=seed,
        extended=True,
        held_gas_ratio=held_gas_ratio,
    )
    return record_frame(df[df["t"] >= settings.discard_s]).reset_index(drop=True)


def ageing_records(settings: RecordSettings | None = None, purpose: str = "train"):
    """Records of the fault-free plant at many chamber ages, for an age-aware NNFM(0).

    Each record of ``settings`` (one per excitation, as :func:`fault_records` gives
    NNFM(0)) is cut into ``AGEING_SEGMENTS`` segments, each of a plant held at one age
    (``simulate(held_gas_ratio=...)``). The ages of all the segments are evenly spaced
    over [0, ``AGEING_MAX_AGE``] and dealt to the segments in an order drawn from the
    records' seed, so that every record sees young and old plants. Ages change at
    200 s boundaries.

    Parameters
    ----------
    settings : RecordSettings, optional
        Durations, excitations, noise and base seed.
    purpose : {"train", "calibrate", "test"}
        Selects disjoint seeds.

    Returns
    -------
    list of DataFrame
        Columns ``t, CV, P1, P2, T1, X, F, Ps`` and ``strength``, the chamber
        age of each sample (``nnfdi.damadics.simulator.chamber_age``), the
        start-up dropped.
    """
    from nnfdi.damadics.simulator import CHUNK_STEPS, STEPS_PER_SECOND, gas_ratio_at_age

    settings = settings or RecordSettings()
    chunk_s = CHUNK_STEPS / STEPS_PER_SECOND
    n_seg = D.AGEING_SEGMENTS
    segment_s = chunk_s * max(int(settings.duration_s / n_seg // chunk_s), 1)
    n_records = len(settings.excitations)
    ages = np.linspace(0.0, D.AGEING_MAX_AGE, n_seg * n_records)
    # the order of the ages has a seed of its own (index 999: no record's)
    shuffle = np.random.default_rng(record_seed(settings.random_state, 0, purpose, 999))
    ages = ages[shuffle.permutation(ages.size)]
    out = []
    for index, kind in enumerate(settings.excitations):
        seed = record_seed(settings.random_state, 0, purpose, index)
        own = ages[index * n_seg : (index + 1) * n_seg]
        schedule = [(k * segment_s, float(gas_ratio_at_age(a))) for k, a in enumerate(own)]
        df = _record(settings, kind, settings.duration_s, [], seed, held_gas_ratio=schedule)
        segment = np.minimum((df["t"].to_numpy() // segment_s).astype(int), n_seg - 1)
        df[STRENGTH_COLUMN] = own[segment]
        df.attrs.update({"excitation": kind, "fault_number": 0, "seed": seed, "ages": list(own)})
        out.append(df)
    return out


def graded_fault_records(
    fault_number: int,
    settings: RecordSettings | None = None,
    strengths=STRENGTH_GRID,
    ramp: bool = True,
    purpose: str = "train",
    aged: bool = False,
    ramp_share: float = 1.0,
) -> list[pd.DataFrame]:
    """Records for a strength-aware model of fault ``fault_number``.

    For every excitation of ``settings``, the record length ``duration_s`` is
    shared (in whole seconds) among one segment per strength of ``strengths`` (the fault acts
    from t = 0 at that constant strength) and, with ``ramp``, one more
    segment in which the strength rises linearly from 0 to 1 over the
    segment. Each segment is a separate simulation with its own noise seed,
    so no regressor row spans two strengths.

    Parameters
    ----------
    fault_number : int >= 1
        The fault f_i.
    settings : RecordSettings, optional
        Durations, excitations, noise and base seed.
    strengths : sequence of float in (0, 1], default ``STRENGTH_GRID``
        The constant strengths, in the DGen direction.
    ramp : bool, default True
        Add the ramp segment.
    ramp_share : float in (0, 1], default 1.0
        Share of the ramp segment over which the strength rises from 0 to 1;
        it then holds at 1. The training of a bank passes the training share
        of its split (``nnfdi.defaults.FRACTIONS``): the split takes each
        record's blocks in turn, and a ramp over the whole segment leaves its
        top strengths to the validation and test blocks alone, where a fault
        that changes regime there (f16's supply below 120 kPa from 0.8) ends
        the training by early stopping before it has learnt the rest.
    purpose : {"train", "calibrate", "test"}
        Selects disjoint seeds.
    aged : bool, default False
        Records for an age-aware model (``NARXModel(age_input=True)``): each
        segment is of a plant held at one chamber age
        (``simulate(held_gas_ratio=...)``), the ages of all the segments
        evenly spaced over [0, ``AGEING_MAX_AGE``] and dealt to them in an
        order drawn from the records' seed, and a ``chamber_age`` column. The
        records have the young plant's seeds, and so its inputs.

    Returns
    -------
    list of DataFrame
        One per segment, columns ``t, CV, P1, P2, T1, X, F, Ps, strength`` (the
        unsigned strength fs(t)), and ``chamber_age`` with ``aged``, the
        start-up of each segment dropped.
    """
    settings = settings or RecordSettings()
    info = fault_info(fault_number)
    levels = [float(s) for s in strengths]
    if not levels or any(not 0.0 < s <= 1.0 for s in levels):
        raise ValueError(f"strengths must be a non-empty sequence in (0, 1], got {strengths!r}")
    if not 0.0 < float(ramp_share) <= 1.0:
        raise ValueError(f"ramp_share must be in (0, 1], got {ramp_share!r}")
    n_segments = len(levels) + int(bool(ramp))
    segment_s = float(np.floor(settings.duration_s / n_segments))  # whole sampling periods
    if segment_s < settings.discard_s + MIN_SEGMENT_S:
        need = n_segments * (settings.discard_s + MIN_SEGMENT_S)
        raise ValueError(
            f"duration_s = {settings.duration_s:g} s is too short for the {n_segments} "
            f"strength segments of a strength-aware model: each needs discard_s + "
            f"{MIN_SEGMENT_S:g} s, so at least {need:g} s"
        )
    profiles = [FaultProfile(info.label, s, onset_s=0.0) for s in levels]
    if ramp:
        ramp_s = float(ramp_share) * segment_s
        profiles.append(FaultProfile(info.label, 1.0, onset_s=0.0, ramp_s=ramp_s))
    ages = None
    if aged:
        from nnfdi.damadics.simulator import gas_ratio_at_age

        n_records = len(profiles) * len(settings.excitations)
        ages = np.linspace(0.0, D.AGEING_MAX_AGE, n_records)
        # the order of the ages has a seed of its own (index 998: no record's)
        shuffle = np.random.default_rng(record_seed(settings.random_state, fault_number,
                                                    purpose, 998))  # fmt: skip
        ages = ages[shuffle.permutation(n_records)]
    out = []
    for index, kind in enumerate(settings.excitations):
        for j, profile in enumerate(profiles):
            # the aged plant's records share the young ones' seeds, and so their inputs: an
            # age-aware model then has the young model's pressure predictors, which the
            # streaming kernel's history holds across the handover
            seed = record_seed(settings.random_state, fault_number, purpose, 1000 * (index + 1) + j)
            age = None if ages is None else float(ages[index * len(profiles) + j])
            held = None if age is None else float(gas_ratio_at_age(age))
            df = _record(settings, kind, segment_s, [profile], seed, held_gas_ratio=held)
            df[STRENGTH_COLUMN] = profile.strength_at(df["t"].to_numpy())
            if age is not None:
                df[CHAMBER_AGE_COLUMN] = age
            df.attrs.update(
                {"excitation": kind, "fault_number": fault_number, "seed": seed,
                 "strength": "ramp" if profile.ramp_s else profile.strength,
                 **({} if age is None else {"chamber_age": age})}
            )  # fmt: skip
            out.append(df)
    return out
