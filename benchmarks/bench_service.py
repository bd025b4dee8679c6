"""The monitoring service: cycle time of a whole plant, the largest plant one core holds, a soak.

Sections (``--sections``, default ``cycle,largest,page,soak``):

- ``cycle``: ``--valves`` simulated valves (default 1000) on one bank, one
  decision step of all of them per sample (:meth:`nnfdi.service.Plant.step`,
  size estimation included with a strength-aware bank), over ``--cycles``
  samples after a warm-up of ``--warmup``; prints the median, p99 and max of
  the cycle time and its time per valve. With ``--store``, the plant also keeps
  its events in an SQLite file and checkpoints its valves' states (a few valves
  per cycle), as ``nnfdi serve`` with a state folder does. The target: p99 below 200 ms for
  1,000 valves at 1 Hz on one core.
- ``largest``: the largest plant one core holds at 1 Hz: the per-valve cost of
  ``cycle`` extrapolated to a p99 of 1 s, then checked by a run of that size.
- ``page``: ``--page-valves`` simulated valves (default 200) served at real time
  for ``--page-s`` seconds with the overview and a valve page open in headless
  Chromium (Debian's ``/usr/bin/chromium``, driven by Playwright): the time from
  a cycle's start (its samples read) to the page showing that cycle's decision,
  median, p99 and max. The target: within 2 s.
- ``soak``: ``--soak-valves`` simulated valves (default 200) over
  ``--soak-s`` seconds (default 7200 s, 2 hours) in accelerated time, a share
  of them with a fault at a random time and size. Counts the injected faults
  detected after their onset (and isolated: the right fault most probable at
  the end), the fault-free valves with any alarm (false alarms), the faulty
  valves alarmed before their onset, and the process's resident memory every
  ``--soak-s / 12`` s (the history ring and the monitors are allocated once,
  so it must stay flat).

"One core": the process is pinned to one CPU (``os.sched_setaffinity``) and
numba to one thread, unless ``--cores`` says otherwise.

Run::

    python benchmarks/bench_service.py --bank BANK [--valves 1000] [--cycles 300]
        [--sections cycle,largest,soak] [--soak-valves 200] [--soak-s 7200] [--store]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def _pin(cores):
    # the last cores: the first one also serves most of the machine's interrupts
    if cores and hasattr(os, "sched_setaffinity"):
        n = os.cpu_count() or cores
        os.sched_setaffinity(0, set(range(max(0, n - cores), n)))
    os.environ.setdefault("NUMBA_NUM_THREADS", str(cores or os.cpu_count()))


def _rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _plant(bank, n, duration_s, seed, faulty_share, jobs, store=None):
    from nnfdi.service import demo_plant

    files = {}
    if store is not None:  # as ``nnfdi serve`` with a state folder: events in SQLite, checkpoints
        files = {"events": Path(store) / "events.sqlite", "state_dir": Path(store) / "state"}
    plant, source = demo_plant(bank, n, duration_s=duration_s, seed=seed,
                               faulty_share=faulty_share, jobs=jobs, **files)  # fmt: skip
    t0 = time.perf_counter()
    source.simulate()
    return plant, source, time.perf_counter() - t0


def _cycles(plant, source, n_cycles, warmup):
    t = source.first_t
    times = []
    for k in range(warmup + n_cycles):
        values = source.read(t)
        start = time.perf_counter()
        plant.step(t, values)
        if k >= warmup:
            times.append(time.perf_counter() - start)
        t += 1.0
    return np.array(times)


def bench_cycle(bank, n, n_cycles, warmup, jobs, store=None):
    """Cycle time of ``n`` valves: median, p99, max [s] and per valve.

    With ``store`` (a folder), the plant keeps its events in SQLite there and
    checkpoints its valves' states into it, as a service with a state folder does.
    """
    plant, source, sim_s = _plant(bank, n, warmup + n_cycles + 30.0, 1, 0.25, jobs, store)
    rss0 = _rss_mb()
    times = _cycles(plant, source, n_cycles, warmup)
    start = time.perf_counter()
    for _ in range(5):
        plant.overview()
    overview_s = (time.perf_counter() - start) / 5
    start = time.perf_counter()
    plant.valve_detail(plant.valves[0])
    detail_s = time.perf_counter() - start
    plant.close()
    return {
        "valves": n,
        "cycles": n_cycles,
        "median_s": float(np.median(times)),
        "p99_s": float(np.percentile(times, 99)),
        "max_s": float(times.max()),
        "per_valve_us": float(np.median(times) / n * 1e6),
        "simulation_s": sim_s,
        "rss_mb": rss0,
        "overview_s": overview_s,
        "valve_detail_s": detail_s,
    }


def bench_soak(bank, n, duration_s, jobs, seed=7):
    """A soak of ``n`` valves over ``duration_s``: faults found, false alarms, memory."""
    plant, source, sim_s = _plant(bank, n, duration_s, seed, 0.25, jobs)
    first_alarm = {}
    rss = []
    t = source.first_t
    checkpoints = set(np.linspace(t, duration_s - 1.0, 13).round().tolist())
    start = time.perf_counter()
    while not source.exhausted:
        for e in plant.step(t, source.read(t)):
            if e.kind == "raised":
                first_alarm.setdefault(e.valve, e.t)
        if t in checkpoints:
            rss.append((t, _rss_mb()))
        t += 1.0
    wall = time.perf_counter() - start
    found = isolated = faulty = false_valves = early = 0
    missed = []
    for valve, faults in source.injected.items():
        session = plant.sessions[valve]
        diagnosis = session.monitor.diagnosis
        if not faults:
            false_valves += valve in first_alarm or diagnosis.detected
            continue
        faulty += 1
        f = faults[0]
        if valve in first_alarm and first_alarm[valve] < f.onset_s:
            early += 1
        if diagnosis.detected and diagnosis.detection_time >= f.onset_s:
            found += 1
            isolated += diagnosis.most_probable == f.fault
        else:
            ramp = f" ramp {f.ramp_s:g} s" if f.ramp_s else ""
            missed.append(f"{valve}: {f.fault} {f.strength:.2f} from {f.onset_s:g} s{ramp}")
    plant.close()
    growth = rss[-1][1] - rss[1][1] if len(rss) > 2 else float("nan")
    return {
        "valves": n, "duration_s": duration_s, "wall_s": wall, "simulation_s": sim_s,
        "faulty": faulty, "found": found, "isolated": isolated, "missed": missed,
        "fault_free": n - faulty, "false_alarm_valves": false_valves, "early_alarms": early,
        "rss_mb": rss, "rss_growth_mb": growth,
    }  # fmt: skip


_WATCH_CYCLES = """() => {
  window.__shown = [];
  new MutationObserver(() => {
    window.__shown.push([Number(document.body.getAttribute('data-cycle')), Date.now() / 1000]);
  }).observe(document.body, {attributes: true, attributeFilter: ['data-cycle']});
}"""


def bench_page(bank, n, seconds, jobs):
    """Latency from a cycle's samples to the page showing its decision [s], two pages."""
    import asyncio
    import threading

    from playwright.sync_api import sync_playwright

    from nnfdi.service import PlantService

    plant, source, _ = _plant(bank, n, seconds + 600.0, 3, 0.25, jobs)
    service = PlantService(plant, [source], port=0, speed=1.0, duration_s=seconds + 20.0)
    read_at = {}
    read = service.read

    def timed_read(t):
        read_at[plant.cycle + 1] = time.time()
        return read(t)

    service.read = timed_read
    service.started = None
    loop = asyncio.new_event_loop()
    ready = threading.Event()

    def run():
        asyncio.set_event_loop(loop)
        service.started = asyncio.Event()

        async def main():
            task = asyncio.create_task(service.run())
            await service.started.wait()
            ready.set()
            await task

        loop.run_until_complete(main())

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    ready.wait(120)
    args = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update",
            "--disable-sync"]  # fmt: skip
    latencies = {}
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=args)
        pages = {"overview": service.url, "valve": service.url + "valve/" + plant.valves[0]}
        opened = {}
        for name, url in pages.items():
            page = browser.new_page()
            page.goto(url)
            page.evaluate(_WATCH_CYCLES)
            opened[name] = page
        time.sleep(seconds)
        for name, page in opened.items():
            shown = page.evaluate("window.__shown")
            latencies[name] = np.array(
                [at - read_at[c] for c, at in shown if c in read_at], dtype=float
            )
        browser.close()
    service.stop()
    thread.join(60)
    plant.close()
    return {
        name: {"updates": len(v), "median_s": float(np.median(v)),
               "p99_s": float(np.percentile(v, 99)), "max_s": float(v.max())}
        for name, v in latencies.items()
    }  # fmt: skip


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--bank", required=True, help="calibrated bank folder")
    p.add_argument("--sections", default="cycle,largest,page,soak")
    p.add_argument("--valves", type=int, default=1000)
    p.add_argument("--cycles", type=int, default=300)
    p.add_argument("--warmup", type=int, default=60)
    p.add_argument("--page-valves", type=int, default=200)
    p.add_argument("--page-s", type=float, default=60.0)
    p.add_argument("--soak-valves", type=int, default=200)
    p.add_argument("--soak-s", type=float, default=7200.0)
    p.add_argument("--soak-seed", type=int, default=7, help="seed of the soak's valves")
    p.add_argument("--cores", type=int, default=1, help="CPUs to pin to (0: all)")
    p.add_argument("--jobs", type=int, default=2, help="simulation threads")
    p.add_argument(
        "--store", action="store_true", help="cycle: events in SQLite, state checkpoints"
    )
    a = p.parse_args(argv)
    _pin(a.cores)
    from nnfdi.nn import load_bank

    bank = load_bank(a.bank)
    sections = a.sections.split(",")
    print(f"bank {a.bank}: {len(bank)} models; pinned to {a.cores or os.cpu_count()} core(s)")
    cycle = None
    if "cycle" in sections or "largest" in sections:
        with tempfile.TemporaryDirectory(prefix="bench_service_") as tmp:
            store = tmp if a.store else None
            cycle = bench_cycle(bank, a.valves, a.cycles, a.warmup, a.jobs, store)
        stored = " (events in SQLite, state checkpoints)" if a.store else ""
        print(f"cycle{stored}, {cycle['valves']} valves, {cycle['cycles']} cycles: median "
              f"{cycle['median_s'] * 1e3:.1f} ms, p99 {cycle['p99_s'] * 1e3:.1f} ms, max "
              f"{cycle['max_s'] * 1e3:.1f} ms; {cycle['per_valve_us']:.0f} us per valve; RSS "
              f"{cycle['rss_mb']:.0f} MB; overview {cycle['overview_s'] * 1e3:.0f} ms, a valve's "
              f"hour {cycle['valve_detail_s'] * 1e3:.0f} ms")  # fmt: skip
    if "largest" in sections:
        n = int(cycle["valves"] * 1.0 / cycle["p99_s"] * 0.9)
        check = bench_cycle(bank, n, max(60, a.cycles // 3), a.warmup, a.jobs)
        print(f"largest at 1 Hz: about {n} valves (from p99 per valve); checked: {n} valves, "
              f"median {check['median_s'] * 1e3:.0f} ms, p99 {check['p99_s'] * 1e3:.0f} ms, "
              f"RSS {check['rss_mb']:.0f} MB")  # fmt: skip
    if "page" in sections:
        pages = bench_page(bank, a.page_valves, a.page_s, a.jobs)
        for name, r in pages.items():
            print(f"page latency, {name} page, {a.page_valves} valves at 1 Hz: {r['updates']} "
                  f"updates, median {r['median_s']:.2f} s, p99 {r['p99_s']:.2f} s, max "
                  f"{r['max_s']:.2f} s")  # fmt: skip
    if "soak" in sections:
        s = bench_soak(bank, a.soak_valves, a.soak_s, a.jobs, seed=a.soak_seed)
        print(f"soak (seed {a.soak_seed}), {s['valves']} valves x {s['duration_s']:g} s in "
              f"{s['wall_s']:.0f} s "
              f"({s['duration_s'] / s['wall_s']:.0f}x real time; simulation "
              f"{s['simulation_s']:.0f} s)")  # fmt: skip
        print(
            f"  injected faults found after their onset: {s['found']}/{s['faulty']} "
            f"(isolated, right fault most probable at the end: {s['isolated']})"
        )
        for m in s["missed"]:
            print(f"    missed {m}")
        print(
            f"  fault-free valves with an alarm or a detection: {s['false_alarm_valves']}/"
            f"{s['fault_free']}; faulty valves alarmed before the onset: {s['early_alarms']}"
        )
        mem = ", ".join(f"{t:g} s {m:.0f} MB" for t, m in s["rss_mb"])
        print(f"  RSS: {mem}; growth after the first period {s['rss_growth_mb']:+.1f} MB")


if __name__ == "__main__":
    main()
