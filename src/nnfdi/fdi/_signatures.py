"""Fault signature table and groups of faults, paper Table 4."""

from __future__ import annotations

import numbers
import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._detection import three_valued_residuals
from .base import FAULT_FREE, OUTPUT_COLUMNS, CalibrationError, NotCalibratedError, entry_names

__all__ = ["SignatureTable", "SignatureGroup"]

_FAULT_NUMBER = re.compile(r"^f(\d+)$")


def _fault_order(label):
    match = _FAULT_NUMBER.match(label)
    return (int(match.group(1)) if match else np.inf, label)


@dataclass(frozen=True)
class SignatureGroup:
    """Faults sharing one signature.

    Attributes
    ----------
    name : str
        ``"G0"`` for the fault-free signature (all zeros), ``"G1"``, ``"G2"``,
        ... for groups of several faults, the fault's label for a fault with
        a unique signature.
    kind : {"undetectable", "group", "isolated"}
        All-zero signature (undetectable by thresholds, grouped with
        fault-free), several faults, or a single fault isolated directly.
    members : tuple of str
        Labels; ``"fault-free"`` comes first in the undetectable group.
    signature : tuple of int
        The 2n binary entries (X+, X-, F+, F-, ...).
    """

    name: str
    kind: str
    members: tuple
    signature: tuple

    @property
    def faults(self):
        """tuple of str: the members other than ``"fault-free"``."""
        return tuple(m for m in self.members if m != FAULT_FREE)


