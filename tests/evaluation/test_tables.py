"""Tables 3-7, misses and summary built from small synthetic run summaries."""

import numpy as np
import pandas as pd
import pytest

from nnfdi.evaluation import (
    SUMMARY_KEYS,
    counts,
    delayed_table,
    false_detection_table,
    fault_model_comparison,
    indices_table,
    miss_reasons,
    signature_comparison,
    structure_comparison,
    summary_records,
    table7,
)
from nnfdi.evaluation._tables import PAPER_SIGNATURES, PAPER_TABLE5
from nnfdi.fdi import SignatureTable

IDX = {
    "t_dt": 5.0,
    "r_fd": 0.0,
    "r_td": 0.9,
    "t_it": 9.0,
    "r_fi": 0.0,
    "r_ti": 0.8,
    "r_mi": 0.1,
    "dacc": 1.0,
}


def row(fault, mode="abrupt-big", noise="noise-off", **kw):
    base = {
        "id": f"{fault}-{mode}",
        "kind": "scenario",
        "fault": fault,
        "mode": mode,
        "noise": noise == "noise-on",
        "noise_setting": noise,
        "truncated": False,
        "detected": True,
        "detection_time": 905.0,
        "detection_delay": 5.0,
        "detection_method": "threshold",
        "false_detection": False,
        "detected_threshold": True,
        "detection_delay_threshold": 5.0,
        "group": "G1",
        "group_members": [fault, "f9"],
        "remaining": [fault],
        "isolated_threshold": fault,
        "isolated_threshold_correct": True,
        "isolation_time": 909.0,
        "isolation_delay": 9.0,
        "most_probable": fault,
        "probability": 0.9,
        "confidence": 0.8,
        "isolated_probability": True,
        "isolation_delay_probability": 9.0,
        "indices": {"threshold": dict(IDX), "probability": dict(IDX)},
        "thresholds": [0.1, 0.2],
        "effect_X": 1.0,
        "effect_F": 1.0,
        "t_end": 1499.0,
    }
    base.update(kw)
    return base


def test_structure_comparison_puts_paper_mse_beside():
    table = pd.DataFrame(
        {
            "structure": ["(6, 3, 2)", "(10, 8, 2)", "(4, 2)"],
            "n_weights": [1, 2, 3],
            "train_mse": [1.0, 2.0, 3.0],
            "val_mse": [1.0, 2.0, 3.0],
            "test_mse": [1.0, 2.0, 3.0],
            "epochs": [1, 1, 1],
            "stop_reason": ["x"] * 3,
            "selected": [True, False, False],
        }
    )
    out = structure_comparison(table)
    assert out["paper_mse"].tolist()[:2] == [3.3e-4, 1.49e-4]
    assert out["paper_mse"].isna().tolist()[2]
    assert out["paper_selected"].tolist() == [True, False, False]


def test_signature_comparison_with_paper_table_matches():
    table = SignatureTable.from_signatures(
        {f: s for f, s in PAPER_SIGNATURES.items() if f != "fault-free"}
    )
    out = signature_comparison(table.to_frame())
    assert out["same_as_paper"].all()
    grp = dict(zip(out["fault"], out["paper_group"], strict=True))
    assert grp["f3"] == "1" and grp["f15"] == "2" and grp["f14"] == "3" and grp["f2"] == "isolated"


def test_signature_comparison_flags_differences():
    sigs = {f: s for f, s in PAPER_SIGNATURES.items() if f != "fault-free"}
    sigs["f2"] = (1, 0, 0, 0)
    out = signature_comparison(SignatureTable.from_signatures(sigs).to_frame())
    assert out.loc[out["fault"] == "f2", "same_as_paper"].tolist() == [False]
    assert out["same_as_paper"].sum() == len(out) - 1


