"""The NARX model of the actuator."""

from __future__ import annotations

import numpy as np

from nnfdi import defaults as D
from nnfdi.schema import OUTPUT_COLUMNS

from ._estimator import (
    _LM_CONSTRAINTS,
    MLPRegressorLM,
    NotFittedError,
    ParamsMixin,
    _check_hidden,
    _is_int,
    check_params,
    fix_input,
    mean_network,
)
from ._evaluator import NARXEvaluator, _check_mode
from ._lm import LM_DEFAULTS
from ._mlp import mlp_n_weights, unpack_weights
from ._regressors import (
    _as_record_list,
    _check_lags,
    _check_predictor,
    _check_taps,
    _max_lag,
    _n_regressors,
    _network_inputs,
    _record_age,
    _record_strength,
    _regressors_of,
    check_outputs,
    derive_seed,
    fit_pressure_predictor,
    record_arrays,
)

__all__ = ["COMBINE_RESTARTS", "NARXModel"]

#: What ``NARXModel`` makes of the restarts of a network (keep the best, or average).
COMBINE_RESTARTS = ("best", "mean")

#: Each piece of a split strength-aware model spans at least this many tenths of the range.
_MIN_PIECE_TENTHS = 3
#: Rows a tenth of the strength range needs for its MSE to count in the split: the residuals
#: of a faulty behaviour are heavy-tailed, and a few dozen rows give a ratio of ten by chance.
_MIN_TENTH_ROWS = 100
#: A split is kept when it divides the geometric-mean MSE of the quiet side's tenths by at least
#: this: a side already fitted to its noise (f16 above 0.7, where the valve no longer moves)
#: gains nothing, and its piece would take the strengths next to the break from the other.
_MIN_SPLIT_GAIN = 2.0
#: ``derive_seed`` key of piece 0 of a split model (piece k: this + k), apart from the outputs'.
_PIECE_SEED_KEY = 1000


