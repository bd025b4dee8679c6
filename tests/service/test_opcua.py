"""The OPC UA source against a real asyncua server on localhost (no mocks), end to end."""

from __future__ import annotations

import asyncio
import random
import time

import numpy as np
import pytest

from _banks import small_bank
from nnfdi.damadics import FaultProfile, simulate
from nnfdi.service.opcua import (
    Backoff,
    OpcUaSource,
    ValveServer,
    demo_plan,
    free_port,
    run_demo_server,
    serve_records,
    simulate_demo,
)
from nnfdi.service.plant import Plant, PlantConfig
from nnfdi.service.runner import PlantService
from nnfdi.service.sources import SourceError, ValveConfig

# about 30 s of real servers: in CI's slow step, so that the default suite stays near 3 minutes
pytestmark = pytest.mark.slow

COLUMNS = ["CV", "P1", "P2", "T1", "X", "F"]
FAST = {"backoff_initial_s": 0.2, "backoff_max_s": 1.0, "subscription_period_ms": 50}


async def until(condition, timeout, what):
    """Poll ``condition()`` every 20 ms; the seconds it took, or fail naming ``what``."""
    start = time.monotonic()
    while not condition():
        if time.monotonic() - start > timeout:
            raise AssertionError(f"not within {timeout:g} s: {what}")
        await asyncio.sleep(0.02)
    return time.monotonic() - start


def valves_of(server, **changes):
    """ValveConfigs of a server's valves; ``changes`` = {valve: {column: node id}}."""
    return [
        ValveConfig(v, signals={**server.node_ids(v), **changes.get(v, {})}) for v in server.valves
    ]


def test_backoff_doubles_up_to_the_cap_with_bounded_jitter():
    backoff = Backoff(0.5, 4.0, random.Random(3), jitter=0.1)
    delays = [backoff.next() for _ in range(7)]
    nominal = [0.5, 1.0, 2.0, 4.0, 4.0, 4.0, 4.0]
    for d, n in zip(delays, nominal, strict=True):
        assert 0.9 * n <= d <= n
    assert len(set(delays)) == len(delays)  # jittered, not the nominal values
    backoff.reset()
    assert 0.45 <= backoff.next() <= 0.5
    again = Backoff(0.5, 4.0, random.Random(3), jitter=0.1)
    assert [again.next() for _ in range(7)] == delays  # seeded: reproducible


def test_bad_settings_are_one_line_errors():
    signals = {c: f"ns=2;s=V1.{c}" for c in COLUMNS}
    url = "opc.tcp://127.0.0.1:4840/"
    with pytest.raises(SourceError, match="valve 'V1' has no node id for signal 'F'"):
        OpcUaSource("opc", [ValveConfig("V1", signals={**signals, "F": ""})], COLUMNS, url)
    templated = OpcUaSource("opc", [ValveConfig("V7", signals={"F": "ns=3;i=9"})], COLUMNS, url,
                            node_template="ns=2;s=Plant/{valve}/{signal}")  # fmt: skip
    assert [templated.node_id("V7", c) for c in COLUMNS] == [
        *(f"ns=2;s=Plant/V7/{c}" for c in COLUMNS[:-1]),
        "ns=3;i=9",
    ]
    with pytest.raises(SourceError, match="node_template 'ns=2;s={tag}' cannot be formatted"):
        OpcUaSource("opc", [ValveConfig("V1")], COLUMNS, url, node_template="ns=2;s={tag}")
    with pytest.raises(SourceError, match="valve 'V1', signal 'X': bad node id 'ns=x;q'"):
        OpcUaSource("opc", [ValveConfig("V1", signals={**signals, "X": "ns=x;q"})], COLUMNS, url)
    with pytest.raises(SourceError, match="url must start with opc.tcp://"):
        OpcUaSource("opc", [ValveConfig("V1", signals=signals)], COLUMNS, "http://x")
    with pytest.raises(SourceError, match="subscription_period_ms .2000. must be at most half"):
        OpcUaSource("opc", [ValveConfig("V1", signals=signals)], COLUMNS, url,
                    subscription_period_ms=2000)  # fmt: skip
    with pytest.raises(SourceError, match="backoff_max_s must be >= backoff_initial_s"):
        OpcUaSource("opc", [ValveConfig("V1", signals=signals)], COLUMNS, url,
                    backoff_initial_s=2.0, backoff_max_s=1.0)  # fmt: skip