class SignatureTable:
    """Binary fault signatures of NNFM(0) residuals and groups of faults.

    Parameters
    ----------
    min_count : int, default 1
        Exceeding samples of one run needed to set an entry.
    outputs : sequence of str, default ("X", "F")
        Output names in residual order; entries are named ``X+``, ``X-``, ...

    Attributes
    ----------
    faults_ : list of str
        Fault labels, ordered by fault number.
    entries_ : list of str
        Entry names; entry 2k is "r_k0 > +S_k0", entry 2k + 1 "r_k0 < -S_k0".
    signatures_ : ndarray of shape (n_faults, 2 n_outputs), int8
        The table: 1 where the entry was observed during the fault.
    counts_ : ndarray of shape (n_faults, 2 n_outputs), int64
        Largest number of exceeding samples of one run, per entry.
    groups_ : list of SignatureGroup
        The undetectable group G0 first, then the others by first member.

    Notes
    -----
    **Reading**: an entry is set when, in at least one run of the fault, r_k0
    exceeds +S_k0 (or -S_k0) on ``min_count`` samples or more from the fault's
    onset to the end of the run (union over runs, so that the online test
    "signature contains every observed entry" does not reject the fault for
    an entry seen in any of its runs).

    Examples
    --------
    >>> table = SignatureTable.from_signatures(
    ...     {"f1": [1, 1, 1, 1], "f2": [0, 0, 1, 0], "f3": [0, 0, 0, 1],
    ...      "f5": [0, 0, 0, 0], "f6": [0, 0, 0, 1]})
    >>> [(g.name, g.members) for g in table.groups_]
    [('G0', ('fault-free', 'f5')), ('f1', ('f1',)), ('f2', ('f2',)), ('G1', ('f3', 'f6'))]
    >>> table.candidates(["F-"])
    ['f1', 'f3', 'f6']
    """

    def __init__(self, min_count=1, outputs=OUTPUT_COLUMNS):
        self.min_count = min_count
        self.outputs = outputs

    def _validate_params(self):
        value = self.min_count
        if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < 1:
            raise ValueError(f"parameter 'min_count' must be an int >= 1; got {value!r}")

    def fit(self, runs, thresholds):
        """Learn the table from NNFM(0) residuals of faulty runs.

        Parameters
        ----------
        runs : dict of str to list of (array_like, int)
            Fault label -> runs, each a pair (residuals of shape (n_samples,
            n_outputs), onset sample index); a single pair is accepted too.
        thresholds : array_like of shape (n_outputs,)
            Thresholds S_k0.

        Returns
        -------
        self
        """
        self._validate_params()
        s = np.asarray(thresholds, dtype=np.float64)
        if s.ndim != 1 or np.any(~(s > 0)):
            raise ValueError(f"thresholds must be positive, one per output; got {s.tolist()}")
        if not runs:
            raise ValueError("no faulty runs given")
        labels = sorted(runs, key=_fault_order)
        if FAULT_FREE in labels:
            raise ValueError(f"{FAULT_FREE!r} has the all-zero signature by definition")
        counts = np.zeros((len(labels), 2 * len(s)), dtype=np.int64)
        table = np.zeros_like(counts, dtype=np.int8)
        for i, label in enumerate(labels):
            fault_runs = runs[label]
            if (
                isinstance(fault_runs, tuple)
                and len(fault_runs) == 2
                and np.isscalar(fault_runs[1])
            ):
                fault_runs = [fault_runs]
            if len(fault_runs) == 0:
                raise ValueError(f"no runs for fault {label!r}")
            for residuals, onset in fault_runs:
                r = np.asarray(residuals, dtype=np.float64)
                if r.ndim != 2 or r.shape[1] != len(s):
                    raise ValueError(
                        f"residuals of {label!r} must have shape (n_samples, {len(s)}); "
                        f"got {r.shape}"
                    )
                onset = int(onset)
                if not 0 <= onset < len(r):
                    raise ValueError(f"onset {onset} of {label!r} outside the run (0..{len(r)})")
                tv = three_valued_residuals(r[onset:], s)
                run_counts = np.empty(2 * len(s), dtype=np.int64)
                run_counts[0::2] = (tv == 1).sum(axis=0)
                run_counts[1::2] = (tv == -1).sum(axis=0)
                counts[i] = np.maximum(counts[i], run_counts)
                table[i] |= (run_counts >= self.min_count).astype(np.int8)
        self._set_table(labels, table, counts, len(s))
        return self

    @classmethod
    def from_signatures(cls, signatures, outputs=OUTPUT_COLUMNS, min_count=1):
        """Build a table from given signatures.

        Parameters
        ----------
        signatures : dict of str to sequence of int
            Fault label -> 2n binary entries.
        outputs : sequence of str
            Output names; n = len(outputs).
        min_count : int
            Stored for online tracking.

        Returns
        -------
        SignatureTable
        """
        table = cls(min_count=min_count, outputs=outputs)
        table._validate_params()
        labels = sorted(signatures, key=_fault_order)
        n_out = len(outputs)
        try:
            sig = np.array([list(signatures[lab]) for lab in labels], dtype=np.int64)
        except (TypeError, ValueError) as exc:
            raise CalibrationError(f"invalid signatures: {exc}") from exc
        if sig.ndim != 2 or sig.shape[1] != 2 * n_out or not np.isin(sig, (0, 1)).all():
            raise CalibrationError(
                f"each signature needs {2 * n_out} entries of 0 or 1 ({entry_names(outputs)})"
            )
        if FAULT_FREE in labels:
            raise CalibrationError(f"{FAULT_FREE!r} has the all-zero signature by definition")
        table._set_table(labels, sig.astype(np.int8), sig.astype(np.int64), n_out)
        return table

    def _set_table(self, labels, table, counts, n_out):
        self.faults_ = list(labels)
        self.entries_ = entry_names(self._output_names(n_out))
        self.signatures_ = table
        self.counts_ = counts
        groups = [
            SignatureGroup(
                name="G0",
                kind="undetectable",
                members=(FAULT_FREE,)
                + tuple(lab for lab, row in zip(labels, table, strict=True) if not row.any()),
                signature=(0,) * (2 * n_out),
            )
        ]
        seen = {}
        for lab, row in zip(labels, table, strict=True):
            if row.any():
                seen.setdefault(tuple(int(v) for v in row), []).append(lab)
        n_multi = 0
        for sig, members in seen.items():
            if len(members) > 1:
                n_multi += 1
                name, kind = f"G{n_multi}", "group"
            else:
                name, kind = members[0], "isolated"
            groups.append(SignatureGroup(name, kind, tuple(members), sig))
        self.groups_ = groups

    def _output_names(self, n):
        names = list(self.outputs)
        return names[:n] if len(names) >= n else [f"y{k + 1}" for k in range(n)]

    def _check_fitted(self):
        if not hasattr(self, "signatures_"):
            raise NotCalibratedError("SignatureTable is not fitted; call fit() first")

    @property
    def n_outputs(self):
        """int: number of outputs n."""
        self._check_fitted()
        return len(self.entries_) // 2

    def signature(self, label):
        """The 2n entries of ``label`` as a tuple of int (zeros for fault-free)."""
        self._check_fitted()
        if label == FAULT_FREE:
            return (0,) * len(self.entries_)
        return tuple(int(v) for v in self.signatures_[self.faults_.index(label)])

    def group_of(self, label):
        """The :class:`SignatureGroup` containing ``label``."""
        self._check_fitted()
        for group in self.groups_:
            if label in group.members:
                return group
        raise KeyError(f"{label!r} is not in the signature table")

    @property
    def isolated_faults(self):
        """list of str: faults with a unique, non-zero signature."""
        self._check_fitted()
        return [g.members[0] for g in self.groups_ if g.kind == "isolated"]

    @property
    def undetectable_faults(self):
        """list of str: faults with the all-zero (fault-free) signature."""
        self._check_fitted()
        return list(self.groups_[0].faults)

    def observed_mask(self, observed):
        """Bit mask of observed entries given by name or as 2n binary values."""
        self._check_fitted()
        observed = list(observed)
        if observed and all(isinstance(e, str) for e in observed):
            unknown = [e for e in observed if e not in self.entries_]
            if unknown:
                raise KeyError(f"unknown entries {unknown}; entries are {self.entries_}")
            return sum(1 << self.entries_.index(e) for e in set(observed))
        if observed and len(observed) != len(self.entries_):
            raise ValueError(f"observed needs {len(self.entries_)} binary values")
        return sum(1 << e for e, v in enumerate(observed) if v)

    def masks(self):
        """ndarray of shape (n_faults,), int64: each signature as a bit mask."""
        self._check_fitted()
        weights = np.left_shift(1, np.arange(self.signatures_.shape[1], dtype=np.int64))
        return (self.signatures_.astype(np.int64) * weights).sum(axis=1)

    def candidates(self, observed):
        """Faults whose signature contains every observed entry.

        Parameters
        ----------
        observed : iterable of str or of int
            Entry names (``"X+"``, ``"F-"``, ...) or 2n binary values.

        Returns
        -------
        list of str
            Candidate faults in table order; empty when no signature contains
            the observation (the online diagnoser then falls back to the
            signatures with the largest overlap, flagged ``unknown_signature``).
        """
        mask = self.observed_mask(observed)
        return [
            lab for lab, m in zip(self.faults_, self.masks(), strict=True) if (m & mask) == mask
        ]

    def to_frame(self):
        """The table as a DataFrame (paper Table 4 layout).

        Returns
        -------
        pandas.DataFrame
            Index ``fault`` (fault-free first), one int column per entry, and
            column ``group`` (the group name, ``"isolated"`` for a unique
            signature).
        """
        self._check_fitted()
        rows = [self.signature(FAULT_FREE)] + [self.signature(lab) for lab in self.faults_]
        frame = pd.DataFrame(rows, index=[FAULT_FREE] + self.faults_, columns=self.entries_)
        frame.index.name = "fault"
        frame["group"] = [
            (lambda g: "isolated" if g.kind == "isolated" else g.name)(self.group_of(lab))
            for lab in frame.index
        ]
        return frame

    def to_csv(self, path_or_buf=None):
        """Write :meth:`to_frame` as CSV; returns the text when no path is given."""
        return self.to_frame().to_csv(path_or_buf)

    @classmethod
    def from_frame(cls, frame, outputs=OUTPUT_COLUMNS, min_count=1):
        """Rebuild a table from :meth:`to_frame` output (e.g. read from CSV)."""
        names = entry_names(outputs)
        missing = [c for c in names if c not in frame.columns]
        if missing:
            raise CalibrationError(f"signature frame lacks entry column(s) {missing}")
        rows = {str(lab): frame.loc[lab, names].tolist() for lab in frame.index}
        rows.pop(FAULT_FREE, None)
        return cls.from_signatures(rows, outputs=outputs, min_count=min_count)

    def to_text(self):
        """Printable text table, one row per fault, like the paper's Table 4."""
        frame = self.to_frame()
        head = ["fault"] + [f"r_{e[:-1]}{'>0' if e[-1] == '+' else '<0'}" for e in self.entries_]
        head.append("group")
        body = [
            [str(lab)]
            + [str(int(v)) for v in frame.loc[lab, self.entries_]]
            + [frame.at[lab, "group"]]
            for lab in frame.index
        ]
        widths = [max(len(row[j]) for row in [head] + body) for j in range(len(head))]
        lines = ["  ".join(c.ljust(w) for c, w in zip(head, widths, strict=True))]
        lines.append("  ".join("-" * w for w in widths))
        lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in body]
        return "\n".join(line.rstrip() for line in lines)

    def __str__(self):
        return self.to_text() if hasattr(self, "signatures_") else repr(self)

    def __repr__(self):
        return f"SignatureTable(min_count={self.min_count!r}, outputs={tuple(self.outputs)!r})"

    def to_dict(self):
        """JSON-able layout stored in ``bank.calibration["fdi"]["signatures"]``.

        Returns
        -------
        dict
            ``{"min_count", "outputs", "entries", "faults", "table", "counts",
            "groups"}``; ``table`` and ``counts`` are lists (one per fault) of
            2n ints; ``groups`` lists ``{"name", "kind", "members",
            "signature"}`` (derived from the table, stored for readers).
        """
        self._check_fitted()
        return {
            "min_count": int(self.min_count),
            "outputs": self._output_names(self.n_outputs),
            "entries": list(self.entries_),
            "faults": list(self.faults_),
            "table": self.signatures_.astype(int).tolist(),
            "counts": self.counts_.astype(int).tolist(),
            "groups": [
                {
                    "name": g.name,
                    "kind": g.kind,
                    "members": list(g.members),
                    "signature": list(g.signature),
                }
                for g in self.groups_
            ],
        }

    @classmethod
    def from_dict(cls, data):
        """Rebuild a table from :meth:`to_dict` output.

        Raises
        ------
        CalibrationError
            When fields are missing or inconsistent.
        """
        try:
            outputs = tuple(data["outputs"])
            faults = list(data["faults"])
            table = data["table"]
            table_obj = cls.from_signatures(
                dict(zip(faults, table, strict=True)),
                outputs=outputs,
                min_count=int(data.get("min_count", 1)),
            )
            if "counts" in data:
                counts = np.asarray(data["counts"], dtype=np.int64)
                order = [faults.index(lab) for lab in table_obj.faults_]
                table_obj.counts_ = counts[order]
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, CalibrationError):
                raise
            raise CalibrationError(f"invalid signature calibration: {exc!r}") from exc
        return table_obj
