"""Defaults shared by the library and the command line, written once.

This module imports nothing heavy, so that the CLI can build its options from it.
"""

__all__ = ["DEFAULT_SCHEME", "DEFAULT_START_S", "DEFAULT_WINDOW_S"]

#: Window T [s] of the cumulative residuals of the decision.
DEFAULT_WINDOW_S = 50.0
#: Decision scheme: hierarchical detection, then the single-stage probability test.
DEFAULT_SCHEME = "combined"
#: First time [s] diagnosed: records of the simulator begin with a 20 s start-up transient,
#: which ``RecordSettings.discard_s`` also drops from the training records.
DEFAULT_START_S = 20.0
