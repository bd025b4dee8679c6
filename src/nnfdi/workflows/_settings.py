"""Settings of the chain: the models' structure and training, their presets, parsing.

Holds ``ModelSettings`` and its ``PRESETS``, ``training_settings`` (a preset with changes,
as model and record settings), ``parse_outputs`` and ``parse_faults`` (the CLI's lists),
and the constants they use (``FAULT_MODELS``, ``FED_BACK_OUTPUTS``, ``PLANT_HOLDOUT``,
``SYNTHETIC_STRENGTHS``).
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable
from dataclasses import asdict, dataclass

from nnfdi import defaults as D
from nnfdi.damadics.faults import fault_number
from nnfdi.damadics.records import OUTPUTS, RecordSettings
from nnfdi.schema import OUTPUT_COLUMNS

ALL_FAULT_NUMBERS = tuple(range(1, 20))
#: Kinds of faulty models: one model over each fault's whole range of strengths, or the
#: paper's models trained at one strength.
FAULT_MODELS = ("strength", "fixed")
#: Outputs whose past values the models take. Ps' is estimated from the inputs and the
#: position, never from its own past: a model that fed back the faulty measurement would
#: follow f14 (a gain on Ps') instead of seeing it.
FED_BACK_OUTPUTS = OUTPUT_COLUMNS
PLANT_HOLDOUT = D.PLANT_HOLDOUT
SYNTHETIC_STRENGTHS = D.SYNTHETIC_STRENGTHS


@dataclass(frozen=True)
class ModelSettings:
    """Structure and training of every model of the bank.

    The defaults are the project's fast settings (``nnfdi.defaults``), the
    same as ``NARXModel``'s, ``nnfdi train``'s and the reproduction's; the
    ``accurate`` preset (``PRESETS``) trades ten times the training time for
    a lower noisy residual (figures in docs/models.md).

    Parameters
    ----------
    hidden_layer_sizes : tuple of int
        Hidden units per tanh layer (the paper's (6, 3, 2) is ``(6, 3)``). The
        default (10, 8) with one network per output is what our structure
        selection found adequate (Table 3 of the ``nnfdi reproduce``
        report); (6, 3) misses the 1e-3 accuracy of NNFM(0) on noise-free
        data.
    input_lags : tuple of int
        Lags of CV, P1, P2, T1 in the regressor (0 = the current sample).
    output_lags : tuple of int
        Lags of X, F in the regressor (empty: no output feedback).
    separate_outputs : bool
        One network per output instead of one with two outputs.
    flow_from_position : bool
        The flow network also takes the position X(t) (needs
        ``separate_outputs``). The valve's flow is a static function of the
        plug position and the pressures: given X(t), NNFM(0) estimates F
        almost exactly on noise-free data instead of inheriting the error of
        the one-step X estimate (see docs/models.md).
    pressure_taps : int
        Past samples of the linear one-step predictors of P1 and P2 whose
        predictions join the regressors (0: none). The transducer noise on
        the measured pressures passes into the X estimate through the plug
        force; the predictions carry a fraction of it, the smaller the more
        taps (see docs/models.md). NNFM(0) has ``reference_pressure_taps``
        on noisy records.
    n_restarts : int
        Networks trained per output of each model, from different
        initialisations, at ``n_restarts`` times the training time; with
        ``combine_restarts="mean"`` their mean cancels much of the
        initialisation-dependent error on noisy records (the ``accurate``
        preset; see docs/models.md).
    combine_restarts : {"best", "mean"}
        ``"best"`` keeps the restart with the lowest validation MSE (it guards
        against runs that early stopping ended too soon); ``"mean"`` keeps the
        mean of all restarts as one wider network, which cancels much of the
        initialisation-dependent error on noisy records (see docs/models.md).
    reference_restarts : int
        Networks trained per output of NNFM(0), the reference model whose
        residuals set the thresholds, when its records are noisy: at least this
        many (``n_restarts`` when that is larger; 1 trains it as the faulty
        models). With ``RecordSettings``'s ``reference_records``, the care that
        brings its noisy flow residual to 1.5 sensor sigmas, at the cost of
        NNFM(0)'s training alone. On noise-free records the mean of restarts
        brings nothing, and NNFM(0) is trained as the faulty models are
        (docs/models.md).
    reference_combine_restarts : {"best", "mean"}
        How NNFM(0)'s networks are combined when it has more than one.
    reference_pressure_taps : int
        Taps of NNFM(0)'s pressure predictors when its records are noisy: at
        least this many (``pressure_taps`` when that is larger; none when
        ``pressure_taps`` is 0, since the models of a bank have predictors or
        none). Longer predictors pass less of the pressure transducers' noise
        into its regressors; the faulty models keep ``pressure_taps``, with
        which they isolate better (docs/strength.md).
    residual_mode : {"series-parallel", "parallel"}
        How the bank computes residuals.
    epochs, max_fail : int
        trainlm's epoch limit and early-stopping patience.
    fractions : tuple of float
        Contiguous train / validation / test blocks of each record.
    fault_models : {"strength", "fixed"}
        ``"strength"``: each NNFM(i) takes the fault strength as an input and
        is trained on records at every strength of ``STRENGTH_GRID`` and on
        a ramp across the range, so the decision block can estimate the
        size of each candidate; ``"fixed"``: the paper's models, trained at
        one strength per fault (0.75, or 1.0 for the incipient-only faults).
    outputs : tuple of str
        The measured outputs the models estimate, from ``("X", "F", "Ps")``,
        X first: the benchmark's X and F by default; ``("X", "F", "Ps")`` adds
        DABLib's chamber-pressure transducer Ps', the only output f14 acts on.
        X and F are fed back (``FED_BACK_OUTPUTS``), Ps' never.
    reference_ageing : bool
        The bank also holds an age-aware NNFM(0), for the servomotor chamber
        that DABLib's formulation ages over long runs (docs/simulator.md,
        "Long runs"): trained on records of plants held at many ages
        (``nnfdi.damadics.records.ageing_records``), with the age as its last
        input. The decision estimates the age online
        (``nnfdi.fdi.ChamberAgeTracker``), and the age-aware model takes over
        from NNFM(0) at ``age_handover``. Simulated records only: a plant's
        records train no age-aware model.
    age_handover : float in [0, 1]
        The chamber age from which the age-aware NNFM(0) and its thresholds
        replace NNFM(0), trained on the young plant; 0: the age-aware model is
        NNFM(0) from the start, and no other NNFM(0) is trained.
    fault_ageing : bool
        With ``reference_ageing``, an ``age_handover`` above 0 and
        strength-aware faulty models: each faulty model has an age-aware twin
        (``ModelBank.fault_ageing_models``), trained on records of plants
        held at many chamber ages, which takes over with the age-aware NNFM(0).
    strength_split : float > 1 or None
        A strength-aware faulty model whose validation error on one side of a
        strength is this many times the other side's is fitted again as two
        pieces (``NARXModel(strength_split=...)``); None: never.
    """

    hidden_layer_sizes: tuple[int, ...] = D.HIDDEN_LAYER_SIZES
    input_lags: tuple[int, ...] = D.INPUT_LAGS
    output_lags: tuple[int, ...] = D.OUTPUT_LAGS
    separate_outputs: bool = D.SEPARATE_OUTPUTS
    flow_from_position: bool = D.FLOW_FROM_POSITION
    pressure_taps: int = D.PRESSURE_TAPS
    n_restarts: int = D.N_RESTARTS
    combine_restarts: str = D.COMBINE_RESTARTS
    reference_restarts: int = D.REFERENCE_N_RESTARTS
    reference_combine_restarts: str = D.REFERENCE_COMBINE_RESTARTS
    reference_pressure_taps: int = D.REFERENCE_PRESSURE_TAPS
    residual_mode: str = "series-parallel"
    epochs: int = 1000
    max_fail: int = 6
    fractions: tuple[float, float, float] = D.FRACTIONS
    fault_models: str = "strength"
    outputs: tuple[str, ...] = OUTPUT_COLUMNS
    reference_ageing: bool = D.REFERENCE_AGEING
    age_handover: float = D.AGE_HANDOVER
    fault_ageing: bool = D.FAULT_AGEING
    strength_split: float | None = D.STRENGTH_SPLIT

    def __post_init__(self):
        from nnfdi.nn import COMBINE_RESTARTS
        from nnfdi.nn._regressors import check_outputs

        outputs = parse_outputs(self.outputs)
        object.__setattr__(self, "outputs", outputs)
        check_outputs(outputs, self.feedback_outputs)

        if not isinstance(self.reference_ageing, bool):
            raise ValueError(f"reference_ageing must be a bool, got {self.reference_ageing!r}")
        handover = self.age_handover
        if (
            isinstance(handover, bool)
            or not isinstance(handover, numbers.Real)
            or not (0.0 <= handover <= 1.0)
        ):
            raise ValueError(f"age_handover must be a real in [0, 1], got {handover!r}")
        object.__setattr__(self, "age_handover", float(handover))
        if not isinstance(self.fault_ageing, bool):
            raise ValueError(f"fault_ageing must be a bool, got {self.fault_ageing!r}")
        split = self.strength_split
        if split is not None and (
            isinstance(split, bool) or not isinstance(split, numbers.Real) or not split > 1
        ):
            raise ValueError(f"strength_split must be a real > 1 or None, got {split!r}")
        if self.fault_models not in FAULT_MODELS:
            raise ValueError(
                f"fault_models must be one of {FAULT_MODELS}, got {self.fault_models!r}"
            )
        for name in ("combine_restarts", "reference_combine_restarts"):
            value = getattr(self, name)
            if value not in COMBINE_RESTARTS:
                raise ValueError(f"{name} must be one of {COMBINE_RESTARTS}, got {value!r}")
        for name, least in (
            ("reference_restarts", 1),
            ("pressure_taps", 0),
            ("reference_pressure_taps", 0),
        ):
            n = getattr(self, name)
            if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < least:
                raise ValueError(f"{name} must be an int >= {least}, got {n!r}")
        if self.flow_from_position and not self.separate_outputs:
            raise ValueError(
                "flow_from_position=True needs separate_outputs=True "
                "(or set flow_from_position=False for one network with two outputs)"
            )

    def to_dict(self) -> dict:
        """Plain-data form."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @property
    def feedback_outputs(self) -> tuple[str, ...]:
        """The outputs fed back: those of ``FED_BACK_OUTPUTS`` among ``outputs``."""
        return tuple(o for o in self.outputs if o in FED_BACK_OUTPUTS)

    def narx_params(self) -> dict:
        """``NARXModel`` parameters of these settings (all but ``random_state``):
        every field that is also a ``NARXModel`` parameter."""
        from nnfdi.nn import NARXModel

        return {k: getattr(self, k) for k in NARXModel().get_params() if hasattr(self, k)}

    def reference_params(self) -> dict:
        """The ``NARXModel`` parameters in which NNFM(0) differs from :meth:`narx_params`."""
        changes = {}
        n = max(self.n_restarts, self.reference_restarts)
        if n != self.n_restarts or (
            n > 1 and self.combine_restarts != self.reference_combine_restarts
        ):
            changes = {"n_restarts": n, "combine_restarts": self.reference_combine_restarts}
        taps = max(self.pressure_taps, self.reference_pressure_taps) if self.pressure_taps else 0
        if taps != self.pressure_taps:
            changes["pressure_taps"] = taps
        return changes


