"""Defaults shared by the library, the command line and the presets, written once.

``NARXModel``, ``train_bank``, ``ModelSettings``, ``RecordSettings``, the options of
``nnfdi train``, ``diagnose`` and ``monitor``, and the presets of ``nnfdi reproduce`` take
their defaults from here. They are the fast settings: NNFM(0) meets the noise-free accuracy
target (X RMS below 1e-3) and a 20-model bank trains in a few minutes on 2 cores. The
slower, more accurate settings are the ``accurate`` preset of ``nnfdi.workflows.PRESETS``
(docs/models.md gives the figures of both). This module imports nothing heavy, so that the
CLI can build its options from it.
"""

__all__ = [
    "AGE_CANDIDATES",
    "AGE_SCORED_FAULTS",
    "AGE_HANDOVER",
    "AGE_MAX_STEP",
    "AGE_UPDATE_S",
    "AGEING_MAX_AGE",
    "AGEING_RECORDS",
    "AGEING_SEGMENTS",
    "AMBIGUITY_RATIO",
    "FAULT_AGEING",
    "CHECKPOINT_EVERY",
    "DEMO_DURATION_S",
    "DEMO_FAULTY_SHARE",
    "DEMO_LIMIT_MARGIN",
    "DEMO_STRENGTH_RANGE",
    "DEMO_SPEED",
    "SERVICE_PORT",
    "PLANT_HOLDOUT",
    "SYNTHETIC_STRENGTHS",
    "COMBINE_RESTARTS",
    "DEFAULT_SCHEME",
    "DEFAULT_START_S",
    "DEFAULT_WINDOW_S",
    "DETECTION_CONFIRMATION",
    "EXCITATIONS",
    "FLOW_FROM_POSITION",
    "FRACTIONS",
    "GROWTH_WINDOW_S",
    "HIDDEN_LAYER_SIZES",
    "INPUT_LAGS",
    "MIN_GROWTH_PER_HOUR",
    "N_RESTARTS",
    "OUTPUT_LAGS",
    "PRESSURE_TAPS",
    "RECORD_DURATION_S",
    "REFERENCE_AGEING",
    "REFERENCE_COMBINE_RESTARTS",
    "REFERENCE_N_RESTARTS",
    "REFERENCE_PRESSURE_TAPS",
    "REFERENCE_RECORDS",
    "SEPARATE_OUTPUTS",
    "STRENGTH_SPLIT",
    "STRENGTH_WINDOW_S",
    "THRESHOLD_KAPPA",
]

# ---- the models
#: Hidden units per tanh layer of each network.
HIDDEN_LAYER_SIZES = (10, 8)
#: Lags of the inputs CV, P1, P2, T1 in the regressor (0: the current sample).
INPUT_LAGS = (0, 1, 2)
#: Lags of the fed-back outputs X, F.
OUTPUT_LAGS = (1,)
#: One network per output.
SEPARATE_OUTPUTS = True
#: The flow network (and any later one) also takes the position X(t).
FLOW_FROM_POSITION = True
#: Past samples of the one-step predictors of P1 and P2 whose predictions join the regressors.
PRESSURE_TAPS = 20
#: Networks trained per output, and what becomes of them ("best" or "mean").
N_RESTARTS = 1
COMBINE_RESTARTS = "best"
#: NNFM(0), the reference model whose residuals set the thresholds, is trained with more
#: care than the faulty models: networks per output, what becomes of them, noisy records
#: per excitation (each with its own noise), and longer pressure predictors.
REFERENCE_N_RESTARTS = 3
REFERENCE_COMBINE_RESTARTS = "mean"
REFERENCE_RECORDS = 2
REFERENCE_PRESSURE_TAPS = 60
#: A strength-aware model whose validation error on one side of a strength is this many times
#: its error on the other side is fitted again as two models, one per side: a single least
#: squares fit gives the quiet range up to the loud one (f4's stick-slip above 0.5).
STRENGTH_SPLIT = 10.0

# ---- the training records of each model
#: Shares of each record for training, validation and test: contiguous blocks, in this order.
#: The ramp of a strength-aware model's records rises within the training block (see
#: ``nnfdi.damadics.records.graded_fault_records``).
FRACTIONS = (0.7, 0.15, 0.15)
#: Length of each simulated record [s].
RECORD_DURATION_S = 12000.0
#: Excitations of the records, one record each.
EXCITATIONS = ("dgen",)

