"""The 19 DAMADICS faults and their time profiles (DABLib FGen).

A fault element ``f_i(t)`` is the signed value every fault entry of the
model reads (spec §3.1): ``f_i = direction * strength``, with the strength
``fs`` in [0, 1] following the FGen law

    f_i(t) = FSD * min(MFS, max(0, S * (t - From)) * [t >= From]) * [t < To]

where ``S = MFS / FDT`` (``FDT`` the development time), or ``1e26`` for an
abrupt fault (``FDT = 0``), so that full strength is reached one step after
the onset.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from nnfdi.damadics._params import N_FAULTS

__all__ = [
    "FAULTS",
    "MODES",
    "MODE_STRENGTH",
    "STRENGTH_GRID",
    "FaultInfo",
    "FaultProfile",
    "FaultSpecError",
    "fault_info",
    "fault_number",
    "fault_vector",
    "profile_for_mode",
    "signed_strength",
]

MODES = ("abrupt-small", "abrupt-medium", "abrupt-big", "incipient")
MODE_STRENGTH = {"abrupt-small": 0.25, "abrupt-medium": 0.5, "abrupt-big": 0.75, "incipient": 1.0}
ABRUPT_SLOPE = 1e26  # FGen's slope for FDT = 0
#: Strengths at which the strength-aware fault models are trained (one constant-strength
#: record segment each, plus a ramp over the whole range) and over which the decision
#: block estimates each candidate's size. The grid starts above 0: at strength 0 every
#: faulty model is the fault-free one, and the decision block must not take noise for
#: a small fault.
STRENGTH_GRID = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


class FaultSpecError(ValueError):
    """A fault, mode, strength or time profile that DABLib does not allow."""


@dataclass(frozen=True)
class FaultInfo:
    """One row of the DAMADICS fault table.

    Attributes
    ----------
    number : int
        1..19, DABLib numbering.
    label : str
        ``"f1"`` .. ``"f19"``.
    description : str
        Benchmark wording (DABLib help file, Table 3).
    group : str
        Actuator part: ``"valve"``, ``"servomotor"``, ``"positioner"`` or ``"external"``.
    signed : bool
        True where the model saturates the element to [-1, 1] (so a negative
        direction has a meaning), False for [0, 1].
    direction : int
        DGen's fault direction FSD: -1 for f12, f14, f19, else +1.
    abrupt_modes : tuple of str
        Benchmark abrupt modes allowed by DGen.
    incipient_ramp_s : float or None
        DGen development time of the incipient mode [s], None if not allowed.
    training_strength : float
        Default strength of the faulty model NNFM(i): 0.75 where abrupt modes
        exist, 1.0 for the incipient-only faults.
    """

    number: int
    label: str
    description: str
    group: str
    signed: bool
    direction: int
    abrupt_modes: tuple[str, ...]
    incipient_ramp_s: float | None
    training_strength: float

    @property
    def modes(self) -> tuple[str, ...]:
        """Benchmark modes allowed for this fault."""
        return self.abrupt_modes + (("incipient",) if self.incipient_ramp_s else ())


_SMB = ("abrupt-small", "abrupt-medium", "abrupt-big")
_B = ("abrupt-big",)
_DAY = 86400.0

_TABLE = [
    # number, description, group, signed, direction, abrupt modes, incipient ramp
    (1, "valve clogging", "valve", False, 1, _SMB, None),
    (2, "valve plug or valve seat sedimentation", "valve", False, 1, _B, _DAY),
    (3, "valve plug or valve seat erosion", "valve", False, 1, (), _DAY),
    (4, "increased valve or bushing friction", "valve", True, 1, (), 3600.0),
    (5, "external leakage", "valve", False, 1, (), _DAY),
    (6, "internal leakage (valve tightness)", "valve", False, 1, (), _DAY),
    (7, "medium evaporation or critical flow", "valve", False, 1, _SMB, None),
    (8, "twisted servomotor rod", "servomotor", False, 1, _SMB, None),
    (9, "servomotor housing or terminals tightness", "servomotor", False, 1, (), _DAY),
    (10, "servomotor diaphragm perforation", "servomotor", False, 1, _SMB, None),
    (11, "servomotor spring fault", "servomotor", False, 1, _B, _DAY),
    (12, "electro-pneumatic transducer fault", "positioner", True, -1, _SMB, None),
    (13, "rod displacement sensor fault", "positioner", True, 1, _SMB, 900.0),
    (14, "pressure sensor fault", "positioner", True, -1, _SMB, None),
    (15, "positioner feedback fault", "positioner", False, 1, _B, None),
    (16, "positioner supply pressure drop", "external", False, 1, _SMB, None),
    (17, "unexpected pressure change across the valve", "external", True, 1, _B, 3600.0),
    (18, "fully or partly opened bypass valve", "external", False, 1, _SMB, _DAY),
    (19, "flow rate sensor fault", "external", True, -1, _SMB, None),
]

FAULTS: dict[str, FaultInfo] = {
    f"f{n}": FaultInfo(
        number=n,
        label=f"f{n}",
        description=desc,
        group=group,
        signed=signed,
        direction=direction,
        abrupt_modes=abrupt,
        incipient_ramp_s=ramp,
        training_strength=0.75 if abrupt else 1.0,
    )
    for n, desc, group, signed, direction, abrupt, ramp in _TABLE
}
"""The fault table, keyed by label ``"f1"`` .. ``"f19"``."""


def fault_number(fault: str | int) -> int:
    """Return the DABLib number 1..19 of a fault given as ``"f3"``, ``"3"`` or 3."""
    if isinstance(fault, bool):
        raise FaultSpecError(f"unknown fault {fault!r}: expected f1..f19")
    if isinstance(fault, int | np.integer):
        n = int(fault)
    else:
        text = str(fault).strip().lower()
        text = text[1:] if text.startswith("f") else text
        try:
            n = int(text)
        except ValueError:
            raise FaultSpecError(f"unknown fault {fault!r}: expected f1..f19") from None
    if not 1 <= n <= N_FAULTS:
        raise FaultSpecError(f"unknown fault {fault!r}: expected f1..f19")
    return n


def fault_info(fault: str | int) -> FaultInfo:
    """Return the :class:`FaultInfo` of a fault given by label or number."""
    return FAULTS[f"f{fault_number(fault)}"]


@dataclass(frozen=True)
class FaultProfile:
    """Time profile of one fault, FGen law.

    Parameters
    ----------
    fault : str
        ``"f1"`` .. ``"f19"`` (numbers and ``"3"`` are accepted and normalised).
    strength : float
        Maximal fault strength MFS in [0, 1].
    onset_s : float
        Time the fault starts (FGen ``From``) [s].
    ramp_s : float
        Development time FDT [s]; 0 for an abrupt fault.
    end_s : float
        Time the fault is removed (FGen ``To``) [s]; ``inf`` for never.
    direction : int or None
        +1 or -1; None takes DGen's direction (-1 for f12, f14, f19). A
        negative direction is only meaningful, and only allowed, for the
        faults whose element the model saturates to [-1, 1].
    """

    fault: str
    strength: float
    onset_s: float = 900.0
    ramp_s: float = 0.0
    end_s: float = math.inf
    direction: int | None = None

    def __post_init__(self) -> None:
        info = fault_info(self.fault)
        object.__setattr__(self, "fault", info.label)
        direction = info.direction if self.direction is None else self.direction
        if direction not in (-1, 1):
            raise FaultSpecError(f"{info.label}: direction must be +1 or -1, got {direction!r}")
        if direction == -1 and not info.signed:
            raise FaultSpecError(
                f"{info.label}: direction -1 is not allowed (its element is saturated to [0, 1])"
            )
        object.__setattr__(self, "direction", int(direction))
        for name in ("strength", "onset_s", "ramp_s", "end_s"):
            value = float(getattr(self, name))
            if math.isnan(value):
                raise FaultSpecError(f"{info.label}: {name} is NaN")
            object.__setattr__(self, name, value)
        if not 0.0 <= self.strength <= 1.0:
            hint = (
                " (use direction=-1 for a negative element of a signed fault)"
                if self.strength < 0 and info.signed
                else ""
            )
            raise FaultSpecError(
                f"{info.label}: strength must be in [0, 1], got {self.strength:g}{hint}"
            )
        if self.ramp_s < 0 or math.isinf(self.ramp_s):
            raise FaultSpecError(f"{info.label}: ramp_s must be finite and >= 0, got {self.ramp_s}")
        if math.isinf(self.onset_s):
            raise FaultSpecError(f"{info.label}: onset_s must be finite")
        if self.end_s <= self.onset_s:
            raise FaultSpecError(
                f"{info.label}: end_s ({self.end_s:g}) must come after onset_s ({self.onset_s:g})"
            )

    @property
    def number(self) -> int:
        """DABLib number of the fault."""
        return fault_number(self.fault)

    @property
    def slope(self) -> float:
        """FGen slope S = MFS / FDT [1/s], 1e26 for an abrupt fault."""
        return ABRUPT_SLOPE if self.ramp_s == 0.0 else self.strength / self.ramp_s

    def element(self, t: float | np.ndarray) -> float | np.ndarray:
        """Signed fault element f_i at time(s) ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        active = (t >= self.onset_s) & (t < self.end_s)
        # The product S*(t - From) overflows nothing: S <= 1e26, t < 1e7.
        value = np.minimum(self.strength, np.maximum(0.0, self.slope * (t - self.onset_s)))
        out = self.direction * np.where(active, value, 0.0)
        return float(out) if out.ndim == 0 else out

    def strength_at(self, t: float | np.ndarray) -> float | np.ndarray:
        """Unsigned fault strength fs at time(s) ``t`` (the benchmark's fs(t))."""
        return np.abs(self.element(t))


