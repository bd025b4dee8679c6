"""The plant: many valves in one decision step, its configuration, sources and service loop."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

import nnfdi
from _banks import small_bank
from nnfdi.defaults import DEMO_LIMIT_MARGIN
from nnfdi.service import (
    AlarmState,
    EventStore,
    Plant,
    PlantConfig,
    PlantConfigError,
    PlantService,
    ServiceError,
    ValveConfig,
    demo_plant,
)
from nnfdi.service.sources import CsvReplaySource, SimulatorSource, SourceError

COLUMNS = ["CV", "P1", "P2", "T1", "X", "F"]


def _records(n=3, duration=700.0):
    faults = [(), nnfdi.FaultProfile("f1", 1.0, onset_s=300.0), ()]
    return [nnfdi.simulate(duration, faults[j % 3], noise=True, seed=40 + j) for j in range(n)]


def _run(plant, records, t_from=20.0):
    t = records[0]["t"].to_numpy()
    values = np.stack([r[COLUMNS].to_numpy() for r in records], axis=1)
    events = []
    for k in np.flatnonzero(t >= t_from):
        events.extend(plant.step(t[k], values[k]))
    return events


def test_plant_step_gives_each_valve_its_own_monitors_decisions(tmp_path):
    bank = small_bank()
    records = _records()
    plant = Plant(["A", "B", "C"], bank, events=tmp_path / "ev.sqlite")
    events = _run(plant, records)
    for j, name in enumerate(plant.valves):
        monitor = nnfdi.monitor(bank)
        rows = records[j][["t", *COLUMNS]].to_numpy()
        last = [monitor.update(r) for r in rows if r[0] >= 20.0][-1]
        assert plant.sessions[name].monitor.diagnosis == monitor.diagnosis
        assert plant._last[j] == last
    ov = plant.overview()
    states = {v["valve"]: v["state"] for v in ov["valves"]}
    assert states["B"] in ("fault isolated", "fault suspected")
    assert states["A"] == states["C"] == "normal"
    assert ov["valves"][0]["valve"] == "B"  # the most severe first
    assert ov["cycle"] == plant.cycle == 680
    with EventStore(tmp_path / "ev.sqlite", read_only=True) as store:
        assert len(store.events()) == len(events) > 0
        assert {e.valve for e in store.events()} == {"B"}
    newest = plant.events(limit=2)
    assert len(newest) == 2 and newest[0]["t"] >= newest[1]["t"]
    plant.close()


def test_valve_detail_holds_the_last_hour_with_the_models_estimate(tmp_path):
    bank = small_bank()
    records = _records()
    plant = Plant(["A", "B", "C"], bank, history_s=600.0)
    _run(plant, records)
    d = plant.valve_detail("B", seconds=3600.0)
    h = d["history"]
    assert len(h["t"]) == 600 and h["t"][-1] == 699.0 and h["t"][0] == 100.0
    x, x_hat, r = (np.array(h[k], dtype=float) for k in ("X", "X_hat", "r_X"))
    ok = np.isfinite(r)
    assert ok.sum() > 500
    np.testing.assert_allclose(x[ok] - x_hat[ok], r[ok], atol=1e-6)
    assert np.nanmax(np.abs(r[:150])) < d["thresholds"]["X"]  # before the onset at 300 s
    assert "f1" in h["probabilities"] and len(h["probabilities"]["f1"]) == 600
    assert set(d["labels"]) == {"f1", "f7"}
    assert plant.valve_detail("A", seconds=10)["history"]["t"][0] == 690.0
    with pytest.raises(KeyError, match="no valve 'Z'"):
        plant.valve_detail("Z")
    plant.close()


def test_operator_actions_go_to_the_store(tmp_path):
    records = _records()
    plant = Plant(["A", "B", "C"], small_bank(), events=tmp_path / "ev.sqlite")
    _run(plant, records)
    alarms = {a["alarm"]: a for a in plant.alarms("B")}
    assert alarms["fault"]["state"] == "UNACKNOWLEDGED"
    plant.acknowledge("B", "fault", user="op1", comment="seen")
    assert plant.sessions["B"].alarms.state("fault") is AlarmState.ACKNOWLEDGED
    plant.shelve("B", "fault", duration_s=600.0, user="op1", reason="maintenance")
    assert plant.sessions["B"].alarms.state("fault") is AlarmState.SHELVED
    plant.unshelve("B", "fault", user="op1")
    with EventStore(tmp_path / "ev.sqlite", read_only=True) as store:
        acks = store.acknowledgements()
        assert [(a["valve"], a["alarm"], a["user"]) for a in acks] == [("B", "fault", "op1")]
        assert [s["action"] for s in store.shelving()] == ["shelved", "unshelved"]
    with pytest.raises(KeyError):
        plant.acknowledge("Z", "fault")
    with pytest.raises(ValueError, match="duration_s"):
        plant.shelve("B", "fault", duration_s=0)
    assert plant.n_alarms_active() >= 1
    plant.close()


def test_step_refuses_bad_shapes_and_times():
    plant = Plant(["A"], small_bank())
    with pytest.raises(ValueError, match="shape"):
        plant.step(0.0, np.zeros((2, 6)))
    plant.step(5.0, np.full((1, 6), 0.5))
    with pytest.raises(ValueError, match="not after"):
        plant.step(5.0, np.full((1, 6), 0.5))
    # a sample of NaN is a data problem, never a fault, and never a fault-free valve either
    plant.step(6.0, np.full((1, 6), np.nan))
    entry = plant.overview()["valves"][0]
    assert entry["state"] == "data problem" and entry["decided"] is False
    assert entry["most_probable"] is None and entry["probability"] is None
    assert entry["confidence"] is None and entry["t"] == 6.0
    assert plant.n_quality_problems() == 1
    plant.close()


def test_restart_from_the_state_folder_loses_no_event(tmp_path):
    bank = small_bank()
    records = _records()
    whole = Plant(["A", "B", "C"], bank, events=tmp_path / "whole.sqlite")
    _run(whole, records)
    whole.close()
    first = Plant(["A", "B", "C"], bank, events=tmp_path / "cut.sqlite",
                  state_dir=tmp_path / "state", checkpoint_every=7)  # fmt: skip
    short = [r[r["t"] < 450.0] for r in records]
    _run(first, short)
    first.close()
    second = Plant(["A", "B", "C"], bank, events=tmp_path / "cut.sqlite",
                   state_dir=tmp_path / "state", checkpoint_every=7)  # fmt: skip
    _run(second, [r[r["t"] >= 440.0] for r in records])  # an overlap, as a replay from a checkpoint
    second.close()
    with (
        EventStore(tmp_path / "whole.sqlite", read_only=True) as a,
        EventStore(tmp_path / "cut.sqlite", read_only=True) as b,
    ):
        assert [e.to_dict() for e in a.events()] == [e.to_dict() for e in b.events()]


def test_rearm_clears_a_latched_detection_and_survives_a_restart(tmp_path):
    bank = small_bank()
    # valve B: f1 from 300 s, repaired at 450 s; the detection latches until re-armed
    repaired = nnfdi.FaultProfile("f1", 1.0, onset_s=300.0, end_s=450.0)
    records = [
        nnfdi.simulate(900.0, f, noise=True, seed=60 + j) for j, f in enumerate(((), repaired))
    ]
    store, state = tmp_path / "ev.sqlite", tmp_path / "state"
    plant = Plant(["A", "B"], bank, events=store, state_dir=state)
    _run(plant, [r[r["t"] < 500.0] for r in records])
    assert plant.sessions["B"].monitor.diagnosis.detected
    with pytest.raises(KeyError):
        plant.rearm("nope")
    (event,) = plant.rearm("B", user="ana", comment="positioner replaced")
    assert (event.alarm, event.kind, event.state_from, event.state_to) == (
        "diagnosis",
        "rearmed",
        "detected",
        "armed",
    )
    assert event.t == plant.t == 499.0 and "re-armed by ana: positioner replaced" in event.message
    assert plant.sessions["A"].monitor.diagnosis.detected is False  # the other valve untouched
    plant.close()
    # a restart from the state folder: the samples up to the re-arm are not decided again
    again = Plant(["A", "B"], bank, events=store, state_dir=state)
    _run(again, [r[r["t"] >= 480.0] for r in records])
    b = again.sessions["B"]
    assert b.n_skipped == 20 and not b.monitor.diagnosis.detected
    fault = {a["alarm"]: a for a in again.alarms("B")}.get("fault")
    assert fault is None or fault["state"] in ("RTN_UNACK", "NORMAL")  # the condition cleared
    again.close()
    with EventStore(store, read_only=True) as events:
        rearms = events.events(kind="rearmed")
        kinds = [e.kind for e in events.events(valve="B", alarm="fault")]
    assert [(e.valve, e.user, e.comment) for e in rearms] == [("B", "ana", "positioner replaced")]
    assert kinds[0] == "raised" and kinds[-1] == "returned"


def test_demo_injects_a_fault_that_leaves_the_past_unchanged():
    bank = small_bank()
    plant, source = demo_plant(bank, 4, duration_s=600.0, seed=3, faulty_share=0.5)
    assert sum(bool(f) for f in source.injected.values()) == 2
    assert all(f.fault in ("f1", "f7") for fs in source.injected.values() for f in fs)
    source.simulate()
    clean = next(v for v, f in source.injected.items() if not f)
    before = np.stack([source.read(t)[source.valves.index(clean)] for t in (100.0, 400.0)])
    source.inject(clean, "f1", 1.0, onset_s=300.0)
    after = np.stack([source.read(t)[source.valves.index(clean)] for t in (100.0, 400.0)])
    np.testing.assert_array_equal(before[0], after[0])
    assert not np.array_equal(before[1], after[1])
    with pytest.raises(SourceError, match="not one of the demo's faults"):
        source.inject(clean, "f2", 0.5)
    with pytest.raises(SourceError, match="strength"):
        source.inject(clean, "f1", 1.5)
    with pytest.raises(KeyError):
        source.inject("nope", "f1", 0.5)
    assert plant.demo is source
    plant.close()


def test_demo_draws_each_fault_clear_of_the_banks_detection_limit(monkeypatch):
    from nnfdi.service.sources import demo_strength_ranges

    assert demo_strength_ranges(["f1", "f7"]) == {"f1": (0.3, 1.0), "f7": (0.3, 1.0)}
    limits = {"f1": None, "f7": 0.8, "f9": 0.2, "f2": 1.0}
    ranges = demo_strength_ranges(["f1", "f7", "f9", "f2", "f3"], limits, (0.3, 0.9), margin=1.0)
    # f1 is detected at no strength and f2 only above the range: left out; f3 has no limit
    assert ranges == {"f7": (0.8, 0.9), "f9": (0.3, 0.9), "f3": (0.3, 0.9)}
    # the margin lifts the low end over the limit; a fault without room above it is left out
    ranges = demo_strength_ranges(["f7", "f9", "f2"], limits, (0.3, 1.0), margin=1.2)
    assert ranges == {"f7": (pytest.approx(0.96), 1.0), "f9": (0.3, 1.0)}
    with pytest.raises(ValueError, match="margin must be >= 1"):
        demo_strength_ranges(["f7"], limits, margin=0.9)
    bank = small_bank()
    section = bank.calibration["fdi"]
    monkeypatch.setitem(section, "detection_limits", {"limits": {"f1": None, "f7": 0.6}})
    plant, source = demo_plant(bank, 40, duration_s=600.0, seed=3, faulty_share=0.5)
    injected = [f for fs in source.injected.values() for f in fs]
    assert len(injected) == 20 and source.faults == ["f7"]
    low = 0.6 * DEMO_LIMIT_MARGIN
    assert all(f.fault == "f7" and low <= f.strength <= 1.0 for f in injected)
    plant.close()
    with pytest.raises(SourceError, match=r"strength_ranges\['f7'\] must be within"):
        SimulatorSource("s", [ValveConfig("V001")], COLUMNS, strength_ranges={"f7": (0.5, 1.2)})


def _write_records(folder, records):
    paths = []
    for j, r in enumerate(records):
        path = folder / f"v{j}.csv"
        r[["t", *COLUMNS]].to_csv(path, index=False)
        paths.append(path)
    return paths


def _config(tmp_path, bank_dir, extra=""):
    text = f"""
