"""Several banks trained as one campaign: every model of every bank is a task."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from ._plain import describe
from ._runner import CampaignResult, run_tasks

__all__ = ["BanksResult", "read_bank_specs", "train_banks"]

#: What ``train_banks`` takes of a bank: the arguments of ``nnfdi.workflows.train_damadics_bank``
#: that say what the bank is (not how it runs).
BANK_SETTINGS = (
    "faults",
    "model",
    "records",
    "strengths",
    "data",
    "random_state",
    "fault_effects",
    "holdout",
    "mapping",
    "effect_reference",
)


@dataclass
class BanksResult:
    """What :func:`train_banks` did.

    Attributes
    ----------
    paths : dict of str to Path
        The folder of each bank that was written, by its name.
    banks : dict of str to ModelBank or ComposedBank
        The banks that were written, by name.
    missing : list of str
        The banks not written because some of their models failed.
    campaign : CampaignResult
        The campaign of all the models (labels ``<bank>/<model>``).
    settings : dict of str to str
        Each bank's settings as given, readable (for the report).
    """

    paths: dict = field(default_factory=dict)
    banks: dict = field(default_factory=dict)
    missing: list = field(default_factory=list)
    campaign: CampaignResult | None = None
    settings: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Every bank was written."""
        return not self.missing

    @property
    def failures(self) -> list:
        """The failed models (:class:`TaskFailure`, labelled ``<bank>/<model>``)."""
        return list(self.campaign.failures) if self.campaign is not None else []

    def report(self) -> str:
        """The campaign's counts and failures, then the banks written and missing."""
        lines = [self.campaign.report()] if self.campaign is not None else []
        if self.paths:
            lines.append(f"wrote {len(self.paths)} bank(s): " + ", ".join(
                f"{name} ({path})" for name, path in self.paths.items()))  # fmt: skip
        if self.missing:
            lines.append(f"not written ({len(self.missing)}): {', '.join(self.missing)}")
            lines += [f"- {name}: {self.settings.get(name, '')}" for name in self.missing]
        return "\n".join(lines)

    def raise_for_failures(self) -> None:
        """Raise :class:`CampaignError` (one line) naming the failed models and their banks."""
        if self.campaign is not None:
            self.campaign.raise_for_failures("models")


#: Keys of a bank's table in a file of banks that pass to its settings as they are, and those
#: that are paths (relative to the file's folder).
_PASSED = ("faults", "holdout", "effect_reference")
_PATHS = ("data", "mapping", "fault_effects")


def read_bank_specs(source: str | Path | Mapping) -> list[tuple[str, dict]]:
    """The banks of a TOML file (or of its parsed form), as :func:`train_banks` takes them.

    ``[defaults]`` holds what every bank takes unless its own table says
    otherwise; each ``[banks.NAME]`` table is one bank, written to the folder
    ``NAME``. A table takes

    - ``preset`` (``"fast"``, ``"accurate"``), ``noise`` (bool) and ``seed``
      (the seed of the records and of every model): as ``nnfdi train``'s
      ``--preset``, ``--noise`` and ``--seed`` (defaults ``"fast"``, true, 0);
    - ``faults``: ``"all"``, ``"none"``, ``"f1,f7"`` or a list;
    - any field of :class:`~nnfdi.workflows.ModelSettings` (``hidden_layer_sizes``,
      ``outputs``, ``pressure_taps``, ``n_restarts``, ``fault_models``, ...) or
      of the records (``duration_s``, ``excitations``, ``discard_s``), lists
      for tuples;
    - ``strengths``: a table of fault label to training strength (fixed-strength
      models);
    - ``data``, ``mapping``, ``fault_effects`` (paths, relative to the file's
      folder), ``holdout``, ``effect_reference``: a bank from recorded data or
      a plant's composed bank, as in :func:`~nnfdi.workflows.train_damadics_bank`.

    Parameters
    ----------
    source : path or mapping
        The TOML file, or the mapping it parses to (paths then relative to
        the working folder).

    Returns
    -------
    list of (str, dict)
        ``(name, settings)`` per bank, in the file's order.

    Raises
    ------
    ValueError
        A key no bank takes, or settings that do not hold (naming the bank).

    Examples
    --------
    A file ``banks.toml``::

        [defaults]
        faults = "all"
        seed = 1

        [banks.noise-on]
        noise = true

        [banks.noise-off]
        noise = false
        hidden_layer_sizes = [6, 3]
    """
    import tomllib

    if isinstance(source, Mapping):
        doc, base = dict(source), None
    else:
        path = Path(source)
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not TOML: {exc}") from None
        base = path.parent
    unknown = sorted(set(doc) - {"defaults", "banks"})
    if unknown:
        raise ValueError(f"unknown table(s) {', '.join(unknown)}: a file of banks has "
                         "[defaults] and [banks.NAME]")  # fmt: skip
    banks = doc.get("banks") or {}
    if not banks:
        raise ValueError("no bank: give one [banks.NAME] table per bank")
    specs = []
    for name, table in banks.items():
        try:
            specs.append((str(name), _spec_settings({**doc.get("defaults", {}), **table}, base)))
        except (ValueError, TypeError) as exc:
            raise ValueError(f"bank {name}: {exc}") from None
    return specs