def profile_for_mode(
    fault: str | int,
    mode: str,
    onset_s: float = 900.0,
    ramp_s: float | None = None,
    end_s: float = math.inf,
    strength: float | None = None,
    direction: int | None = None,
) -> FaultProfile:
    """Build the DGen profile of a benchmark mode.

    Parameters
    ----------
    fault : str or int
        Fault label or number.
    mode : {"abrupt-small", "abrupt-medium", "abrupt-big", "incipient"}
        Benchmark mode; it must be allowed for the fault (DGen's rules).
    onset_s, end_s : float
        FGen ``From`` and ``To`` [s].
    ramp_s : float, optional
        Overrides the mode's development time (0 for abrupt modes, the
        fault's DGen time for the incipient mode).
    strength : float, optional
        Overrides the mode's strength (0.25 / 0.5 / 0.75 / 1.0).
    direction : int, optional
        +1 or -1 (:class:`FaultProfile`'s); default DGen's.

    Returns
    -------
    FaultProfile
    """
    info = fault_info(fault)
    if mode not in MODES:
        raise FaultSpecError(f"unknown mode {mode!r}: expected one of {', '.join(MODES)}")
    if mode not in info.modes:
        allowed = ", ".join(info.modes) or "none"
        raise FaultSpecError(f"{info.label}: mode {mode!r} is not allowed (allowed: {allowed})")
    if ramp_s is None:
        ramp_s = info.incipient_ramp_s if mode == "incipient" else 0.0
    return FaultProfile(
        fault=info.label,
        strength=MODE_STRENGTH[mode] if strength is None else strength,
        onset_s=onset_s,
        ramp_s=ramp_s,
        end_s=end_s,
        direction=direction,
    )