class NARXModel(ParamsMixin):
    """NARX neural model of the actuator: ``[CV, P1, P2, T1, X, F] -> [X, F](t)``.

    The defaults are the project's (``nnfdi.defaults``), the same as ``nnfdi
    train`` and ``ModelSettings``.

    Parameters
    ----------
    hidden_layer_sizes : tuple of int, default (10, 8)
        Hidden layer widths of each network.
    outputs : tuple of str, default ("X", "F")
        Record columns the model estimates, X first; ``("X", "F", "Ps")``
        adds the chamber-pressure transducer Ps' of DABLib's ExtAct block.
    feedback_outputs : tuple of str or None, default None
        The first outputs, whose past measured values are regressors at each
        output lag; None: all outputs. A measurement fault such as f14 (a gain
        on Ps') is hidden from a model that feeds the faulty signal back, so
        Ps' is best estimated without its own past: ``feedback_outputs=("X",
        "F")``.
    input_lags : tuple of int, default (0, 1, 2)
        Lags of the inputs ``CV, P1, P2, T1``.
    output_lags : tuple of int, default (1,)
        Lags of the outputs ``X, F`` fed back; ``()`` for no output feedback.
    separate_outputs : bool, default True
        False: one network with all outputs; True: one network per output.
    flow_from_position : bool, default True
        The flow network (and the network of every later output) also takes
        the position X(t): measured in series-parallel evaluation, the model's
        own estimate of X(t) in parallel (free-run) evaluation. Needs
        ``separate_outputs=True``.
    pressure_taps : int, default 20
        With ``N > 0``, linear one-step predictors of P1 and P2 from their own
        past N samples are fitted on the training records
        (``fit_pressure_predictor``), and the predicted pressures at each
        input lag are added to the regressors. The position responds to the
        pressures through the plug force, so the transducer noise on P1', P2'
        passes into the X estimate; the predictions carry much less of it,
        and the network learns how to blend them with the measured values.
    n_restarts : int >= 1, default 1
        Networks trained per output from different initialisations, combined
        as ``combine_restarts`` says. Their MSE on the validation records
        (training records without) ranks them: on noisy records early
        stopping sometimes ends a run long before it has converged, and the
        validation MSE tells such runs apart (see docs/models.md). Training time
        grows in proportion.
    combine_restarts : {"best", "mean"}, default "best"
        What becomes of the ``n_restarts`` networks of an output: ``"best"``
        keeps the one with the lowest validation MSE; ``"mean"`` keeps them
        all (those with a finite MSE) as one network whose estimate is their
        mean (``mean_network``: hidden layers ``n_restarts`` times wider,
        block-diagonal). On noisy
        records the mean cancels much of the error that depends on the
        initialisation (see docs/models.md); evaluation costs grow with the
        width.
    strength_input : bool, default False
        A strength-aware model of a faulty behaviour: every network also
        takes the fault strength theta(t) (the records' ``strength`` column,
        unsigned, in [0, 1]) as its last regressor, so one model covers the
        fault's whole range. Its estimates need a strength: ``at_strength``
        gives the ordinary model at one strength (the strength folded into
        the first layer's biases), which the bank evaluates at every
        strength of its grid.
    age_input : bool, default False
        With ``strength_input``, an age-aware model of a faulty behaviour:
        every network also takes the chamber age (the records'
        ``chamber_age`` column, in [0, 1]) after the strength. ``at_age``
        gives the strength-aware model of a plant of one age.
    strength_split : float > 1 or None, default 10.0
        With ``strength_input``: after the fit, the validation MSE (the
        training MSE without validation records) is taken per tenth of the
        strength range. Where their geometric mean on one side of a break is
        ``strength_split`` times that on the other (the break is the change
        point of the log MSE, each side at least three tenths wide), the
        model is fitted again as two pieces, one on the rows of each side: a
        single least-squares fit otherwise spends its networks on the loud
        side. The pieces are kept if they at least halve the geometric-mean
        MSE of the quiet side's tenths on the same rows; a quiet side already
        at its noise gains nothing from its own piece. A tenth with fewer than
        100 rows, or an MSE of 0, does not count. None: never split.
    epochs, goal, max_fail, min_grad, mu, mu_dec, mu_inc, mu_max
        Levenberg-Marquardt parameters (see ``MLPRegressorLM``).
    random_state : int >= 0 or None, default 0
        Seed of the initialisation (per-output networks use
        ``derive_seed(random_state, k)``; restart ``r >= 1`` of a network
        seeded ``s`` uses ``derive_seed(s, r)``).

    Attributes
    ----------
    networks_ : list of MLPRegressorLM
        One network (all outputs) or one per output, in the order of ``outputs``.
    outputs_ : tuple of str
        Validated outputs.
    n_feedback_ : int
        Number of fed-back outputs (the first ``n_feedback_`` of ``outputs_``).
    input_lags_, output_lags_ : tuple of int
        Validated lags.
    max_lag_ : int
        Largest lag, counting the pressure taps; the first ``max_lag_``
        samples of a record have no estimate.
    n_regressors_ : int
        Regressor length ``4 * len(input_lags) + n_feedback_ * len(output_lags)``, plus
        ``2 * len(input_lags)`` with pressure predictors (without the strength
        of a strength-aware model, which comes after them).
    pressure_taps_ : int
        Taps of the pressure predictors (0: none).
    pressure_predictor_ : ndarray of shape (2, pressure_taps_ + 1) or None
        Their coefficients (``fit_pressure_predictor``).
    records_ : list of TrainingRecord
        Training record of each network.
    stop_reasons_ : list of str
        Stop reason of each network.
    n_epochs_ : list of int
        Epochs of each network.
    restart_mse_ : list of list of float or None
        Per network, the scaled-space MSE that chose among the restarts
        (validation, else training), one entry per restart; with
        ``combine_restarts="best"`` the kept network is the first with the
        lowest, with ``"mean"`` the merged network carries that restart's
        training record, stop reason and epochs. None for models assembled from networks
        (pruning) or loaded from files written before restarts existed.
    strength_breaks_ : tuple of float
        The strengths where a strength-aware model changes from one piece to
        the next (``strength_split``); ``()`` for a model of one piece.
    pieces_ : list of NARXModel
        With ``strength_breaks_``, the strength-aware model of each piece
        (piece ``k`` covers the strengths above break ``k - 1`` up to break
        ``k``, the first from 0, the last up to 1); ``networks_``,
        ``records_``, ``stop_reasons_``, ``n_epochs_`` and ``restart_mse_``
        are then the first piece's. Empty for a model of one piece.
    strength_mse_ : ndarray of shape (10,) or None
        The MSE per tenth of the strength range that decided the split (NaN
        for a tenth of fewer than 100 rows) of a strength-aware model fitted
        with ``strength_split``; None otherwise.

    Notes
    -----
    The regressor of sample t is, for each input lag ``d``,
    ``CV, P1, P2, T1`` at ``t - d``, then for each output lag ``d``, ``X, F`` at
    ``t - d`` (``regressor_names`` gives the column names); with
    ``flow_from_position`` the flow network's regressor ends with ``X(t)``.
    Regressor columns that are constant in the training data are removed by the
    networks. Training is always series-parallel (measured past outputs in the
    regressors), with early stopping on the validation records. Estimates can
    be computed series-parallel (one step ahead) or parallel (free run on the
    model's own past estimates, initialised from measured outputs).
    """

    _PARAM_NAMES = (
        "hidden_layer_sizes",
        "outputs",
        "feedback_outputs",
        "input_lags",
        "output_lags",
        "separate_outputs",
        "flow_from_position",
        "pressure_taps",
        "n_restarts",
        "combine_restarts",
        "strength_input",
        "age_input",
        "strength_split",
        *LM_DEFAULTS,
        "random_state",
    )

    def __init__(
        self,
        hidden_layer_sizes=D.HIDDEN_LAYER_SIZES,
        outputs=OUTPUT_COLUMNS,
        feedback_outputs=None,
        input_lags=D.INPUT_LAGS,
        output_lags=D.OUTPUT_LAGS,
        separate_outputs=D.SEPARATE_OUTPUTS,
        flow_from_position=D.FLOW_FROM_POSITION,
        pressure_taps=D.PRESSURE_TAPS,
        n_restarts=D.N_RESTARTS,
        combine_restarts=D.COMBINE_RESTARTS,
        strength_input=False,
        age_input=False,
        strength_split=D.STRENGTH_SPLIT,
        epochs=1000,
        goal=0.0,
        max_fail=6,
        min_grad=1e-7,
        mu=0.001,
        mu_dec=0.1,
        mu_inc=10.0,
        mu_max=1e10,
        random_state=0,
    ):
        self.hidden_layer_sizes = hidden_layer_sizes
        self.outputs = outputs
        self.feedback_outputs = feedback_outputs
        self.input_lags = input_lags
        self.output_lags = output_lags
        self.separate_outputs = separate_outputs
        self.flow_from_position = flow_from_position
        self.pressure_taps = pressure_taps
        self.n_restarts = n_restarts
        self.combine_restarts = combine_restarts
        self.strength_input = strength_input
        self.strength_split = strength_split
        self.age_input = age_input
        self.epochs = epochs
        self.goal = goal
        self.max_fail = max_fail
        self.min_grad = min_grad
        self.mu = mu
        self.mu_dec = mu_dec
        self.mu_inc = mu_inc
        self.mu_max = mu_max
        self.random_state = random_state

    def _validate_params(self):
        check_params(self.get_params(), _LM_CONSTRAINTS)
        if not _check_hidden(self.hidden_layer_sizes):
            raise ValueError(
                "parameter 'hidden_layer_sizes' must be a non-empty sequence of ints >= 1, "
                f"got {self.hidden_layer_sizes!r}"
            )
        if not isinstance(self.separate_outputs, (bool, np.bool_)):
            raise ValueError(
                f"parameter 'separate_outputs' must be a bool, got {self.separate_outputs!r}"
            )
        if not isinstance(self.flow_from_position, (bool, np.bool_)):
            raise ValueError(
                f"parameter 'flow_from_position' must be a bool, got {self.flow_from_position!r}"
            )
        if self.flow_from_position and not self.separate_outputs:
            raise ValueError("flow_from_position=True needs separate_outputs=True")
        if not isinstance(self.strength_input, (bool, np.bool_)):
            raise ValueError(
                f"parameter 'strength_input' must be a bool, got {self.strength_input!r}"
            )
        if not isinstance(self.age_input, (bool, np.bool_)):
            raise ValueError(f"parameter 'age_input' must be a bool, got {self.age_input!r}")
        if self.age_input and not self.strength_input:
            raise ValueError("age_input=True needs strength_input=True")
        split = self.strength_split
        if split is not None and not (_is_number(split) and np.isfinite(split) and split > 1):
            raise ValueError(
                f"parameter 'strength_split' must be a number > 1 or None, got {split!r}"
            )
        _check_taps(self.pressure_taps)
        if not (_is_int(self.n_restarts) and self.n_restarts >= 1):
            raise ValueError(f"parameter 'n_restarts' must be an int >= 1, got {self.n_restarts!r}")
        combine = self.combine_restarts
        if not (isinstance(combine, str) and combine in COMBINE_RESTARTS):
            raise ValueError(
                f"parameter 'combine_restarts' must be one of {COMBINE_RESTARTS}, got {combine!r}"
            )
        rs = self.random_state
        if not (rs is None or (_is_int(rs) and rs >= 0)):
            raise ValueError(f"parameter 'random_state' must be an int >= 0 or None, got {rs!r}")
        check_outputs(self.outputs, self.feedback_outputs)
        return _check_lags(self.input_lags, self.output_lags)

    def _network(self, random_state):
        lm = {k: getattr(self, k) for k in LM_DEFAULTS}
        return MLPRegressorLM(
            hidden_layer_sizes=tuple(int(h) for h in self.hidden_layer_sizes),
            random_state=random_state,
            **lm,
        )

    def _fit_network(self, seed, X, y, Xv, yv):
        """Train ``n_restarts`` networks; keep the lowest validation (else training)
        MSE, or their mean with ``combine_restarts="mean"``."""
        nets, best, best_score, scores = [], 0, np.inf, []
        for r in range(int(self.n_restarts)):
            net = self._network(seed if r == 0 else derive_seed(seed, r)).fit(X, y, Xv, yv)
            score = float(net.val_mse_ if Xv is not None else net.train_mse_)
            scores.append(score)
            # a NaN score (diverged run) never beats a finite one
            if np.isfinite(score) and score < best_score:
                best, best_score = r, score
            nets.append(net)
        # a diverged run would spoil the mean: average the finite ones only
        finite = [r for r, score in enumerate(scores) if np.isfinite(score)]
        if self.combine_restarts == "mean" and len(finite) > 1:
            members = [nets[r] for r in finite]
            return mean_network(members, X, y, Xv, yv, record_from=finite.index(best)), scores
        return nets[best], scores

    def fit(self, records, val_records=None):
        """Train series-parallel on the training records.

        Parameters
        ----------
        records : DataFrame or list of DataFrame
            Training records (columns ``CV, P1, P2, T1``, the outputs, and
            ``strength`` for a strength-aware model, and ``chamber_age`` for an
            age-aware one).
        val_records : DataFrame, list of DataFrame or None
            Validation records for early stopping.

        Returns
        -------
        self : NARXModel
        """
        il, ol = self._validate_params()
        outputs, nb = check_outputs(self.outputs, self.feedback_outputs)
        taps = int(self.pressure_taps)
        coef = fit_pressure_predictor(records, taps) if taps else None
        graded, aged = bool(self.strength_input), bool(self.age_input)
        Phi, T, _ = _regressors_of(records, il, ol, coef, graded, outputs, nb, aged)
        if Phi.shape[0] == 0:
            raise ValueError("the training records are too short for the lags")
        Pv = Tv = None
        if val_records is not None and len(_as_record_list(val_records)) > 0:
            Pv, Tv, _ = _regressors_of(val_records, il, ol, coef, graded, outputs, nb, aged)
            if Pv.shape[0] == 0:
                Pv = Tv = None
        self._fit_rows(Phi, T, Pv, Tv, il, ol, coef, self.random_state)
        if graded and self.strength_split is not None:
            scored = (Phi, T) if Pv is None else (Pv, Tv)
            self.strength_mse_ = self._strength_mse(*scored)
            split = _strength_break(self.strength_mse_, float(self.strength_split))
            if split is not None:
                self._try_pieces(Phi, T, Pv, Tv, il, ol, coef, split, scored)
        return self

    def _try_pieces(self, Phi, T, Pv, Tv, il, ol, coef, split, scored):
        """Fit the two pieces of ``split``; keep them if they fit the quiet side better by
        ``_MIN_SPLIT_GAIN`` on the scored rows, else go back to the model of one piece."""
        single = (self.networks_, self.restart_mse_, self.pressure_predictor_)
        before = self.strength_mse_
        self._fit_pieces(Phi, T, Pv, Tv, il, ol, coef, (split,))
        if _quiet_side_gain(before, self._strength_mse(*scored), split) >= _MIN_SPLIT_GAIN:
            return self
        nets, restart_mse, pressure_predictor = single
        self._set_networks(nets, il, ol, pressure_predictor)
        self.restart_mse_ = restart_mse
        self.strength_mse_ = before
        return self

    def _fit_rows(self, Phi, T, Pv, Tv, il, ol, coef, random_state):
        """Train the networks on regressor rows (``Pv``, ``Tv``: validation rows or None)."""
        if self.separate_outputs:
            position = bool(self.flow_from_position)
            fitted = []
            for k in range(T.shape[1]):
                Xk = _network_inputs(Phi, T, k, position)
                Xvk = None if Pv is None else _network_inputs(Pv, Tv, k, position)
                yvk = None if Tv is None else Tv[:, k]
                seed = derive_seed(random_state, k)
                fitted.append(self._fit_network(seed, Xk, T[:, k], Xvk, yvk))
        else:
            fitted = [self._fit_network(random_state, Phi, T, Pv, Tv)]
        self._set_networks([net for net, _ in fitted], il, ol, coef)
        self.restart_mse_ = [scores for _, scores in fitted]
        return self

    def _strength_mse(self, Phi, T):
        """Mean squared error per tenth of the strength range (NaN with fewer than
        ``_MIN_TENTH_ROWS`` rows)."""
        err = np.sum((T - self.predict_regressors(Phi, position=T[:, 0])) ** 2, axis=1)
        tenth = _strength_tenth(Phi[:, self.n_regressors_])
        out = np.full(10, np.nan)
        for k in range(10):
            sel = (tenth == k) & np.isfinite(err)
            if sel.sum() >= _MIN_TENTH_ROWS:
                out[k] = float(err[sel].mean())
        return out

    def _fit_pieces(self, Phi, T, Pv, Tv, il, ol, coef, breaks):
        """Fit one strength-aware model per piece of the range, each on its own rows."""
        side = _piece_index(breaks, Phi[:, self.n_regressors_])
        side_v = None if Pv is None else _piece_index(breaks, Pv[:, self.n_regressors_])
        params = {**self.get_params(), "strength_split": None}
        pieces = []
        for k in range(len(breaks) + 1):
            rows = side == k
            if not rows.any():
                raise ValueError(f"no training rows in piece {k} of the strengths {breaks}")
            vrows = None if side_v is None else side_v == k
            has_val = vrows is not None and vrows.any()
            piece = NARXModel(**params)
            piece._fit_rows(
                Phi[rows],
                T[rows],
                Pv[vrows] if has_val else None,
                Tv[vrows] if has_val else None,
                il,
                ol,
                coef,
                derive_seed(self.random_state, _PIECE_SEED_KEY + k),
            )
            pieces.append(piece)
        mse = self.strength_mse_
        self._set_pieces(pieces, breaks)
        self.strength_mse_ = mse
        return self

    def _set_pieces(self, pieces, breaks):
        """Make this model the pieces ``pieces`` split at ``breaks`` (its networks and
        training attributes those of the first)."""
        first = pieces[0]
        self._set_networks(
            first.networks_, first.input_lags_, first.output_lags_, first.pressure_predictor_
        )
        self.restart_mse_ = first.restart_mse_
        self.pieces_ = list(pieces)
        self.strength_breaks_ = tuple(float(b) for b in breaks)
        return self

    def _piece_of(self, strength):
        """Index of the piece a strength falls in."""
        return int(_piece_index(self.strength_breaks_, float(strength)))

    def _set_networks(self, nets, il, ol, pressure_predictor=None):
        taps = 0 if pressure_predictor is None else pressure_predictor.shape[1] - 1
        self.outputs_, self.n_feedback_ = check_outputs(self.outputs, self.feedback_outputs)
        self.networks_ = list(nets)
        self.input_lags_ = tuple(il)
        self.output_lags_ = tuple(ol)
        self.pressure_taps_ = taps
        self.pressure_predictor_ = pressure_predictor
        self.max_lag_ = _max_lag(il, ol, taps)
        self.n_regressors_ = _n_regressors(il, ol, taps, self.n_feedback_)
        self.records_ = [n.record_ for n in nets]
        self.stop_reasons_ = [n.stop_reason_ for n in nets]
        self.n_epochs_ = [n.n_epochs_ for n in nets]
        self.restart_mse_ = None
        self.strength_breaks_ = ()
        self.pieces_ = []
        self.strength_mse_ = None
        self._evaluator = None
        return self

    def _check_fitted(self):
        if not hasattr(self, "networks_"):
            raise NotFittedError("this NARXModel is not fitted yet; call fit before using it")

    @property
    def structure_(self) -> list[tuple[int, ...]]:
        """Layer sizes ``(n_inputs_used, *hidden, n_outputs)`` of each network."""
        self._check_fitted()
        return [tuple(n.layer_sizes_) for n in self.networks_]

    @property
    def n_weights_(self) -> int:
        """Total number of weights and biases of the networks (of every piece)."""
        self._check_fitted()
        if self.pieces_:
            return sum(p.n_weights_ for p in self.pieces_)
        return sum(n.n_weights_ for n in self.networks_)

    def regressors(self, records):
        """Regressors and targets of records as this model sees them.

        ``build_regressors`` with the model's lags and pressure predictors,
        and the records' strength as the last column of a strength-aware model
        (followed by the chamber age for an age-aware one).

        Returns
        -------
        Phi, T, index
            As ``build_regressors``.
        """
        self._check_fitted()
        return _regressors_of(
            records,
            self.input_lags_,
            self.output_lags_,
            self.pressure_predictor_,
            bool(self.strength_input),
            self.outputs_,
            self.n_feedback_,
            bool(self.age_input),
        )

    def evaluator(self) -> NARXEvaluator:
        """Compiled evaluator of this model (cached)."""
        self._check_fitted()
        if self.strength_input:
            raise ValueError(
                "a strength-aware model has no evaluator of its own; use at_strength(theta)"
            )
        if getattr(self, "_evaluator", None) is None:
            self._evaluator = NARXEvaluator([self])
        return self._evaluator

    def predict_regressors(self, Phi, position=None):
        """Estimates of the outputs at t from a regressor matrix.

        Parameters
        ----------
        Phi : ndarray of shape (n_rows, n_regressors_)
        position : ndarray of shape (n_rows,), optional
            X(t) for the later networks of a ``flow_from_position`` model:
            the measured position (series-parallel); by default the model's
            own estimate of X(t) (as in a free run).

        Returns
        -------
        ndarray of shape (n_rows, len(outputs_))
        """
        self._check_fitted()
        if self.pieces_:
            Phi = np.asarray(Phi, dtype=np.float64)
            side = _piece_index(self.strength_breaks_, Phi[:, self.n_regressors_])
            out = np.empty((Phi.shape[0], len(self.outputs_)))
            for k, piece in enumerate(self.pieces_):
                rows = side == k
                if rows.any():
                    x = None if position is None else np.asarray(position)[rows]
                    out[rows] = piece.predict_regressors(Phi[rows], position=x)
            return out
        if len(self.networks_) == 1:
            return self.networks_[0].predict(Phi)
        x_hat = self.networks_[0].predict(Phi)
        later = Phi
        if getattr(self, "flow_from_position", False):
            x_in = x_hat if position is None else np.asarray(position, dtype=np.float64)
            later = np.column_stack([Phi, x_in])
        return np.column_stack([x_hat, *(net.predict(later) for net in self.networks_[1:])])

    def predict(self, record, mode="series-parallel", start=None):
        """Estimates of the outputs (X, F, ...) for every sample of one record.

        Parameters
        ----------
        record : DataFrame
            Columns ``CV, P1, P2, T1`` and the outputs.
        mode : {"series-parallel", "parallel"}, default "series-parallel"
            One-step-ahead on measured past outputs, or free run on the model's
            own past estimates.
        start : int or None
            First sample to estimate (default ``max_lag_``); in parallel mode
            the free run starts there, initialised from the measured outputs.

        Returns
        -------
        ndarray of shape (n_samples, len(outputs_))
            Estimates of the outputs, NaN before ``max(start, max_lag_)``.

        Notes
        -----
        A strength-aware model takes the record's ``strength`` column: at a
        constant strength it runs as ``at_strength(theta)``; a varying one
        is supported series-parallel only.
        """
        if self.strength_input:
            return self._graded_predict(record, mode, start)
        U, Y = record_arrays(record, self.outputs_)
        return self.evaluator().estimates(U, Y, mode, start)[:, 0, :]

    def _graded_predict(self, record, mode, start):
        self._check_fitted()
        if self.age_input:
            age = _record_age(record)
            if not (age.size and np.all(age == age[0])):
                raise ValueError("an age-aware model predicts at one chamber age; use at_age(age)")
            return self.at_age(float(age[0])).predict(record, mode, start)
        theta = _record_strength(record)
        if theta.size and np.all(theta == theta[0]):
            return self.at_strength(float(theta[0])).predict(record, mode, start)
        if _check_mode(mode):
            raise ValueError("a varying strength is supported series-parallel only")
        Phi, T, idx = self.regressors(record)
        out = np.full((len(record), len(self.outputs_)), np.nan)
        rows = idx[:, 1]
        est = self.predict_regressors(Phi, position=T[:, 0])
        keep = rows >= (0 if start is None else int(start))
        out[rows[keep]] = est[keep]
        return out

    def at_strength(self, strength) -> NARXModel:
        """The model of the faulty behaviour at one fault strength.

        Parameters
        ----------
        strength : float in [0, 1]
            Unsigned fault strength.

        Returns
        -------
        NARXModel
            An ordinary fitted model (``strength_input=False``) whose networks
            compute exactly what this model's networks compute with the
            strength input at ``strength`` (``nnfdi.nn.fix_input``).
        """
        self._check_fitted()
        if not self.strength_input:
            raise ValueError("at_strength needs a strength-aware model (strength_input=True)")
        if self.age_input:
            raise ValueError("an age-aware model needs its age first: at_age(age).at_strength(...)")
        s = float(strength)
        if not 0.0 <= s <= 1.0:
            raise ValueError(f"strength must be in [0, 1], got {strength!r}")
        if self.pieces_:
            return self.pieces_[self._piece_of(s)].at_strength(s)
        return self._fold(self.n_regressors_, s, strength_input=False)

    def _fold(self, column, value, **changed):
        """This model with input ``column`` held at ``value`` (``fix_input``), its parameters
        ``changed``."""
        nets = [fix_input(net, column, value) for net in self.networks_]
        model = NARXModel(**{**self.get_params(), **changed})._set_networks(
            nets, self.input_lags_, self.output_lags_, self.pressure_predictor_
        )
        model.restart_mse_ = self.restart_mse_
        return model

    def at_age(self, age) -> NARXModel:
        """The strength-aware model of the faulty behaviour of a plant of one chamber age.

        Parameters
        ----------
        age : float in [0, 1]
            Chamber age (``nnfdi.damadics.simulator.chamber_age``).

        Returns
        -------
        NARXModel
            A strength-aware model (``age_input=False``) whose networks compute
            exactly what this model's networks compute with the age input at
            ``age``; its layout is that of a strength-aware model of the same
            structure.
        """
        self._check_fitted()
        if not self.age_input:
            raise ValueError("at_age needs an age-aware model (age_input=True)")
        a = float(age)
        if not 0.0 <= a <= 1.0:
            raise ValueError(f"age must be in [0, 1], got {age!r}")
        if self.pieces_:
            model = NARXModel(**{**self.get_params(), "age_input": False})
            return model._set_pieces([p.at_age(a) for p in self.pieces_], self.strength_breaks_)
        # the age comes after the strength
        return self._fold(self.n_regressors_ + 1, a, age_input=False)

    def mse(self, records, mode="series-parallel"):
        """Mean squared error of the estimates over records and all outputs.

        Parameters
        ----------
        records : DataFrame or list of DataFrame
        mode : {"series-parallel", "parallel"}

        Returns
        -------
        float
            Mean of ``(Y - estimate)**2`` over all estimated samples and all
            outputs, in the units of the records (NaN if no sample).
        """
        self._check_fitted()
        se, n = 0.0, 0
        for rec in _as_record_list(records):
            U, Y = record_arrays(rec, self.outputs_)
            if U.shape[0] == 0:
                continue
            e = Y - self.predict(rec, mode)
            ok = np.all(np.isfinite(e), axis=1)
            se += float(np.sum(e[ok] ** 2))
            n += int(ok.sum()) * Y.shape[1]
        return se / n if n else float("nan")

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        """Plain-data form: ``{"meta": JSON-able dict, "arrays": dict of ndarray}``.

        The arrays of network ``k`` are stored under ``net{k}/<name>`` (see
        ``MLPRegressorLM.to_dict``).
        """
        self._check_fitted()
        params = self.get_params()
        params["hidden_layer_sizes"] = [int(h) for h in params["hidden_layer_sizes"]]
        params["outputs"] = list(self.outputs_)
        params["feedback_outputs"] = list(self.outputs_[: self.n_feedback_])
        params["input_lags"] = [int(v) for v in params["input_lags"]]
        params["output_lags"] = [int(v) for v in params["output_lags"]]
        params["separate_outputs"] = bool(params["separate_outputs"])
        params["flow_from_position"] = bool(params["flow_from_position"])
        params["pressure_taps"] = int(params["pressure_taps"])
        params["n_restarts"] = int(params["n_restarts"])
        params["combine_restarts"] = str(params["combine_restarts"])
        params["strength_input"] = bool(params["strength_input"])
        params["age_input"] = bool(params["age_input"])
        split = params["strength_split"]
        params["strength_split"] = None if split is None else float(split)
        for k in LM_DEFAULTS:
            v = params[k]
            params[k] = int(v) if _is_int(v) else float(v)
        rs = params["random_state"]
        params["random_state"] = None if rs is None else int(rs)
        nets_meta, arrays = [], {}
        pieces_meta = []
        for k, piece in enumerate(self.pieces_):
            d = piece.to_dict()
            pieces_meta.append(d["meta"])
            for name, arr in d["arrays"].items():
                arrays[f"piece{k}/{name}"] = arr
        for k, net in enumerate([] if self.pieces_ else self.networks_):
            d = net.to_dict()
            nets_meta.append(d["meta"])
            for name, arr in d["arrays"].items():
                arrays[f"net{k}/{name}"] = arr
        if self.pressure_predictor_ is not None:
            arrays["pressure_predictor"] = np.array(self.pressure_predictor_)
        meta = {
            "class": "NARXModel",
            "params": params,
            "input_lags": list(self.input_lags_),
            "output_lags": list(self.output_lags_),
            "pressure_taps": int(self.pressure_taps_),
            "networks": nets_meta,
        }
        if self.restart_mse_ is not None:
            meta["restart_mse"] = [[_json_float(v) for v in s] for s in self.restart_mse_]
        if self.pieces_:
            meta["strength_breaks"] = list(self.strength_breaks_)
            meta["pieces"] = pieces_meta
        if self.strength_mse_ is not None:
            meta["strength_mse"] = [_json_float(v) for v in self.strength_mse_]
        return {"meta": meta, "arrays": arrays}

    @classmethod
    def from_dict(cls, data) -> NARXModel:
        """Rebuild a fitted model from ``to_dict`` output."""
        meta, arrays = data["meta"], data["arrays"]
        if meta.get("class") != "NARXModel":
            raise ValueError(f"not a NARXModel dict (class={meta.get('class')!r})")
        params = dict(meta["params"])
        params["hidden_layer_sizes"] = tuple(params["hidden_layer_sizes"])
        params["input_lags"] = tuple(params["input_lags"])
        params["output_lags"] = tuple(params["output_lags"])
        # files written before the outputs were a parameter hold X and F, both fed back
        params["outputs"] = tuple(params.get("outputs", OUTPUT_COLUMNS))
        fb = params.get("feedback_outputs")
        params["feedback_outputs"] = None if fb is None else tuple(fb)
        outputs, nb = check_outputs(params["outputs"], params["feedback_outputs"])
        if "pieces" in meta:
            return cls._from_pieces(meta, arrays, params)
        model = cls(**params)
        nets = []
        for k, nm in enumerate(meta["networks"]):
            pre = f"net{k}/"
            arrs = {n[len(pre) :]: a for n, a in arrays.items() if n.startswith(pre)}
            nets.append(MLPRegressorLM.from_dict({"meta": nm, "arrays": arrs}))
        if len(nets) not in (1, len(outputs)):
            raise ValueError(
                f"a NARXModel of {len(outputs)} outputs has 1 or {len(outputs)} networks, "
                f"got {len(nets)}"
            )
        il, ol = _check_lags(meta["input_lags"], meta["output_lags"])
        taps = _check_taps(meta.get("pressure_taps", 0))
        coef = None
        if taps:
            if "pressure_predictor" not in arrays:
                raise ValueError("the pressure predictor's coefficients are missing")
            coef = _check_predictor(arrays["pressure_predictor"])
            if coef.shape[1] != taps + 1:
                raise ValueError("the pressure predictor does not match pressure_taps")
        position = bool(params.get("flow_from_position", False))
        graded = int(bool(params.get("strength_input", False)))
        # files written before the age input held none
        params["age_input"] = bool(params.get("age_input", False))
        graded += int(params["age_input"])
        if params["age_input"] and not params.get("strength_input", False):
            raise ValueError("an age-aware model needs strength_input")
        if position and len(nets) != len(outputs):
            raise ValueError("a flow_from_position model has one network per output")
        for k, net in enumerate(nets):
            extra = (1 if position and k >= 1 else 0) + graded
            if net.n_features_in_ != _n_regressors(il, ol, taps, nb) + extra:
                raise ValueError("network inputs do not match the lags")
        if sum(n.n_outputs_ for n in nets) != len(outputs):
            raise ValueError(f"the networks must have {len(outputs)} outputs in total")
        model._set_networks(nets, il, ol, coef)
        restart_mse = meta.get("restart_mse")
        if restart_mse is not None:
            ok = isinstance(restart_mse, list) and len(restart_mse) == len(nets)
            ok = ok and all(
                isinstance(s, list) and s and all(v is None or _is_number(v) for v in s)
                for s in restart_mse
            )
            if not ok:
                raise ValueError("restart_mse must list the restarts' MSEs of each network")
            model.restart_mse_ = [[_float_or_nan(v) for v in s] for s in restart_mse]
        model.strength_mse_ = _strength_mse_of(meta)
        return model

    @classmethod
    def _from_pieces(cls, meta, arrays, params) -> NARXModel:
        """A split strength-aware model from its pieces (``to_dict`` of a model with
        ``strength_breaks_``)."""
        breaks, metas = meta.get("strength_breaks"), meta["pieces"]
        ok = isinstance(breaks, list) and breaks and all(_is_number(b) for b in breaks)
        ok = ok and all(a < b for a, b in zip([0.0, *breaks], [*breaks, 1.0], strict=True))
        if not ok:
            raise ValueError(
                f"strength_breaks must increase strictly within (0, 1), got {breaks!r}"
            )
        if not isinstance(metas, list) or len(metas) != len(breaks) + 1:
            raise ValueError(
                f"a model split at {len(breaks)} strengths has {len(breaks) + 1} pieces"
            )
        pieces = []
        for k, piece_meta in enumerate(metas):
            pre = f"piece{k}/"
            sub = {n[len(pre) :]: a for n, a in arrays.items() if n.startswith(pre)}
            piece = cls.from_dict({"meta": piece_meta, "arrays": sub})
            pieces.append(piece)
        first = pieces[0]
        for piece in pieces:
            same = piece.strength_input and not piece.pieces_
            same = same and bool(piece.age_input) == bool(params.get("age_input", False))
            # the networks of two pieces may drop different constant columns: their layer
            # sizes can differ, their regressors cannot
            same = same and (piece.input_lags_, piece.output_lags_, piece.outputs_) == (
                first.input_lags_, first.output_lags_, first.outputs_)  # fmt: skip
            same = same and piece.pressure_taps_ == first.pressure_taps_
            if not same:
                raise ValueError(
                    "the pieces of a split model must be strength-aware models of the same "
                    "regressors and outputs"
                )
        if not params.get("strength_input", False):
            raise ValueError("only a strength-aware model is split by strength")
        model = cls(**params)._set_pieces(pieces, breaks)
        model.strength_mse_ = _strength_mse_of(meta)
        return model


