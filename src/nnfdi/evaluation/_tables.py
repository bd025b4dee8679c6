"""Tables of the reproduction (paper Tables 3-7, indices, misses) from run summaries.

Every function here takes plain data (lists of run dicts as written by the
diagnosis stage, DataFrames) and returns a DataFrame, so that the tables
can be checked on small synthetic inputs.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from nnfdi.fdi import confidence_factor, fault_probabilities

from ._decisions import INDEX_COLUMNS, METHODS, SET_METHOD
from ._strength_sweep import visible_effect

__all__ = [
    "PAPER_GROUPS",
    "PAPER_SIGNATURES",
    "PAPER_STRUCTURE_MSE",
    "PAPER_TABLE5",
    "PAPER_TABLE6",
    "PAPER_TABLE7",
    "SUMMARY_KEYS",
    "counts",
    "delayed_table",
    "false_detection_table",
    "indices_table",
    "miss_reasons",
    "signature_comparison",
    "structure_comparison",
    "summary_records",
    "table7",
]

FAULTS = [f"f{i}" for i in range(1, 20)]

#: Paper Table 3: MSE per structure.
PAPER_STRUCTURE_MSE = {
    "(6, 3, 2)": 3.3e-4,
    "(10, 8, 2)": 1.49e-4,
    "(21, 12, 2)": 3.91e-4,
    "(26, 26, 2)": 4.84e-6,
}

#: Paper Table 4: (X+, X-, F+, F-) per fault.
PAPER_SIGNATURES = {
    "fault-free": (0, 0, 0, 0),
    "f1": (1, 1, 1, 1),
    "f2": (0, 0, 1, 0),
    "f3": (0, 0, 0, 1),
    "f4": (0, 0, 1, 1),
    "f5": (0, 0, 0, 0),
    "f6": (0, 0, 0, 1),
    "f7": (1, 1, 1, 1),
    "f8": (0, 0, 0, 0),
    "f9": (0, 0, 0, 1),
    "f10": (1, 1, 1, 1),
    "f11": (1, 1, 1, 0),
    "f12": (0, 0, 0, 1),
    "f13": (0, 1, 0, 1),
    "f14": (0, 0, 0, 0),
    "f15": (1, 1, 1, 1),
    "f16": (1, 0, 0, 1),
    "f17": (1, 1, 1, 1),
    "f18": (0, 0, 0, 1),
    "f19": (0, 0, 0, 1),
}

#: Paper §5.1 groups.
PAPER_GROUPS = {
    "1": ("f3", "f6", "f9", "f12", "f18", "f19"),
    "2": ("f1", "f7", "f10", "f15", "f17"),
    "3": ("fault-free", "f5", "f8", "f14"),
}

#: Paper Table 5 (f3, T = t = 1000 s, tau = 501 s): rho1, rho2, D, P.
PAPER_TABLE5 = {
    "f3": (0.01, 0.90, 0.90, 0.51),
    "f6": (0.03, 6.48, 6.48, 0.07),
    "f9": (0.09, 1.84, 1.84, 0.25),
    "f12": (2.71, 5.73, 6.34, 0.07),
    "f18": (0.03, 9.92, 9.92, 0.04),
    "f19": (0.03, 13.13, 13.13, 0.03),
}

#: Paper Table 6 (f15, T = t = 1000 s, tau = 458 s): rho1, rho2, D, P.
PAPER_TABLE6 = {
    "f1": (8.93, 4.09, 9.82, 0.007),
    "f7": (10.38, 12.52, 16.27, 0.004),
    "f10": (1.23, 1.44, 1.90, 0.037),
    "f15": (0.06, 0.04, 0.07, 0.935),
    "f17": (1.69, 4.50, 4.81, 0.015),
}

#: Paper Table 7: (detection with threshold, isolation with threshold, FDI with P and CF).
PAPER_TABLE7 = {f: (True, True, True) for f in FAULTS}
for _f in ("f5", "f8", "f14"):
    PAPER_TABLE7[_f] = (False, False, True)
for _f in ("f1", "f3", "f6", "f9"):
    PAPER_TABLE7[_f] = (True, False, True)

#: Keys every object of ``summary.json`` has.
SUMMARY_KEYS = (
    "fault",
    "mode",
    "noise",
    "detected",
    "isolated_threshold",
    "most_probable",
    "probability",
    "confidence",
    "detection_delay",
    "isolation_delay",
)


def _paper_group(label: str) -> str:
    for name, members in PAPER_GROUPS.items():
        if label in members:
            return name
    return "isolated"


def structure_comparison(table: pd.DataFrame) -> pd.DataFrame:
    """Table 3: our MSEs per structure beside the paper's MSE."""
    out = table[
        [
            "structure",
            "n_weights",
            "train_mse",
            "val_mse",
            "test_mse",
            "epochs",
            "stop_reason",
            "selected",
        ]
    ].copy()
    out["paper_mse"] = [PAPER_STRUCTURE_MSE.get(s) for s in out["structure"]]
    out["paper_selected"] = out["structure"] == "(6, 3, 2)"
    return out