def test_the_source_reads_what_the_server_publishes():
    async def main():
        server = ValveServer(["V1", "V2"], COLUMNS)
        await server.start()
        source = OpcUaSource("opc", valves_of(server), COLUMNS, server.url, **FAST)
        try:
            assert source.valves == ["V1", "V2"] and source.realtime and not source.exhausted
            await source.start()
            await until(lambda: source.status()["connected"], 5, "connected")
            # nothing published yet: the server's nodes wait for initial data
            assert np.isnan(source.read(0.0)).all()
            values = np.arange(12.0).reshape(2, 6) / 10
            await server.publish(values)
            await until(lambda: np.array_equal(source.read(1.0), values), 3, "first cycle")
            values = values + 1.0
            values[1, 4] = np.nan  # published as "no data" (status BadNoData)
            await server.publish(values)
            await until(lambda: source.read(2.0)[0, 0] == values[0, 0], 3, "second cycle")
            read = source.read(2.0)
            assert np.array_equal(read, values, equal_nan=True) and np.isnan(read[1, 4])
            uncertain = np.zeros((2, 6), dtype=bool)
            uncertain[0, 2] = True  # a value whose status is not Good reads as NaN
            await server.publish(values + 1.0, uncertain=uncertain)
            await until(lambda: source.read(3.0)[0, 0] == values[0, 0] + 1.0, 3, "third cycle")
            expected = values + 1.0
            expected[0, 2] = np.nan
            assert np.array_equal(source.read(3.0), expected, equal_nan=True)
            status = source.status()
            assert status["connected"] and status["reconnects"] == 0
            assert status["last_error"] is None and status["missing_nodes"] == []
            assert status["values_received"] >= 36 and status["url"] == server.url
        finally:
            await source.stop()
            await server.stop()
        assert np.isnan(source.read(4.0)).all() and not source.status()["connected"]

    asyncio.run(main())


def test_a_missing_node_is_reported_and_the_other_values_still_arrive():
    async def main():
        server = ValveServer(["V1", "V2"], COLUMNS)
        await server.start()
        wrong = f"ns={server.namespace_index};s=V2.Flow"
        source = OpcUaSource("opc", valves_of(server, V2={"F": wrong}), COLUMNS, server.url,
                             **FAST)  # fmt: skip
        try:
            await source.start()
            await until(lambda: source.status()["connected"], 5, "connected")
            error = source.status()["last_error"]
            assert error is not None and "\n" not in error
            assert "'V2'" in error and "'F'" in error and wrong in error
            assert "BadNodeIdUnknown" in error
            assert source.status()["missing_nodes"] == [
                {"valve": "V2", "column": "F", "node_id": wrong, "status": "BadNodeIdUnknown"}
            ]
            values = np.linspace(0.1, 0.9, 12).reshape(2, 6)
            await server.publish(values)
            await until(lambda: np.isfinite(source.read(0.0)).sum() == 11, 3, "11 values")
            read = source.read(0.0)
            assert np.isnan(read[1, 5])
            expected = values.copy()
            expected[1, 5] = np.nan
            assert np.array_equal(read, expected, equal_nan=True)
        finally:
            await source.stop()
            await server.stop()

    asyncio.run(main())


def test_values_go_stale_unless_the_subscription_confirms_them():
    async def main():
        server = ValveServer(["V1"], COLUMNS)
        await server.start()
        stale = 0.6
        strict = OpcUaSource("strict", valves_of(server), COLUMNS, server.url, stale_after_s=stale,
                             refresh_on_keepalive=False, **FAST)  # fmt: skip
        held = OpcUaSource("held", valves_of(server), COLUMNS, server.url, stale_after_s=stale,
                           **FAST)  # fmt: skip
        try:
            await strict.start()
            await held.start()
            await until(lambda: strict.status()["connected"] and held.status()["connected"], 5,
                        "both connected")  # fmt: skip
            values = np.full((1, 6), 0.5)
            published = time.monotonic()
            await server.publish(values)
            await until(lambda: np.array_equal(strict.read(0.0), values), 3, "strict has it")
            await until(lambda: np.array_equal(held.read(0.0), values), 3, "held has it")
            # the value does not change: the strict source forgets it after stale_after_s
            # (its arrival came after the publication, so not before this) ...
            await until(lambda: np.isnan(strict.read(0.0)).all(), 3 * stale, "stale")
            assert time.monotonic() - published >= stale
            # ... the other one keeps it, as the subscription's keep-alives confirm it
            while time.monotonic() - published < 2.0 * stale:
                assert np.array_equal(held.read(0.0), values)
                await asyncio.sleep(0.05)
            assert held.status()["connected"] and strict.status()["connected"]
        finally:
            await strict.stop()
            await held.stop()
            await server.stop()

    asyncio.run(main())