# ---- the decision
#: Thresholds S_k0 = kappa * sigma_k of the fault-free residuals, in their standard deviations
#: (the paper's kappa).
THRESHOLD_KAPPA = 10.0
#: Consecutive samples beyond a threshold (of one output) that detect a fault. The paper's eq.
#: (6) detects on one sample; a monitor that must not cry wolf needs two, since single samples
#: beyond 10 sigma occur on healthy valves at the rod's stick-slip jumps (docs/reliability.md).
#: The single-stage probability test takes the same count. ``nnfdi reproduce`` keeps the paper's 1.
DETECTION_CONFIRMATION = 2
#: Window T [s] of the cumulative residuals of the decision.
DEFAULT_WINDOW_S = 50.0
#: Window [s] of each faulty model's strength estimate when the decision window is unlimited
#: or 0 (otherwise the decision window).
STRENGTH_WINDOW_S = 50.0
#: Window [s] of the straight-line fit of the strength estimates that gives a fault's growth.
GROWTH_WINDOW_S = 1800.0
#: Smallest growth of a fault's size that the diagnosis reports, in strength per hour. A
#: precise size estimate makes a drift of a few thousandths per hour statistically
#: significant; at 0.01 per hour a fault takes four days to grow from nothing to full
#: strength, four times as long as the slowest incipient fault of the benchmark (one day).
MIN_GROWTH_PER_HOUR = 0.01
#: Decision scheme: hierarchical detection, then the single-stage probability test.
DEFAULT_SCHEME = "combined"
#: A candidate whose probability is at least this share of the most probable fault's is named
#: with it (``Diagnosis.ambiguous``): the faults the decision cannot tell apart at that size.
AMBIGUITY_RATIO = 0.5
#: First time [s] diagnosed: records of the simulator begin with a 20 s start-up transient,
#: which ``RecordSettings.discard_s`` also drops from the training records.
DEFAULT_START_S = 20.0

# ---- monitoring
#: Samples between two saves of a monitor's state file (``nnfdi monitor --state``).
CHECKPOINT_EVERY = 300

# ---- plant data
#: Share of each fault-free plant record, at its end, held out of NNFM(0)'s training and of
#: the thresholds' calibration: the false-alarm check on data never fitted.
PLANT_HOLDOUT = 0.25
#: Constant strengths of the synthetic faulty plant runs that calibrate a composed bank.
SYNTHETIC_STRENGTHS = (0.25, 0.5, 0.75, 1.0)

# ---- the monitoring service
#: Port of ``nnfdi serve``'s page, health and metrics.
SERVICE_PORT = 8050
#: Simulated time per wall time of ``nnfdi serve --demo`` (a config's sources run at 1).
DEMO_SPEED = 10.0
#: Length of each demo valve's simulated record [s].
DEMO_DURATION_S = 3600.0
#: Share of the demo's valves given a fault at a random time and size.
DEMO_FAULTY_SHARE = 0.25
#: Range of the demo's fault strengths, for a bank without detection limits.
DEMO_STRENGTH_RANGE = (0.3, 1.0)
#: Factor over a fault's calibrated detection limit from which the demo draws its strength.
#: The limit is the smallest calibrated strength that was detected, in one run: near it a
#: fault is found or missed by the operating point and the noise, so the demo keeps clear.
DEMO_LIMIT_MARGIN = 1.25

# ---- the plant's age (a bank with an age-aware NNFM(0), ``ModelBank.ageing_model``)
#: Period of the chamber-age estimate, and the samples it uses [s].
AGE_UPDATE_S = 1000.0
#: Largest change of the age estimate per period: DABLib's chamber ages by about 0.004 to
#: 0.005 per 1000 s under DGen's inputs, which the estimate follows; a slowly developing fault
#: that looks like ageing (f11's spring) can move it no faster, nor bring the handover to the
#: age-aware NNFM(0) (AGE_HANDOVER) before 10,000 s (docs/reliability.md).
AGE_MAX_STEP = 0.006
#: Candidate ages per period, from the estimate to AGE_MAX_STEP above it (each costs one
#: evaluation of NNFM(0) over the period).
AGE_CANDIDATES = 3
#: While a fault is present, the faults whose age-aware twins score each candidate age: those
#: whose models fit the period best at the current age (each costs one evaluation of its twin
#: over the grid of strengths per candidate).
AGE_SCORED_FAULTS = 3
#: The bank also holds an age-aware NNFM(0) (``ModelBank.ageing_model``), trained on records
#: of plants held at many chamber ages (``nnfdi.damadics.records.ageing_records``), which takes
#: over from NNFM(0) once the plant has aged to AGE_HANDOVER.
REFERENCE_AGEING = True
#: Chamber age from which the age-aware NNFM(0) and its thresholds replace NNFM(0), trained on
#: the young plant alone, which fits it better: DGen's plant reaches it after about 15,000 s,
#: and the young plant's NNFM(0) holds to about twice that age (docs/reliability.md).
AGE_HANDOVER = 0.06
#: With the age-aware NNFM(0), each strength-aware faulty model has an age-aware twin
#: (``ModelBank.fault_ageing_models``), trained on its records' segments each held at one
#: chamber age (``graded_fault_records(aged=True)``): from the handover on, the faulty models
#: follow the plant's age too, and while a fault is present the age estimate goes on from
#: them (docs/reliability.md).
FAULT_AGEING = True
#: Records per excitation of the age-aware NNFM(0) (``RecordSettings.reference_records`` for
#: its records); it has more ages to learn than NNFM(0).
AGEING_RECORDS = 4
#: Segments of one age in each of the age-aware NNFM(0)'s training records.
AGEING_SEGMENTS = 6
#: Oldest chamber age of those records: a gas-law ratio of 0.4, which DABLib's chamber
#: reaches after about 200,000 s under DGen's inputs.
AGEING_MAX_AGE = 0.85
