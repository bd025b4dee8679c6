"""Training of a bank: NNFM(i) for each fault number, in worker processes or as campaign tasks."""

from __future__ import annotations

import functools
import inspect
import math
from dataclasses import dataclass

import numpy as np

from nnfdi import defaults as D

from ._estimator import _is_int, _is_real
from ._evaluator import _check_mode
from ._lm import LM_DEFAULTS
from ._narx import NARXModel
from ._regressors import OUTPUT_COLUMNS, _check_taps, check_outputs, derive_seed
from ._regressors import split_records as _split_records
from .bank import BankModel, ModelBank, _check_grid, fault_label

__all__ = ["BankPlan", "plan_bank", "train_bank"]


def _resolve_strengths(fault_numbers, strengths):
    if strengths is None:
        return [None] * len(fault_numbers)
    if _is_real(strengths):
        return [None if f == 0 else float(strengths) for f in fault_numbers]
    if isinstance(strengths, dict):
        return [None if strengths.get(f) is None else float(strengths[f]) for f in fault_numbers]
    s = list(strengths)
    if len(s) != len(fault_numbers):
        raise ValueError(f"strengths has {len(s)} entries for {len(fault_numbers)} fault numbers")
    return [None if v is None else float(v) for v in s]


def _nan_to_none(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _train_one(records_for, fault_number, narx_params, fractions):
    """Train NNFM(fault_number); returns plain data (runs in worker processes)."""
    records = records_for(fault_number)
    if hasattr(records, "columns"):
        records = [records]
    records = list(records)
    if not records:
        raise ValueError(f"records_for({fault_number}) returned no records")
    train, val, test = _split_records(records, fractions)
    model = NARXModel(**narx_params).fit(train, val or None)
    data_settings = {
        "fractions": [float(f) for f in fractions],
        "n_records": len(records),
        "n_samples": [len(r) for r in records],
        "train_mse": _nan_to_none(model.mse(train)),
        "val_mse": _nan_to_none(model.mse(val)) if val else None,
        "test_mse": _nan_to_none(model.mse(test)) if test else None,
        "random_state": narx_params["random_state"],
    }
    return fault_number, model.to_dict(), data_settings


#: Key of the age-aware NNFM(0)'s task and result when it takes over from NNFM(0).
AGEING = "ageing"


def _ageing_records_of(fault_number, records):
    """``records_for`` of the age-aware NNFM(0) that takes over from NNFM(0)."""
    return records()


def fault_ageing_key(fault_number) -> str:
    """The key of the task and result of an age-aware faulty model."""
    return f"{AGEING}:{int(fault_number)}"


def _fault_ageing_number(key):
    """The fault number of an age-aware faulty model's key, or None for any other key."""
    if isinstance(key, str) and key.startswith(AGEING + ":"):
        return int(key.partition(":")[2])
    return None


def _fault_ageing_records_of(fault_number, records, fault):
    """``records_for`` of the age-aware model of fault ``fault``."""
    return records(fault)


def _records_of(records_for, fault_number):
    """``records_for`` as the task of one model takes it.

    A ``functools.partial`` of a function marked ``reads_own_entry`` (its
    ``table`` keyword maps fault numbers to records, and it reads only
    ``table[fault_number]``) keeps that model's entry only: each task then
    carries its own records, and its cache key depends on them alone.
    """
    if not isinstance(records_for, functools.partial):
        return records_for
    table = records_for.keywords.get("table")
    if not getattr(records_for.func, "reads_own_entry", False) or not isinstance(table, dict):
        return records_for
    own = {k: v for k, v in table.items() if k == fault_number}
    return functools.partial(records_for.func, *records_for.args,
                             **{**records_for.keywords, "table": own})  # fmt: skip


@dataclass
class BankPlan:
    """The models of one bank as tasks, and how their results make the bank.

    :func:`plan_bank` checks a bank's settings and makes the plan without
    training anything; :func:`train_bank` is a plan whose tasks it runs.
    Several plans can share one campaign (:func:`nnfdi.campaign.train_banks`):
    each model is a task of its own, and the bank is assembled from the
    results in whatever order they finished.

    Attributes
    ----------
    records_for : callable
        ``records_for(fault_number) -> list of DataFrame``.
    fault_numbers : list of int
        The models, in bank order.
    strengths : list of float or None
        The metadata strength of each model.
    models : list of (int or str, dict, tuple)
        Per model: its fault number (``AGEING`` for the age-aware NNFM(0)
        that takes over), its ``NARXModel`` parameters (with its seed) and
        the train / validation / test fractions.
    settings : dict
        The bank's settings, with the training's under ``"training"``.
    residual_mode : str
    strength_grid : array or None
        The strength grid of a bank of strength-aware models.
    ageing_records : callable or None
        The records of an age-aware NNFM(0) that takes over from NNFM(0) at
        ``age_handover`` (its task is keyed ``AGEING``).
    age_handover : float
        The bank's ``age_handover`` (0 without such a model).
    fault_ageing_records : callable or None
        ``fault_ageing_records(fault_number)``: the records of the age-aware
        model of that fault (tasks keyed :func:`fault_ageing_key`).
    """

    records_for: object
    fault_numbers: list
    strengths: list
    models: list
    settings: dict
    residual_mode: str
    strength_grid: object = None
    ageing_records: object = None
    age_handover: float = 0.0
    fault_ageing_records: object = None

    def records_of(self, key):
        """The ``records_for`` of the task ``key`` (a fault number, ``AGEING`` or the key of an
        age-aware faulty model)."""
        if key == AGEING:
            return functools.partial(_ageing_records_of, records=self.ageing_records)
        fault = _fault_ageing_number(key)
        if fault is not None:
            return functools.partial(_fault_ageing_records_of, records=self.fault_ageing_records,
                                     fault=fault)  # fmt: skip
        return _records_of(self.records_for, key)

    def campaign_tasks(self, prefix: str = "") -> list:
        """One :class:`nnfdi.campaign.Task` per model, labelled ``prefix`` + its fault label.

        Each task trains one model from its settings and seed and returns
        plain data: ``(fault number, model as a dict of arrays, data settings)``.
        """
        from nnfdi.campaign import Task

        return [
            Task(
                _train_one,
                {
                    "records_for": self.records_of(f),
                    "fault_number": f,
                    "narx_params": p,
                    "fractions": fr,
                },
                label=prefix + _task_label(f),
            )  # fmt: skip
            for f, p, fr in self.models
        ]

    def assemble(self, results) -> ModelBank:
        """The bank from the results of its models' tasks (any order).

        Parameters
        ----------
        results : iterable of tuple
            What each task returned (:meth:`campaign_tasks`).
        """
        by_number = {r[0] if isinstance(r[0], str) else int(r[0]): r for r in results}
        missing = [_task_label(f) for f, _, _ in self.models if f not in by_number]
        if missing:
            raise ValueError(f"no result for the model(s) {', '.join(missing)}")
        models, ageing = [], None
        for f, s in zip(self.fault_numbers, self.strengths, strict=True):
            _, mdict, ds = by_number[f]
            model = NARXModel.from_dict(mdict)
            if f == 0 and model.strength_input:
                ageing, model = model, model.at_strength(0.0)
            models.append(BankModel(fault_number=f, model=model, strength=s,
                                    data_settings=ds))  # fmt: skip
        settings = self.settings
        if AGEING in by_number:
            ageing = NARXModel.from_dict(by_number[AGEING][1])
            settings = {**settings, "ageing_model": by_number[AGEING][2]}
        handover = self.age_handover if AGEING in by_number else 0.0
        fault_ageing, unsplit = {}, {}
        for key, (_, mdict, ds) in by_number.items():
            fault = _fault_ageing_number(key)
            if fault is None:
                continue
            twin = NARXModel.from_dict(mdict)
            own = models[self.fault_numbers.index(fault)].model
            if twin.strength_breaks_ != own.strength_breaks_:
                # the bank writes a twin over its faulty model's networks, grid strength by
                # grid strength, so the two must change piece at the same strengths; where
                # their own errors split them differently, the faulty model decides at every
                # age, as the faulty models of a bank without twins do
                unsplit[str(fault)] = {"model": list(own.strength_breaks_),
                                       "twin": list(twin.strength_breaks_)}  # fmt: skip
                continue
            fault_ageing[fault] = twin
            settings = {**settings, "fault_ageing_models": {
                **settings.get("fault_ageing_models", {}), str(fault): ds}}  # fmt: skip
        if unsplit:
            settings = {**settings, "fault_ageing_left_out": unsplit}
        return ModelBank(models, residual_mode=self.residual_mode, settings=settings,
                         strength_grid=self.strength_grid, ageing_model=ageing,
                         age_handover=handover, fault_ageing_models=fault_ageing)  # fmt: skip


def _task_label(key):
    """The label of a model's task: its fault label, and whether it is age-aware."""
    if key == AGEING:
        return "fault-free, age-aware"
    fault = _fault_ageing_number(key)
    return fault_label(key) if fault is None else f"{fault_label(fault)}, age-aware"


def _train_on_campaign(plan, jobs, scheduler, cache, progress):
    """The models of a bank as tasks of a campaign (``nnfdi.campaign``)."""
    from nnfdi.campaign import run_tasks

    campaign = plan.campaign_tasks()
    count = 0

    def on_task(index, task, ok):
        nonlocal count
        count += 1
        if progress is not None and ok:
            progress(count, len(campaign), task.label)

    done = run_tasks(campaign, jobs=min(jobs, len(campaign)), scheduler=scheduler, cache=cache,
                     on_task=on_task, description="training")  # fmt: skip
    done.raise_for_failures("models")
    return done.results


#: The arguments of :func:`train_bank` that say how it runs, not what the bank is.
_RUNNING = ("jobs", "progress", "scheduler", "cache")
#: The settings of :func:`train_bank` that one model may have of its own (``overrides``).
OVERRIDABLE = ("n_restarts", "combine_restarts", "pressure_taps", "epochs", "max_fail")


def _check_overrides(overrides, fault_numbers, base) -> dict:
    """``overrides`` as {fault number: {setting: value}}, checked; only real changes kept."""
    if overrides is None:
        return {}
    if not isinstance(overrides, dict):
        raise ValueError(f"overrides must be a dict by fault number, got {overrides!r}")
    out = {}
    for f, changes in overrides.items():
        if not _is_int(f) or int(f) not in fault_numbers:
            raise ValueError(f"overrides names model {f!r}, which is not among {fault_numbers}")
        if not isinstance(changes, dict):
            raise ValueError(f"overrides of model {f} must be a dict of settings, got {changes!r}")
        unknown = sorted(set(changes) - set(OVERRIDABLE))
        if unknown:
            raise ValueError(
                f"overrides of model {f}: {', '.join(unknown)} cannot differ between models "
                f"(one of {', '.join(OVERRIDABLE)})"
            )
        params = {**base, **changes}
        NARXModel(**params)._validate_params()
        if (_check_taps(params["pressure_taps"]) > 0) != (base["pressure_taps"] > 0):
            raise ValueError(
                f"overrides of model {f}: pressure_taps={params['pressure_taps']!r}, but the "
                f"bank's models have pressure_taps={base['pressure_taps']}; the models of a bank "
                "all have pressure predictors or none"
            )
        # numpy ints are not JSON
        kept = {k: v if k == "combine_restarts" else int(v)
                for k, v in changes.items() if v != base[k]}  # fmt: skip
        if kept:
            out[int(f)] = kept
    return out


def plan_bank(records_for, fault_numbers, **settings) -> BankPlan:
    """Check a bank's settings and plan its models as tasks, without training.

    Parameters
    ----------
    records_for, fault_numbers, **settings
        As :func:`train_bank`, every argument but ``jobs``, ``progress``,
        ``scheduler`` and ``cache``; the same defaults.

    Returns
    -------
    BankPlan
        ``plan.assemble(results)`` of the results of ``plan.campaign_tasks()``
        is the bank :func:`train_bank` trains with these settings, bit for bit.
    """
    running = sorted(set(settings) & set(_RUNNING))
    if running:
        raise TypeError(f"plan_bank takes the bank's settings, not {', '.join(running)}")
    bound = inspect.signature(train_bank).bind(records_for, fault_numbers, **settings)
    bound.apply_defaults()
    arguments = {k: v for k, v in bound.arguments.items() if k not in _RUNNING}
    return _plan(**arguments)


def train_bank(
    records_for,
    fault_numbers,
    strengths=None,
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
    overrides=None,
    strength_input=False,
    strength_grid=None,
    strength_split=D.STRENGTH_SPLIT,
    reference_ageing=False,
    ageing_records=None,
    age_handover=D.AGE_HANDOVER,
    fault_ageing_records=None,
    fractions=D.FRACTIONS,
    lm_params=None,
    residual_mode="series-parallel",
    settings=None,
    jobs=1,
    random_state=0,
    progress=None,
    scheduler=None,
    cache=None,
) -> ModelBank:
    """Train NNFM(i) for each fault number and assemble a bank.

    Parameters
    ----------
    records_for : callable
        ``records_for(fault_number) -> list of DataFrame`` (columns ``CV, P1,
        P2, T1`` and the outputs): the training records of that model, with the fault
        present from t = 0. Must be picklable when ``jobs > 1`` (a top-level
        function or a ``functools.partial`` of one).
    fault_numbers : sequence of int >= 0
        Models to train, 0 for fault-free; bank order follows this sequence.
    strengths : None, float, dict or sequence, default None
        Fault strength of each model's data (metadata only): one value for all
        faulty models, a dict by fault number or one entry per fault number.
    hidden_layer_sizes, outputs, feedback_outputs, input_lags, output_lags
        ``NARXModel`` structure (defaults: ``nnfdi.defaults``, as ``NARXModel``).
    separate_outputs, flow_from_position, pressure_taps
        ``NARXModel`` structure.
    n_restarts : int >= 1
        Networks trained per output of each model (``NARXModel``).
    combine_restarts : {"best", "mean"}
        Keep the restart with the lowest validation MSE, or the mean of all
        restarts as one network (``NARXModel``).
    overrides : dict or None
        Fault number -> training settings of that model alone, from
        ``OVERRIDABLE`` (``n_restarts``, ``combine_restarts``,
        ``pressure_taps`` and the Levenberg-Marquardt ``epochs`` and
        ``max_fail``): for example ``{0: {"n_restarts": 3, "combine_restarts":
        "mean", "pressure_taps": 60}}`` trains NNFM(0), whose residuals set
        the thresholds, with more care. The rest of the structure is one for
        the whole bank, which its kernel evaluates as one, and its models all
        have pressure predictors or none.
    strength_input : bool, default False
        Strength-aware faulty models (``NARXModel(strength_input=True)``):
        ``records_for(i)`` must then give records with a ``strength``
        column. NNFM(0) is never strength-aware.
    strength_grid : sequence of float or None
        Strengths at which the bank evaluates the strength-aware models
        (needed with ``strength_input``).
    strength_split : float > 1 or None, default 10.0
        The faulty models' ``NARXModel(strength_split=...)``: where a
        strength-aware model's validation error differs this much between the
        two sides of a strength, it is fitted again as two pieces. The
        age-aware NNFM(0), whose strength input is the age, is never split.
    reference_ageing : bool, default False
        An age-aware NNFM(0), the bank's ``ageing_model``, trained on records
        with a ``strength`` column holding the age of the plant's chamber
        (``nnfdi.damadics.simulator.chamber_age``): those of
        ``ageing_records``, or without it those of ``records_for(0)``, and
        the ageing model is then NNFM(0) at every age.
    ageing_records : callable or None
        With ``reference_ageing``: ``ageing_records() -> list of DataFrame``
        (picklable when ``jobs > 1``), the ageing model's records. NNFM(0) is
        then trained on ``records_for(0)`` (the young plant) as usual, with
        the same settings, and the ageing model takes over from it at
        ``age_handover``.
    age_handover : float in [0, 1], default ``nnfdi.defaults.AGE_HANDOVER``
        The bank's ``age_handover`` when ``ageing_records`` is given.
    fault_ageing_records : callable or None
        With ``ageing_records`` and ``strength_input``:
        ``fault_ageing_records(fault_number) -> list of DataFrame`` (picklable
        when ``jobs > 1``), records of plants of many chamber ages with
        ``strength`` and ``chamber_age`` columns. Each faulty model then has
        an age-aware twin (``NARXModel(age_input=True)``, the same settings
        and seed) in the bank's ``fault_ageing_models``, which takes over
        with the age-aware NNFM(0). A twin whose own errors split it at other
        strengths than its faulty model (``strength_split``) is left out
        (``settings["fault_ageing_left_out"]`` names it): the faulty model
        then decides at every age.
    fractions : sequence of float, default ``nnfdi.defaults.FRACTIONS``
        Contiguous train / validation / test split of each record.
    lm_params : dict or None
        Levenberg-Marquardt parameters (keys of ``nnfdi.nn.LM_DEFAULTS``).
    residual_mode : {"series-parallel", "parallel"}
        Default mode of the bank.
    settings : dict or None
        Extra JSON-able bank settings; the training settings are stored under
        ``settings["training"]``.
    jobs : int, default 1
        Worker processes (``ProcessPoolExecutor`` with the spawn start method:
        each worker imports the main module, so a script that trains with
        ``jobs > 1`` guards its entry point with ``if __name__ == "__main__":``).
    random_state : int >= 0, default 0
        Model ``i`` is seeded with ``derive_seed(random_state, i)``, so results
        do not depend on ``jobs``.
    progress : callable or None
        ``progress(done, total, label)`` after each model.
    scheduler : None, "local", address or distributed.Client, optional
        Train each model as a task of :func:`nnfdi.campaign.run_tasks`:
        ``"local"`` on a Dask ``LocalCluster`` of ``jobs`` processes (in this
        process for ``jobs=1``), an address (``tcp://host:8786``) or a client
        on an existing cluster. None (default): the process pool above. The
        models are the same bit for bit on every path.
    cache : path or fsspec URL, optional
        Keep each finished model there (implies the campaign path, by
        default on a local cluster): a rerun trains only the missing ones.

    Returns
    -------
    ModelBank
    """
    arguments = dict(locals())  # the bank's settings: every argument but how it runs
    for name in _RUNNING:
        del arguments[name]
    if not _is_int(jobs) or jobs < 1:
        raise ValueError(f"parameter 'jobs' must be an int >= 1, got {jobs!r}")
    plan = _plan(**arguments)
    total = len(plan.models)
    if scheduler is not None or cache is not None:
        return plan.assemble(_train_on_campaign(plan, jobs, scheduler or "local", cache, progress))
    results = []
    if jobs == 1 or total == 1:
        for done, (f, params, fr) in enumerate(plan.models, start=1):
            results.append(_train_one(plan.records_of(f), f, params, fr))
            if progress is not None:
                progress(done, total, _task_label(f))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, total), mp_context=ctx) as ex:
            futs = {ex.submit(_train_one, plan.records_of(f), f, params, fr): f
                    for f, params, fr in plan.models}  # fmt: skip
            for done, fut in enumerate(as_completed(futs), start=1):
                results.append(fut.result())
                if progress is not None:
                    progress(done, total, _task_label(futs[fut]))
    return plan.assemble(results)


