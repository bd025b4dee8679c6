"""Neural models of behaviour: MLPs, Levenberg-Marquardt, NARX models, model bank.

Networks
--------
mlp_n_weights
    Number of weights and biases of an MLP with given layer sizes.
mlp_layer_slices, unpack_weights
    Layout of the flat weight vector (per layer: W row-major, then b).
mlp_mean_weights
    Weights of one MLP computing the mean of several (members side by side).
mlp_forward
    Forward pass (tanh hidden layers, linear output layer).
mlp_jacobian
    Outputs and analytic Jacobian of all outputs w.r.t. all weights.
nguyen_widrow
    Seeded Nguyen-Widrow initial weights.
MapMinMax
    MATLAB ``mapminmax`` scaling to [-1, 1] and its inverse.

Training
--------
train_lm
    Levenberg-Marquardt with early stopping, MATLAB ``trainlm`` semantics.
LM_DEFAULTS, STOP_MESSAGES
    ``trainlm`` defaults; stop-reason codes and MATLAB messages.
LMResult, TrainingRecord
    Result of ``train_lm`` and its per-epoch record.
MLPRegressorLM
    Estimator: scaling + Nguyen-Widrow + ``trainlm``; ``to_dict``/``from_dict``.
mean_network
    One fitted network averaging several trained on the same data.

NARX models of the actuator
---------------------------
INPUT_COLUMNS, OUTPUT_COLUMNS, RESIDUAL_MODES
    ``(CV, P1, P2, T1)``, ``(X, F)``, ``("series-parallel", "parallel")``.
build_regressors, regressor_names, record_arrays
    Regressor matrices from records (DataFrames), never across records.
fit_pressure_predictor
    Least-squares one-step predictors of P1, P2 from their own past.
split_records
    Contiguous train / validation / test blocks of each record.
NARXModel
    NARX estimator (one 2-output network or one network per output),
    series-parallel or parallel (free-run) estimates.
COMBINE_RESTARTS
    ``("best", "mean")``: what ``NARXModel`` makes of a network's restarts.
NARXEvaluator
    Compiled evaluation of several NARX models (used by the bank).
derive_seed
    Reproducible child seeds (per model, per output).

Structure selection and pruning
-------------------------------
select_structure, StructureSelection, DEFAULT_CANDIDATES
    Train candidate structures (paper Table 3) and pick the smallest adequate.
prune_hidden_units, PruningResult
    Backward elimination of hidden units with warm-started retraining.

Model bank NNFM(0..p)
---------------------
ModelBank
    Models of fault-free and faulty behaviour: estimates, residuals,
    streaming, ``save``/``load``.
BankModel, fault_label
    One model of the bank with its fault number and metadata; labels.
BankStreamer
    Sample-by-sample residuals (single or batched streams).
bank_step
    The compiled one-sample step of a bank's models on the buffers of
    ``BankStreamer.one_stream_kernel()``; the monitor of ``nnfdi.fdi`` runs
    it inside its own compiled decision kernel (``FusableStreamer``).
train_bank
    Train a bank, optionally in parallel processes or as Dask tasks.
plan_bank, BankPlan
    A bank's training checked and laid out as one task per model, for a
    campaign that trains several banks at once (``nnfdi.campaign.train_banks``).
ComposedBank
    A plant's own NNFM(0) with a simulator bank's fault effects
    (``r_i = r_0,plant + r_i,sim - r_0,sim``), saved as a folder of both banks.
BankFormatError
    Raised for missing, damaged, truncated or foreign bank files.
NotFittedError
    Raised when a model is used before ``fit``.
"""

from ._composed import ComposedBank, load_bank
from ._estimator import MLPRegressorLM, NotFittedError, mean_network
from ._evaluator import RESIDUAL_MODES, NARXEvaluator
from ._lm import LM_DEFAULTS, STOP_MESSAGES, LMResult, TrainingRecord, train_lm
from ._mlp import (
    mlp_forward,
    mlp_jacobian,
    mlp_layer_slices,
    mlp_mean_weights,
    mlp_n_weights,
    nguyen_widrow,
    unpack_weights,
)
from ._narx import COMBINE_RESTARTS, NARXModel
from ._narx_kernels import bank_step
from ._regressors import (
    INPUT_COLUMNS,
    OUTPUT_COLUMNS,
    build_regressors,
    derive_seed,
    fit_pressure_predictor,
    record_arrays,
    regressor_names,
    split_records,
)
from ._scaling import MapMinMax
from ._selection import (
    DEFAULT_CANDIDATES,
    PruningResult,
    StructureSelection,
    prune_hidden_units,
    select_structure,
)
from .bank import (
    BANK_FORMAT,
    BANK_FORMAT_VERSION,
    BankFormatError,
    BankModel,
    BankPlan,
    BankStreamer,
    ModelBank,
    fault_label,
    plan_bank,
    train_bank,
)

__all__ = [
    "BANK_FORMAT",
    "BANK_FORMAT_VERSION",
    "COMBINE_RESTARTS",
    "DEFAULT_CANDIDATES",
    "INPUT_COLUMNS",
    "LM_DEFAULTS",
    "RESIDUAL_MODES",
    "OUTPUT_COLUMNS",
    "STOP_MESSAGES",
    "BankFormatError",
    "BankModel",
    "BankPlan",
    "BankStreamer",
    "ComposedBank",
    "LMResult",
    "MLPRegressorLM",
    "MapMinMax",
    "ModelBank",
    "NARXEvaluator",
    "NARXModel",
    "NotFittedError",
    "PruningResult",
    "StructureSelection",
    "TrainingRecord",
    "bank_step",
    "build_regressors",
    "derive_seed",
    "fit_pressure_predictor",
    "fault_label",
    "load_bank",
    "mean_network",
    "mlp_forward",
    "mlp_jacobian",
    "mlp_layer_slices",
    "mlp_mean_weights",
    "mlp_n_weights",
    "nguyen_widrow",
    "plan_bank",
    "prune_hidden_units",
    "record_arrays",
    "regressor_names",
    "select_structure",
    "split_records",
    "train_bank",
    "train_lm",
    "unpack_weights",
]
