"""Small I/O helpers shared by the library and the CLI.

- :func:`write_table`: a DataFrame to ``.csv`` / ``.parquet``, atomically;
- :class:`FileOperationError`, :func:`file_operation`, :func:`check_writable` and
  :func:`describe_os_error`: operating-system errors as one line naming the path and
  the operation ("cannot write /x/y.csv: permission denied");
- :class:`CsvLineReader`: the line reader of ``nnfdi monitor`` (CSV text arriving
  line by line: a header, then one sample per line; bad lines are reported, not
  fatal);
- :func:`plain_numbers`: numbers in messages without numpy's reprs.
"""

from __future__ import annotations

import errno
import math
import os
import re
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

__all__ = [
    "CsvInputError",
    "CsvLineReader",
    "FileOperationError",
    "IncompleteLineWarning",
    "LineWarning",
    "check_writable",
    "describe_os_error",
    "file_operation",
    "one_line",
    "plain_numbers",
    "split_incomplete_line",
    "time_column_problem",
    "time_order_problem",
    "number_column_problem",
    "write_table",
]

TABLE_SUFFIXES = (".csv", ".parquet", ".pq")


# --------------------------------------------------------------------------- OS errors
#: Plain words for the usual operating-system errors (else the system's own text).
_REASONS = {
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ENOENT: "no such file or folder",
    errno.EISDIR: "it is a folder, not a file",
    errno.ENOTDIR: "a part of the path is not a folder",
    errno.EEXIST: "it already exists",
    errno.ENOSPC: "no space left on the device (disk full)",
    errno.EROFS: "read-only file system",
    errno.EDQUOT: "disk quota exceeded",
    errno.EFBIG: "file too large",
    errno.EPIPE: "broken pipe",
    errno.EIO: "input/output error",
    errno.ENAMETOOLONG: "file name too long",
    errno.ELOOP: "too many levels of symbolic links",
    errno.EMFILE: "too many open files",
    errno.EBUSY: "device or resource busy",
}
#: Errors that only writing gives (the operation of an unlabelled error).
_WRITE_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EFBIG}


def _reason(exc: OSError) -> str:
    if exc.errno in _REASONS:
        return _REASONS[exc.errno]
    text = exc.strerror or str(exc) or type(exc).__name__
    return text[:1].lower() + text[1:]


def describe_os_error(
    exc: OSError, operation: str | None = None, path: str | Path | None = None
) -> str:
    """One line for an operating-system error: ``cannot <operation> <path>: <reason>``.

    Parameters
    ----------
    exc : OSError
        The error (``PermissionError``, ``IsADirectoryError``, ``FileNotFoundError``,
        disk full, ...). A :class:`FileOperationError` carries its own operation and
        path. An ``OSError`` without an errno (a library's own message) gives its text.
    operation : str, optional
        ``"read"``, ``"write"``, ...; default "write" for errors only writing gives
        (disk full, read-only file system), else "open".
    path : path, optional
        The file the user named; default the error's file name.
    """
    if isinstance(exc, FileOperationError):
        return str(exc)
    if exc.errno is None and exc.filename is None:
        return str(exc)
    if operation is None:
        operation = "write" if exc.errno in _WRITE_ERRNOS else "open"
    filename = None if exc.filename is None else Path(os.fsdecode(exc.filename))
    target = Path(path) if path is not None else filename
    reason = _reason(exc)
    if filename is not None and target is not None and filename != target:
        if filename in target.parents:
            # a folder on the way: say which one
            if exc.errno in (errno.EEXIST, errno.ENOTDIR):
                reason = f"{filename} is a file, not a folder"
            else:
                reason = f"{reason} ({filename})"
        elif target in filename.parents:
            target = filename  # a file inside the named folder: the precise one
    if target is None:
        return f"cannot {operation}: {reason}"
    return f"cannot {operation} {target}: {reason}"


