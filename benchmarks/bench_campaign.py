"""Campaigns on Dask: speed-up of 1 against 2 workers, and overhead against the current pool.

Every measurement runs in a fresh Python process (imports, numba's cached kernels and the
cluster's start-up count, as they do for a user), ``--repeat`` times; the medians are
reported.

- ``sweep``: :func:`nnfdi.evaluation.sweep.run_sweep` of ``--runs`` runs (the issue's target
  is 1000) in this process (``jobs=1``), on a LocalCluster of 1 worker and of 2 workers.
- ``simulate``: ``simulate_many`` of ``--records`` records, the current threads against
  ``scheduler="local"`` (a LocalCluster of one worker with 1 or 2 threads in the process,
  ``dask1``, ``dask2``) and against LocalClusters of 2 worker processes (``dask2-fork``,
  ``dask2-spawn``).
- ``train``: the models of one bank, the current process pool against LocalClusters.
- ``reproduce``: the smoke (or ``--preset quick`` or ``full``) reproduction, stage by stage:
  the current pool against LocalClusters of 1 and 2 workers.

Usage::

    python benchmarks/bench_campaign.py --runs 1000 --repeat 3      # all parts
    python benchmarks/bench_campaign.py --parts sweep --runs 60 --bank BANK
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve()


# --------------------------------------------------------------------------- children
def _backend(kind: str):
    """(scheduler, jobs, closer) of a condition: pool2, here, dask1, dask2, dask2-spawn.

    ``daskN`` is the LocalCluster a user gets (:func:`nnfdi.campaign.open_client`, with its
    dashboard and its start method); ``daskN-spawn`` the same with spawned workers, Dask's
    default start method; ``daskN-daskdefaults`` the same with Dask's own bookkeeping
    intervals (``nnfdi.campaign.BOOKKEEPING``) instead of nnfdi's.
    """
    if kind == "here":
        return None, 1, lambda: None
    if kind == "pool2":
        return None, 2, lambda: None
    from nnfdi.campaign import open_client

    workers, _, variant = kind.removeprefix("dask").partition("-")
    if variant == "daskdefaults":
        # Dask's own bookkeeping intervals, which nnfdi's LocalCluster would otherwise relax
        from nnfdi.campaign import BOOKKEEPING
        from nnfdi.campaign._runner import dask_variable

        for key, (default, _ours) in BOOKKEEPING.items():
            os.environ[dask_variable(key)] = default
    elif variant:
        os.environ["DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD"] = variant
    stack = contextlib.ExitStack()
    client = stack.enter_context(open_client(int(workers), "local", announce=lambda line: None))
    return client, int(workers), stack.close


def child_sweep(args) -> dict:
    from nnfdi.evaluation.sweep import run_sweep

    grid = json.loads(args.grid)
    t0 = time.perf_counter()
    scheduler, jobs, close = _backend(args.kind)
    if args.kind == "here":
        scheduler = "in-process"
    with tempfile.TemporaryDirectory() as out:
        res = run_sweep(args.bank, out=out, jobs=jobs, scheduler=scheduler, cache=False,
                        figures=False, announce=lambda line: None, **grid)  # fmt: skip
    close()
    return {"seconds": time.perf_counter() - t0, "runs": len(res.table)}


def _records(n: int):
    from nnfdi.damadics import FaultProfile, SimulationConfig
    from nnfdi.damadics.faults import FAULTS

    labels = list(FAULTS)
    return [
        SimulationConfig(
            1500.0,
            (FaultProfile(labels[i % 19], 0.5, onset_s=900.0),),
            seed=i,
            extended=True,
            name=f"r{i}",
        )  # fmt: skip
        for i in range(n)
    ]


def child_simulate(args) -> dict:
    from nnfdi.damadics import simulate_many

    configs = _records(args.records)
    t0 = time.perf_counter()
    if args.kind == "pool2":
        simulate_many(configs, n_jobs=2)
    elif args.kind in ("dask1", "dask2"):
        # what a user of simulate_many(scheduler="local") gets: one worker of N threads
        simulate_many(configs, n_jobs=int(args.kind.removeprefix("dask")), scheduler="local")
    else:  # a LocalCluster of worker processes: dask2-fork, dask2-spawn
        scheduler, jobs, close = _backend(args.kind)
        simulate_many(configs, n_jobs=jobs, scheduler=scheduler)
        close()
    return {"seconds": time.perf_counter() - t0}


def _train_settings():
    from nnfdi.damadics.records import RecordSettings
    from nnfdi.workflows import ModelSettings

    # a small bank, NNFM(0) trained as the faulty models
    model = ModelSettings(hidden_layer_sizes=(6, 4), pressure_taps=2, n_restarts=1,
                          combine_restarts="best", reference_restarts=1,
                          reference_pressure_taps=0, epochs=60)  # fmt: skip
    records = RecordSettings(duration_s=2000.0, excitations=("dgen",), noise=True, random_state=3,
                             reference_records=1)  # fmt: skip
    return model, records


def child_train(args) -> dict:
    from nnfdi.workflows import train_damadics_bank

    model, records = _train_settings()
    t0 = time.perf_counter()
    scheduler, jobs, close = _backend(args.kind)
    train_damadics_bank(args.faults, model, records, jobs=jobs, random_state=3,
                        scheduler=scheduler)  # fmt: skip
    close()
    return {"seconds": time.perf_counter() - t0}


def child_reproduce(args) -> dict:
    from nnfdi.evaluation import full_settings, quick_settings, reproduce, smoke_settings

    presets = {"full": full_settings, "quick": quick_settings, "smoke": smoke_settings}
    settings = presets[args.preset]()
    t0 = time.perf_counter()
    scheduler, jobs, close = _backend(args.kind)
    with tempfile.TemporaryDirectory() as out:
        res = reproduce(out, jobs=jobs, settings=settings, scheduler=scheduler)
    close()
    return {"seconds": time.perf_counter() - t0, "stages": res.timings}


CHILDREN = {
    "sweep": child_sweep,
    "simulate": child_simulate,
    "train": child_train,
    "reproduce": child_reproduce,
}


# --------------------------------------------------------------------------- parent
def _measure(part: str, kinds: tuple[str, ...], repeat: int, extra: list[str]) -> dict:
    """Each condition ``repeat`` times, interleaved (A B C A B C ...) so that a change of the
    machine's load falls on every condition alike; wall and CPU seconds of each child."""
    import resource

    out: dict[str, list[dict]] = {k: [] for k in kinds}
    for _ in range(repeat):
        for kind in kinds:
            cmd = [sys.executable, str(HERE), "--child", part, "--kind", kind, *extra]
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            if done.returncode != 0:
                raise SystemExit(f"{part}/{kind} failed:\n{done.stderr[-3000:]}")
            row = json.loads(done.stdout.strip().splitlines()[-1])
            row["cpu"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            out[kind].append(row)
            print(f"  {part:<9} {kind:<11} {row['seconds']:8.2f} s  (cpu of all processes "
                  f"{row['cpu']:7.2f} s)", flush=True)  # fmt: skip
    return out


def _median(rows: list[dict], key: str = "seconds") -> float:
    return statistics.median(r[key] for r in rows)


def _bank(path: str | None, folder: Path, faults: str) -> str:
    if path:
        return path
    target = folder / "bench-bank"
    if (target / "bank.json").exists():
        return str(target)
    from nnfdi.damadics.records import RecordSettings
    from nnfdi.workflows import CalibrationSettings, calibrate_damadics_bank, train_damadics_bank

    model, records = _train_settings()
    print(f"training and calibrating a small bank ({faults}) into {target} ...", flush=True)
    bank = train_damadics_bank(faults, model, records, jobs=2, random_state=3)
    calibrate_damadics_bank(bank, CalibrationSettings(
        fault_free=RecordSettings(duration_s=1500.0, excitations=("dgen",)),
        run_duration_s=900.0, onset_s=300.0, modes=False, strengths=(0.3, 0.6, 0.9)),
        jobs=2)  # fmt: skip
    bank.save(target)
    return str(target)


def _grid(runs: int, faults: list[str]) -> dict:
    strengths = [round(0.1 * k, 1) for k in range(1, 11)]
    seeds = max(1, -(-runs // (len(faults) * len(strengths))))
    # trim the strengths so that the grid is close to the asked size
    while len(strengths) > 1 and len(faults) * (len(strengths) - 1) * seeds >= runs:
        strengths = strengths[:-1]
    return {"faults": faults, "strengths": strengths, "onsets": [900.0], "seeds": seeds,
            "noise": [True], "after_s": 600.0}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", default="sweep,simulate,train,reproduce")
    parser.add_argument("--runs", type=int, default=60, help="runs of the sweep (target 1000)")
    parser.add_argument("--records", type=int, default=40, help="records of the simulation part")
    parser.add_argument("--faults", default="f1,f2,f7,f13,f16,f18", help="faults of the bank")
    parser.add_argument("--bank", help="a calibrated bank for the sweep (default: train one)")
    parser.add_argument("--preset", default="smoke", choices=("smoke", "quick", "full"))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument(
        "--kinds",
        default="pool2,dask1,dask2",
        help="conditions: pool2 (in-process for the sweep), dask1, dask2, dask2-spawn, ...",
    )
    parser.add_argument("--out", default=str(Path(tempfile.gettempdir()) / "nnfdi-bench"))
    parser.add_argument("--json", help="write the measurements to this file")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--kind", help=argparse.SUPPRESS)
    parser.add_argument("--grid", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(CHILDREN[args.child](args)))
        return

    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    common = ["--records", str(args.records), "--faults", args.faults, "--preset", args.preset]
    kinds = tuple(k.strip() for k in args.kinds.split(",") if k.strip())
    print(f"{os.cpu_count()} cores, load average before: {os.getloadavg()}", flush=True)
    results: dict = {"load_before": os.getloadavg(), "cores": os.cpu_count()}
    if "sweep" in parts:
        bank = _bank(args.bank, folder, args.faults)
        from nnfdi.nn import load_bank

        faults = [lab for lab in load_bank(bank).fault_labels if lab != "fault-free"]
        grid = _grid(args.runs, faults)
        n = len(grid["faults"]) * len(grid["strengths"]) * grid["seeds"]
        print(f"sweep of {n} runs with {bank}", flush=True)
        extra = [*common, "--bank", bank, "--grid", json.dumps(grid)]
        sweep_kinds = tuple(dict.fromkeys("here" if k == "pool2" else k for k in kinds))
        results["sweep"] = _measure("sweep", sweep_kinds, args.repeat, extra)
        results["sweep_runs"] = n
    if "simulate" in parts:
        results["simulate"] = _measure("simulate", kinds, args.repeat, common)
    if "train" in parts:
        results["train"] = _measure("train", kinds, args.repeat, common)
    if "reproduce" in parts:
        results["reproduce"] = _measure("reproduce", kinds, args.repeat, common)
    results["load_after"] = os.getloadavg()
    _report(results)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))


NAMES = {
    "here": "in-process",
    "pool2": "current pool (2)",
    "dask1": "1 worker",
    "dask2": "2 workers",
    "dask1-spawn": "1 worker, spawned",
    "dask2-spawn": "2 workers, spawned",
    "dask2-fork": "2 workers, forked",
    "dask1-daskdefaults": "1 worker, Dask's bookkeeping",
    "dask2-daskdefaults": "2 workers, Dask's bookkeeping",
}


def _kinds(results: dict) -> list[str]:
    """The conditions measured, in the order of --kinds."""
    seen: dict[str, None] = {}
    for part in ("sweep", "simulate", "train", "reproduce"):
        seen.update(dict.fromkeys(results.get(part, {})))
    return list(seen)


def _report(results: dict) -> None:
    print(f"\nmedians; load average before {results['load_before']}, after "
          f"{results['load_after']} (2 cores shared with other work)")  # fmt: skip
    kinds = _kinds(results)
    for key, what in (("seconds", "wall seconds"), ("cpu", "CPU seconds of all processes")):
        print(f"\n{what} (medians), and each condition against the current pool / in-process")
        print("| part | " + " | ".join(NAMES.get(k, k) for k in kinds) + " |")
        print("|---" * (len(kinds) + 1) + "|")
        for part in ("sweep", "simulate", "train", "reproduce"):
            if part not in results:
                continue
            m = {k: _median(v, key) for k, v in results[part].items()}
            base = m.get("pool2", m.get("here", math.nan))
            name = f"sweep ({results['sweep_runs']} runs)" if part == "sweep" else part
            cells = [f"{m[k]:.1f} ({m[k] / base - 1:+.0%})" if k in m else "-" for k in kinds]
            print(f"| {name} | " + " | ".join(cells) + " |")
    if "simulate" in results:
        print(
            "(simulate: 1 worker and 2 workers are simulate_many(scheduler='local'), one "
            "worker of 1 or 2 threads in the process; forked and spawned: worker processes)"
        )
    if "reproduce" in results:
        print("\nreproduction stages (medians, s)")
        runs = results["reproduce"]
        stages = list(next(iter(runs.values()))[0]["stages"])
        print("| stage | " + " | ".join(NAMES.get(k, k) for k in runs) + " |")
        print("|---" * (len(runs) + 1) + "|")
        for stage in stages:
            cells = [statistics.median(r["stages"].get(stage, 0.0) for r in runs[k]) for k in runs]
            print(f"| {stage} | " + " | ".join(f"{c:.1f}" for c in cells) + " |")


if __name__ == "__main__":
    main()
