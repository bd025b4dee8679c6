"""Stages of a reproduction with their cache: bank, calibration, records, results.

Every stage writes its products into ``out_dir`` and a marker
``out_dir/cache/<stage>.json`` holding the fingerprint of everything it
depends on (its settings and the fingerprints of the stages before it). A
stage is reused when its marker's fingerprint matches, unless ``force``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from nnfdi._io import write_table
from nnfdi.damadics import SCENARIOS, FaultProfile, SimulationConfig, simulate_many
from nnfdi.damadics.faults import fault_info
from nnfdi.damadics.records import RecordSettings, record_seed, with_pressure
from nnfdi.fdi import Diagnoser, read_calibration
from nnfdi.workflows import (
    CalibrationSettings,
    calibrate_damadics_bank,
    structure_selection_table,
    train_damadics_bank,
)

from ._decisions import method_indices, signals_of_result
from ._settings import ReproductionSettings, code_fingerprint, fingerprint

__all__ = ["RunSpec", "StageCache", "evaluate_run", "run_specs"]

#: Version of the run summaries; part of their fingerprint, bumped when their content changes.
RESULT_VERSION = 3
# Bumped when calibration code changes what it stores (2: the learnt single-stage ratio;
# 3: signatures over strengths and the strength interval scale of strength-aware banks).
CALIBRATION_VERSION = 3

Progress = Callable[[str, int, int], None]


def _noop(stage: str, done: int, total: int) -> None:
    return None


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-able: {type(obj).__name__}")


def _clean(obj):
    """Replace NaN / inf by None, recursively (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(obj, path: Path) -> None:
    """Write strict JSON atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_clean(obj), indent=1, default=_json_default, allow_nan=False))
    tmp.replace(path)


class StageCache:
    """Fingerprint markers of the stages of one output folder.

    Parameters
    ----------
    out_dir : Path
        Output folder; markers go to ``out_dir/cache``.
    force : bool
        Treat every marker as stale.

    Attributes
    ----------
    computed : list of str
        Stages (re)computed by this run, in order.
    reused : list of str
        Stages taken from the cache.
    """

    def __init__(self, out_dir: Path, force: bool = False):
        self.dir = Path(out_dir) / "cache"
        self.force = force
        self.computed: list[str] = []
        self.reused: list[str] = []

    def _path(self, name: str) -> Path:
        return self.dir / f"{name}.json"

    def valid(self, name: str, fp: str, *products: Path) -> bool:
        """Whether stage ``name`` with fingerprint ``fp`` can be reused."""
        if self.force:
            return False
        path = self._path(name)
        if not path.exists() or not all(Path(p).exists() for p in products):
            return False
        try:
            ok = json.loads(path.read_text()).get("fingerprint") == fp
        except (OSError, ValueError):
            return False
        if ok:
            self.reused.append(name)
        return ok

    def mark(self, name: str, fp: str, **info) -> None:
        """Record that stage ``name`` was computed with fingerprint ``fp``."""
        self.computed.append(name)
        write_json({"fingerprint": fp, **info}, self._path(name))

    def info(self, name: str) -> dict:
        """The marker's content (empty if absent)."""
        path = self._path(name)
        return json.loads(path.read_text()) if path.exists() else {}


# --------------------------------------------------------------------------- structure, bank
def structure_stage(out: Path, s: ReproductionSettings, cache: StageCache, jobs: int = 1,
                    scheduler=None) -> pd.DataFrame:  # fmt: skip
    """Train the candidate structures of NNFM(0): the table behind Table 3.

    With ``scheduler`` (``nnfdi.campaign``), each candidate is a task; without, they
    are trained here one after the other. The table is the same.
    """
    from nnfdi.workflows import ModelSettings

    target = out / "cache" / "structure.csv"
    model = ModelSettings(**{**asdict(s.model), "epochs": s.structure_epochs})
    fp = fingerprint(
        "structure",
        code_fingerprint("models"),
        s.structures,
        model.to_dict(),
        s.structure_records.to_dict(),
        s.structure_tol,
        s.random_state,
    )
    if cache.valid("structure", fp, target):
        return pd.read_csv(target)
    t0 = time.perf_counter()
    sel = structure_selection_table(
        s.structures, model, s.structure_records, s.structure_tol, s.random_state,
        jobs=jobs if scheduler is not None else 1, scheduler=scheduler,
    )  # fmt: skip
    table = sel.table.copy()
    write_table(table, target)
    cache.mark("structure", fp, seconds=time.perf_counter() - t0, selected=list(sel.selected))
    return table


def _bank_file_fingerprint(path: Path) -> str:
    return fingerprint("bank-file", (path / "bank.json").read_text())


def bank_stage(
    out: Path,
    s: ReproductionSettings,
    bank,
    noise_name: str,
    noise: bool,
    jobs: int,
    cache: StageCache,
    progress: Progress,
    scheduler=None,
):
    """Train NNFM(0..19) on records of one noise setting into ``out/bank-<noise>``.

    A given bank (ModelBank or path) is copied there instead, for both noise
    settings. Returns ``(bank, fingerprint)``.
    """
    from nnfdi.nn.bank import ModelBank

    target = out / f"bank-{noise_name}"
    name = f"bank-{noise_name}"
    if bank is not None:
        if isinstance(bank, str | Path):
            bank = ModelBank.load(bank)
        bank.save(target)
        fp = _bank_file_fingerprint(target)
        if not cache.valid(name, fp, target / "bank.json"):
            cache.mark(name, fp, source="given")
        return ModelBank.load(target), fp
    records = RecordSettings(
        **{**s.records.to_dict(), "noise": noise, "excitations": tuple(s.records.excitations)}
    )
    fp = fingerprint(
        name,
        code_fingerprint("models"),
        s.model.to_dict(),
        records.to_dict(),
        sorted(s.strengths.items()),
        s.random_state,
    )
    if cache.valid(name, fp, target / "bank.json"):
        return ModelBank.load(target), fp
    t0 = time.perf_counter()
    stage = f"train ({noise_name})"
    progress(stage, 0, 20)
    trained = train_damadics_bank(
        "all",
        s.model,
        records,
        dict(s.strengths),
        jobs=jobs,
        random_state=s.random_state,
        progress=lambda done, total, label: progress(stage, done, total),
        scheduler=scheduler,
    )
    trained.save(target)
    cache.mark(name, fp, seconds=time.perf_counter() - t0)
    return ModelBank.load(target), fp


def calibration_stage(
    out: Path,
    s: ReproductionSettings,
    bank,
    bank_fp: str,
    noise_name: str,
    noise: bool,
    jobs: int,
    cache: StageCache,
    progress: Progress,
    scheduler=None,
    records: str | Path | None = None,
):
    """Thresholds and signatures for one noise setting into ``out/bank-<noise>``.

    With ``records`` (a folder or fsspec URL), the calibration runs' tasks write
    their records to ``<records>/calibrate-<noise>/`` and the calibration reads them
    from there.

    Returns
    -------
    (ModelBank, str, dict)
        The calibrated bank, its fingerprint and the calibration summary.
    """
    from nnfdi.nn.bank import ModelBank

    target = out / f"bank-{noise_name}-calibrated"
    name = f"calibrate-{noise_name}"
    # the tolerances are learnt with the detection rule the reproduction diagnoses with
    cal = CalibrationSettings(**{**asdict(s.calibration), "noise": noise,
                                 "fault_free": s.calibration.fault_free,
                                 "confirmation": s.confirmation})  # fmt: skip
    fp = fingerprint(
        name, CALIBRATION_VERSION, code_fingerprint("calibration"), bank_fp, _cal_dict(cal)
    )
    summary_path = out / "cache" / f"{name}-summary.json"
    if cache.valid(name, fp, target / "bank.json", summary_path):
        return ModelBank.load(target), fp, json.loads(summary_path.read_text())
    t0 = time.perf_counter()
    bank = ModelBank.load(out / f"bank-{noise_name}")
    where = None if records is None else f"{str(records).rstrip('/')}/calibrate-{noise_name}"
    summary = calibrate_damadics_bank(
        bank, cal, jobs=jobs, progress=lambda d, t: progress(f"calibrate ({noise_name})", d, t),
        scheduler=scheduler, records=where,
    )  # fmt: skip
    bank.save(target)
    summary_dict = summary.to_dict()
    for key in ("single_stage_ratio", "outlier_tolerance", "strength_interval_scale"):
        summary_dict[key] = bank.calibration["fdi"].get(key)
    write_json(summary_dict, summary_path)
    cache.mark(name, fp, seconds=time.perf_counter() - t0)
    return ModelBank.load(target), fp, json.loads(summary_path.read_text())


def _cal_dict(cal: CalibrationSettings) -> dict:
    d = asdict(cal)
    d["fault_free"] = cal.fault_free.to_dict()
    return d


# --------------------------------------------------------------------------- runs and records
@dataclass(frozen=True)
class RunSpec:
    """One simulated run of the evaluation.

    Attributes
    ----------
    id : str
        File stem (scenario id, ``"showcase-f3-incipient"``, ``"reference-1500"``).
    kind : {"scenario", "showcase", "reference", "validation"}
        A Step-I scenario, a showcase run, the noise-free fault-free twin of
        the scenarios of one length, or the fault-free record of Figure 2.
    fault : str or None
        ``"f1"`` .. ``"f19"``; None for fault-free runs.
    mode : str
        Benchmark mode (``"abrupt-big"``, ``"incipient"``, ...) or ``"fault-free"``.
    profile : FaultProfile or None
    duration_s : float
        Record length [s] (possibly truncated).
    t_on, t_from, t_hor : float
        Time zones [s] (t_hor is the benchmark's, even when truncated).
    seed : int
        Noise seed (the same for both noise settings).
    """

    id: str
    kind: str
    fault: str | None
    mode: str
    profile: FaultProfile | None
    duration_s: float
    t_on: float
    t_from: float
    t_hor: float
    seed: int

    @property
    def truncated(self) -> bool:
        """The record is shorter than the benchmark horizon."""
        return self.kind == "scenario" and self.duration_s < self.t_hor

    def to_dict(self) -> dict:
        d = asdict(self)
        d["profile"] = None if self.profile is None else asdict(self.profile)
        return d


def run_specs(s: ReproductionSettings) -> list[RunSpec]:
    """Every run of the evaluation: showcase, scenarios, references, validation."""
    specs = []
    for index, sc in enumerate(s.showcase):
        number = fault_info(sc.fault).number
        profile = FaultProfile(sc.fault, sc.strength, onset_s=sc.onset_s, ramp_s=sc.ramp_s)
        specs.append(
            RunSpec(
                f"showcase-{sc.name}",
                "showcase",
                sc.fault,
                sc.mode,
                profile,
                sc.duration_s,
                s.discard_s,
                sc.onset_s,
                sc.duration_s,
                record_seed(s.random_state, number, "test", 200 + index),
            )
        )
    durations = set()
    for sc in SCENARIOS.values():
        if s.scenarios is not None and sc.id not in s.scenarios:
            continue
        duration = sc.duration_s
        if s.max_horizon_s is not None:
            duration = min(duration, float(s.max_horizon_s))
        durations.add(duration)
        number = fault_info(sc.fault).number
        specs.append(
            RunSpec(
                sc.id,
                "scenario",
                sc.fault,
                sc.mode,
                sc.profile,
                duration,
                sc.t_on_s,
                sc.t_from_s,
                sc.t_hor_s,
                record_seed(s.random_state, number, "test", 100 + sc.number),
            )
        )
    for duration in sorted(durations):
        specs.append(
            RunSpec(
                f"reference-{int(duration)}",
                "reference",
                None,
                "fault-free",
                None,
                duration,
                300.0,
                duration,
                duration,
                record_seed(s.random_state, 0, "test", 300),
            )
        )
    specs.append(
        RunSpec(
            "validation",
            "validation",
            None,
            "fault-free",
            None,
            s.validation_duration_s,
            s.discard_s,
            s.validation_duration_s,
            s.validation_duration_s,
            record_seed(s.random_state, 0, "test", 400),
        )
    )
    return specs


def records_stage(
    out: Path,
    specs: list[RunSpec],
    noise_name: str,
    noise: bool,
    jobs: int,
    cache: StageCache,
    progress: Progress,
    scheduler=None,
) -> dict[str, Path]:
    """Simulate the runs of one noise setting into ``out/records/<noise>/*.parquet``.

    With ``scheduler`` (``nnfdi.campaign``), each run is a task that writes its
    record where the workers see ``out`` (a shared folder on a remote cluster);
    the runs finished before a failure stay cached.
    """
    folder = out / "records" / noise_name
    folder.mkdir(parents=True, exist_ok=True)
    name = f"records-{noise_name}"
    old = cache.info(name).get("runs", {}) if not cache.force else {}
    code = code_fingerprint("records")
    fps = {sp.id: fingerprint("record", code, sp.to_dict(), noise) for sp in specs}
    paths = {sp.id: folder / f"{sp.id}.parquet" for sp in specs}
    todo = [sp for sp in specs if old.get(sp.id) != fps[sp.id] or not paths[sp.id].exists()]
    if not todo:
        cache.reused.append(name)
        return paths
    t0 = time.perf_counter()
    configs = [
        SimulationConfig(
            sp.duration_s,
            () if sp.profile is None else (sp.profile,),
            None,
            noise,
            sp.seed,
            extended=True,
            name=sp.id,
        )
        for sp in todo
    ]
    total = len(configs)
    progress(f"simulate ({noise_name})", 0, total)
    if scheduler is not None:
        from nnfdi.campaign import Task, run_tasks

        tasks = [Task(simulate_record_file, {"config": c, "path": str(paths[sp.id])}, label=sp.id)
                 for sp, c in zip(todo, configs, strict=True)]  # fmt: skip
        stage = f"simulate ({noise_name})"
        done = run_tasks(tasks, jobs=jobs, scheduler=scheduler,
                         progress=lambda d, t: progress(stage, d, t))  # fmt: skip
        for i, sp in enumerate(todo):
            if done.results[i] is not None:
                old[sp.id] = fps[sp.id]
        cache.mark(name, fingerprint(name, sorted(old.items())), runs=old,
                   seconds=time.perf_counter() - t0)  # fmt: skip
        done.raise_for_failures(f"simulations ({noise_name})")
        return paths
    # in bounded batches, so that memory stays small and progress moves
    batch = max(1, 2 * max(jobs, 1))
    done = 0
    for start in range(0, total, batch):
        part = todo[start : start + batch]
        frames = simulate_many(configs[start : start + batch], n_jobs=jobs)
        for sp, df in zip(part, frames, strict=True):
            write_table(with_pressure(df), paths[sp.id])
            old[sp.id] = fps[sp.id]
        done += len(part)
        progress(f"simulate ({noise_name})", done, total)
    cache.mark(
        name, fingerprint(name, sorted(fps.items())), runs=old, seconds=time.perf_counter() - t0
    )
    return paths


def simulate_record_file(config: SimulationConfig, path: str) -> str:
    """Simulate one run and write it (with Ps') to ``path``: a task of the records stage."""
    from nnfdi.damadics.simulator import run_config

    write_table(with_pressure(run_config(config)), Path(path))
    return path


def read_record(path: Path, discard_s: float = 0.0) -> pd.DataFrame:
    """A stored record from ``discard_s`` on."""
    df = pd.read_parquet(path)
    return df[df["t"] >= discard_s].reset_index(drop=True)


# --------------------------------------------------------------------------- evaluation
def fault_effect(faulty: pd.DataFrame, reference: pd.DataFrame, t_from: float) -> dict:
    """Largest change of X and F caused by the fault (noise-free twin runs).

    Returns
    -------
    dict
        ``effect_X``, ``effect_F``: max |y_fault - y_fault-free| over t >= t_from.
    """
    n = min(len(faulty), len(reference))
    f, r = faulty.iloc[:n], reference.iloc[:n]
    after = f["t"].to_numpy() >= t_from
    out = {}
    for col in ("X", "F"):
        d = np.abs(f[col].to_numpy() - r[col].to_numpy())[after]
        out[f"effect_{col}"] = float(d.max()) if d.size else 0.0
    return out


def _first_time(mask: np.ndarray, t: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def _delayed_rho(result, start: float, dt: float) -> dict[str, list[float]]:
    """rho_ki(t_end, T = t, start) of every model: the paper's Tables 5 and 6."""
    t = result.timepts
    use = t >= start
    r = np.nan_to_num(result.residuals[use], nan=0.0)
    rho = np.sqrt(np.sum(r**2, axis=0) * dt)
    return {lab: [float(rho[j, 0]), float(rho[j, 1])] for j, lab in enumerate(result.fault_labels)}


def evaluate_run(
    bank,
    record: pd.DataFrame,
    spec: RunSpec,
    s: ReproductionSettings,
    noise_name: str,
    effect: dict | None = None,
):
    """Diagnose one faulty run and summarise it.

    Parameters
    ----------
    bank : ModelBank
        Calibrated bank of the noise setting.
    record : DataFrame
        The run from ``s.discard_s`` on (with its ``fN`` column).
    spec : RunSpec
    s : ReproductionSettings
    noise_name : str
    effect : dict, optional
        Output of :func:`fault_effect` for the run.

    Returns
    -------
    (dict, DiagnosisResult, DiagnosisResult or None)
        The JSON-able summary of the run, the per-sample result of
        ``s.scheme`` and that of ``s.compare_scheme`` (None if not set).

    Notes
    -----
    The keys ``ss_*`` of the summary describe the run under
    ``s.compare_scheme`` (by default the combined scheme, which adds the
    single-stage probability test for the undetectable group).
    """
    diag = _diagnoser(bank, s, s.scheme)
    result = diag.run(record)
    d = result.diagnosis
    t = result.timepts
    fault = spec.fault
    fs = record[fault].to_numpy(dtype=float) if fault in record else np.zeros(len(record))
    signals = signals_of_result(result, fault)
    indices = method_indices(t, fs, signals, max(spec.t_on, float(t[0])), spec.t_hor, spec.t_from)
    det_time = d.detection_time
    tau = _first_time(np.isfinite(result.tau), t)
    detected = det_time is not None and det_time >= spec.t_from
    detected_thr = tau is not None and tau >= spec.t_from
    iso = d.isolated_threshold
    iso_ok = detected_thr and iso == fault
    thresholds = [float(x) for x in read_calibration(bank)[0].thresholds_]
    row = {
        "id": spec.id,
        "kind": spec.kind,
        "fault": fault,
        "mode": spec.mode,
        "noise": noise_name == "noise-on",
        "noise_setting": noise_name,
        "strength": None if spec.profile is None else spec.profile.strength,
        "t_on": spec.t_on,
        "t_from": spec.t_from,
        "t_hor": spec.t_hor,
        "t_end": float(t[-1]),
        "truncated": spec.truncated,
        "detected": bool(detected),
        "detection_time": det_time,
        "detection_delay": det_time - spec.t_from if detected else None,
        "detection_method": d.detection_method if detected else None,
        "false_detection": det_time is not None and det_time < spec.t_from,
        "false_detection_time": det_time if det_time is not None and not detected else None,
        "detected_threshold": bool(detected_thr),
        "detection_delay_threshold": tau - spec.t_from if detected_thr else None,
        "group": d.group_name,
        "group_members": list(d.group),
        "remaining": list(d.remaining),
        "isolated_threshold": iso,
        "isolated_threshold_correct": bool(iso_ok),
        "isolation_time": d.isolation_time,
        "isolation_delay": d.isolation_time - spec.t_from if iso_ok else None,
        "most_probable": d.most_probable,
        "probability": d.probability,
        "confidence": d.confidence,
        "ambiguous": list(d.ambiguous),
        "isolated_probability": bool(detected and d.most_probable == fault),
        "isolation_delay_probability": indices["probability"]["t_it"],
        "indices": indices,
        "thresholds": thresholds,
        # the decision's NNFM(0) from then on: the age-aware one, at the estimated age
        "age_aware_since": result.age_aware_since,
        "chamber_age_end": None if result.chamber_age is None else float(result.chamber_age[-1]),
        **_own_model_fit(result, fault, tau, thresholds, bank),
        **(effect or {}),
    }
    if spec.kind == "showcase":
        start = tau if tau is not None else (det_time if det_time is not None else spec.t_from)
        row["delayed_from"] = start
        row["delayed_rho"] = _delayed_rho(result, start, float(diag.dt or 1.0))
        j = result.fault_labels.index(fault)
        row["p_one_time"] = _first_time(result.probabilities[:, j] >= 0.99, t)
    other = None
    if s.compare_scheme:
        other = _diagnoser(bank, s, s.compare_scheme).run(record)
        od = other.diagnosis
        o_time = od.detection_time
        o_ok = o_time is not None and o_time >= spec.t_from
        o_sig = signals_of_result(other, fault)
        o_idx = method_indices(t, fs, o_sig, max(spec.t_on, float(t[0])), spec.t_hor, spec.t_from)
        row.update(
            {
                "ss_scheme": s.compare_scheme,
                "ss_detected": bool(o_ok),
                "ss_detection_time": o_time,
                "ss_detection_method": od.detection_method,
                "ss_detection_delay": o_time - spec.t_from if o_ok else None,
                "ss_false_detection": o_time is not None and not o_ok,
                "ss_most_probable": od.most_probable,
                "ss_probability": od.probability,
                "ss_confidence": od.confidence,
                "ss_isolated_probability": bool(o_ok and od.most_probable == fault),
                "ss_indices": o_idx["probability"],
            }
        )
    return row, result, other


def _own_model_fit(result, fault: str, tau: float | None, thresholds, bank) -> dict:
    """How the true fault's own model fits the run after tau (threshold isolation check)."""
    j = result.fault_labels.index(fault)
    strength = next((m.strength for m in bank.models if m.fault_label == fault), None)
    out = {"own_model_strength": strength, "own_exceed_fraction": None, "own_max_ratio": None}
    if tau is None:
        return out
    r = result.residuals[result.timepts >= tau, j, :]
    r = r[np.isfinite(r).all(axis=1)]
    if not len(r):
        return out
    ratio = np.abs(r) / np.asarray(thresholds)
    out["own_exceed_fraction"] = float(np.mean((ratio > 1).any(axis=1)))
    out["own_max_ratio"] = float(ratio.max())
    return out


def _diagnoser(bank, s: ReproductionSettings, scheme: str) -> Diagnoser:
    return Diagnoser(
        bank,
        window=s.window_s,
        vote_window=s.vote_window_s,
        scheme=scheme,
        confirmation=s.confirmation,
        outlier_tolerance=s.outlier_tolerance,
        single_stage_ratio=s.single_stage_ratio,
    )


def sample_frame(result) -> pd.DataFrame:
    """Per-sample residuals, rho, P, CF of every model (for the figures)."""
    cols: dict[str, np.ndarray] = {"t": result.timepts}
    for j, lab in enumerate(result.fault_labels):
        cols[f"rX_{lab}"] = result.residuals[:, j, 0]
        cols[f"rF_{lab}"] = result.residuals[:, j, 1]
        cols[f"rho1_{lab}"] = result.rho[:, j, 0]
        cols[f"rho2_{lab}"] = result.rho[:, j, 1]
        cols[f"P_{lab}"] = result.probabilities[:, j]
    cols["CF"] = result.confidence
    cols["tau"] = result.tau
    cols["detection_time"] = result.detection_time
    cols["most_probable"] = result.most_probable.astype(str)
    return pd.DataFrame(cols)


def results_stage(
    out: Path,
    s: ReproductionSettings,
    bank,
    cal_fp: str,
    specs: list[RunSpec],
    paths: dict[str, Path],
    effects: dict[str, dict],
    noise_name: str,
    cache: StageCache,
    progress: Progress,
    records_name: str | None = None,
    jobs: int = 1,
    scheduler=None,
) -> list[dict]:
    """Diagnose every faulty run of one noise setting (cached per run).

    ``records_name`` names the records' noise setting when it is not
    ``noise_name`` (a second bank diagnosing the same records). With
    ``scheduler`` (``nnfdi.campaign``), each run is a task that reads the
    calibrated bank from ``out/bank-<noise_name>-calibrated`` and its record,
    and writes its summary; without, the runs are diagnosed here in turn.
    """
    folder = out / "results" / noise_name
    folder.mkdir(parents=True, exist_ok=True)
    name = f"diagnose-{noise_name}"
    diag_settings = (
        s.window_s,
        s.vote_window_s,
        s.scheme,
        s.confirmation,
        s.outlier_tolerance,
        s.discard_s,
        s.single_stage_ratio,
        s.compare_scheme,
    )
    rec_info = cache.info(f"records-{records_name or noise_name}").get("runs", {})
    old = cache.info(name).get("runs", {}) if not cache.force else {}
    faulty = [sp for sp in specs if sp.kind in ("scenario", "showcase")]
    new, todo = {}, []
    t0 = time.perf_counter()
    stage = f"diagnose ({noise_name})"
    progress(stage, 0, len(faulty))
    for sp in faulty:
        fp = fingerprint(
            "result",
            RESULT_VERSION,
            code_fingerprint("diagnosis"),
            cal_fp,
            rec_info.get(sp.id),
            diag_settings,
            effects.get(sp.id),
        )
        need = [folder / f"{sp.id}.json"]
        if sp.kind == "showcase":
            need += [folder / f"{sp.id}-samples.parquet"]
            need += [folder / f"{sp.id}-samples-compare.parquet"] if s.compare_scheme else []
        if old.get(sp.id) != fp or not all(p.exists() for p in need):
            todo.append(sp)
        new[sp.id] = fp
    done = len(faulty) - len(todo)
    progress(stage, done, len(faulty))
    args = [
        {"record_path": str(paths[sp.id]), "spec": sp, "s": s, "noise_name": noise_name,
         "effect": effects.get(sp.id), "folder": str(folder)}
        for sp in todo
    ]  # fmt: skip
    if scheduler is None:
        for a in args:
            diagnose_run_file(bank, **a)
            done += 1
            progress(stage, done, len(faulty))
    else:
        from nnfdi.campaign import Task, run_tasks

        bank_path = str(out / f"bank-{noise_name}-calibrated")
        tasks = [Task(diagnose_run_file, {"bank": bank_path, **a}, label=a["spec"].id)
                 for a in args]  # fmt: skip
        finished = run_tasks(
            tasks, jobs=jobs, scheduler=scheduler,
            progress=lambda d, t: progress(stage, done + d, len(faulty)),
        )  # fmt: skip
        if not finished.ok:  # keep what finished for the rerun, then say what is missing
            for a, result in zip(args, finished.results, strict=True):
                if result is None:
                    new.pop(a["spec"].id)
            cache.mark(name, fingerprint(name, sorted(new.items())), runs=new,
                       seconds=time.perf_counter() - t0)  # fmt: skip
            finished.raise_for_failures(f"diagnoses ({noise_name})")
    rows = [json.loads((folder / f"{sp.id}.json").read_text()) for sp in faulty]
    if new == old:
        cache.reused.append(name)
    else:
        cache.mark(
            name, fingerprint(name, sorted(new.items())), runs=new, seconds=time.perf_counter() - t0
        )
    return rows


def diagnose_run_file(bank, record_path: str, spec: RunSpec, s: ReproductionSettings,
                      noise_name: str, effect: dict | None, folder: str) -> str:  # fmt: skip
    """Diagnose one stored run and write its summary (and samples): a task of the results stage.

    ``bank`` is a calibrated bank or the path of its folder (read once per process).
    Returns the path of the summary ``<folder>/<spec.id>.json``.
    """
    if isinstance(bank, str | Path):
        bank = cached_bank(bank)
    folder = Path(folder)
    record = read_record(Path(record_path), s.discard_s)
    row, result, other = evaluate_run(bank, record, spec, s, noise_name, effect)
    target = folder / f"{spec.id}.json"
    write_json(row, target)
    if spec.kind == "showcase":
        write_table(sample_frame(result), folder / f"{spec.id}-samples.parquet")
        if other is not None:
            write_table(sample_frame(other), folder / f"{spec.id}-samples-compare.parquet")
    return str(target)


_BANKS: dict = {}


def cached_bank(path: str | Path):
    """The bank of a folder (``nnfdi.nn.load_bank``), kept for the next task of this process
    while its files are unchanged (the last four folders)."""
    from nnfdi.nn import load_bank

    folder = Path(path)
    try:
        stamp = tuple((p.stat().st_mtime_ns, p.stat().st_size) for p in sorted(folder.iterdir()))
    except OSError:
        stamp = None
    key = (str(folder.resolve()), stamp)
    if key not in _BANKS:
        if len(_BANKS) >= 4:
            _BANKS.pop(next(iter(_BANKS)))
        _BANKS[key] = load_bank(folder)
    return _BANKS[key]


def effects_of(specs: list[RunSpec], paths: dict[str, Path]) -> dict[str, dict]:
    """Effect of each fault on X and F from the noise-free records."""
    refs = {sp.duration_s: paths[sp.id] for sp in specs if sp.kind == "reference"}
    out = {}
    ref_frames: dict[float, pd.DataFrame] = {}
    for sp in specs:
        if sp.kind not in ("scenario", "showcase"):
            continue
        if sp.kind == "showcase":
            continue
        ref = ref_frames.setdefault(sp.duration_s, read_record(refs[sp.duration_s]))
        out[sp.id] = fault_effect(read_record(paths[sp.id]), ref, sp.t_from)
    return out


# --------------------------------------------------------------------------- strength sweep
#: Version of the sweep tables; part of their fingerprint.
SWEEP_VERSION = 1


def separability_stage(out: Path, s: ReproductionSettings, jobs: int, cache: StageCache):
    """What a perfect residual can see and tell apart (noise-free runs), cached."""
    from ._strength_sweep import separability_table

    name = "separability"
    target = out / "cache" / f"{name}.parquet"
    fp = fingerprint(
        name, SWEEP_VERSION, code_fingerprint("sweep"), s.sweep_faults, s.separability_step
    )
    if not cache.valid(name, fp, target):
        n = int(round(1.0 / s.separability_step))
        levels = [round(s.separability_step * k, 6) for k in range(1, n + 1)]
        write_table(separability_table(levels, faults=s.sweep_faults, jobs=jobs), target)
        cache.mark(name, fp)
    return pd.read_parquet(target)


def sweep_stage(
    out: Path,
    s: ReproductionSettings,
    kind: str,
    bank,
    cal_fp: str,
    jobs: int,
    cache: StageCache,
    progress: Progress,
    scheduler=None,
    bank_path: Path | None = None,
) -> pd.DataFrame:
    """Isolation and size by strength with one calibrated bank (noise on), cached.

    ``bank_path``, the calibrated bank's folder, lets each run be a task of ``scheduler``.
    """
    from ._strength_sweep import strength_sweep

    name = f"sweep-{kind}"
    target = out / "cache" / f"{name}.parquet"
    fp = fingerprint(
        name,
        SWEEP_VERSION,
        RESULT_VERSION,
        code_fingerprint("sweep"),
        cal_fp,
        list(s.sweep_strengths),
        s.sweep_seeds,
        s.sweep_faults,
        s.window_s,
        s.vote_window_s,
        s.discard_s,
        s.random_state,
        s.confirmation,
    )
    if not cache.valid(name, fp, target):
        t0 = time.perf_counter()
        stage = f"sweep ({kind})"
        df = strength_sweep(
            bank,
            strengths=s.sweep_strengths,
            seeds=range(s.sweep_seeds),
            faults=s.sweep_faults,
            noise=True,
            window_s=s.window_s,
            start_s=s.discard_s,
            random_state=s.random_state,
            jobs=jobs,
            progress=lambda done, total: progress(stage, done, total),
            scheduler=scheduler,
            bank_path=bank_path,
            confirmation=s.confirmation,
            vote_window=s.vote_window_s,
        )
        write_table(df, target)
        cache.mark(name, fp, seconds=time.perf_counter() - t0)
    return pd.read_parquet(target)
