"""Online estimate of the plant's chamber age, for a bank with an age-aware NNFM(0).

DABLib's servomotor chamber ages over long runs: its gas-law ratio p V / (m R T0) falls by
about 0.4 % per 1000 s, and the slower chamber moves NNFM(0)'s residuals past their
thresholds after 30,000 to 50,000 s (docs/simulator.md, "Long runs"). A bank trained with
an age-aware NNFM(0) (``ModelBank.ageing_model``) models the plant at every age; this stage
estimates the age from the data, so that NNFM(0) follows the plant as it ages, while a fault
does not move the estimate:

- the estimate is updated once per period (``update_s``, 1000 s by default), from the
  period's samples only, by least squares of NNFM(0)'s residuals (scaled by its thresholds)
  over a few candidate ages;
- it only grows, and by at most ``max_step`` per period: DABLib's chamber only ages, at
  about a quarter of that rate under DGen's inputs;
- a period with fewer than half of its samples decided (data quality) leaves the estimate
  where it is, and so does a period in which one of NNFM(0)'s residuals exceeds its
  threshold, unless the bank has age-aware faulty models (``ModelBank.fault_ageing_models``):
  then the twins of the faults whose models fit the period best (``AGE_SCORED_FAULTS``)
  score the candidate ages, each at its best strength of the grid, so that the estimate goes
  on while a fault is present.

With an ``age_handover`` (``ModelBank.age_handover``), the bank's own NNFM(0), trained on
the young plant, decides until the estimate reaches it; from then on the ageing model at
the estimate does, with thresholds of its own (``aged_thresholds`` of the calibration), and
so do the age-aware faulty models at the estimate.

The batch decision (:meth:`ChamberAgeTracker.track`) and the monitor (its streaming twin in
``_monitor``) make the same choices from the same samples.
"""

from __future__ import annotations

import numpy as np

from nnfdi import defaults as D
from nnfdi.nn._evaluator import NARXEvaluator

__all__ = ["AgeStream", "ChamberAgeTracker"]


