"""Records of a campaign in a shared folder or an object store (fsspec URLs), as Parquet.

A task that simulates a record can write it where the user says instead of
returning it: then only the record's address travels back through the
scheduler, and whoever needs the record reads it from there.
"""

from __future__ import annotations

import re
import uuid
from collections.abc import Callable, Iterable
from pathlib import Path

import pandas as pd

from ._plain import fingerprint

__all__ = ["read_record", "record_url", "simulate_record", "simulate_records", "write_record"]


def record_url(location: str | Path, name: str) -> str:
    """The address of the record ``name`` (``.parquet`` added) under a folder or fsspec URL."""
    text = str(location).rstrip("/")
    return f"{text}/{name}.parquet"


def write_record(frame: pd.DataFrame, url: str | Path) -> str:
    """Write a record as Parquet to a path or fsspec URL (whole, then moved into place).

    The record's ``attrs`` go with it (Parquet metadata). Returns ``url`` as a string.
    """
    import fsspec

    fs, path = fsspec.core.url_to_fs(str(url))
    fs.makedirs(path.rsplit("/", 1)[0], exist_ok=True)
    tmp = f"{path}.{uuid.uuid4().hex}.tmp"
    with fs.open(tmp, "wb") as fh:
        frame.to_parquet(fh)
    fs.mv(tmp, path)
    return str(url)


def read_record(url: str | Path) -> pd.DataFrame:
    """A record written by :func:`write_record`, from a path or fsspec URL."""
    import fsspec

    with fsspec.open(str(url), "rb") as fh:
        return pd.read_parquet(fh)


def _file_name(config) -> str:
    """``<name>-<fingerprint>``: the same configuration always has the same file."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", getattr(config, "name", "") or "run").strip("_")
    return f"{name or 'run'}-{fingerprint(config)[:16]}"


def simulate_record(config, records: str) -> str:
    """Simulate one run and write its record under ``records``: a campaign task.

    Parameters
    ----------
    config : nnfdi.damadics.SimulationConfig
        The run.
    records : str
        A folder every worker can write to, or an fsspec URL
        (``s3://bucket/prefix``, ``file:///shared/records``, ``memory://...``
        within one process).

    Returns
    -------
    str
        The record's address, ``<records>/<name>-<fingerprint>.parquet``.
    """
    from nnfdi.damadics.simulator import run_config

    return write_record(run_config(config), record_url(records, _file_name(config)))


def simulate_records(
    configs: Iterable,
    records: str | Path,
    *,
    jobs: int | None = 1,
    scheduler=None,
    retries: int = 0,
    progress: bool | Callable[[int, int], None] | None = None,
    announce: Callable[[str], None] | None = None,
) -> list[str]:
    """Simulate runs as tasks that write their records to a folder or an object store.

    The records are those of ``nnfdi.damadics.simulate_many`` for the same
    configurations, value for value, with their ``attrs``; but instead of
    the records, only their addresses come back from the workers.

    Parameters
    ----------
    configs : iterable of SimulationConfig
    records : str or Path
        Where the records go: a folder that the workers share with the caller,
        or an fsspec URL (the protocol's package installed where the tasks
        run and where the records are read).
    jobs, scheduler, retries, progress, announce
        As :func:`nnfdi.campaign.run_tasks`.

    Returns
    -------
    list of str
        The address of each record, in the order of ``configs``
        (:func:`read_record` reads one).

    Raises
    ------
    CampaignError
        A run failed on every attempt (one line naming the runs).
    """
    from ._runner import Task, run_tasks

    location = str(records)
    if "://" not in location:  # a folder: the same one for workers started elsewhere
        location = str(Path(location).resolve())
    tasks = [Task(simulate_record, {"config": c, "records": location},
                  label=getattr(c, "name", "") or f"run {i}")
             for i, c in enumerate(configs)]  # fmt: skip
    done = run_tasks(tasks, jobs=jobs, scheduler=scheduler, retries=retries, progress=progress,
                     description="simulations", announce=announce)  # fmt: skip
    done.raise_for_failures("simulations")
    return list(done.results)