class FileOperationError(OSError):
    """An operating-system error while reading or writing a named file.

    ``str()`` is one line, ``cannot <operation> <path>: <reason>``. ``errno`` and
    ``strerror`` are the original error's, ``operation`` and ``path`` what was being
    done, ``error`` the original ``OSError``.
    """

    def __init__(self, operation: str, path: str | Path, error: OSError):
        super().__init__(error.errno, error.strerror)
        self.filename = error.filename
        self.operation = operation
        self.path = Path(path)
        self.error = error

    def __str__(self) -> str:
        return describe_os_error(self.error, self.operation, self.path)

    def __reduce__(self):
        return (type(self), (self.operation, self.path, self.error))


def _related(filename: Path, path: Path) -> bool:
    """The error's file is the path, a folder on its way, inside it or beside it."""
    return (
        filename == path
        or filename in path.parents
        or path in filename.parents
        or filename.parent == path.parent
    )


@contextmanager
def file_operation(operation: str, path: str | Path):
    """Turn an ``OSError`` about ``path`` into a :class:`FileOperationError`.

    ``with file_operation("write", out): ...``: an error about ``out``, a folder on
    its way, a file inside it or a temporary file beside it names ``out`` and the
    operation; an error about an unrelated file passes unchanged.
    """
    path = Path(path)
    try:
        yield
    except FileOperationError:
        raise
    except OSError as exc:
        name = None if exc.filename is None else Path(os.fsdecode(exc.filename))
        if exc.errno is not None and (name is None or _related(name, path)):
            raise FileOperationError(operation, path, exc) from exc
        raise


def check_writable(path: str | Path, directory: bool = False) -> Path:
    """Fail early, before a long computation, if ``path`` cannot be written.

    ``path`` is a file to write (a folder with ``directory``). The nearest existing
    folder on its way must be a folder the user may write into; an existing
    ``path`` must be of the right kind. Raises :class:`FileOperationError`.
    (Permissions are those of ``os.access``: the superuser passes them.)
    """
    path = Path(path)

    def fail(code: int, name: Path) -> None:
        error = OSError(code, os.strerror(code), str(name))
        raise FileOperationError("write", path, error)

    if path.exists():
        if directory and not path.is_dir():
            fail(errno.ENOTDIR, path)
        if not directory and path.is_dir():
            fail(errno.EISDIR, path)
        folder = path if directory else path.parent
        if not os.access(folder, os.W_OK | os.X_OK):
            fail(errno.EACCES, folder)
        return path
    ancestor = next((p for p in path.parents if p.exists()), Path("."))
    if not ancestor.is_dir():
        fail(errno.ENOTDIR, ancestor)
    if not os.access(ancestor, os.W_OK | os.X_OK):
        fail(errno.EACCES, ancestor)
    return path


# --------------------------------------------------------------------------- tables
def write_table(df: pd.DataFrame, path: str | Path) -> Path:
    """Write a DataFrame to ``.csv`` or ``.parquet`` atomically.

    The data go to a temporary file in the target folder that is renamed
    into place only once complete, so a failure never leaves a partial file.

    Raises
    ------
    ValueError
        If the suffix is neither ``.csv`` nor ``.parquet``.
    FileOperationError
        If the file cannot be written (permission, a file on the way, disk full...):
        one line, ``cannot write <path>: <reason>``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in TABLE_SUFFIXES:
        raise ValueError(f"{path}: output must end in .csv or .parquet, not {suffix or '(none)'}")
    with file_operation("write", path):
        if path.is_dir():
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        try:
            if suffix == ".csv":
                df.to_csv(tmp, index=False)
            else:
                df.to_parquet(tmp, index=False)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    return path


def one_line(exc: BaseException, limit: int = 300) -> str:
    """An exception's message on one line (whitespace runs joined), at most ``limit`` long."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def split_incomplete_line(data: bytes) -> tuple[bytes, str | None]:
    """The complete lines of a CSV file's bytes, and a note when a last line is left out.

    A last line without a newline at its end (a file still being written) is
    incomplete: it is left out and the note names it ("line N: ..."). A last line of
    only blanks is kept (it is no sample).
    """
    end = max(data.rfind(b"\n"), data.rfind(b"\r"))
    if not data[end + 1 :].strip():
        return data, None
    number = (data.count(b"\n") if b"\n" in data else data.count(b"\r")) + 1
    note = (
        f"line {number}: the last line has no newline at its end; ignored as incomplete "
        "(a file still being written?)"
    )
    return data[: end + 1], note