class ChamberAgeTracker:
    """The age estimate of a bank's ageing model, period by period.

    Parameters
    ----------
    bank : ModelBank
        A bank with an ``ageing_model``; NNFM(0) is model 0.
    scale : array-like of shape (n_outputs,)
        The ageing model's thresholds S_k0: the residuals' scale in the least
        squares and, from the handover on, the limit beyond which a period
        does not update the estimate.
    young_scale : array-like of shape (n_outputs,), optional
        That limit before the handover: the thresholds of the bank's own
        NNFM(0); default ``scale``.
    dt : float
        Sampling period [s].
    update_s : float
        Period of the estimate and length of the samples it uses [s].
    max_step : float
        Largest change of the age per period.
    n_candidates : int >= 2
        Candidate ages per period, from the current estimate to
        ``max_step`` above it, evenly spaced.

    Attributes
    ----------
    n_update : int
        Samples per period.
    history : int
        Samples before a period that its regressors need (the bank's ``max_lag``).
    """

    def __init__(
        self,
        bank,
        scale,
        young_scale=None,
        dt=1.0,
        update_s=D.AGE_UPDATE_S,
        max_step=D.AGE_MAX_STEP,
        n_candidates=D.AGE_CANDIDATES,
    ):
        if bank.ageing_model is None:
            raise ValueError("a ChamberAgeTracker needs a bank with an ageing_model")
        scale = _check_scale(scale, "scale")
        young_scale = scale if young_scale is None else _check_scale(young_scale, "young_scale")
        if not update_s > 0 or not dt > 0 or not 0 < max_step <= 1 or int(n_candidates) < 2:
            raise ValueError(
                "need update_s > 0, dt > 0, 0 < max_step <= 1 and n_candidates >= 2; got "
                f"{update_s!r}, {dt!r}, {max_step!r}, {n_candidates!r}"
            )
        self.bank = bank
        self.scale = scale
        self.young_scale = young_scale
        self.n_update = max(int(round(update_s / dt)), 1)
        self.max_step = float(max_step)
        self.n_candidates = int(n_candidates)
        self.history = int(bank.max_lag)
        self._i0 = bank.index_of(0)
        self._twins = {}
        self._aged = None
        self.n_scored = int(D.AGE_SCORED_FAULTS)

    def candidates(self, age):
        """The ages tried after a period whose estimate was ``age``."""
        steps = np.linspace(0.0, self.max_step, self.n_candidates)
        # rounded, so that a sum of steps meets an age such as the bank's handover exactly
        return np.unique(np.minimum(np.round(age + steps, 12), 1.0))

    def next_age(self, age, U, Y, r0, fits=None):
        """The estimate after one period.

        Parameters
        ----------
        age : float
            The estimate during the period.
        U, Y : ndarray of shape (n, 4), (n, n_outputs)
            Inputs and measured outputs of the period's last ``n <= history +
            n_update`` samples, those before the period first.
        r0 : ndarray of shape (n_update, n_outputs)
            NNFM(0)'s residuals at ``age`` over the period (NaN where no
            decision was made).
        fits : ndarray of shape (n_models, n_grid) or callable, optional
            With age-aware faulty models: each model's mean scaled squared
            residual at each strength over the period's decided samples, as
            the decision had them (:meth:`period_fits`), or a callable that
            returns it when it is needed; a period beyond
            NNFM(0)'s thresholds scores the twins of the ``AGE_SCORED_FAULTS``
            best fitting faults at each candidate age.

        Returns
        -------
        float
        """
        return self._choose(age, U, Y, r0, fits)[0]

    def period_fits(self, residuals, r0, sums=None, count=0):
        """:meth:`next_age`'s ``fits`` from the period's residuals of every model.

        Parameters
        ----------
        residuals : ndarray of shape (n, n_models, n_grid, n_outputs)
            The period's samples, or its last ``n`` ones with ``sums``.
        r0 : ndarray of shape (n, n_outputs)
            NNFM(0)'s, which say which samples were decided.
        sums, count : ndarray of shape (n_models, n_grid) and int, optional
            What :meth:`period_sums` gave for the period's earlier samples.

        Returns
        -------
        ndarray of shape (n_models, n_grid)
        """
        sums, count = self.period_sums(residuals, r0, sums, count)
        return sums / max(count, 1)

    def period_sums(self, residuals, r0, sums=None, count=0):
        """The sums of :meth:`period_fits` and the number of decided samples, sample by
        sample, so that they come out the same however a period is cut (a monitor saved and
        resumed within it)."""
        sums = np.zeros(residuals.shape[1:3]) if sums is None else sums.copy()
        for row, decided in zip(residuals, np.all(np.isfinite(r0), axis=1), strict=True):
            if decided:
                sums += np.sum((row / self.scale) ** 2, axis=-1)
                count += 1
        return sums, count

    def _choose(self, age, U, Y, r0, fits=None):
        """:meth:`next_age`, and the flattened NNFM(0) at the new age when it changed."""
        ok = np.all(np.isfinite(r0), axis=1)
        aged = self.bank.aged(age)
        limit = self.scale if aged else self.young_scale
        if 2 * int(ok.sum()) < self.n_update:
            return age, None
        if np.any(np.abs(r0[ok]) > limit):
            if not self.bank.fault_ageing_models or fits is None:
                return age, None
            faults = self._best_fitting(fits() if callable(fits) else fits)
            if not faults:
                return age, None
            ages = self.candidates(age)
            costs = [min(self._twin_cost(f, g, float(a), U, Y, ok) for f, g in faults)
                     for a in ages]  # fmt: skip
            if not np.all(np.isfinite(costs)):
                return age, None
            return float(ages[int(np.argmin(costs))]), None
        ages = self.candidates(age)
        # once the ageing model decides, the current age's cost comes from the residuals the
        # decision used; each other candidate is the ageing model alone, which evaluates
        # fastest
        costs, buffers = [], []
        if aged:
            costs, buffers = [np.mean((r0[ok] / self.scale) ** 2)], [None]
        for a in ages[len(costs) :]:
            evaluator = NARXEvaluator([self.bank.ageing_model.at_strength(float(a))])
            est = evaluator.estimates(U, Y, "series-parallel")[-len(r0) :, 0]
            costs.append(np.mean(((Y[-len(r0) :] - est)[ok] / self.scale) ** 2))
            buffers.append(evaluator.fc)
        if not np.all(np.isfinite(costs)):
            return age, None
        best = int(np.argmin(costs))
        if not self.bank.aged(ages[best]):
            return float(ages[best]), None  # the young plant's NNFM(0) stays
        return float(ages[best]), buffers[best]

    def _best_fitting(self, fits):
        """``(fault, grid index)`` of the faults with twins whose models fit the period best
        at the current age, and the strength at which each fits best."""
        bank = self.bank
        scored = []
        for f in bank.fault_ageing_models:
            own = fits[bank.index_of(f)]
            if np.any(np.isfinite(own)):
                g = int(np.nanargmin(own))
                scored.append((float(own[g]), f, g))
        return [(f, g) for _, f, g in sorted(scored)[: self.n_scored]]

    def _twin_cost(self, fault, g, age, U, Y, ok):
        """The mean scaled squared residual over the period of the twin of ``fault`` at
        ``age``, at the best of the grid's strengths next to and at index ``g``."""
        grid = self.bank.strength_grid
        twin = self._twins.get(fault)
        if twin is None:
            # the twin at each strength of the grid, at ages 0 and 1; its parameters at an
            # age lie on the line between (the age enters the first-layer biases linearly)
            model = self.bank.fault_ageing_models[fault]
            twin = []
            for strength in grid:
                ends = [NARXEvaluator([model.at_age(a).at_strength(float(strength))])
                        for a in (0.0, 1.0)]  # fmt: skip
                positions = np.flatnonzero(ends[0].fc != ends[1].fc)
                base = ends[0].fc[positions]
                twin.append((ends[0], positions, base, ends[1].fc[positions] - base))
            self._twins[fault] = twin
        n = len(ok)
        costs = []
        # the strength changes little with an age a step away: the best at the current age
        # and its neighbours
        for evaluator, positions, base, slope in twin[max(g - 1, 0) : g + 2]:
            evaluator.fc[positions] = base + age * slope
            r = Y[-n:] - evaluator.estimates(U, Y, "series-parallel")[-n:, 0]
            costs.append(np.mean(np.sum((r[ok] / self.scale) ** 2, axis=-1)))
        return float(np.min(costs))

    def track(self, U, Y, residuals, initial_age=0.0):
        """The estimate over a whole record, and NNFM(0)'s residuals at it.

        Parameters
        ----------
        U, Y : ndarray of shape (n_samples, 4), (n_samples, n_outputs)
            The record's inputs and outputs on its regular grid (held values
            where samples are missing).
        residuals : ndarray of shape (n_samples, n_models, [n_grid,] n_outputs)
            The bank's residuals at age 0, NaN where no decision is made;
            NNFM(0)'s are replaced in place by its residuals at the estimate,
            and so are those of every model with age-aware faulty models.
        initial_age : float in [0, 1], default 0.0
            The estimate of the first period.

        Returns
        -------
        ndarray of shape (n_samples,)
            The age estimate each sample was decided with.
        """
        n = len(U)
        age = float(initial_age)
        ages = np.full(n, age)
        # a view: the periods already decided hold their residuals at their own estimate
        own = residuals[:, self._i0, 0] if residuals.ndim == 4 else residuals[:, self._i0]

        def decide_at(age, lo):
            """NNFM(0)'s residuals of the period from ``lo`` at ``age``, where the bank's own
            (the young plant's NNFM(0), or the ageing model at age 0) are not those; with
            age-aware faulty models, every model's."""
            if age == 0.0 or not self.bank.aged(age):
                return
            hi = min(lo + self.n_update, n)
            undecided = np.isnan(own[lo:hi, 0])
            if self.bank.fault_ageing_models:
                r = self.bank_residuals_at(age, U, Y, lo, hi)
                r[undecided] = np.nan
                residuals[lo:hi] = r
                return
            r0 = self.residuals_at(age, U, Y, lo, hi)
            r0[undecided] = np.nan
            residuals[lo:hi, self._i0] = r0[:, None, :] if residuals.ndim == 4 else r0

        decide_at(age, 0)
        b = self.n_update
        scoring = bool(self.bank.fault_ageing_models) and residuals.ndim == 4
        while b < n:
            lo = max(b - self.n_update - self.history, 0)
            period = slice(b - self.n_update, b)
            fits = None
            if scoring:

                def fits(period=period):
                    return self.period_fits(residuals[period], own[period])

            age = self.next_age(age, U[lo:b], Y[lo:b], own[period], fits)
            decide_at(age, b)
            ages[b:] = age
            b += self.n_update
        return ages

    def residuals_at(self, age, U, Y, lo, hi):
        """NNFM(0)'s residuals at ``age`` for the samples ``lo:hi``.

        NNFM(0) at ``age`` alone: a network alone in its pack is evaluated the same way
        in any bank, so these are the residuals the monitor's kernel computes with the
        whole bank, bit for bit (``tests/fdi/test_ageing.py`` checks it).
        """
        evaluator = NARXEvaluator([self.bank.ageing_model.at_strength(float(age))])
        start = max(lo - self.history, 0)
        est = evaluator.estimates(U[start:hi], Y[start:hi], "series-parallel")
        return Y[lo:hi] - est[lo - start :, 0]

    def bank_residuals_at(self, age, U, Y, lo, hi):
        """Every model's residuals at ``age`` for the samples ``lo:hi``, per strength of the
        grid: with ``ModelBank.age_parameters`` written into a copy of the bank's kernel
        buffer, as the monitor writes them into its own."""
        bank = self.bank
        if self._aged is None:
            self._aged = bank._evaluator_copy()
        positions, values = bank.age_parameters(age)
        self._aged.fc[positions] = values
        start = max(lo - self.history, 0)
        est = self._aged.estimates(U[start:hi], Y[start:hi], "series-parallel")
        return Y[lo:hi, None, None, :] - est[lo - start :][:, bank._columns, :]