def test_a_lost_server_gives_nan_and_a_restarted_one_is_reconnected():
    async def main():
        server = ValveServer(["V1", "V2"], COLUMNS, port=free_port())
        stale = 1.0
        source = OpcUaSource("opc", valves_of(server), COLUMNS, server.url, stale_after_s=stale,
                             **FAST)  # fmt: skip
        try:
            # the server is down: start() returns at once, the source keeps trying
            started = time.monotonic()
            await source.start()
            assert time.monotonic() - started < 0.5
            await until(lambda: source.status()["attempts"] >= 2, 5, "two attempts")
            status = source.status()
            assert not status["connected"] and "cannot connect" in status["last_error"]
            assert np.isnan(source.read(0.0)).all()

            await server.start()
            await until(lambda: source.status()["connected"], 5, "connected")
            values = np.full((2, 6), 0.25)
            await server.publish(values)
            await until(lambda: np.array_equal(source.read(0.0), values), 3, "values")
            assert source.status()["reconnects"] == 0

            await server.stop()
            took = await until(lambda: np.isnan(source.read(0.0)).all(), stale, "NaN")
            assert took < stale
            await until(lambda: not source.status()["connected"], stale, "disconnected")
            assert source.status()["disconnects"] == 1

            await server.start()  # the same port
            await until(lambda: source.status()["connected"], 5, "reconnected")
            assert source.status()["reconnects"] == 1
            values = np.full((2, 6), 0.75)
            await server.publish(values)
            await until(lambda: np.array_equal(source.read(0.0), values), 3, "values again")
        finally:
            await source.stop()
            await server.stop()

    asyncio.run(main())


def test_a_plant_diagnoses_valves_served_over_opc_ua():
    """3 simulated valves (V2: f1 from 150 s) served in accelerated time, with a server outage."""
    bank = small_bank()
    duration, onset, outage = 210, 150.0, (80, 90)
    records = [
        simulate(duration, seed=31),
        simulate(duration, FaultProfile("f1", 1.0, onset_s=onset), seed=32),
        simulate(duration, seed=33),
    ]
    records = [r.loc[r["t"] >= 20, ["t", *COLUMNS]].reset_index(drop=True) for r in records]
    names = ["V1", "V2", "V3"]
    states = {v: [] for v in names}
    server = ValveServer(names, COLUMNS)
    valves = valves_of(server)  # node ids are known before the server starts
    plant = Plant(valves, bank)
    assert plant.signal_columns == COLUMNS

    async def main():
        source = OpcUaSource("opc", valves, plant.signal_columns, server.url, stale_after_s=1.0,
                             backoff_initial_s=0.2, backoff_max_s=1.0,
                             subscription_period_ms=20)  # fmt: skip

        def step(t, values):
            plant.step(t, values)
            for entry in plant.overview()["valves"]:
                states[entry["valve"]].append((t, entry["state"], entry["quality"]))

        async def cycle(k, t, frames):
            row = np.stack([f[COLUMNS].to_numpy()[k] for f in frames])
            await until(lambda: np.array_equal(source.read(t), row), 3, f"the row of t = {t:g}")
            step(t, source.read(t))

        def part(lo, hi):
            return [r[(r["t"] >= lo) & (r["t"] < hi)].reset_index(drop=True) for r in records]

        try:
            await server.start()
            await source.start()
            await until(lambda: source.status()["connected"], 5, "connected")
            before, after = part(0, outage[0]), part(outage[1], duration)
            await serve_records(server, before, speed=40.0,
                                on_publish=lambda k, t: cycle(k, t, before))  # fmt: skip
            await server.stop()
            await until(lambda: not source.status()["connected"], 2, "the outage seen")
            for t in range(*outage):  # the service goes on sampling: nothing comes
                values = source.read(float(t))
                assert np.isnan(values).all()
                step(float(t), values)
            await server.start()
            await until(lambda: source.status()["connected"], 5, "reconnected")
            await serve_records(server, after, speed=40.0,
                                on_publish=lambda k, t: cycle(k, t, after))  # fmt: skip
        finally:
            await source.stop()
            await server.stop()

    try:
        asyncio.run(main())
        assert plant.cycle == duration - 20
        for valve in names:
            during = [s for t, s, q in states[valve] if outage[0] <= t < outage[1]]
            assert during and all(s == "data problem" for s in during), valve
            qualities = {q.split(":")[0] for t, s, q in states[valve] if outage[0] <= t < outage[1]}
            assert qualities <= {"absent", "invalid"}, qualities
        for valve in ("V1", "V3"):  # fault-free: no fault, no alarm, outage or not
            assert not any(s.startswith("fault") for _, s, _ in states[valve]), valve
            assert not [e for e in plant.events(valve=valve) if e["kind"] == "raised"], valve
        raised = [e for e in plant.events(valve="V2") if e["kind"] == "raised"]
        assert {e["alarm"] for e in raised} >= {"fault", "f1"}
        assert all(e["t"] >= onset for e in raised)
        assert not any(s.startswith("fault") for t, s, _ in states["V2"] if t < onset)
        final = {e["valve"]: e for e in plant.overview()["valves"]}
        assert final["V2"]["state"] == "fault isolated" and final["V2"]["most_probable"] == "f1"
        assert final["V1"]["state"] == final["V3"]["state"] == "normal"
    finally:
        plant.close()