def signature_comparison(frame: pd.DataFrame) -> pd.DataFrame:
    """Table 4: our signatures and groups beside the paper's.

    Parameters
    ----------
    frame : DataFrame
        :meth:`nnfdi.fdi.SignatureTable.to_frame` (index ``fault``).
    """
    out = frame.reset_index()
    entries = [c for c in frame.columns if c != "group"]
    out["paper_signature"] = ["".join(map(str, PAPER_SIGNATURES[f])) for f in out["fault"]]
    out["signature"] = ["".join(str(int(v)) for v in row) for row in out[entries].to_numpy()]
    out["same_as_paper"] = out["signature"] == out["paper_signature"]
    out["paper_group"] = [_paper_group(f) for f in out["fault"]]
    return out


def delayed_table(row: dict, group: list[str], paper: dict) -> pd.DataFrame:
    """Tables 5 and 6: rho_1, rho_2, D, P at the end of a showcase run with T = t.

    Parameters
    ----------
    row : dict
        Showcase run summary with ``delayed_rho`` (label -> [rho1, rho2]) and
        ``delayed_from`` (start of the sums, s).
    group : list of str
        Our candidates (the signature group of the fault).
    paper : dict
        The paper's rows (label -> (rho1, rho2, D, P)).

    Returns
    -------
    DataFrame
        One row per fault of our group or the paper's, with ``rho1, rho2, D``,
        ``P`` over our group and ``P_paper_group`` over the paper's group,
        the paper's values, and the CF of each candidate set in ``attrs``.
    """
    rho = row["delayed_rho"]
    labels = list(dict.fromkeys([*group, *paper]))
    labels = [lab for lab in labels if lab in rho]
    d = {lab: float(np.hypot(*rho[lab])) for lab in labels}

    def probs(members):
        members = [m for m in members if m in d]
        if not members:
            return {}, None
        p = fault_probabilities(np.array([d[m] for m in members]))
        return dict(zip(members, p, strict=True)), float(confidence_factor(p))

    p_ours, cf_ours = probs(group)
    p_paper, cf_paper = probs(list(paper))
    rows = []
    for lab in labels:
        pr = paper.get(lab, (None,) * 4)
        rows.append(
            {
                "fault": lab,
                "in_our_group": lab in group,
                "in_paper_group": lab in paper,
                "rho1": rho[lab][0],
                "rho2": rho[lab][1],
                "D": d[lab],
                "P": p_ours.get(lab),
                "P_paper_group": p_paper.get(lab),
                "paper_rho1": pr[0],
                "paper_rho2": pr[1],
                "paper_D": pr[2],
                "paper_P": pr[3],
            }
        )
    out = pd.DataFrame(rows)
    out.attrs.update(
        {
            "CF": cf_ours,
            "CF_paper_group": cf_paper,
            "tau": row["delayed_from"],
            "t_end": row["t_end"],
        }
    )
    return out


def _pick_scenario(rows: list[dict], fault: str, noise: str) -> dict | None:
    """The big abrupt scenario of a fault, else its incipient one."""
    cands = [
        r
        for r in rows
        if r["kind"] == "scenario" and r["fault"] == fault and r["noise_setting"] == noise
    ]
    for mode in ("abrupt-big", "incipient", "abrupt-medium", "abrupt-small"):
        for r in cands:
            if r["mode"] == mode:
                return r
    return None