def _spec_settings(spec: dict, base: Path | None) -> dict:
    """The settings of one bank's table of a file of banks (:func:`read_bank_specs`)."""
    from nnfdi.damadics.faults import fault_number
    from nnfdi.workflows import training_settings

    spec = dict(spec)
    preset, noise, seed = spec.pop("preset", "fast"), spec.pop("noise", True), spec.pop("seed", 0)
    settings = {k: spec.pop(k) for k in _PASSED if k in spec}
    for k in _PATHS:
        if k in spec:
            p = Path(spec.pop(k))
            settings[k] = p if base is None or p.is_absolute() else base / p
    if "strengths" in spec:
        given = spec.pop("strengths")
        settings["strengths"] = {fault_number(k): float(v) for k, v in given.items()}
    changes = {k: tuple(v) if isinstance(v, list) else v for k, v in spec.items()}
    model, records = training_settings(preset, noise=bool(noise), random_state=int(seed), **changes)
    return {**settings, "model": model, "records": records, "random_state": int(seed)}


def _settings_of(name: str, settings: Mapping | None) -> dict:
    """The bank's settings with ``train_damadics_bank``'s defaults filled in."""
    from nnfdi.workflows import train_damadics_bank

    given = dict(settings or {})
    unknown = sorted(set(given) - set(BANK_SETTINGS))
    if unknown:
        raise ValueError(
            f"bank {name}: unknown setting(s) {', '.join(unknown)}; a bank takes "
            f"{', '.join(BANK_SETTINGS)}"
        )
    bound = inspect.signature(train_damadics_bank).bind(**given)
    bound.apply_defaults()
    return {k: bound.arguments[k] for k in BANK_SETTINGS}


def _plan(name: str, settings: Mapping | None):
    """``(BankPlan, finish)`` of one bank; ``finish`` makes a plant's ComposedBank (or None)."""
    from nnfdi.nn import plan_bank

    s = _settings_of(name, settings)
    try:
        if s["fault_effects"] is None:
            from nnfdi.workflows._training import _damadics_arguments

            keys = ("faults", "model", "records", "strengths", "data", "random_state", "mapping")
            return plan_bank(**_damadics_arguments(*(s[k] for k in keys))), None
        if s["data"] is None:
            raise ValueError("fault_effects compose a plant's NNFM(0): give its records (data)")
        from nnfdi.plant_bank import _plant_plan

        keys = ("data", "fault_effects", "faults", "model", "holdout", "random_state", "mapping",
                "effect_reference")  # fmt: skip
        arguments, finish = _plant_plan(*(s[k] for k in keys))
        return plan_bank(**arguments), finish
    except (ValueError, TypeError, OSError) as exc:
        raise ValueError(f"bank {name}: {exc}") from exc


def _save(bank, folder: Path) -> None:
    """``bank.save``; a model bank's folder loses a composed manifest left from before."""
    from nnfdi.nn import ComposedBank
    from nnfdi.nn._composed import COMPOSED_MANIFEST

    bank.save(folder)
    if not isinstance(bank, ComposedBank):
        (folder / COMPOSED_MANIFEST).unlink(missing_ok=True)