def test_the_service_samples_an_opc_ua_source_at_the_wall_clock():
    """PlantService (the runner) with an OpcUaSource: wall-clock cycles of published values."""
    records = [simulate(60, seed=s) for s in (41, 42)]
    records = [r.loc[r["t"] >= 20, ["t", *COLUMNS]].reset_index(drop=True) for r in records]

    server = ValveServer(["V1", "V2"], COLUMNS)
    valves = valves_of(server)
    plant = Plant(valves, small_bank())

    async def main():
        source = OpcUaSource("opc", valves, plant.signal_columns, server.url, **FAST)
        await server.start()
        stop = asyncio.Event()
        publisher = asyncio.create_task(serve_records(server, records, speed=1.0, stop=stop))
        try:
            service = PlantService(plant, [source], web=False, duration_s=2.0)
            return await service.run()
        finally:
            stop.set()
            await publisher
            await server.stop()

    try:
        result = asyncio.run(main())
        assert result["cycles"] == 2 and plant.t > 1e9  # epoch seconds
        for entry in plant.overview()["valves"]:
            assert entry["quality"] == "ok" and entry["state"] == "normal", entry
        connected = plant.metrics.registry.get_sample_value(
            "nnfdi_source_connected", {"source": "opc"}
        )
        assert connected == 1.0
    finally:
        plant.close()


def test_the_demo_server_publishes_its_simulated_valves(tmp_path):
    plan = demo_plan(4, 60.0, seed=5)
    assert plan == demo_plan(4, 60.0, seed=5)  # seeded
    assert [v.name for v in plan] == ["V001", "V002", "V003", "V004"]
    assert plan[0].fault is None and any(v.fault is not None for v in plan)
    records = simulate_demo(plan, COLUMNS, 60.0)
    assert [len(r) for r in records] == [40] * 4 and records[0]["t"].iloc[0] == 20.0
    faulty = next(i for i, v in enumerate(plan) if v.fault is not None)
    alone = simulate(60.0, plan[faulty].fault, seed=plan[faulty].seed)
    assert np.array_equal(records[faulty]["X"].to_numpy(), alone["X"].to_numpy()[20:])

    lines = []
    config = tmp_path / "plant.toml"
    cycles = run_demo_server(2, COLUMNS, port=0, speed=200.0, duration_s=25.0, seed=1,
                             config_path=config, announce=lines.append)  # fmt: skip
    assert cycles == 5
    assert lines[0].startswith("OPC UA server at opc.tcp://127.0.0.1:")
    assert "ns=2;s=<valve>.<signal>" in lines[0]
    assert [line.split(":")[0].strip() for line in lines[1:3]] == ["V001", "V002"]
    assert str(config) in lines[3]

    # the configuration it wrote is one the service reads: an OPC UA source of both valves
    small_bank().save(tmp_path / "bank")
    plant, sources = PlantConfig.from_toml(config).build()
    try:
        (source,) = sources
        assert isinstance(source, OpcUaSource) and source.valves == ["V001", "V002"]
        assert source.url.startswith("opc.tcp://127.0.0.1:") and source.url.endswith("/nnfdi/")
        assert source.node_id("V002", "X") == "ns=2;s=V002.X"
    finally:
        plant.close()
