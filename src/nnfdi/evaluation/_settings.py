"""Global settings of a reproduction run, with quick and full presets."""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from nnfdi.damadics.records import RecordSettings
from nnfdi.evaluation._strength_sweep import SWEEP_STRENGTHS
from nnfdi.workflows import CalibrationSettings, ModelSettings

__all__ = [
    "NOISE_SETTINGS",
    "ReproductionSettings",
    "STAGE_CODE",
    "ShowcaseScenario",
    "code_fingerprint",
    "fingerprint",
    "full_settings",
    "quick_settings",
    "smoke_settings",
]

#: The two noise settings of every run: (name, transducer noise on).
NOISE_SETTINGS = (("noise-off", False), ("noise-on", True))

_MODELS = ("nnfdi.damadics", "nnfdi.nn", "nnfdi.workflows", "nnfdi._io")
_DECISION = (*_MODELS, "nnfdi.fdi")
#: The code behind each kind of stage of ``reproduce`` (modules, or packages with all their
#: modules): a stage's fingerprint covers their source and the package version, so that
#: changing any of them makes the stage stale.
STAGE_CODE = {
    "records": ("nnfdi.damadics", "nnfdi._io"),
    "models": _MODELS,
    "calibration": _DECISION,
    "diagnosis": (*_DECISION, "nnfdi.evaluation._runs", "nnfdi.evaluation._decisions"),
    "sweep": (*_DECISION, "nnfdi.evaluation._strength_sweep"),
    "observability": ("nnfdi.damadics", "nnfdi.evaluation._observability"),
    "figures": (*_DECISION, "nnfdi.evaluation"),
}


@dataclass(frozen=True)
class ShowcaseScenario:
    """One of the paper's three showcase runs (paper §5).

    Parameters
    ----------
    name : str
        Short name used in file names (``"f3-incipient"``).
    fault : str
        ``"f1"`` .. ``"f19"``.
    onset_s : float
        Fault onset [s].
    strength : float
        Maximal fault strength (the paper does not give it).
    ramp_s : float
        Development time [s]; 0 for an abrupt fault (the paper does not give it).
    duration_s : float
        Record length [s] (the paper's runs last 1000 s).
    """

    name: str
    fault: str
    onset_s: float
    strength: float
    ramp_s: float
    duration_s: float = 1000.0

    @property
    def mode(self) -> str:
        """``"incipient"`` when the fault ramps, else ``"abrupt"``."""
        return "incipient" if self.ramp_s > 0 else "abrupt"


def _model(**changes) -> ModelSettings:
    """The project's model defaults (``nnfdi.defaults``) with some changes; the fingerprint
    and the report hold every value, so a change of the defaults shows in both."""
    return ModelSettings(**changes)


def _default_showcase() -> tuple[ShowcaseScenario, ...]:
    return (
        ShowcaseScenario("f3-incipient", "f3", 487.0, 1.0, 500.0),
        ShowcaseScenario("f15-abrupt", "f15", 451.0, 0.75, 0.0),
        ShowcaseScenario("f5-incipient", "f5", 302.0, 1.0, 500.0),
    )


