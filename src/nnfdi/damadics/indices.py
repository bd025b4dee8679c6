"""DAMADICS benchmark performance indices (DABLib ``PICalc``).

Implements the 12 outputs of DABLib's ``PICalc`` block, following the
Benchmark Definition (Appendix II) and the block's implementation details as
recorded in the project's actuator specification, section 3.4.

Public API
----------
benchmark_indices
    Detection, isolation and accuracy indices of one scenario.
BenchmarkIndices
    Frozen result holding the 12 indices.
diagnosis_accuracy
    ``dacc = 1/L`` from a vector of indicated faults.
theoretical_mean_accuracy
    ``dacc_tm``, the mean of ``1/L_i`` over elementary diagnoses.
INDEX_NAMES
    The 12 index names in PICalc output order.

Notes
-----
Signals are treated as sampled and held (zero-order hold): sample ``k`` holds
its value over ``[t[k], t[k+1])`` and the last sample covers no time. That is
exact for the 1-s ZOH decisions of the benchmark files and makes every integral
a sum of interval lengths, so results can be checked by hand.

Readings chosen where the sources leave room:

* An undefined index is ``None`` (PICalc's ``-1``); ``BenchmarkIndices.to_dict``
  can map it to any placeholder, e.g. ``-1.0``.
* A "rising edge" of DD at sample ``k`` means ``DD[k]`` is on and ``DD[k-1]`` is
  off (``DD[-1]`` counts as off). It is latched only if sample ``k`` lies in
  ``BZ_Fault = [fs != 0] and [t_on <= t < t_hor]``. A decision already on when
  the fault starts therefore gives no detection time (it is a false alarm that
  happens to last), and it does not count towards the true rate.
* "The current time" in the rate denominators is ``min(t[-1], t_hor)``, so a
  record longer than the horizon gives S3's ``t_hor - t_from`` and a shorter
  one uses only the time observed.
* The false-decision integrand is the decision inside the time windows of its
  own denominator, ``[t_on, t_from)`` and, once ``t_to`` is known,
  ``[t_to, t_hor)``. The true-decision integrand is
  ``BZ_Fault and decision and [time index defined]`` over ``[t_on, t_hor)``,
  as in PICalc.
* ``t_from`` (if not given) is the first sample of ``BZ_Fault``; ``t_to`` (if
  not given) is the last sample inside ``[t_on, t_hor)`` where ``fs`` becomes 0
  after being nonzero, later than ``t_from``. Recovery times use falling edges
  in ``[t_to, t_hor)``.
* ``dacc`` is evaluated at the last sample inside ``[t_on, t_hor)``, with
  ``L = [PID >= 0.5] + CID + [FFID >= 0.5]`` (primary plus complementary
  indications plus the fault-free one); it is undefined when ``L = 0`` or no
  isolation is given.
* ``r_mi`` divides by ``t_hor - t_on`` as in S3, whatever the record length.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

__all__ = [
    "INDEX_NAMES",
    "BenchmarkIndices",
    "benchmark_indices",
    "diagnosis_accuracy",
    "theoretical_mean_accuracy",
]

INDEX_NAMES: tuple[str, ...] = (
    "t_dt",
    "t_drt",
    "r_fd",
    "r_td",
    "fs_d",
    "t_it",
    "t_irt",
    "r_fi",
    "r_ti",
    "r_mi",
    "fs_i",
    "dacc",
)

DECISION_THRESHOLD = 0.5  # PICalc reads every decision signal as [x >= 0.5]


@dataclass(frozen=True)
class BenchmarkIndices:
    """The 12 PICalc performance indices of one scenario.

    ``None`` marks an undefined index (PICalc's ``-1``).

    Attributes
    ----------
    t_dt : float or None
        Detection time [s]: last rising DD edge in ``BZ_Fault`` minus t_from.
    t_drt : float or None
        Detection recovery time [s]: last falling DD edge in
        ``[t_to, t_hor)`` minus t_to.
    r_fd : float or None
        False detection rate [-].
    r_td : float or None
        True detection rate [-].
    fs_d : float or None
        Fault strength at the latched detection edge.
    t_it, t_irt, r_fi, r_ti, fs_i : float or None
        The same five quantities for the primary isolation decision PID.
    r_mi : float or None
        Mismatch isolation rate: time integral of CID over ``[t_on, t_hor)``
        divided by ``t_hor - t_on``.
    dacc : float or None
        Diagnosis accuracy ``1/L`` at the end of the benchmark zone.
    t_from, t_to : float or None
        Fault start and end times actually used [s] (given or found).
    """

    t_dt: float | None
    t_drt: float | None
    r_fd: float | None
    r_td: float | None
    fs_d: float | None
    t_it: float | None
    t_irt: float | None
    r_fi: float | None
    r_ti: float | None
    r_mi: float | None
    fs_i: float | None
    dacc: float | None
    t_from: float | None = None
    t_to: float | None = None

    def to_dict(self, undefined: float | None = None) -> dict[str, float | None]:
        """Return the 12 indices keyed by :data:`INDEX_NAMES`.

        Parameters
        ----------
        undefined : float or None, default None
            Value written for undefined indices; ``-1.0`` reproduces PICalc.

        Returns
        -------
        dict of str to float or None
        """
        values = asdict(self)
        return {name: (undefined if values[name] is None else values[name]) for name in INDEX_NAMES}


@dataclass(frozen=True)
class _DecisionIndices:
    time: float | None
    recovery_time: float | None
    false_rate: float | None
    true_rate: float | None
    strength: float | None


def diagnosis_accuracy(
    indicated: Sequence[float] | np.ndarray, fault_free_indication: float = 0.0
) -> float | None:
    """Diagnosis accuracy ``dacc = 1/L`` of one diagnosis.

    Parameters
    ----------
    indicated : array_like of shape (n_faults,)
        Decision per fault (0/1, bool or a degree thresholded at 0.5).
    fault_free_indication : float, default 0.0
        FFID, whether the diagnosis also admits the fault-free state.

    Returns
    -------
    float or None
        ``1 / (sum_i [f_i >= 0.5] + [FFID >= 0.5])``, or None if nothing is
        indicated.

    Examples
    --------
    >>> diagnosis_accuracy([0, 1, 1, 0])
    0.5
    >>> diagnosis_accuracy([0, 1], fault_free_indication=1) is not None
    True
    """
    decisions = np.asarray(indicated, dtype=float)
    if decisions.ndim != 1:
        raise ValueError(f"indicated must be 1-D, got shape {decisions.shape}")
    n_indicated = int(np.count_nonzero(decisions >= DECISION_THRESHOLD))
    n_indicated += int(float(fault_free_indication) >= DECISION_THRESHOLD)
    return 1.0 / n_indicated if n_indicated > 0 else None


def theoretical_mean_accuracy(diagnosis_sizes: Sequence[int] | np.ndarray) -> float:
    """Theoretical mean diagnosis accuracy ``dacc_tm``.

    Parameters
    ----------
    diagnosis_sizes : array_like of int, shape (n_diagnoses,)
        ``L_i``, the number of faults in each elementary diagnosis (DGN0 also
        counts the OK state).

    Returns
    -------
    float
        ``(1/N) * sum_i 1/L_i``.

    Examples
    --------
    >>> theoretical_mean_accuracy([1, 2, 4])
    0.5833333333333334
    """
    sizes = np.asarray(diagnosis_sizes, dtype=float)
    if sizes.ndim != 1 or sizes.size == 0:
        raise ValueError(f"diagnosis_sizes must be a non-empty 1-D array, got shape {sizes.shape}")
    if np.any(sizes < 1) or np.any(sizes != np.round(sizes)):
        raise ValueError("diagnosis_sizes must be integers >= 1")
    return float(np.mean(1.0 / sizes))


def _as_signal(name: str, values, n: int) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if arr.shape[0] != n:
        raise ValueError(f"{name} must have the same length as t ({n}), got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _check_time(name: str, value: float | None) -> float | None:
    if value is None:
        return None
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite or None, got {value}")
    return value


def _window_durations(t: np.ndarray, start: float, stop: float) -> np.ndarray:
    """Time each held sample spends inside ``[start, stop)`` [s]."""
    right = np.append(t[1:], t[-1])  # the last sample covers no time
    return np.clip(np.minimum(right, stop) - np.maximum(t, start), 0.0, None)


def _rising(on: np.ndarray) -> np.ndarray:
    previous = np.concatenate(([False], on[:-1]))
    return on & ~previous


def _falling(on: np.ndarray) -> np.ndarray:
    previous = np.concatenate(([False], on[:-1]))
    return ~on & previous


def _decision_indices(
    t: np.ndarray,
    fs: np.ndarray,
    decision: np.ndarray,
    bz_fault: np.ndarray,
    t_on: float,
    t_hor: float,
    t_from: float | None,
    t_to: float | None,
    false_denominator: float,
    true_denominator: float,
) -> _DecisionIndices:
    """Time, recovery time, rates and strength for one decision signal."""
    on = decision >= DECISION_THRESHOLD

    latched = _rising(on) & bz_fault
    if np.any(latched) and t_from is not None:
        k = int(np.flatnonzero(latched)[-1])
        time, strength = float(t[k] - t_from), float(fs[k])
    else:
        time, strength = None, None

    recovery_time = None
    if t_to is not None:
        falls = _falling(on) & (t >= t_to) & (t < t_hor)
        if np.any(falls):
            recovery_time = float(t[np.flatnonzero(falls)[-1]] - t_to)

    false_time = float(
        np.sum(_window_durations(t, t_on, t_from if t_from is not None else t_hor)[on])
    )
    if t_to is not None:
        false_time += float(np.sum(_window_durations(t, t_to, t_hor)[on]))
    false_rate = false_time / false_denominator if false_denominator > 0.0 else None

    # PICalc counts true time only once the time index has been latched.
    defined = np.cumsum(latched) > 0
    true_mask = bz_fault & on & defined
    true_time = float(np.sum(_window_durations(t, t_on, t_hor)[true_mask]))
    true_rate = true_time / true_denominator if true_denominator > 0.0 else None

    return _DecisionIndices(time, recovery_time, false_rate, true_rate, strength)


def benchmark_indices(
    t: Sequence[float] | np.ndarray,
    fault_strength: Sequence[float] | np.ndarray,
    detection: Sequence[float] | np.ndarray,
    isolation: Sequence[float] | np.ndarray | None = None,
    mismatch: Sequence[float] | np.ndarray | None = None,
    fault_free_indication: Sequence[float] | np.ndarray | None = None,
    *,
    t_on: float = 300.0,
    t_hor: float,
    t_from: float | None = None,
    t_to: float | None = None,
) -> BenchmarkIndices:
    """Compute the DAMADICS performance indices of one scenario.

    Parameters
    ----------
    t : array_like of shape (n_samples,)
        Sample times [s], strictly increasing (1-s samples in the benchmark).
    fault_strength : array_like of shape (n_samples,)
        Fault strength fs(t); the fault is present where fs != 0.
    detection : array_like of shape (n_samples,)
        Detection decision DD(t), 0/1, bool or a degree read as ``>= 0.5``.
    isolation : array_like of shape (n_samples,), optional
        Primary isolation decision PID(t): the true fault is indicated.
    mismatch : array_like of shape (n_samples,), optional
        Complementary isolation decision CID(t): number of wrongly indicated
        faults (0 ... N-2).
    fault_free_indication : array_like of shape (n_samples,), optional
        FFID(t): the diagnosis also admits the fault-free state.
    t_on : float, default 300.0
        End of the set-up zone [s].
    t_hor : float
        Benchmark horizon [s] (1500 for abrupt faults in Step I).
    t_from : float, optional
        Fault start [s]; found as the first sample of ``BZ_Fault`` if omitted.
    t_to : float, optional
        Fault end [s]; found as the last fall of fs != 0 in the zone if omitted
        (undefined in Step I, where faults are never removed).

    Returns
    -------
    BenchmarkIndices
        The 12 indices; isolation indices are None without ``isolation``,
        ``r_mi`` is None without ``mismatch``.

    Raises
    ------
    ValueError
        If the arrays are not 1-D of equal length, contain non-finite values,
        ``t`` is not strictly increasing, ``t_hor <= t_on`` or
        ``t_to < t_from``.

    Notes
    -----
    With ``BZ_Fault = [fs != 0] and [t_on <= t < t_hor]``:

    * ``t_dt = t_e - t_from`` for the last rising DD edge ``t_e`` in
      ``BZ_Fault``; ``fs_d = fs(t_e)``.
    * ``r_fd`` = time with DD on in ``[t_on, t_from)`` and ``[t_to, t_hor)``
      divided by ``max(0, t_from - t_on) + max(0, t_hor - t_to)`` (second term
      only when t_to is defined).
    * ``r_td`` = time with ``BZ_Fault and DD and [t_dt latched]`` divided by
      ``max(0, (t_to or t_now) - t_from)``, with ``t_now = min(t[-1], t_hor)``.
    * Isolation indices are the same with PID; ``r_mi`` integrates CID.

    See the module docstring for every reading chosen where the sources leave
    room.

    References
    ----------
    M. Bartyś, M. Syfert, *Using DAMADICS Actuator Benchmark Library (DABLib)*,
    v1.22, 2002 (PICalc block). *DAMADICS Benchmark Definition*, v1.0, 2002,
    Appendix II.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0.0, 1501.0)
    >>> fs = (t >= 900).astype(float)
    >>> dd = (t >= 930).astype(float)
    >>> res = benchmark_indices(t, fs, dd, t_hor=1500.0)
    >>> res.t_dt, res.r_fd, res.r_td
    (30.0, 0.0, 0.95)
    """
    t_arr = np.asarray(t, dtype=float)
    if t_arr.ndim != 1 or t_arr.size == 0:
        raise ValueError(f"t must be a non-empty 1-D array, got shape {t_arr.shape}")
    if not np.all(np.isfinite(t_arr)):
        raise ValueError("t must be finite")
    if np.any(np.diff(t_arr) <= 0.0):
        raise ValueError("t must be strictly increasing")
    n = t_arr.shape[0]
    fs = _as_signal("fault_strength", fault_strength, n)
    dd = _as_signal("detection", detection, n)
    pid = None if isolation is None else _as_signal("isolation", isolation, n)
    cid = None if mismatch is None else _as_signal("mismatch", mismatch, n)
    ffid = (
        None
        if fault_free_indication is None
        else _as_signal("fault_free_indication", fault_free_indication, n)
    )
    t_on = _check_time("t_on", t_on)
    t_hor = _check_time("t_hor", t_hor)
    if t_on is None or t_hor is None:
        raise ValueError("t_on and t_hor must be given")
    if t_hor <= t_on:
        raise ValueError(f"t_hor must be greater than t_on ({t_on}), got {t_hor}")
    t_from = _check_time("t_from", t_from)
    t_to = _check_time("t_to", t_to)

    in_zone = (t_arr >= t_on) & (t_arr < t_hor)
    bz_fault = in_zone & (fs != 0.0)

    if t_from is None and np.any(bz_fault):
        t_from = float(t_arr[np.flatnonzero(bz_fault)[0]])
    if t_to is None and t_from is not None:
        ends = _falling(fs != 0.0) & in_zone & (t_arr > t_from)
        if np.any(ends):
            t_to = float(t_arr[np.flatnonzero(ends)[-1]])
    if t_from is not None and t_to is not None and t_to < t_from:
        raise ValueError(f"t_to ({t_to}) must not precede t_from ({t_from})")

    # "x or t": a time not yet defined is replaced by the current time.
    t_now = min(float(t_arr[-1]), t_hor)
    false_denominator = max(0.0, (t_from if t_from is not None else t_now) - t_on)
    if t_to is not None:
        false_denominator += max(0.0, t_hor - t_to)
    true_denominator = (
        max(0.0, (t_to if t_to is not None else t_now) - t_from) if t_from is not None else 0.0
    )

    common = (t_arr, fs)
    limits = (bz_fault, t_on, t_hor, t_from, t_to, false_denominator, true_denominator)
    det = _decision_indices(*common, dd, *limits)
    iso = _decision_indices(*common, pid, *limits) if pid is not None else None

    r_mi = None
    if cid is not None:
        r_mi = float(np.sum(_window_durations(t_arr, t_on, t_hor) * cid)) / (t_hor - t_on)

    dacc = None
    if pid is not None and np.any(in_zone):
        k = int(np.flatnonzero(in_zone)[-1])
        n_indicated = int(pid[k] >= DECISION_THRESHOLD)
        n_indicated += int(round(cid[k])) if cid is not None else 0
        n_indicated += int(ffid[k] >= DECISION_THRESHOLD) if ffid is not None else 0
        dacc = 1.0 / n_indicated if n_indicated > 0 else None

    return BenchmarkIndices(
        t_dt=det.time,
        t_drt=det.recovery_time,
        r_fd=det.false_rate,
        r_td=det.true_rate,
        fs_d=det.strength,
        t_it=None if iso is None else iso.time,
        t_irt=None if iso is None else iso.recovery_time,
        r_fi=None if iso is None else iso.false_rate,
        r_ti=None if iso is None else iso.true_rate,
        r_mi=r_mi,
        fs_i=None if iso is None else iso.strength,
        dacc=dacc,
        t_from=t_from,
        t_to=t_to,
    )