def _plan(records_for, fault_numbers, strengths, hidden_layer_sizes, outputs, feedback_outputs,
          input_lags, output_lags, separate_outputs, flow_from_position, pressure_taps,
          n_restarts, combine_restarts, overrides, strength_input, strength_grid, strength_split,
          reference_ageing, ageing_records, age_handover, fault_ageing_records, fractions,
          lm_params, residual_mode, settings, random_state) -> BankPlan:  # fmt: skip
    """:func:`plan_bank` of all of :func:`train_bank`'s settings."""
    fault_numbers = [int(f) for f in fault_numbers]
    if not fault_numbers:
        raise ValueError("fault_numbers must not be empty")
    for f in fault_numbers:
        fault_label(f)
    if len(set(fault_numbers)) != len(fault_numbers):
        raise ValueError(f"fault_numbers must be distinct, got {fault_numbers}")
    if not _is_int(random_state) or random_state < 0:
        raise ValueError(f"parameter 'random_state' must be an int >= 0, got {random_state!r}")
    _check_mode(residual_mode)
    strengths = _resolve_strengths(fault_numbers, strengths)
    lm = dict(LM_DEFAULTS)
    if lm_params:
        unknown = set(lm_params) - set(LM_DEFAULTS)
        if unknown:
            raise ValueError(f"unknown lm_params {sorted(unknown)}")
        lm.update(lm_params)
    outputs, n_feedback = check_outputs(outputs, feedback_outputs)
    base = {
        "hidden_layer_sizes": tuple(int(h) for h in hidden_layer_sizes),
        "outputs": outputs,
        "feedback_outputs": outputs[:n_feedback],
        "input_lags": tuple(int(v) for v in input_lags),
        "output_lags": tuple(int(v) for v in output_lags),
        "separate_outputs": bool(separate_outputs),
        "flow_from_position": bool(flow_from_position),
        "pressure_taps": _check_taps(pressure_taps),
        "n_restarts": n_restarts,
        "combine_restarts": combine_restarts,
        "strength_split": None if strength_split is None else float(strength_split),
        **lm,
    }
    NARXModel(**base)._validate_params()
    base["n_restarts"] = int(base["n_restarts"])  # numpy ints are not JSON
    if not isinstance(strength_input, (bool, np.bool_)):
        raise ValueError(f"parameter 'strength_input' must be a bool, got {strength_input!r}")
    strength_grid = _check_grid(strength_grid)
    if strength_input and strength_grid is None:
        raise ValueError("strength_input=True needs a strength_grid")
    if not isinstance(reference_ageing, (bool, np.bool_)):
        raise ValueError(f"parameter 'reference_ageing' must be a bool, got {reference_ageing!r}")
    if reference_ageing and 0 not in fault_numbers:
        raise ValueError("reference_ageing=True needs the fault-free model (fault number 0)")
    if ageing_records is not None and not (reference_ageing and callable(ageing_records)):
        raise ValueError("ageing_records must be a callable, and needs reference_ageing=True")
    handing_over = ageing_records is not None
    if fault_ageing_records is not None and not (
        handing_over and strength_input and callable(fault_ageing_records)
    ):
        raise ValueError(
            "fault_ageing_records must be a callable, and needs ageing_records and "
            "strength_input=True"
        )
    if handing_over:
        from .bank import _check_age

        age_handover = _check_age(age_handover, "age_handover")
    overrides = _check_overrides(overrides, fault_numbers, base)
    tasks = [
        (
            f,
            {
                **base,
                **overrides.get(f, {}),
                "strength_input": bool(strength_input and f != 0)
                or bool(reference_ageing and f == 0 and not handing_over),
                # NNFM(0)'s strength input, when it has one, is the chamber age
                **({"strength_split": None} if f == 0 else {}),
                "random_state": derive_seed(random_state, f),
            },
            tuple(fractions),
        )
        for f in fault_numbers
    ]
    if handing_over:
        # the ageing model has NNFM(0)'s structure, which the handover needs, with
        # NNFM(0)'s settings and seed, the age its last input; it has the most records, so it
        # goes right after NNFM(0), the other long task: both start first
        i0 = fault_numbers.index(0)
        young = tasks[i0][1]
        tasks.insert(i0 + 1, (AGEING, {**young, "strength_input": True}, tuple(fractions)))
    if fault_ageing_records is not None:
        # each faulty model's age-aware twin has its settings and seed, and the age after the
        # strength as its last input
        tasks += [(fault_ageing_key(f), {**p, "age_input": True}, fr)
                  for f, p, fr in list(tasks) if isinstance(f, int) and f != 0]  # fmt: skip
    training = {
        **{k: (list(v) if isinstance(v, tuple) else v) for k, v in base.items()},
        "overrides": {str(f): dict(o) for f, o in sorted(overrides.items())},
        "strength_input": bool(strength_input),
        **({"reference_ageing": True} if reference_ageing else {}),
        **({"age_handover": age_handover} if handing_over else {}),
        **({"fault_ageing": True} if fault_ageing_records is not None else {}),
        "fractions": [float(x) for x in fractions],
        "random_state": int(random_state),
        "seeds": {str(f): derive_seed(random_state, f) for f in fault_numbers},
    }
    bank_settings = dict(settings or {})
    bank_settings["training"] = training
    return BankPlan(
        records_for=records_for,
        fault_numbers=fault_numbers,
        strengths=strengths,
        models=tasks,
        settings=bank_settings,
        residual_mode=residual_mode,
        strength_grid=strength_grid if strength_input else None,
        ageing_records=ageing_records,
        age_handover=age_handover if handing_over else 0.0,
        fault_ageing_records=fault_ageing_records,
    )