@dataclass(frozen=True)
class ReproductionSettings:
    """Every global setting of :func:`nnfdi.evaluation.reproduce`.

    Parameters
    ----------
    preset : str
        Name of the preset the settings came from (``"quick"``, ``"full"``, ...).
    model : ModelSettings
        Structure, regressors, residual mode and training of every model.
    records : RecordSettings
        Training records of each model (simulated).
    strengths : dict
        Fault number -> training strength; empty for the defaults (0.75 where
        the fault has abrupt modes, 1.0 otherwise).
    structures : tuple of tuple of int
        Candidate hidden-layer sizes of NNFM(0) for Table 3.
    structure_records : RecordSettings
        Records of the structure-selection runs.
    structure_epochs : int
        Epoch limit of the structure-selection runs.
    structure_tol : float
        Relative tolerance on the validation MSE for choosing the structure.
    calibration : CalibrationSettings
        Thresholds (kappa) and the signature runs; its ``noise`` is replaced
        by the noise setting of each calibration.
    window_s : float
        Window T of the cumulative residuals for the per-sample decisions and
        the 44 scenarios (paper: T = 50 s).
    vote_window_s : float or None
        Isolation vote of the diagnoses [s] (``vote_window`` of
        :class:`nnfdi.fdi.Diagnoser`): None, the window T; 0, the paper's
        rule (the largest probability of each sample).
    scheme : str
        Decision scheme of :class:`nnfdi.fdi.Diagnoser` for the main results
        (``"hierarchical"``: probabilities within the group found by the
        thresholds).
    compare_scheme : str or None
        Second scheme run on every record (``"combined"``: adds the
        single-stage test for the undetectable group, the paper's way to
        find f5); reported beside the first.
    confirmation, outlier_tolerance : int
        Diagnoser options (outlier_tolerance None: the tolerance learnt on the
        calibration runs).
    single_stage_ratio : float or None
        Single-stage detection when max_j P_j > ratio * P_0 (the undetectable
        group holds f14, whose model equals NNFM(0) on X and F, so a ratio of
        1 fires on fault-free data). None (default) uses the ratio learnt on
        the fault-free calibration records
        (:func:`nnfdi.fdi.learn_single_stage_ratio`).
    discard_s : float
        Start-up transient dropped from every record before diagnosis [s].
    showcase : tuple of ShowcaseScenario
        The paper's three showcase runs.
    max_horizon_s : float or None
        Cap on the record length of the 44 scenarios (None: the benchmark's
        horizons 1500 / 2400 / 5100 / 85500 s).
    scenarios : tuple of str or None
        Scenario ids to run (None: all 44).
    validation_duration_s : float
        Length of the fault-free DGen record of Figure 2 [s].
    sweep_strengths : tuple of float
        Strengths of the "isolation and size by strength" sweep (noise on,
        every fault abrupt from 900 s in 1500 s runs).
    sweep_seeds : int
        Noise seeds per (fault, strength) of the sweep; 0 skips it.
    sweep_faults : tuple of str or None
        Faults of the sweep (None: all 19).
    separability_step : float
        Step of the strength grid (from the step to 1) on which the
        noise-free separability of the sweep's pairs is computed.
    compare_fault_models : bool
        With strength-aware models (``model.fault_models == "strength"``),
        also train, calibrate and diagnose a bank of the paper's
        fixed-strength models on the noise-on records, and report both side
        by side (ignored when a bank is given).
    pressure_output : bool
        Also train, calibrate and diagnose a bank of the models' outputs plus
        the chamber-pressure transducer Ps' (``outputs=("X", "F", "Ps")``)
        on the noise-on records, and report Table 7 with and without Ps'
        (ignored when a bank is given).
    jobs : int
        Default worker count when ``reproduce`` gets ``jobs=None``.
    random_state : int
        Base seed of every record and model.
    """

    preset: str = "full"
    model: ModelSettings = field(default_factory=lambda: _model(epochs=200))
    records: RecordSettings = field(
        default_factory=lambda: RecordSettings(
            duration_s=12000.0, excitations=("dgen",), noise=False, discard_s=20.0
        )
    )
    strengths: dict = field(default_factory=dict)
    structures: tuple = ((6, 3), (10, 8), (21, 12), (26, 26))
    structure_records: RecordSettings = field(
        default_factory=lambda: RecordSettings(
            duration_s=2000.0, excitations=("dgen", "multisine"), noise=False
        )
    )
    structure_epochs: int = 100
    structure_tol: float = 0.05
    calibration: CalibrationSettings = field(
        default_factory=lambda: CalibrationSettings(
            kappa=10.0,
            fault_free=RecordSettings(duration_s=1500.0, excitations=("dgen", "dgen")),
            run_duration_s=900.0,
            onset_s=300.0,
            modes=True,
            incipient_ramp_s=500.0,
            min_count=1,
            random_state=0,
        )
    )
    window_s: float = 50.0
    vote_window_s: float | None = None
    scheme: str = "hierarchical"
    compare_scheme: str | None = "combined"
    #: the paper's eq. (6): detection at the first sample beyond a threshold
    confirmation: int = 1
    outlier_tolerance: int | None = None
    single_stage_ratio: float | None = None
    discard_s: float = 20.0
    showcase: tuple = field(default_factory=_default_showcase)
    max_horizon_s: float | None = None
    scenarios: tuple | None = None
    validation_duration_s: float = 1000.0
    sweep_strengths: tuple = SWEEP_STRENGTHS
    sweep_seeds: int = 3
    sweep_faults: tuple | None = None
    separability_step: float = 0.05
    compare_fault_models: bool = True
    pressure_output: bool = True
    jobs: int = 2
    random_state: int = 0

    def to_dict(self) -> dict:
        """Plain JSON-able form (tuples as lists)."""
        return json.loads(json.dumps(asdict(self), default=list))

    def replace(self, **changes) -> ReproductionSettings:
        """Copy with some fields changed."""
        return replace(self, **changes)