def _piece_index(breaks, strength):
    """Piece of each strength of a model split at ``breaks``: a break belongs to the piece
    below it."""
    return np.searchsorted(np.asarray(breaks, dtype=np.float64), strength, side="left")


def _strength_tenth(strength):
    """Tenth of the strength range of each strength: k for (k/10, (k+1)/10], 0 for 0."""
    s = np.asarray(strength, dtype=np.float64)
    return np.clip(np.ceil(s * 10 - 1e-9) - 1, 0, 9).astype(np.int64)


def _strength_break(tenth_mse, ratio):
    """The break of a split (a multiple of 0.1), or None.

    The change point of the log MSE over the tenths: the break (each side at least
    ``_MIN_PIECE_TENTHS`` wide and with rows) that leaves the least squared deviation of the
    log MSE from its mean on each side. It splits if the geometric means of the two sides
    differ by ``ratio`` or more. In logs, a tenth next to the break that is a few times
    louder than its side stays there, where it would tip the arithmetic means.
    """
    with np.errstate(divide="ignore"):
        log_mse = np.log(np.asarray(tenth_mse, dtype=np.float64))
    best, best_spread = None, np.inf
    for j in range(_MIN_PIECE_TENTHS, 11 - _MIN_PIECE_TENTHS):
        left, right = log_mse[:j], log_mse[j:]
        left, right = left[np.isfinite(left)], right[np.isfinite(right)]
        if not (left.size and right.size):
            continue
        spread = float(np.sum((left - left.mean()) ** 2) + np.sum((right - right.mean()) ** 2))
        if spread < best_spread:
            best, best_spread = (j, abs(float(right.mean() - left.mean()))), spread
    if best is None or best[1] < np.log(float(ratio)):
        return None
    return best[0] / 10