def test_delayed_table_reproduces_spec_check_values():
    # Table 5 check values of the spec: D = (0.90, 6.48, 1.84, 6.34, 9.92, 13.13)
    rho = {f: [0.0, v[2]] for f, v in PAPER_TABLE5.items()}
    rho["f1"] = [1.0, 1.0]
    out = delayed_table(
        {"delayed_rho": rho, "delayed_from": 501.0, "t_end": 999.0},
        list(PAPER_TABLE5),
        PAPER_TABLE5,
    )
    p = dict(zip(out["fault"], out["P"], strict=True))
    assert p["f3"] == pytest.approx(0.518, abs=1e-3)
    assert p["f9"] == pytest.approx(0.253, abs=1e-3)
    assert out.attrs["CF"] == pytest.approx(0.51, abs=0.01)
    assert "f1" not in p  # not in either group
    assert np.allclose(out["D"], out["paper_D"])


def test_table7_picks_big_abrupt_then_incipient_and_counts():
    rows = []
    for i in range(1, 20):
        f = f"f{i}"
        if f in ("f3", "f4", "f5", "f6", "f9"):
            rows.append(row(f, "incipient", isolated_threshold_correct=False))
        else:
            rows.append(row(f, "abrupt-small", detected_threshold=False))
            rows.append(row(f, "abrupt-big"))
    rows.append(row("f1", "abrupt-big", noise="noise-on", isolated_probability=False))
    t7 = table7(rows, "noise-off")
    assert len(t7) == 19
    assert t7.set_index("fault").loc["f1", "scenario"] == "f1-abrupt-big"
    assert t7.set_index("fault").loc["f3", "scenario"] == "f3-incipient"
    c = counts(t7)
    assert c["detection_threshold"]["count"] == 19
    assert c["isolation_threshold"]["count"] == 14
    assert c["detection_threshold"]["paper_count"] == 16
    assert c["isolation_threshold"]["paper_count"] == 12
    t7_on = table7(rows, "noise-on")
    assert len(t7_on) == 1 and not t7_on["fdi_probability"].iloc[0]
    assert not t7_on["fdi_probability_named"].iloc[0]
    # taken for its twin, but named with it: found by the ambiguous set only
    twin = row("f1", noise="noise-on", isolated_probability=False, most_probable="f16",
               ambiguous=["f16", "f1"])  # fmt: skip
    t7_twin = table7([twin], "noise-on")
    assert t7_twin["fdi_probability_named"].iloc[0] and not t7_twin["fdi_probability"].iloc[0]
    assert t7_twin["ambiguous"].iloc[0] == "f16, f1"
    assert counts(t7_twin)["fdi_probability_named"]["count"] == 1


def test_indices_and_false_detection_tables():
    a = row("f1")
    b = row("f2")
    b["indices"]["threshold"]["r_fd"] = 0.5
    ind = indices_table([a, b, {**row("f3"), "kind": "showcase"}])
    assert len(ind) == 4
    fd = false_detection_table(ind).set_index("method")
    assert fd.loc["threshold", "mean_r_fd"] == pytest.approx(0.25)
    assert fd.loc["threshold", "scenarios_with_false_detection"] == 1
    assert fd.loc["probability", "scenarios_with_false_detection"] == 0