def time_column_problem(t: pd.Series, text: bytes | None = None) -> str | None:
    """Why a time column is not all finite numbers ("line N: time t ..."), or None.

    ``text`` is the CSV text the column was read from (its lines are numbered from
    1, the header on the first non-blank line, blank lines skipped as pandas skips
    them); without it the message names the row (from 0).
    """
    import numpy as np

    values = pd.to_numeric(t, errors="coerce").to_numpy(dtype=float, na_value=np.nan)
    bad = ~np.isfinite(values)
    if not bad.any():
        return None
    row = int(np.argmax(bad))
    where = f"row {row}" if text is None else f"line {_line_of_row(text, row)}"
    raw = t.iloc[row]
    if np.isinf(values[row]):
        what = "is infinite; expected a finite time in s"
    elif isinstance(raw, str) and raw.strip() and raw.strip().lower() != "nan":
        what = f"is not a number ({_quoted(raw.strip())}); expected a time in s"
        if _is_timestamp(raw.strip()):
            what += (
                ' (timestamps need a plant mapping, --mapping, whose time is of kind "iso": '
                "docs/plant-data.md)"
            )
    else:
        what = "is not a number; expected a time in s"
    return f"{where}: time {t.name} {what}"


def _is_timestamp(text: str) -> bool:
    """Whether ``text`` reads as a date and time (an ISO timestamp, say)."""
    import warnings

    if not any(c.isdigit() for c in text) or not any(c in text for c in "-/:"):
        return False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            pd.Timestamp(text)
        except (ValueError, TypeError, OverflowError):
            return False
    return True


def time_order_problem(t: pd.Series, text: bytes | None = None) -> str | None:
    """Why a time column of finite numbers does not increase ("line N: time t ..."), or None.

    ``text`` as in :func:`time_column_problem`; the wording is the monitor's
    (:class:`CsvLineReader`) for the same line.
    """
    import numpy as np

    values = pd.to_numeric(t, errors="coerce").to_numpy(dtype=float, na_value=np.nan)
    back = np.flatnonzero(np.diff(values) <= 0)
    if not len(back):
        return None
    row = int(back[0]) + 1
    where = f"row {row}" if text is None else f"line {_line_of_row(text, row)}"
    return f"{where}: {_not_increasing(t.name, values[row], values[row - 1])}"


def number_column_problem(df: pd.DataFrame, columns, text: bytes | None = None) -> str | None:
    """Why one of ``columns`` of ``df`` holds a field that is not a number ("line N: X ..."),
    or None. Empty fields and ``nan`` are missing values, not problems.

    ``text`` as in :func:`time_column_problem`; the wording is the monitor's
    (:class:`CsvLineReader`) for the same field.
    """
    import numpy as np

    first = None
    for name in columns:
        if name not in df.columns or pd.api.types.is_numeric_dtype(df[name]):
            continue
        column = df[name]
        numbers = pd.to_numeric(column, errors="coerce")
        bad = numbers.isna().to_numpy() & column.notna().to_numpy()
        bad &= ~column.astype(str).str.strip().str.lower().isin(("", "nan")).to_numpy()
        if bad.any():
            row = int(np.argmax(bad))
            if first is None or row < first[0]:
                first = (row, name, str(column.iloc[row]).strip())
    if first is None:
        return None
    row, name, field = first
    where = f"row {row}" if text is None else f"line {_line_of_row(text, row)}"
    return f"{where}: {_not_a_number(name, field)}"


def _not_increasing(name, t: float, previous: float) -> str:
    """The words for a time that does not increase, the same in a file and in a stream."""
    return (
        f"time {name} = {t:g} s does not increase (the previous sample is at {previous:g} s); "
        "expected a later time"
    )


