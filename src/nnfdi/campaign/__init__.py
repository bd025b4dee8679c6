"""Campaigns: many tasks in this process, on a local Dask cluster or on an existing one.

A campaign is a list of :class:`Task`: a top-level function and its plain
keyword arguments (settings and seeds; a bank as the path of its JSON + npz
folder), returning arrays, tables, rows or file paths. :func:`run_tasks`
runs them

- in this process, one after the other (``jobs=1``);
- on a ``distributed.LocalCluster`` of ``jobs`` worker processes with one
  thread each (``jobs > 1``, or ``scheduler="local"``);
- on a running Dask cluster (``scheduler="tcp://host:8786"``), whose workers
  have nnfdi installed (docs/campaigns.md).

The same task gives the same result on every backend. A failed task is tried
again (``retries``), then reported with its settings while the others
complete; a cache folder or fsspec URL keeps finished results so that a rerun
only runs what is missing; a Rich progress bar follows the tasks and the Dask
dashboard's link is printed.

Public API
----------
Task, run_tasks, CampaignResult, TaskFailure, CampaignError
    The tasks, running them, and what came of it.
open_client
    The Dask client of a campaign (or None in-process), to share between stages.
train_banks, BanksResult, read_bank_specs
    Several banks as one campaign: every model of every bank is a task; the
    banks of a TOML file.
simulate_records, simulate_record, read_record, write_record, record_url
    Simulations whose tasks write their records as Parquet to a shared folder or
    an object store (fsspec URL) and return the address.
ResultCache, code_version
    Finished results on disk or in an object store; the code part of their keys.
LOCAL, IN_PROCESS
    Scheduler names for a local cluster and for the in-process path.
"""

from ._banks import BanksResult, read_bank_specs, train_banks
from ._cache import ResultCache, code_version
from ._plain import PlainDataError
from ._records import read_record, record_url, simulate_record, simulate_records, write_record
from ._runner import (
    BOOKKEEPING,
    IN_PROCESS,
    LOCAL,
    CampaignError,
    CampaignResult,
    Task,
    TaskFailure,
    open_client,
    run_tasks,
    uses_dask,
)

__all__ = [
    "BOOKKEEPING",
    "IN_PROCESS",
    "LOCAL",
    "BanksResult",
    "CampaignError",
    "CampaignResult",
    "PlainDataError",
    "ResultCache",
    "Task",
    "TaskFailure",
    "code_version",
    "open_client",
    "read_bank_specs",
    "read_record",
    "record_url",
    "run_tasks",
    "simulate_record",
    "simulate_records",
    "train_banks",
    "uses_dask",
    "write_record",
]