def _quiet_side_gain(before, after, split):
    """How many times a split lowers the geometric-mean MSE of the tenths on its quieter side
    (the side with the lower MSE ``before``)."""
    j = int(round(float(split) * 10))
    with np.errstate(divide="ignore", invalid="ignore"):
        log_before = np.log(np.asarray(before, dtype=np.float64))
        log_after = np.log(np.asarray(after, dtype=np.float64))
    sides = (slice(0, j), slice(j, 10))
    means = []
    for side in sides:
        finite = log_before[side][np.isfinite(log_before[side])]
        means.append(float(finite.mean()) if finite.size else np.inf)
    quiet = sides[int(np.argmin(means))]
    ok = np.isfinite(log_before[quiet]) & np.isfinite(log_after[quiet])
    if not ok.any():
        return 0.0
    return float(np.exp(np.mean(log_before[quiet][ok]) - np.mean(log_after[quiet][ok])))


def _strength_mse_of(meta):
    values = meta.get("strength_mse")
    if values is None:
        return None
    if not (isinstance(values, list) and len(values) == 10):
        raise ValueError("strength_mse must list the MSE of the 10 tenths of the strength range")
    if not all(v is None or _is_number(v) for v in values):
        raise ValueError("strength_mse must hold numbers")
    return np.array([_float_or_nan(v) for v in values])


def _json_float(v):
    v = float(v)
    return v if np.isfinite(v) else None


def _float_or_nan(v):
    return float("nan") if v is None else float(v)


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _remove_hidden_unit(weights, sizes, layer, unit):
    """Weights and sizes of the network without hidden unit ``unit`` of ``layer``.

    ``layer`` counts hidden layers from 1. Row ``unit`` of ``W_layer`` and
    ``b_layer`` and column ``unit`` of ``W_{layer+1}`` are dropped.
    """
    sizes = tuple(sizes)
    new_sizes = list(sizes)
    new_sizes[layer] -= 1
    new_sizes = tuple(new_sizes)
    old = unpack_weights(np.asarray(weights), sizes)
    w = np.empty(mlp_n_weights(new_sizes))
    new = unpack_weights(w, new_sizes)
    for l, ((Wo, bo), (Wn, bn)) in enumerate(zip(old, new, strict=True)):
        Wt, bt = Wo, bo
        if l == layer - 1:
            Wt = np.delete(Wt, unit, axis=0)
            bt = np.delete(bt, unit)
        if l == layer:
            Wt = np.delete(Wt, unit, axis=1)
        Wn[...] = Wt
        bn[...] = bt
    return w, new_sizes