def signed_strength(fault: str | int, strength: float, direction: int | None = None):
    """The strength and direction that a signed value of ``nnfdi simulate --strength`` means.

    A value in [0, 1] is a strength in ``direction`` (default DGen's: -1 for f12,
    f14 and f19). A negative value, for a fault whose element may be negative
    (f4, f12, f13, f14, f17, f19), is the element itself: its size in direction -1,
    as ``nnfdi scenarios`` prints f12's -0.25.

    Parameters
    ----------
    fault : str or int
        Fault label or number.
    strength : float
        The value given, in [-1, 1].
    direction : int, optional
        +1 or -1 if given; it must agree with a negative ``strength``.

    Returns
    -------
    strength : float
        In [0, 1].
    direction : int or None
        As :class:`FaultProfile` takes it (None: DGen's).

    Examples
    --------
    >>> signed_strength("f12", -0.25)
    (0.25, -1)
    >>> signed_strength("f12", 0.25)
    (0.25, None)
    """
    info = fault_info(fault)
    value = float(strength)
    if math.isnan(value):
        raise FaultSpecError(f"{info.label}: the strength is NaN")
    if value >= 0:
        return value, direction
    if not info.signed:
        signed = ", ".join(f.label for f in FAULTS.values() if f.signed)
        raise FaultSpecError(
            f"{info.label}: strength must be in [0, 1], got {value:g} (only the faults whose "
            f"element may be negative take a negative strength: {signed})"
        )
    if value < -1.0:
        raise FaultSpecError(f"{info.label}: strength must be in [-1, 1], got {value:g}")
    if direction == 1:
        raise FaultSpecError(
            f"{info.label}: a negative strength ({value:g}) is direction -1, but direction "
            "+1 was given"
        )
    return -value, -1


def check_profiles(profiles: Iterable[FaultProfile]) -> list[FaultProfile]:
    """Validate a collection of profiles: at most one per fault."""
    out = list(profiles)
    for p in out:
        if not isinstance(p, FaultProfile):
            raise FaultSpecError(f"expected FaultProfile objects, got {type(p).__name__}")
    labels = [p.fault for p in out]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise FaultSpecError(f"more than one profile for {', '.join(dup)}")
    return out


def profile_arrays(profiles: Sequence[FaultProfile]) -> np.ndarray:
    """Pack profiles into the kernel's (19, 5) array.

    Columns: direction, maximal strength MFS, onset [s], slope [1/s], end [s].
    Faults without a profile have a zero row (strength 0, so always 0).
    """
    table = np.zeros((N_FAULTS, 5))
    for p in check_profiles(profiles):
        table[p.number - 1] = (p.direction, p.strength, p.onset_s, p.slope, p.end_s)
    return table


def fault_vector(t: float, profiles: Sequence[FaultProfile]) -> np.ndarray:
    """Signed fault vector f1..f19 at time ``t`` [s], shape (19,)."""
    out = np.zeros(N_FAULTS)
    for p in profiles:
        out[p.number - 1] = p.element(t)
    return out