[service]
events = "events.sqlite"
port = 0

[alarms]
on_delay_s = 5.0

[banks]
default = "{bank_dir}"

[sources.replay]
kind = "csv"

[[valves]]
name = "V1"
file = "v0.csv"

[[valves]]
name = "V2"
file = "v1.csv"
alarms = {{ on_delay_s = 2.0 }}
{extra}"""
    path = tmp_path / "plant.toml"
    path.write_text(text)
    return path


def test_config_builds_a_plant_on_replayed_files(tmp_path):
    bank = small_bank()
    bank.save(tmp_path / "bank")
    _write_records(tmp_path, _records(2, 500.0))
    cfg = PlantConfig.from_toml(_config(tmp_path, "bank"))
    plant, sources = cfg.build()
    assert plant.valves == ["V1", "V2"] and plant.events_path == tmp_path / "events.sqlite"
    assert plant.settings["V1"].on_delay_s == 5.0 and plant.settings["V2"].on_delay_s == 2.0
    (source,) = sources
    assert isinstance(source, CsvReplaySource)
    service = PlantService(plant, sources, port=0, speed=0, web=False)
    summary = asyncio.run(service.run())
    assert summary["cycles"] == 500 and summary["t_first"] == 0.0 and summary["t_last"] == 499.0
    assert {v["valve"]: v["state"] for v in plant.overview()["valves"]}["V2"] != "normal"
    plant.close()


def test_config_sets_the_detection_confirmation(tmp_path):
    from nnfdi.defaults import DETECTION_CONFIRMATION

    bank = small_bank()
    bank.save(tmp_path / "bank")
    doc = {"banks": {"default": str(tmp_path / "bank")},
           "sources": {"sim": {"kind": "simulator"}}, "valves": [{"name": "V1"}]}  # fmt: skip
    for service, expected in (({}, DETECTION_CONFIRMATION), ({"confirmation": 1}, 1)):
        plant, _ = PlantConfig.from_dict({**doc, "service": service}, tmp_path / "p.toml").build()
        assert plant.sessions["V1"].monitor._diagnoser.confirmation == expected
        plant.close()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('\n[[valves]]\nname = "V1"\nfile = "v0.csv"\n', "two valves of this name"),
        ('\n[[valves]]\nname = "V3"\nbank = "other"\n', "bank 'other' is not in"),
        ('\n[[valves]]\nname = "V3"\nsource = "opc"\n', "source 'opc' is not in"),
        ('\n[sources.x]\nkind = "modbus"\n', "is not one of opcua, csv, simulator"),
        ("\n[extra]\na = 1\n", "unknown table"),
        ('\n[[valves]]\nname = "V4"\nalarms = { p_on = 2.0 }\n', "p_on"),
    ],
)
def test_config_errors_are_one_line_naming_file_and_key(tmp_path, extra, message):
    path = _config(tmp_path, "bank", extra)
    with pytest.raises(PlantConfigError, match=message) as info:
        PlantConfig.from_toml(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_config_that_is_not_toml_or_absent(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[service\nport = 1")
    with pytest.raises(PlantConfigError, match="not a TOML file"):
        PlantConfig.from_toml(bad)
    with pytest.raises(PlantConfigError, match="cannot read"):
        PlantConfig.from_toml(tmp_path / "absent.toml")


def test_replay_source_has_gaps_as_nan_and_ends(tmp_path):
    r = _records(1, 50.0)[0]
    r = r[(r["t"] < 20) | (r["t"] > 24)]
    _write_records(tmp_path, [r])
    src = CsvReplaySource("r", [ValveConfig("A", options={"file": tmp_path / "v0.csv"})], COLUMNS)
    asyncio.run(src.start())
    assert np.isnan(src.read(22.0)).all() and np.isfinite(src.read(25.0)).all()
    assert np.isnan(src.read(-5.0)).all() and not src.exhausted
    src.read(49.0)
    assert src.exhausted
    with pytest.raises(SourceError, match="needs a 'file'"):
        CsvReplaySource("r", [ValveConfig("A")], COLUMNS)


def test_service_counts_late_cycles_instead_of_dropping_them():
    plant, source = demo_plant(small_bank(), 3, duration_s=200.0, seed=1)
    # 1e5 times real time: no cycle can keep up, and every sample is still processed
    service = PlantService(plant, [source], speed=1e5, web=False)
    summary = asyncio.run(service.run())
    assert summary["cycles"] == 180 == plant.cycle
    assert plant.late_cycles > 100 and plant.behind_s > 0
    plant.close()


def test_service_refuses_sources_that_do_not_fit_the_plant():
    plant, source = demo_plant(small_bank(), 2, duration_s=100.0)
    other = SimulatorSource("b", [ValveConfig("V001")], COLUMNS, duration_s=100.0)
    with pytest.raises(ServiceError, match="fed by two sources"):
        PlantService(plant, [source, other])
    with pytest.raises(ServiceError, match="no source feeds valve V001, V002"):
        PlantService(plant, [])
    with pytest.raises(ServiceError, match="speed"):
        PlantService(plant, [source], speed=-1)
    plant.close()


def test_the_demo_plan_draws_each_fault_from_its_own_range():
    from nnfdi.service.opcua import demo_plan

    plan = demo_plan(
        60, 1200.0, seed=4, faulty_share=0.5, faults={"f7": (0.8, 0.9), "f1": (0.5, 0.6)}
    )
    profiles = [v.fault for v in plan if v.fault is not None]
    assert len(profiles) == 30 and {p.fault for p in profiles} == {"f1", "f7"}
    for p in profiles:
        low, high = {"f7": (0.8, 0.9), "f1": (0.5, 0.6)}[p.fault]
        assert low <= p.strength <= high
    default = [v.fault for v in demo_plan(60, 1200.0, seed=4, faulty_share=0.5, faults=["f7"])]
    assert all(0.5 <= p.strength <= 1.0 for p in default if p is not None)


def test_a_cached_demo_bank_without_detection_limits_is_calibrated_again(tmp_path, monkeypatch):
    import copy

    from _banks import CALIBRATION
    from nnfdi.service.runner import demo_bank

    bank = copy.deepcopy(small_bank())
    del bank.calibration["fdi"]["detection_limits"]  # as an earlier nnfdi calibrated it
    bank.save(tmp_path / "demo")
    calibrate = nnfdi.calibrate
    monkeypatch.setattr(nnfdi, "calibrate", lambda b, jobs=None: calibrate(b, CALIBRATION))
    monkeypatch.setattr(nnfdi, "train", lambda *a, **k: pytest.fail("the bank was trained again"))
    loaded, folder, trained = demo_bank(tmp_path / "demo")
    assert not trained and folder == tmp_path / "demo"
    assert loaded.calibration["fdi"]["detection_limits"]["limits"].keys() == {"f1", "f7"}
    again, _, trained = demo_bank(tmp_path / "demo")  # now it has them: loaded as it is
    assert not trained
    assert (
        again.calibration["fdi"]["detection_limits"]
        == loaded.calibration["fdi"]["detection_limits"]
    )


def test_the_demo_banks_cache_folder_changes_with_the_defaults(tmp_path, monkeypatch):
    from nnfdi.damadics.records import RecordSettings
    from nnfdi.service.runner import demo_bank, demo_bank_key
    from nnfdi.workflows import ModelSettings

    key = demo_bank_key()
    assert key == demo_bank_key(ModelSettings(), RecordSettings())
    assert demo_bank_key(ModelSettings(reference_restarts=1)) != key
    assert demo_bank_key(records=RecordSettings(reference_records=1)) != key
    bank = small_bank()
    monkeypatch.setenv("NNFDI_CACHE", str(tmp_path))
    bank.save(tmp_path / f"demo-bank-{nnfdi.__version__}-{key}")
    monkeypatch.setattr(nnfdi, "train", lambda *a, **k: pytest.fail("the bank was trained again"))
    _, folder, trained = demo_bank()
    assert not trained and folder.name.endswith(key)
