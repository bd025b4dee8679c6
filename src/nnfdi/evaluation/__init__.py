"""Reproduction of the paper's evaluation: runs, tables, figures and report.

Reproduction
------------
reproduce
    Generate data, train and calibrate the bank, run the showcase and the
    44 Step-I scenarios with noise off and on, write tables (CSV), figures
    (PNG), ``report.md``, ``report.html`` and ``summary.json``; cached.
ReproductionResult
    Tables, summary, counts, timings and paths of a reproduction.

Settings
--------
ReproductionSettings
    Every global setting of a reproduction.
ShowcaseScenario
    One of the paper's showcase runs (fault, onset, strength, ramp).
full_settings, quick_settings, smoke_settings
    Presets (full: the whole evaluation; quick: shorter, for a first look; smoke:
    tests); docs/reproduction.md gives their run times.
NOISE_SETTINGS
    The two noise settings ("noise-off", "noise-on").

Decisions and tables
--------------------
decision_signals, signals_of_result
    DD, PID, CID of the threshold and probability methods.
method_indices
    DAMADICS indices of both methods for one run.
structure_comparison, signature_comparison, delayed_table, table7, counts
    Paper Tables 3, 4, 5/6 and 7 beside the paper's numbers.
indices_table, false_detection_table, miss_reasons, summary_records
    Scenario indices, false detection rate, misses with reasons, summary.json.

Isolation and size by strength
------------------------------
separability_table
    Which (fault, strength) pairs a perfect residual sees and tells apart.
visible_effect
    Whether a fault's largest change of X' and F' is one a perfect residual sees.
strength_sweep, sweep_summary, sweep_confusion
    Every fault over a grid of strengths and seeds with a bank; its rates.
fault_model_comparison
    Strength-aware against fixed-strength models on the same scenarios.

Report
------
render_markdown, render_html, write_report
    Blocks of text, tables and figures to Markdown and offline HTML.
ps_residual_analysis
    Effect of f14 on X, F and Ps' and a residual test on Ps'.
real_data (module): evaluate_lublin, the real Lublin actuator-3 evaluation.
"""

from ._decisions import decision_signals, method_indices, signals_of_result
from ._observability import ps_residual_analysis
from ._report import render_html, render_markdown, write_report
from ._settings import (
    NOISE_SETTINGS,
    ReproductionSettings,
    ShowcaseScenario,
    full_settings,
    quick_settings,
    smoke_settings,
)
from ._strength_sweep import (
    separability_table,
    strength_sweep,
    sweep_confusion,
    sweep_summary,
    visible_effect,
)
from ._tables import (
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
from .reproduce import ReproductionResult, reproduce

__all__ = [
    "reproduce",
    "ReproductionResult",
    "ReproductionSettings",
    "ShowcaseScenario",
    "full_settings",
    "quick_settings",
    "smoke_settings",
    "NOISE_SETTINGS",
    "decision_signals",
    "signals_of_result",
    "method_indices",
    "structure_comparison",
    "signature_comparison",
    "delayed_table",
    "table7",
    "counts",
    "indices_table",
    "false_detection_table",
    "miss_reasons",
    "summary_records",
    "SUMMARY_KEYS",
    "fault_model_comparison",
    "separability_table",
    "strength_sweep",
    "sweep_summary",
    "sweep_confusion",
    "visible_effect",
    "render_markdown",
    "render_html",
    "write_report",
    "ps_residual_analysis",
]