def _not_a_number(name, field: str) -> str:
    """The words for a signal field that is not a number, the same in a file and in a stream."""
    return (
        f"{name} is not a number ({_quoted(field)}); expected a number, or an empty field for a "
        "missing value"
    )


def _line_of_row(text: bytes, row: int) -> int:
    """Line number (from 1) of data row ``row`` of a CSV text, blank lines skipped."""
    sep = b"\n" if b"\n" in text else b"\r"
    seen = -1  # the header is the first non-blank line
    for number, line in enumerate(text.split(sep), start=1):
        if line.strip():
            if seen == row:
                return number
            seen += 1
    return row + 2


# --------------------------------------------------------------------------- messages
_NUMPY_SCALAR = re.compile(
    r"\bnp\.(?:float|int|uint|complex)(?:8|16|32|64|128)?\(([^()]*)\)|\bnp\.(True|False)_"
)
_NEGATIVE_ZERO = re.compile(r"(?<![^\s\[(=,])-0(?:\.0*)?(?:e[+-]?0+)?(?=[\s,;:)\]]|$)")


def _plain_scalar(match: re.Match) -> str:
    if match.group(2) is not None:
        return match.group(2)
    text = match.group(1).strip()
    try:
        return format(float(text), "g")
    except ValueError:
        return text


def plain_numbers(text: str) -> str:
    """``text`` with numpy's scalar reprs and negative zeros written plainly.

    ``np.float64(5.0)`` becomes ``5``, ``np.True_`` ``True`` and ``-0`` ``0``
    (``[-0, 1]`` reads ``[0, 1]``); everything else, quotes included, is kept.
    """
    text = _NUMPY_SCALAR.sub(_plain_scalar, str(text))
    return _NEGATIVE_ZERO.sub("0", text)


# --------------------------------------------------------------------------- CSV lines
class CsvInputError(ValueError):
    """CSV text that cannot be read at all (no header, or a header lacking columns)."""


class LineWarning(UserWarning):
    """A line of CSV input was skipped: it cannot be a sample."""


class IncompleteLineWarning(LineWarning):
    """The last line of CSV input has no newline at its end: incomplete, ignored."""


#: Relative tolerance of the time grid (as the decision engine's).
_GRID_TOL = 1e-6


def _quoted(text: str, limit: int = 30) -> str:
    """A field of the input, quoted, shortened when long, control characters shown."""
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return repr(text) if text.isprintable() else ascii(text)


def _field(text: str) -> str:
    return text.strip().strip('"').strip()


