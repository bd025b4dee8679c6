"""Data quality before decisions: dropouts, frozen signals and bad values never raise a fault.

Sections (``--sections``, default all):

- ``dropouts``: fault-free noisy DGen records (``--seeds``), each damaged at
  ``--positions`` positions by a dropout of 1 to 300 samples of one of four
  kinds: rows deleted, whole rows set to NaN, one signal (X, F, P1 or CV) set to
  NaN, one signal out of range. Counts the damaged records on which a fault is
  detected (a false alarm) and the samples whose decision was suspended.
- ``frozen``: the same records with one signal frozen (held at its value) for 5
  to 300 samples; counts false alarms and how often the frozen signal is named.
- ``faults``: the abrupt Step-I scenarios (1500 s, fault from 900 s), each
  diagnosed as simulated and with a dropout of ``--gap`` seconds of deleted rows
  ending ``--gap-end`` seconds before the onset; counts the faults detected
  with and without the dropout and the change of the detection delay.

A calibrated bank is needed (``nnfdi train --out BANK && nnfdi calibrate --bank
BANK``); calibrate it with this version, which learns the frozen limits.

Run::

    python benchmarks/bench_data_quality.py --bank BANK [--seeds 2] [--positions 21]
        [--sections dropouts,frozen,faults] [--jobs 2]
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np

DURATION_S = 1200.0
LENGTHS = (1, 2, 10, 30, 100, 300)
FROZEN_LENGTHS = (5, 30, 100, 300)


def _diagnose(bank, record):
    from nnfdi.workflows import diagnose_record

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return diagnose_record(bank, record)


def _records(seeds):
    from nnfdi.damadics import simulate

    return [simulate(DURATION_S, (), noise=True, seed=1000 + s) for s in seeds]


def _positions(n, length):
    """``n`` start times spread over the record, the dropout inside it after the 20 s start."""
    return np.linspace(40.0, DURATION_S - length - 20.0, n).round()


def _damage(record, kind, start, length):
    rec = record.copy()
    rows = (rec["t"] >= start) & (rec["t"] < start + length)
    if kind == "rows deleted":
        return rec[~rows].reset_index(drop=True)
    if kind == "rows NaN":
        rec.loc[rows, rec.columns[1:]] = np.nan
        return rec
    signal = kind.split()[0]
    if kind.endswith("NaN"):
        rec.loc[rows, signal] = np.nan
    elif kind.endswith("out of range"):
        rec.loc[rows, signal] = 1.5
    else:  # frozen
        first = int(np.flatnonzero(rows.to_numpy())[0])
        rec.loc[rows, signal] = rec[signal].iloc[first]
    return rec


def _at_range_end(record, kind, start):
    """The damage freezes a signal at 0 or 1: saturation to the data-quality stage."""
    if not kind.endswith("frozen"):
        return False
    value = record.loc[record["t"] >= start, kind.split()[0]].iloc[0]
    return value in (0.0, 1.0)


def _false_alarm_table(bank, records, kinds, lengths, n_positions):
    rows = []
    for kind in kinds:
        for length in lengths:
            alarms = suspended = named = runs = 0
            for record in records:
                for start in _positions(n_positions, length):
                    res = _diagnose(bank, _damage(record, kind, start, length))
                    runs += 1
                    if res.diagnosis.detected and _at_range_end(record, kind, start):
                        found = res.diagnosis.most_probable
                        print(f"  ({kind} at its range end from t = {start:g} s, saturation to "
                              f"the data-quality stage: {found} detected)")  # fmt: skip
                    alarms += int(res.diagnosis.detected)
                    quality = res.table["quality"]
                    suspended += int((quality != "ok").sum())
                    named += int(quality.str.contains(kind.split()[0], regex=False).any())
            rows.append((kind, length, runs, alarms, suspended / runs, named))
    return rows


def section_dropouts(bank, args):
    kinds = ("rows deleted", "rows NaN", "X NaN", "F NaN", "P1 NaN", "CV NaN", "F out of range")
    records = _records(range(args.seeds))
    clean = sum(int(_diagnose(bank, r).diagnosis.detected) for r in records)
    print(f"\n## dropouts ({len(records)} fault-free noisy {DURATION_S:g} s records; "
          f"false alarms on the undamaged records: {clean})")  # fmt: skip
    t0 = time.perf_counter()
    rows = _false_alarm_table(bank, records, kinds, LENGTHS, args.positions)
    print(f"{'damage':>16} {'samples':>7} {'runs':>5} {'false alarms':>12} "
          f"{'suspended/run':>13}")  # fmt: skip
    for kind, length, runs, alarms, suspended, _ in rows:
        print(f"{kind:>16} {length:>7} {runs:>5} {alarms:>12} {suspended:>13.1f}")
    total = sum(r[3] for r in rows)
    print(f"total false alarms: {total} of {sum(r[2] for r in rows)} damaged records "
          f"({time.perf_counter() - t0:.0f} s)")  # fmt: skip


def section_frozen(bank, args):
    kinds = ("X frozen", "F frozen", "P1 frozen", "CV frozen")
    records = _records(range(args.seeds))
    print(f"\n## frozen signals ({len(records)} records)")
    rows = _false_alarm_table(bank, records, kinds, FROZEN_LENGTHS, args.positions)
    print(f"{'damage':>10} {'samples':>7} {'runs':>5} {'false alarms':>12} "
          f"{'suspended/run':>13} {'named frozen':>12}")  # fmt: skip
    for kind, length, runs, alarms, suspended, named in rows:
        print(f"{kind:>10} {length:>7} {runs:>5} {alarms:>12} {suspended:>13.1f} {named:>12}")
    print(f"total false alarms: {sum(r[3] for r in rows)} of {sum(r[2] for r in rows)}")


def section_faults(bank, args):
    from nnfdi.damadics import simulate
    from nnfdi.damadics.scenarios import SCENARIOS

    abrupt = [s for s in SCENARIOS.values() if s.mode.startswith("abrupt")]
    print(
        f"\n## faults still found ({len(abrupt)} abrupt Step-I scenarios; a dropout of "
        f"{args.gap:g} s of deleted rows ending {args.gap_end:g} s before the onset)"
    )
    found = found_gap = 0
    changes = []
    lost = []
    for k, scenario in enumerate(abrupt):
        record = simulate(scenario.duration_s, scenario.profile, noise=True, seed=2000 + k)
        onset = scenario.t_from_s
        start = onset - args.gap_end - args.gap
        damaged = _damage(record, "rows deleted", start, args.gap)
        d0 = _diagnose(bank, record).diagnosis
        d1 = _diagnose(bank, damaged).diagnosis
        hit0 = d0.detected and d0.detection_time >= onset
        hit1 = d1.detected and d1.detection_time >= onset
        found += hit0
        found_gap += hit1
        if hit0 and hit1:
            changes.append(d1.detection_time - d0.detection_time)
        if hit0 != hit1:
            lost.append(f"{scenario.id} ({'lost' if hit0 else 'gained'})")
    print(f"detected after onset: {found}/{len(abrupt)} without the dropout, "
          f"{found_gap}/{len(abrupt)} with it")  # fmt: skip
    if changes:
        print(f"detection time change with the dropout: median {statistics.median(changes):+.1f} s,"
              f" max {max(changes):+.1f} s over {len(changes)} scenarios")  # fmt: skip
    if lost:
        print("changed: " + ", ".join(lost))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bank", required=True, help="a calibrated bank folder")
    parser.add_argument("--seeds", type=int, default=2, help="fault-free records (>= 1)")
    parser.add_argument("--positions", type=int, default=21)
    parser.add_argument("--gap", type=float, default=30.0, help="dropout before onsets [s]")
    parser.add_argument("--gap-end", type=float, default=30.0,
                        help="the dropout ends this long before the onset [s]")  # fmt: skip
    parser.add_argument("--sections", default="dropouts,frozen,faults")
    args = parser.parse_args()
    sections = {"dropouts": section_dropouts, "frozen": section_frozen, "faults": section_faults}
    chosen = [name.strip() for name in args.sections.split(",")]
    unknown = [name for name in chosen if name not in sections]
    if unknown:
        parser.error(f"unknown section(s) {', '.join(unknown)}; expected {', '.join(sections)}")
    if args.seeds < 1 or args.positions < 1:
        parser.error(f"--seeds and --positions must be at least 1, got {args.seeds}, "
                     f"{args.positions}")  # fmt: skip
    from nnfdi.nn import ModelBank

    bank = ModelBank.load(args.bank)
    for name in chosen:
        sections[name](bank, args)


if __name__ == "__main__":
    main()