#: Named settings of the models and of their training records, as changes to the defaults:
#: ``fast`` is the defaults themselves (NNFM(0) the mean of 3 networks per output on two noisy
#: records, the faulty models one network on one record); ``accurate`` every model the mean of
#: 5 networks per output on two noisy DGen records, at about ten times the training time
#: (docs/models.md).
PRESETS = {
    "fast": {},
    "accurate": {
        "n_restarts": 5,
        "combine_restarts": "mean",
        "excitations": ("dgen", "dgen"),
        "reference_records": 1,
        "pressure_taps": D.REFERENCE_PRESSURE_TAPS,
    },
}


def training_settings(
    preset: str = "fast", noise: bool = True, random_state: int = 0, **changes
) -> tuple[ModelSettings, RecordSettings]:
    """The settings of the models and of their records for a preset, with changes.

    Parameters
    ----------
    preset : {"fast", "accurate"}
        A name of ``PRESETS``.
    noise : bool
        Transducer noise of the training records.
    random_state : int
        Seed of the records.
    **changes
        Fields of ``ModelSettings`` or ``RecordSettings`` (``duration_s``,
        ``excitations``) that override the preset; None leaves a field as the
        preset has it.

    Returns
    -------
    (ModelSettings, RecordSettings)
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {', '.join(PRESETS)}")
    values = {**PRESETS[preset], **{k: v for k, v in changes.items() if v is not None}}
    record_fields = {
        "duration_s", "excitations", "discard_s", "reference_records", "ageing_records"
    }  # fmt: skip
    unknown = set(values) - record_fields - set(ModelSettings.__dataclass_fields__)
    if unknown:
        raise ValueError(f"unknown settings {sorted(unknown)}")
    model = ModelSettings(**{k: v for k, v in values.items() if k not in record_fields})
    records = RecordSettings(
        **{k: v for k, v in values.items() if k in record_fields},
        noise=noise,
        random_state=random_state,
    )
    return model, records


def parse_outputs(outputs: str | Iterable[str]) -> tuple[str, ...]:
    """Outputs from ``"X,F,Ps"`` or a sequence of names; X and F must be among them."""
    items = outputs.replace(" ", "").split(",") if isinstance(outputs, str) else list(outputs)
    items = [str(x) for x in items if str(x)]
    unknown = [x for x in items if x not in OUTPUTS]
    if unknown:
        raise ValueError(f"unknown output(s) {', '.join(unknown)}; expected some of X, F, Ps")
    if len(set(items)) != len(items):
        raise ValueError(f"an output is listed twice in {','.join(items)}")
    if items[:2] != ["X", "F"]:
        raise ValueError(
            f"outputs must start with X,F (the benchmark's measured signals); got {','.join(items)}"
        )
    return tuple(items)


def parse_faults(faults: str | Iterable[str | int] | None) -> list[int]:
    """Fault numbers from ``"all"``, ``"f1,f3"``, ``["f1", 3]`` or None (all)."""
    if faults is None or (isinstance(faults, str) and faults.strip().lower() == "all"):
        return list(ALL_FAULT_NUMBERS)
    if isinstance(faults, str):
        items = [x for x in faults.replace(" ", "").split(",") if x]
        if not items:
            return []
        if items == ["none"]:
            return []
    else:
        items = list(faults)
    numbers = [fault_number(x) for x in items]
    if len(set(numbers)) != len(numbers):
        raise ValueError(f"a fault is listed twice in {faults!r}")
    return sorted(numbers)