def table7(rows: list[dict], noise: str) -> pd.DataFrame:
    """Table 7 for one noise setting: the three techniques per fault.

    Uses each fault's big abrupt scenario (the paper gives results "in case
    of big magnitude"), or its incipient scenario when it has no abrupt mode.
    A decision is correct (+) when it holds at the end of the run and, for
    detection, was taken at or after the onset. ``fdi_probability_named``: the
    fault was detected and is the most probable one or named with it in the
    ambiguous set (``Diagnosis.ambiguous``).
    """
    out = []
    for fault in FAULTS:
        r = _pick_scenario(rows, fault, noise)
        paper = PAPER_TABLE7[fault]
        if r is None:
            continue
        out.append(
            {
                "fault": fault,
                "scenario": r["id"],
                "detection_threshold": r["detected_threshold"],
                "isolation_threshold": r["isolated_threshold_correct"],
                "fdi_probability": r["isolated_probability"],
                "fdi_probability_combined": r.get("ss_isolated_probability"),
                "fdi_probability_named": bool(
                    r["isolated_probability"]
                    or (r["detected"] and r["fault"] in r.get("ambiguous", []))
                ),
                "ambiguous": ", ".join(r.get("ambiguous", [])),
                "detection_delay_threshold": r["detection_delay_threshold"],
                "isolation_delay_threshold": r["isolation_delay"],
                "detection_delay": r["detection_delay"],
                "isolation_delay_probability": r["isolation_delay_probability"],
                "most_probable": r["most_probable"],
                "P": r["probability"],
                "CF": r["confidence"],
                "most_probable_combined": r.get("ss_most_probable"),
                "P_combined": r.get("ss_probability"),
                "CF_combined": r.get("ss_confidence"),
                "false_detection_combined": r.get("ss_false_detection"),
                "paper_detection_threshold": paper[0],
                "paper_isolation_threshold": paper[1],
                "paper_fdi_probability": paper[2],
            }
        )
    return pd.DataFrame(out)


def counts(t7: pd.DataFrame) -> dict:
    """Counts and percentages of Table 7 (ours and the paper's)."""
    n = len(t7)
    out = {"n_faults": n}
    for col in (
        "detection_threshold",
        "isolation_threshold",
        "fdi_probability",
        "fdi_probability_combined",
        "fdi_probability_named",
    ):
        if col not in t7:
            continue
        k = int(t7[col].fillna(False).astype(bool).sum()) if n else 0
        paper = f"paper_{col}" if f"paper_{col}" in t7 else "paper_fdi_probability"
        kp = int(t7[paper].sum()) if n else 0
        out[col] = {
            "count": k,
            "percent": 100.0 * k / n if n else None,
            "paper_count": kp,
            "paper_percent": 100.0 * kp / n if n else None,
        }
    return out


def indices_table(rows: list[dict]) -> pd.DataFrame:
    """DAMADICS indices per scenario, noise setting and method (long format)."""
    out = []
    for r in rows:
        if r["kind"] != "scenario":
            continue
        methods = list(r["indices"].items())
        if r.get("ss_indices") is not None:
            methods.append((r["ss_scheme"], r["ss_indices"]))
        for method, idx in methods:
            out.append(
                {
                    "scenario": r["id"],
                    "fault": r["fault"],
                    "mode": r["mode"],
                    "noise": r["noise_setting"],
                    "method": method,
                    "truncated": r["truncated"],
                    **{k: idx[k] for k in INDEX_COLUMNS},
                }
            )
    return pd.DataFrame(out)


def false_detection_table(indices: pd.DataFrame) -> pd.DataFrame:
    """False detection rate on the fault-free zones [t_on, t_from) of the scenarios."""
    out = []
    for (noise, method), g in indices.groupby(["noise", "method"], sort=False):
        r = g["r_fd"].astype(float)
        out.append(
            {
                "noise": noise,
                "method": method,
                "scenarios": len(g),
                "mean_r_fd": float(r.mean()) if len(r) else None,
                "scenarios_with_false_detection": int((r > 0).sum()),
                "max_r_fd": float(r.max()) if len(r) else None,
            }
        )
    return pd.DataFrame(out)


