"""nnfdi: fault detection and isolation with neural models of behaviour.

Subpackages
-----------
damadics
    The DAMADICS electro-pneumatic actuator: a compiled port of DABLib v1.22,
    its 19 faults, the 44 benchmark scenarios, inputs, real-data loaders and
    the benchmark performance indices.
nn
    Multilayer perceptrons trained by Levenberg-Marquardt (trainlm semantics),
    NARX regressors, structure selection, pruning and the model bank.
fdi
    Residuals, thresholds, signatures, isolation, fault probabilities and the
    confidence factor, in batch and streaming.
evaluation
    Reproduction of the seed paper, reports and figures.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