def test_fault_model_comparison_rates_over_visible_scenarios():
    def scenario(fault, r_ti, effect, **kw):
        r = row(fault, noise="noise-on", effect_X=effect, effect_F=effect, **kw)
        r["indices"] = {
            "threshold": {**IDX, "r_ti": 0.0},
            "probability": {**IDX, "r_ti": r_ti},
            "ambiguous-set": {**IDX, "r_ti": 1.0 if r_ti else r_ti, "dacc": 0.5},
        }
        return r

    rows = [
        scenario("f1", 0.9, 0.5),
        scenario("f2", 0.5, 0.5, most_probable="f7"),
        scenario("f8", None, 0.002, most_probable="fault-free"),  # 1.4 sigmas: invisible
        {**scenario("f7", 0.4, None), "effect_X": None, "effect_F": None},  # unknown: counted
    ]
    comp = fault_model_comparison({"strength": rows}).iloc[0]
    assert comp["r_ti prob abrupt-big"] == pytest.approx((0.9 + 0.5 + 0.4) / 4)
    assert comp["r_ti prob abrupt-big, visible"] == pytest.approx((0.9 + 0.5 + 0.4) / 3)
    assert comp["visible scenarios abrupt-big"] == 3
    assert comp["r_ti set abrupt-big, visible"] == pytest.approx(1.0)
    assert comp["set size abrupt-big, visible"] == pytest.approx(2.0)
    assert comp["right at end abrupt-big"] == "2/4"
    assert comp["visible scenarios incipient"] == 0
    assert comp["r_ti prob incipient, visible"] is None
    with pytest.raises(ValueError, match="one noise setting"):
        fault_model_comparison({"strength": rows + [row("f3")]})


def test_miss_reasons():
    rows = [
        row(
            "f14",
            detected=False,
            detected_threshold=False,
            isolated_threshold=None,
            isolated_threshold_correct=False,
            isolated_probability=False,
            most_probable="fault-free",
            effect_X=0.0,
            effect_F=0.0,
        ),
        row(
            "f5",
            "incipient",
            detected=False,
            detected_threshold=False,
            isolated_threshold_correct=False,
            isolated_probability=False,
            effect_X=0.01,
            effect_F=0.01,
        ),
        row(
            "f3",
            "incipient",
            isolated_threshold=None,
            isolated_threshold_correct=False,
            remaining=["f3", "f9"],
            most_probable="f9",
            isolated_probability=False,
        ),
        row("f7", false_detection=True, detection_time=400.0, detected=False),
        row(
            "f4",
            "incipient",
            isolated_threshold=None,
            isolated_threshold_correct=False,
            remaining=["f9"],
            own_exceed_fraction=0.25,
            own_max_ratio=3.0,
            own_model_strength=1.0,
            strength=0.5,
        ),
        row("f1"),
    ]
    # effects above the thresholds that NNFM(0) followed: on its own, and the age-aware
    # NNFM(0), which took the fault's effect for the chamber's age
    missed = {"detected": False, "detected_threshold": False, "isolated_threshold_correct": False,
              "isolated_probability": False, "effect_X": 0.3, "effect_F": 0.1}  # fmt: skip
    rows.append(row("f6", "incipient", **missed))
    rows.append(row("f9", "incipient", **missed, age_aware_since=14020.0, chamber_age_end=0.21))
    m = miss_reasons(rows, {"noise-off": ["f5", "f14"]})
    by = {(r.fault, r.technique): r.reason for r in m.itertuples()}
    assert "unobservable" in by[("f14", "detection (threshold)")]
    assert "below the thresholds" in by[("f5", "detection (threshold)")]
    assert "all-zero signature" in by[("f5", "FDI (probability)")]
    assert "same signature" in by[("f3", "isolation (threshold)")]
    f4 = by[("f4", "isolation (threshold)")]
    assert "own model NNFM(4) was eliminated" in f4
    assert "25.0 %" in f4 and "trained at strength 1, run at 0.5" in f4
    assert "f9" in by[("f3", "FDI (probability)")]
    assert "false detection" in by[("f7", "detection")]
    assert "the model follows the faulty outputs" in by[("f6", "detection (threshold)")]
    f9 = by[("f9", "detection (threshold)")]
    assert "from t = 14020 s the age-aware NNFM(0)" in f9 and "age of 0.21" in f9
    assert not any(f == "f1" for f, _ in by)


def test_summary_records_keys():
    rows = [row("f1"), row("f2", noise="noise-on"), {**row("f3"), "kind": "showcase"}]
    out = summary_records(rows)
    assert len(out) == 2
    for obj in out:
        assert set(SUMMARY_KEYS) <= set(obj)
    assert [o["noise"] for o in out] == [False, True]