def miss_reasons(
    rows: list[dict], undetectable: dict[str, list[str]] | None = None
) -> pd.DataFrame:
    """Every scenario where a technique misses or confuses the fault, with the reason.

    Parameters
    ----------
    rows : list of dict
        Scenario summaries.
    undetectable : dict, optional
        Noise setting -> faults with the all-zero signature.
    """
    undetectable = undetectable or {}
    out = []
    for r in rows:
        if r["kind"] != "scenario":
            continue
        s_x, s_f = r["thresholds"]
        e_x, e_f = r.get("effect_X"), r.get("effect_F")
        problems = []
        if r["false_detection"]:
            problems.append(
                (
                    "detection",
                    f"false detection at t = {r['detection_time']:.0f} s "
                    "before the fault (latched; the run is not diagnosed)",
                )
            )
        elif not r["detected_threshold"]:
            if e_x is not None and e_x == 0.0 and e_f == 0.0:
                why = "unobservable with outputs X and F (the fault leaves X and F unchanged)"
            elif e_x is not None and e_x < s_x and e_f < s_f:
                why = (
                    f"effect on X, F below the thresholds (max |dX| = {e_x:.3g} < S_X0 = "
                    f"{s_x:.3g}, max |dF| = {e_f:.3g} < S_F0 = {s_f:.3g})"
                )
            elif e_x is not None and r.get("age_aware_since") is not None:
                why = (
                    f"effect exceeds a threshold in the noise-free twin (|dX| = {e_x:.3g}, "
                    f"|dF| = {e_f:.3g}) but not in the residual of NNFM(0): from t = "
                    f"{r['age_aware_since']:.0f} s the age-aware NNFM(0) decided, at an estimated "
                    f"chamber age of {r['chamber_age_end']:.2f} at the end, and the fault's "
                    "effect was taken for the chamber's age"
                )
            elif e_x is not None:
                why = (
                    f"effect exceeds a threshold in the noise-free twin (|dX| = {e_x:.3g}, "
                    f"|dF| = {e_f:.3g}) but not in the residual of NNFM(0): the model follows "
                    "the faulty outputs"
                )
            else:
                why = "residuals of NNFM(0) stayed within the thresholds"
            if r["truncated"]:
                why += "; horizon truncated in this preset"
            problems.append(("detection (threshold)", why))
        if r["detected_threshold"] and not r["isolated_threshold_correct"]:
            remaining = list(r["remaining"])
            members = [m for m in r.get("group_members", []) if m != "fault-free"]
            if members and r["fault"] not in members:
                why = (
                    "observed signature entries fit other faults only "
                    f"({', '.join(members)}): the fault's signature at this strength differs "
                    "from the one learnt"
                )
            elif r["fault"] not in remaining:
                frac, ratio = r.get("own_exceed_fraction"), r.get("own_max_ratio")
                why = f"the fault's own model NNFM({r['fault'][1:]}) was eliminated"
                if frac is not None:
                    why += (
                        f": its residuals exceed S_k0 on {100 * frac:.1f} % of the samples after "
                        f"tau (max |r|/S = {ratio:.3g}); the faulty model is not as accurate as "
                        "NNFM(0), whose residual noise sets the thresholds"
                    )
                trained = r.get("own_model_strength")
                if trained is not None and r.get("strength") is not None:
                    if abs(trained - r["strength"]) > 1e-9:
                        why += f"; trained at strength {trained:g}, run at {r['strength']:g}"
                if remaining:
                    why += f"; left: {', '.join(remaining)}"
            else:
                others = [m for m in remaining if m != r["fault"]]
                why = (
                    f"not separable from {', '.join(others)} by thresholds (same signature, "
                    f"residuals of their models also within the thresholds; group {r['group']})"
                )
            problems.append(("isolation (threshold)", why))
        if not r["isolated_probability"] and not r["false_detection"]:
            if not r["detected"]:
                why = "not detected by thresholds nor by the single-stage probability test"
                if r["fault"] in undetectable.get(r["noise_setting"], []):
                    why += " (all-zero signature)"
            else:
                p = r["probability"]
                why = (
                    f"most probable is {r['most_probable']}"
                    + (f" (P = {p:.2f})" if p is not None else "")
                    + ": model of the fault not distinguishable from it on X and F"
                )
            problems.append(("FDI (probability)", why))
        if r.get("ss_false_detection"):
            problems.append(
                (
                    "FDI (combined scheme)",
                    f"single-stage test fired at t = "
                    f"{r['ss_detection_time']:.0f} s before the fault: some model of the "
                    "undetectable group fits fault-free data better than NNFM(0)",
                )
            )
        elif r.get("ss_scheme") and not r.get("ss_isolated_probability"):
            why = (
                "not detected"
                if not r.get("ss_detected")
                else f"most probable is {r.get('ss_most_probable')}"
            )
            problems.append(("FDI (combined scheme)", why))
        for technique, why in problems:
            out.append(
                {
                    "scenario": r["id"],
                    "fault": r["fault"],
                    "mode": r["mode"],
                    "noise": r["noise_setting"],
                    "technique": technique,
                    "reason": why,
                }
            )
    return pd.DataFrame(out, columns=["scenario", "fault", "mode", "noise", "technique", "reason"])