class CsvLineReader:
    """Read CSV text line by line, as ``nnfdi monitor`` reads its input.

    The first non-blank line is the header (a UTF-8 byte-order mark before it is
    dropped); it must name every one of ``columns`` (in any order; other columns
    are ignored). Every later line is one sample; :meth:`parse` gives its values
    or says, in one line, why it cannot be one:

    - a blank line is no sample (and no problem);
    - a line with another number of fields than the header;
    - a field of ``columns`` that is not a number (an empty field, ``nan``, is a
      missing value, held by the decision engine);
    - a time that is empty, NaN or infinite, that does not increase, or whose step
      from the previous sample is not a whole number of sampling periods ``dt``;
    - the last line of the input when it has no newline at its end: it is
      incomplete (a file still being written) and ignored. This applies when the
      lines carry their line ends (read from a file or a pipe); lines given without
      them (a list of strings) are all complete.

    A line that cannot be a sample leaves the reader as it was: the next sample's
    step is taken from the last good one, and the decision engine takes the
    samples in between as absent.

    Parameters
    ----------
    columns : sequence of str
        The fields wanted, in the order :meth:`parse` returns them.
    dt : float, default 1.0
        Sampling period in s.
    time_column : str, default "t"
        The time field, one of ``columns``.
    """

    def __init__(self, columns: Sequence[str], dt: float = 1.0, time_column: str = "t"):
        self.columns = tuple(columns)
        if time_column not in self.columns:
            raise ValueError(f"the time column {time_column} is not one of the columns")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"the sampling period must be positive and finite, got {dt:g}")
        self.dt = float(dt)
        self.time_column = time_column
        self._t_pos = self.columns.index(time_column)
        #: Fields of the header (None before :meth:`header`).
        self.fields: list[str] | None = None
        #: Line number of the header.
        self.header_line = 0
        #: Time of the last good sample (None before the first).
        self.last_t: float | None = None
        self._index: list[int] = []
        self._terminated = False

    def header(self, lines: Iterator[str]) -> list[str]:
        """Read the header from ``lines`` (an iterator: the lines up to it are consumed).

        Returns the header's fields. Raises :class:`CsvInputError` when the input
        holds no header or the header lacks one of ``columns``.
        """
        number = 0
        for line in lines:
            number += 1
            text = line.replace("\ufeff", "", 1) if number == 1 else line
            if text.strip():
                break
        else:
            raise CsvInputError(
                f"no CSV header on the input; expected a first line naming "
                f"{', '.join(self.columns)}"
            )
        fields = [_field(f) for f in text.strip().split(",")]
        missing = [c for c in self.columns if c not in fields]
        if missing:
            shown = ",".join(fields)
            shown = shown if len(shown) <= 80 else shown[:77] + "..."
            raise CsvInputError(
                f"line {number}: the CSV header lacks column(s) {', '.join(missing)}; "
                f"expected a header naming {', '.join(self.columns)}, got {_quoted(shown, 80)}"
            )
        self.fields = fields
        self.header_line = number
        self._index = [fields.index(c) for c in self.columns]
        self._terminated = line.endswith(("\n", "\r"))
        return fields

    def parse(self, line: str, number: int) -> tuple[list[float] | None, str | None]:
        """One line of the input, line ``number`` (counted from 1 at the first line).

        Returns
        -------
        values : list of float or None
            The ``columns`` of the sample (NaN for an empty field), or None when the
            line is no sample.
        problem : str or None
            Why the line is no sample, one line naming it and what was expected;
            None for a sample or a blank line.
        """
        if self.fields is None:
            raise ValueError("read the header first (CsvLineReader.header)")
        text = line.strip()
        if not text:
            return None, None
        if self._terminated and not line.endswith(("\n", "\r")):
            return None, (
                f"line {number}: the last line has no newline at its end; ignored as "
                "incomplete (a file still being written?)"
            )
        fields = text.split(",")
        if len(fields) != len(self.fields):
            if [_field(f) for f in fields] == self.fields:
                return None, f"line {number}: a repeated header; expected a sample"
            return None, (
                f"line {number}: {len(fields)} field(s); expected {len(self.fields)}, "
                "as in the header"
            )
        values = []
        for name, i in zip(self.columns, self._index, strict=True):
            field = _field(fields[i])
            if not field:
                values.append(math.nan)
                continue
            try:
                values.append(float(field))
            except ValueError:
                if [_field(f) for f in fields] == self.fields:
                    return None, f"line {number}: a repeated header; expected a sample"
                return None, f"line {number}: {_not_a_number(name, field)}"
        problem = self._check_time(values[self._t_pos], number)
        if problem is not None:
            return None, problem
        self.last_t = values[self._t_pos]
        return values, None

    def _check_time(self, t: float, number: int) -> str | None:
        name = self.time_column
        if math.isnan(t):
            return f"line {number}: time {name} is not a number; expected a time in s"
        if math.isinf(t):
            return f"line {number}: time {name} is infinite; expected a finite time in s"
        last = self.last_t
        if last is None:
            return None
        step = t - last
        if step <= 0:
            return f"line {number}: {_not_increasing(name, t, last)}"
        ratio = step / self.dt
        k = round(ratio)
        if k < 1 or abs(ratio - k) > _GRID_TOL * max(1.0, k):
            return (
                f"line {number}: time {name} = {t:g} s is off the {self.dt:g} s grid of the "
                f"previous sample (at {last:g} s); expected {last:g} s plus a whole number "
                f"of {self.dt:g} s"
            )
        return None