def fingerprint(*parts) -> str:
    """Short SHA-256 fingerprint of JSON-able parts (settings, upstream fingerprints)."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def source_fingerprint(modules) -> str:
    """Fingerprint of the nnfdi version and the source files of modules and packages.

    Parameters
    ----------
    modules : sequence of str
        Importable names; a package stands for every ``.py`` file under it.

    Returns
    -------
    str
    """
    from nnfdi import __version__

    digest = hashlib.sha256(__version__.encode())
    for name in sorted(set(modules)):
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise ValueError(f"no module {name!r} to fingerprint")
        origin = Path(spec.origin)
        files = sorted(origin.parent.rglob("*.py")) if spec.submodule_search_locations else [origin]
        for path in files:
            digest.update(f"{name}:{path.relative_to(origin.parent).as_posix()}".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@functools.cache
def code_fingerprint(kind: str) -> str:
    """``source_fingerprint`` of the code behind a kind of stage (``STAGE_CODE``), once per run."""
    return source_fingerprint(STAGE_CODE[kind])


def full_settings(random_state: int = 0) -> ReproductionSettings:
    """The full reproduction (its run time: docs/reproduction.md).

    The project's model defaults ((10, 8) network per output, input lags
    0-2, X and F at t - 1, the flow network also taking X(t), series-parallel
    residuals) trained for up to 200
    LM epochs on one 12000 s DGen record per model (a strength-aware model
    shares it among its ten strengths and the ramp); the signature runs with
    every benchmark mode; the 44 scenarios over their whole horizons; the
    fixed-strength comparison bank, the bank with Ps' and the strength sweep
    (three seeds).
    """
    return ReproductionSettings(preset="full", random_state=random_state)


def quick_settings(random_state: int = 0) -> ReproductionSettings:
    """Fewer, shorter records and fewer epochs; same code path (its run time:
    docs/reproduction.md).

    The 44 scenarios are cut at 2400 s (the 5100 s and 85500 s incipient
    scenarios are truncated, so their faults barely develop); no bank with
    Ps' (the full reproduction has it).
    """
    return ReproductionSettings(
        preset="quick",
        # short predictors: a 1200 s strength-aware record leaves each strength 89 samples;
        # no age-aware NNFM(0): its records are as short, and no scored record is long enough
        # for the plant to age to the handover
        model=_model(
            epochs=40, pressure_taps=20, reference_pressure_taps=20, reference_ageing=False
        ),  # fmt: skip
        records=RecordSettings(duration_s=1200.0, excitations=("dgen",), noise=False),
        structure_records=RecordSettings(duration_s=600.0, excitations=("dgen",), noise=False),
        structure_epochs=15,
        calibration=CalibrationSettings(
            # as long as the longest scored record, so that the thresholds see the
            # slow drift of the simulated plant over it
            fault_free=RecordSettings(duration_s=2400.0, excitations=("dgen",)),
            run_duration_s=800.0,
            modes=False,
        ),
        max_horizon_s=2400.0,
        sweep_strengths=(0.2, 0.4, 0.6, 0.8, 1.0),
        sweep_seeds=1,
        separability_step=0.1,
        pressure_output=False,
        random_state=random_state,
    )


def smoke_settings(random_state: int = 0) -> ReproductionSettings:
    """An even smaller preset for the test suite (same code path as quick).

    Short records, a handful of epochs, two structures and a subset of the
    scenarios cut at 1500 s: it checks the plumbing, not the numbers.
    """
    return ReproductionSettings(
        preset="smoke",
        # short predictors: the 300 s structure records leave 45-sample validation blocks
        model=_model(
            hidden_layer_sizes=(6, 3),
            separate_outputs=False,
            flow_from_position=False,
            pressure_taps=20,
            reference_pressure_taps=20,
            epochs=8,
            reference_ageing=False,
        ),  # fmt: skip
        records=RecordSettings(duration_s=900.0, excitations=("dgen",), noise=False),
        structures=((6, 3), (10, 8)),
        structure_records=RecordSettings(duration_s=300.0, excitations=("dgen",), noise=False),
        structure_epochs=4,
        calibration=CalibrationSettings(
            fault_free=RecordSettings(duration_s=600.0, excitations=("dgen",)),
            run_duration_s=500.0,
            modes=False,
        ),
        max_horizon_s=1500.0,
        scenarios=("f1-abrupt-big", "f5-incipient", "f14-abrupt-big", "f15-abrupt-big"),
        validation_duration_s=300.0,
        sweep_strengths=(0.3, 0.8),
        sweep_seeds=1,
        sweep_faults=("f1", "f15"),
        separability_step=0.1,
        random_state=random_state,
    )