def _check_scale(scale, name):
    scale = np.asarray(scale, dtype=np.float64)
    if scale.ndim != 1 or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
        raise ValueError(f"{name} must be positive finite thresholds, got {scale!r}")
    return scale


class AgeStream:
    """The streaming twin of :meth:`ChamberAgeTracker.track`, sample by sample.

    Parameters
    ----------
    tracker : ChamberAgeTracker
    n_outputs : int

    Attributes
    ----------
    age : float
        The current estimate (the age the next sample is decided at).
    count : int
        Samples pushed since the last reset.
    """

    def __init__(self, tracker, n_outputs):
        self.tracker = tracker
        self._length = tracker.history + tracker.n_update
        self._values = np.full((self._length, 4 + n_outputs), np.nan)
        self._r0 = np.full((tracker.n_update, n_outputs), np.nan)
        bank = tracker.bank
        # with age-aware faulty models: the period's residuals of every model, added up
        # (period_fits) only when a period beyond NNFM(0)'s thresholds needs them, from the
        # sums carried over a restart within the period and the samples since (from ``_first``)
        self._period = None
        if bank.fault_ageing_models and bank.strength_grid is not None:
            shape = (tracker.n_update, len(bank), bank.strength_grid.size, n_outputs)
            self._period = np.full(shape, np.nan)
            self._carried = np.zeros(shape[1:3])
        self.reset()

    def reset(self, age=0.0):
        """Back to ``age`` (the estimate of the first period), no samples."""
        self.age = float(age)
        self.count = 0
        self._values[:] = np.nan
        self._r0[:] = np.nan
        self._new_period()

    def _new_period(self):
        self._first, self._carried_count = 0, 0
        if self._period is not None:
            self._carried[:] = 0.0

    def push(self, values, r0, r=None):
        """Take one sample; at the end of a period, the new estimate.

        Parameters
        ----------
        values : ndarray of shape (4 + n_outputs,)
            CV, P1, P2, T1 and the outputs the bank saw (held values of a
            missing sample).
        r0 : ndarray of shape (n_outputs,)
            NNFM(0)'s residuals of the sample at :attr:`age` (NaN: not decided).
        r : ndarray of shape (n_models, n_grid, n_outputs), optional
            Every model's residuals of the sample, for a bank with age-aware
            faulty models.

        Returns
        -------
        tuple of ndarray or None
            ``(positions, values)`` to write into the bank kernel's ``fc``
            (``ModelBank.age_parameters``) when the estimate changed at or past
            the bank's handover age, else None.
        """
        tracker = self.tracker
        self._values[self.count % self._length] = values
        self._r0[self.count % tracker.n_update] = r0
        if self._period is not None:
            self._period[self.count % tracker.n_update] = r
        self.count += 1
        if self.count % tracker.n_update:
            return None
        n = min(self.count, self._length)
        rows = (self.count - n + np.arange(n)) % self._length
        window = self._values[rows]
        fits = None
        if self._period is not None:
            first, carried, carried_count = self._first, self._carried.copy(), self._carried_count

            def fits():
                return tracker.period_fits(self._period[first:], self._r0[first:], carried,
                                           carried_count)  # fmt: skip

        self._new_period()
        new, alone = tracker._choose(self.age, window[:, :4], window[:, 4:], self._r0, fits)
        if new == self.age:
            return None
        self.age = new
        bank = tracker.bank
        if not bank.aged(new):
            return None  # before the handover: the young plant's models stay
        if alone is None or bank.fault_ageing_models:
            return bank.age_parameters(new)
        return bank._age_parameters(alone)

    def state_arrays(self):
        """The state as arrays: ``(scalars, values, r0, fits)``, scalars ``[age, count,
        decided samples of the period]``, ``fits`` the period's sums of every model's scaled
        squared residuals (an empty array without age-aware faulty models)."""
        fits, decided = np.zeros((0, 0)), 0
        if self._period is not None:
            done = self.count % self.tracker.n_update
            fits, decided = self.tracker.period_sums(
                self._period[self._first : done], self._r0[self._first : done],
                self._carried, self._carried_count,
            )  # fmt: skip
        scalars = np.array([self.age, float(self.count), float(decided)])
        return scalars, self._values.copy(), self._r0.copy(), fits

    def load_state_arrays(self, scalars, values, r0, fits=None):
        """Resume from :meth:`state_arrays`; returns the ``(positions, values)`` of the age."""
        own = np.zeros((0, 0)) if self._period is None else self._carried
        # a state written before the fits were kept has none, and two scalars
        fits = np.zeros_like(own) if fits is None else fits
        if (values.shape != self._values.shape or r0.shape != self._r0.shape
                or scalars.size not in (2, 3) or fits.shape != own.shape):  # fmt: skip
            raise ValueError("the saved age estimate does not fit this bank")
        self.age, self.count = float(scalars[0]), int(scalars[1])
        np.copyto(self._values, values)
        np.copyto(self._r0, r0)
        self._new_period()
        if self._period is not None:
            # the period's samples so far are in the saved sums; the buffer takes the rest
            np.copyto(self._carried, fits)
            self._carried_count = int(scalars[2]) if scalars.size == 3 else 0
            self._first = self.count % self.tracker.n_update
        return self.tracker.bank.age_parameters(self.age)