def train_banks(
    banks: Iterable[tuple[str | Path, Mapping | None]] | Mapping[str | Path, Mapping | None],
    out: str | Path | None = None,
    *,
    jobs: int = 1,
    scheduler=None,
    retries: int = 0,
    cache: str | Path | bool | None = None,
    progress: bool | Callable[[int, int], None] | None = None,
    announce: Callable[[str], None] | None = None,
) -> BanksResult:
    """Train several banks as one campaign and save each to its own folder.

    Every model of every bank is one task of a single
    :func:`~nnfdi.campaign.run_tasks` call, so the models of all the banks
    share the workers. Each task simulates (or receives) its records and
    trains one model from its settings and seed. A bank is the one
    :func:`nnfdi.workflows.train_damadics_bank` trains alone with the same
    settings, bit for bit. It is written as ``bank.json`` + ``arrays.npz``
    (a plant's composed bank as its folder of both banks), never pickled.

    Parameters
    ----------
    banks : iterable of (name or folder, settings), or a mapping of them
        Each bank's folder (relative to ``out`` when ``out`` is given) and
        its settings: a mapping of the arguments of
        :func:`~nnfdi.workflows.train_damadics_bank` that say what the bank
        is (``BANK_SETTINGS``: ``faults``, ``model``, ``records``,
        ``strengths``, ``data``, ``random_state``, and for a plant's bank
        ``fault_effects``, ``holdout``, ``mapping``, ``effect_reference``),
        with the same defaults. The banks may differ in any of them (faults,
        structures, outputs, noise, seeds).
    out : str or Path, optional
        The folder of the banks' folders, and of the default cache.
    jobs : int
        Worker processes of a local Dask cluster; 1: in this process.
    scheduler : None, "local", "in-process", address or distributed.Client
        Where the tasks run (:func:`~nnfdi.campaign.open_client`).
    retries : int
        Further attempts of a model whose task failed.
    cache : path, fsspec URL, False or None
        Where each finished model is kept (None: ``<out>/cache`` with
        ``out``, else none; False: none). A rerun trains only the models
        that are not there, and writes every bank again.
    progress, announce
        As :func:`~nnfdi.campaign.run_tasks`: a progress bar (True) or
        ``progress(done, total)`` over all the models, and the receiver of
        the line with the dashboard's link.

    Returns
    -------
    BanksResult
        The banks written and their folders. A model that failed on every
        attempt is in ``.failures`` with its bank and settings (its task's
        label is ``<bank>/<model>``); its bank is not written and is named in
        ``.missing``, while the other banks are written. Nothing is raised
        for it: see :meth:`BanksResult.raise_for_failures`.

    Raises
    ------
    ValueError
        A bank's settings are wrong (the message names the bank), or two banks
        share a folder; nothing has been trained then.
    CampaignError
        The scheduler cannot be reached.

    Examples
    --------
    >>> from nnfdi.campaign import train_banks
    >>> from nnfdi.workflows import training_settings
    >>> model, records = training_settings("fast", noise=True, random_state=1)
    >>> quiet = training_settings("fast", noise=False, random_state=1)[1]
    >>> res = train_banks([("noise-on", {"model": model, "records": records, "random_state": 1}),
    ...                    ("noise-off", {"model": model, "records": quiet, "random_state": 1})],
    ...                   out="banks", jobs=2)  # doctest: +SKIP
    >>> print(res.report())  # doctest: +SKIP
    """
    items = list(banks.items()) if isinstance(banks, Mapping) else list(banks)
    if not items:
        raise ValueError("no banks given")
    root = None if out is None else Path(out)
    folders, seen = [], {}
    for name, _ in items:
        folder = Path(name) if root is None or Path(name).is_absolute() else root / name
        key = str(folder.resolve())
        if key in seen:
            raise ValueError(f"banks {seen[key]} and {name} share the folder {folder}")
        seen[key] = str(name)
        folders.append(folder)
    plans = [_plan(str(name), settings) for name, settings in items]
    tasks, spans = [], []
    for (name, _), (plan, _) in zip(items, plans, strict=True):
        own = plan.campaign_tasks(prefix=f"{name}/")
        spans.append((len(tasks), len(tasks) + len(own)))
        tasks.extend(own)
    if cache is None:
        cache = None if root is None else root / "cache"
    elif cache is False:
        cache = None
    if isinstance(cache, Path) and str(cache.resolve()) in seen:
        raise ValueError(f"bank {seen[str(cache.resolve())]} is in the cache folder {cache}")
    jobs = max(1, min(int(jobs), len(tasks)))  # no idle local workers
    campaign = run_tasks(tasks, jobs=jobs, scheduler=scheduler, retries=retries, cache=cache,
                         progress=progress, description="training banks",
                         announce=announce)  # fmt: skip
    given = {str(name): describe(dict(settings or {}), limit=2000) for name, settings in items}
    result = BanksResult(campaign=campaign, settings=given)
    for (name, _), folder, (plan, finish), (a, b) in zip(items, folders, plans, spans,
                                                         strict=True):  # fmt: skip
        found = campaign.results[a:b]
        if any(r is None for r in found):
            result.missing.append(str(name))
            continue
        bank = plan.assemble(found)
        if finish is not None:
            bank = finish(bank)
        _save(bank, folder)
        result.paths[str(name)] = folder
        result.banks[str(name)] = bank
    return result