def summary_records(rows: list[dict]) -> list[dict]:
    """The objects of ``summary.json``: one per scenario (fault, mode) and noise setting."""
    out = []
    for r in rows:
        if r["kind"] != "scenario":
            continue
        obj = {k: r[k] for k in SUMMARY_KEYS}
        obj.update(
            {
                "scenario": r["id"],
                "noise_setting": r["noise_setting"],
                "detection_method": r["detection_method"],
                "false_detection": r["false_detection"],
                "detected_threshold": r["detected_threshold"],
                "detection_delay_threshold": r["detection_delay_threshold"],
                "isolated_threshold_correct": r["isolated_threshold_correct"],
                "isolated_probability": r["isolated_probability"],
                "isolation_delay_probability": r["isolation_delay_probability"],
                "combined_detected": r.get("ss_detected"),
                "combined_detection_delay": r.get("ss_detection_delay"),
                "combined_false_detection": r.get("ss_false_detection"),
                "combined_most_probable": r.get("ss_most_probable"),
                "combined_probability": r.get("ss_probability"),
                "combined_confidence": r.get("ss_confidence"),
                "group": r["group"],
                "truncated": r["truncated"],
                "t_end": r["t_end"],
            }
        )
        out.append(obj)
    return out


def _rates(indices: pd.DataFrame, method: str, column: str) -> pd.Series:
    """One index of one method from :func:`indices_table`'s rows, as floats (NaN: undefined)."""
    return pd.to_numeric(indices.loc[indices["method"] == method, column], errors="coerce")


def fault_model_comparison(rows_by_kind: dict[str, list[dict]]) -> pd.DataFrame:
    """Strength-aware against fixed-strength fault models on the same scenarios.

    Parameters
    ----------
    rows_by_kind : dict of str to list of dict
        Kind of faulty models (``"strength"``, ``"fixed"``) -> the result rows
        of one noise setting diagnosed with that bank.

    Returns
    -------
    pandas.DataFrame
        One row per kind: Table 7 counts of the three techniques and of the
        faults named by probabilities (most probable, or in the ambiguous set),
        then per benchmark mode the mean true isolation rate r_ti of the
        probability and the threshold methods, the probability method's r_ti
        over the scenarios whose fault is visible (:func:`visible_effect` of
        the run's ``effect_X`` and ``effect_F``; a run without them counts as
        visible) and their number, the r_ti of the ambiguous set
        (``SET_METHOD``) over the same scenarios with the set's mean size at
        the end, and the share of scenarios whose most probable fault at the
        end is the right one; last the mean false detection rate r_fd of the
        probability method.
    """
    out = []
    for kind, rows in rows_by_kind.items():
        noises = sorted({r["noise_setting"] for r in rows})
        if len(noises) != 1:
            raise ValueError(f"{kind}: rows of one noise setting expected, got {noises}")
        c = counts(table7(rows, noises[0]))
        n = c["n_faults"]
        row = {"fault models": kind}
        for key in ("detection_threshold", "isolation_threshold", "fdi_probability",
                    "fdi_probability_named"):  # fmt: skip
            row[f"Table 7 {key}"] = f"{c[key]['count']}/{n}"
        ind = indices_table(rows)
        scen = [r for r in rows if r["kind"] == "scenario"]
        for mode in ("abrupt-big", "abrupt-medium", "abrupt-small", "incipient"):
            sel = ind[(ind["mode"] == mode)]
            for method in METHODS:
                row[f"r_ti {method[:4]} {mode}"] = float(
                    _rates(sel, method, "r_ti").fillna(0.0).mean()
                )
            # a run without its effect counts as visible
            seen = {
                r["id"]
                for r in scen
                if r["mode"] == mode
                and visible_effect(r.get("effect_X"), r.get("effect_F")) is not False
            }
            visible = sel[sel["scenario"].isin(seen)]
            prob = _rates(visible, "probability", "r_ti").fillna(0.0)
            row[f"r_ti prob {mode}, visible"] = float(prob.mean()) if len(prob) else None
            row[f"visible scenarios {mode}"] = len(prob)
            named = _rates(visible, SET_METHOD, "r_ti").fillna(0.0)
            if len(named):  # rows from before the set's indices have none
                row[f"r_ti set {mode}, visible"] = float(named.mean())
                size = 1.0 / _rates(visible, SET_METHOD, "dacc")
                row[f"set size {mode}, visible"] = float(size.mean())
            right = [r["most_probable"] == r["fault"] for r in scen if r["mode"] == mode]
            row[f"right at end {mode}"] = f"{sum(right)}/{len(right)}"
        row["r_fd probability"] = float(_rates(ind, "probability", "r_fd").mean())
        out.append(row)
    return pd.DataFrame(out)
