"""nnfdi._io: one-line OS errors, atomic tables, plain numbers, the monitor's line reader."""

import errno
import math
import os
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nnfdi._io import (
    CsvInputError,
    CsvLineReader,
    FileOperationError,
    IncompleteLineWarning,
    check_writable,
    describe_os_error,
    file_operation,
    plain_numbers,
    write_table,
)
from nnfdi.damadics.inputs import InputError, read_table

COLUMNS = ("t", "CV", "P1", "P2", "T1", "X", "F")
HEADER = ",".join(COLUMNS) + "\n"
ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def row(t, x=0.5):
    return f"{t},0.5,0.6,0.3,0.4,{x},0.2\n"


# --------------------------------------------------------------------------- OS errors
def test_describe_os_error_names_the_path_and_the_operation():
    e = PermissionError(errno.EACCES, "Permission denied", "/x/y.csv")
    assert describe_os_error(e, "write") == "cannot write /x/y.csv: permission denied"
    full = OSError(errno.ENOSPC, "No space left on device", "/x/y.csv")
    assert describe_os_error(full) == (
        "cannot write /x/y.csv: no space left on the device (disk full)"
    )
    folder = IsADirectoryError(errno.EISDIR, "Is a directory", "/data")
    assert describe_os_error(folder, "read") == "cannot read /data: it is a folder, not a file"
    on_the_way = FileExistsError(errno.EEXIST, "File exists", "/x/file.txt")
    text = describe_os_error(on_the_way, "write", "/x/file.txt/out.csv")
    assert text == "cannot write /x/file.txt/out.csv: /x/file.txt is a file, not a folder"
    # a library's own message (no errno) is kept as it is
    assert describe_os_error(FileNotFoundError("no records in /x")) == "no records in /x"


def test_file_operation_wraps_errors_about_its_path_only(tmp_path):
    target = tmp_path / "out.csv"
    with pytest.raises(FileOperationError) as info, file_operation("write", target):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / ".out.csv.x.tmp"))
    assert str(info.value) == f"cannot write {target}: permission denied"
    assert isinstance(info.value, OSError) and info.value.errno == errno.EACCES
    with pytest.raises(PermissionError), file_operation("write", target):
        raise PermissionError(errno.EACCES, "Permission denied", "/elsewhere/bank.json")


def test_check_writable(tmp_path):
    plain = tmp_path / "file.txt"
    plain.write_text("x")
    with pytest.raises(FileOperationError, match="file.txt is a file, not a folder"):
        check_writable(plain / "out.csv")
    with pytest.raises(FileOperationError, match="not a folder"):
        check_writable(plain, directory=True)
    with pytest.raises(FileOperationError, match="it is a folder, not a file"):
        check_writable(tmp_path)
    assert check_writable(tmp_path / "new" / "deeper" / "out.csv").name == "out.csv"


@pytest.mark.skipif(ROOT, reason="running as root: chmod does not stop root from writing")
def test_check_writable_read_only_folder(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.raises(FileOperationError, match="permission denied"):
            check_writable(folder / "out.csv")
        with pytest.raises(FileOperationError, match=r"cannot write .*out\.csv: permission"):
            write_table(pd.DataFrame({"a": [1]}), folder / "out.csv")
    finally:
        folder.chmod(0o700)


def test_write_table_errors_are_one_line_and_leave_nothing(tmp_path, monkeypatch):
    df = pd.DataFrame({"t": [0.0, 1.0]})
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(FileOperationError, match="is a file, not a folder"):
        write_table(df, tmp_path / "file.txt" / "out.csv")
    with pytest.raises(FileOperationError, match="it is a folder, not a file"):
        (tmp_path / "d.csv").mkdir()
        write_table(df, tmp_path / "d.csv")

    def disk_full(self, path, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(pd.DataFrame, "to_csv", disk_full)
    with pytest.raises(FileOperationError) as info:
        write_table(df, tmp_path / "full.csv")
    full = tmp_path / "full.csv"
    assert str(info.value) == f"cannot write {full}: no space left on the device (disk full)"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.csv", "file.txt"]


# --------------------------------------------------------------------------- messages
def test_plain_numbers():
    assert plain_numbers("got np.float64(5.0) s") == "got 5 s"
    assert plain_numbers("outside [-0, 1]") == "outside [0, 1]"
    assert plain_numbers("x = np.float64(-0.0), n = np.int64(3), np.True_") == "x = 0, n = 3, True"
    kept = 'it\'s "quoted", -0.5, run-0, /tmp/-0/x, 1e-05'
    assert plain_numbers(kept) == kept


# --------------------------------------------------------------------------- the line reader
def reader_after_header(text=HEADER, dt=1.0):
    reader = CsvLineReader(COLUMNS, dt=dt)
    reader.header(iter(text.splitlines(keepends=True)))
    return reader


def test_header_bom_order_and_missing_columns():
    reader = CsvLineReader(COLUMNS)
    lines = iter(["\n", "\ufeff" + "F,X,T1,P2,P1,CV,t,extra\n", "0,0.2,0.4,0.3,0.6,0.5,0,zz\n"])
    # the BOM is on the first line only; a blank line before the header is skipped
    with pytest.raises(CsvInputError, match="lacks column"):
        reader.header(lines)
    reader = CsvLineReader(COLUMNS)
    lines = iter(["\ufeff" + "F,X,T1,P2,P1,CV,t,extra\n", "0.2,0.5,0.4,0.3,0.6,0.5,7,zz\n"])
    assert reader.header(lines)[-2:] == ["t", "extra"]
    assert reader.parse(next(lines), 2) == ([7.0, 0.5, 0.6, 0.3, 0.4, 0.5, 0.2], None)
    with pytest.raises(CsvInputError, match="no CSV header"):
        CsvLineReader(COLUMNS).header(iter(["", "  \n"]))
    with pytest.raises(CsvInputError, match=r"lacks column\(s\) X, F"):
        CsvLineReader(COLUMNS).header(iter(["t,CV,P1,P2,T1\n"]))


def test_parse_rejects_bad_lines_with_their_line_number():
    reader = reader_after_header()
    assert reader.parse(row(0), 2) == ([0.0, 0.5, 0.6, 0.3, 0.4, 0.5, 0.2], None)
    assert reader.parse("   \n", 3) == (None, None)
    cases = {
        "1,2,3\n": "line 4: 3 field(s); expected 7",
        "1,0.5,abc,0.3,0.4,0.5,0.2\n": "line 4: P1 is not a number ('abc')",
        "nan,0.5,0.6,0.3,0.4,0.5,0.2\n": "line 4: time t is not a number",
        ",0.5,0.6,0.3,0.4,0.5,0.2\n": "line 4: time t is not a number",
        "inf,0.5,0.6,0.3,0.4,0.5,0.2\n": "line 4: time t is infinite",
        row(0): "line 4: time t = 0 s does not increase",
        row(-5): "line 4: time t = -5 s does not increase",
        row(1.5): "line 4: time t = 1.5 s is off the 1 s grid",
        row(1e-9): "off the 1 s grid",
        HEADER: "line 4: a repeated header",
        row(1).rstrip("\n"): "line 4: the last line has no newline at its end",
    }
    for line, expected in cases.items():
        values, problem = reader.parse(line, 4)
        assert values is None and expected in problem, (line, problem)
        assert "\n" not in problem
    assert reader.last_t == 0.0  # bad lines leave the reader as it was
    values, problem = reader.parse(row(3), 5)  # a gap of two samples is fine
    assert problem is None and values[0] == 3.0
    values, _ = reader.parse('4,"0.5", 0.6 ,,0.4,nan,0.2\n', 6)  # quotes, blanks, missing values
    assert values[:3] == [4.0, 0.5, 0.6] and math.isnan(values[3]) and math.isnan(values[5])


def test_lines_without_line_ends_are_all_complete():
    reader = CsvLineReader(COLUMNS)
    reader.header(iter([HEADER.rstrip("\n")]))
    assert reader.parse(row(0).rstrip("\n"), 2)[1] is None
    assert reader.parse(row(1).rstrip("\n"), 3)[1] is None


def test_parse_on_another_sampling_period():
    reader = reader_after_header(dt=0.5)
    assert reader.parse(row(0), 2)[1] is None
    assert reader.parse(row(0.5), 3)[1] is None
    assert "off the 0.5 s grid" in reader.parse(row(0.75), 4)[1]


@FUZZ
@given(st.lists(st.text(max_size=60), max_size=8))
def test_fuzz_parse_never_raises(lines):
    reader = reader_after_header()
    previous = None
    for number, text in enumerate(lines, start=2):
        values, problem = reader.parse(text + "\n", number)
        assert values is None or problem is None
        if problem is not None:
            assert problem.startswith(f"line {number}: ") and "\n" not in problem
        if values is not None:
            assert len(values) == len(COLUMNS) and all(isinstance(v, float) for v in values)
            t = values[0]
            assert math.isfinite(t) and (previous is None or t >= previous + 1 - 1e-6)
            previous = t


@FUZZ
@given(st.lists(st.sampled_from(["0", "1", "2", "-1", "nan", "", "x", "1e308", "0.5"]),
                min_size=7, max_size=7), st.integers(1, 3))  # fmt: skip
def test_fuzz_parse_numeric_fields(fields, repeat):
    reader = reader_after_header()
    for number in range(repeat):
        values, problem = reader.parse(",".join(fields) + "\n", number + 2)
        assert (values is None) != (problem is None)


@FUZZ
@given(st.text(max_size=200))
def test_fuzz_header_raises_only_csv_input_error(text):
    reader = CsvLineReader(COLUMNS)
    try:
        reader.header(iter(text.splitlines(keepends=True)))
    except CsvInputError as exc:
        assert "\n" not in str(exc)


# --------------------------------------------------------------------------- read_table
def test_read_table_ignores_an_incomplete_last_line(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text(HEADER + row(0) + row(1) + "2,0.5,0.6,0.3,0.")
    with pytest.warns(IncompleteLineWarning, match=r"r\.csv: line 4: the last line has no newline"):
        df = read_table(path)
    assert list(df["t"]) == [0, 1]
    path.write_text(HEADER + row(0) + row(1) + "   ")  # trailing blanks: no sample, no note
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(read_table(path)) == 2
    path.write_text(HEADER.rstrip("\n"))
    with pytest.warns(IncompleteLineWarning), pytest.raises(InputError, match="no complete line"):
        read_table(path)


def test_read_table_bom_and_time_errors(tmp_path):
    path = tmp_path / "r.csv"
    path.write_bytes(("\ufeff" + HEADER + row(0) + row(1)).encode())
    assert list(read_table(path).columns) == list(COLUMNS)
    path.write_text(HEADER + row(0) + "\n" + row("nan") + row(3))
    with pytest.raises(InputError, match=r"r\.csv: line 4: time t is not a number"):
        read_table(path)
    path.write_text(HEADER + row(0) + row("soon"))
    with pytest.raises(InputError, match=r"line 3: time t is not a number \('soon'\)"):
        read_table(path)
    path.write_text(HEADER + row(0) + ",0.5,0.6,0.3,0.4,0.5,0.2\n")
    with pytest.raises(InputError, match="line 3: time t is not a number"):
        read_table(path)
    path.write_text(HEADER + row(0) + row("inf"))
    with pytest.raises(InputError, match="line 3: time t is infinite"):
        read_table(path)
    pq = tmp_path / "r.parquet"
    pd.DataFrame({"t": [0.0, np.nan], "X": [0.1, 0.2]}).to_parquet(pq)
    with pytest.raises(InputError, match=r"r\.parquet: row 1: time t is not a number"):
        read_table(pq)


def test_read_table_names_the_line_of_a_bad_sample_as_the_monitor_does(tmp_path):
    """A file that ``nnfdi diagnose`` refuses names the line, in the words the monitor's line
    reader uses for the same line."""
    path = tmp_path / "r.csv"
    cases = {
        HEADER + row(0) + row(1) + row(1) + row(2): "line 4: time t = 1 s does not increase",
        HEADER + row(0) + row(5) + row(3): "line 4: time t = 3 s does not increase",
        HEADER + row(0) + row(1, x="abc") + row(2): "line 3: X is not a number ('abc')",
    }
    for text, words in cases.items():
        path.write_text(text)
        with pytest.raises(InputError, match=rf"^{re.escape(str(path))}: {re.escape(words)}"):
            read_table(path, record=True)
        lines = text.splitlines(keepends=True)
        reader = CsvLineReader(COLUMNS)
        stream = iter(lines)
        reader.header(stream)
        problems = [reader.parse(line, n)[1] for n, line in enumerate(stream, start=2)]
        assert any(p is not None and p.startswith(words) for p in problems), problems
    # empty fields and nan are missing values, not problems; other columns are not checked
    path.write_text(HEADER.rstrip("\n") + ",note\n" + "0,0.5,,0.3,0.4,nan,0.2,ok\n")
    assert read_table(path, record=True)["note"].tolist() == ["ok"]
    pq = tmp_path / "r.parquet"
    pd.DataFrame({"t": [0.0, 2.0, 1.0], "X": [0.1, 0.2, 0.3]}).to_parquet(pq)
    with pytest.raises(InputError, match=r"r\.parquet: row 2: time t = 1 s does not increase"):
        read_table(pq, record=True)
    # a plant's own table is read as it is (its mapping says what its columns hold)
    path.write_text(HEADER + row(5) + row(3, x="bad"))
    assert len(read_table(path)) == 2


@FUZZ
@given(st.lists(st.sampled_from([row(0), row(1), row(1, x="abc"), row("nan"), row(-3), "x,y\n",
                                 "0;1;2\n", ",,,,,,\n", row("2001-10-11 10:00"), "\n"]),
                max_size=6),
       st.sampled_from([HEADER, HEADER.replace(",", ";"), "t,X\n", ""]))  # fmt: skip
def test_fuzz_read_table_raises_only_its_one_line_error(lines, header):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "r.csv"
        path.write_text(header + "".join(lines))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                read_table(path, record=True)
        except InputError as exc:
            assert str(path) in str(exc) and "\n" not in str(exc)


def test_read_table_says_what_a_misread_file_seems_to_be(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text(HEADER.replace(",", ";") + row(0).replace(",", ";"))
    with pytest.raises(InputError, match="seem separated by ';', expected ','"):
        read_table(path)
    path.write_text(HEADER.replace(",", "\t") + row(0).replace(",", "\t"))
    with pytest.raises(InputError, match="seem separated by tabs"):
        read_table(path)
    path.write_text(HEADER + row("2001-10-11T10:00:00Z"))
    with pytest.raises(InputError, match='time t is not a number .* kind "iso"'):
        read_table(path)
    path.write_text(HEADER + row("soon"))
    with pytest.raises(InputError, match=r"\('soon'\); expected a time in s$"):
        read_table(path)


def test_read_table_os_errors(tmp_path):
    with pytest.raises(FileOperationError, match="cannot read .*: it is a folder, not a file"):
        read_table(tmp_path)
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(FileOperationError, match=r"cannot read .*d\.csv: it is a folder"):
        read_table(tmp_path / "d.csv")
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(InputError, match="not found"):
        read_table(tmp_path / "file.txt" / "r.csv")


@pytest.mark.skipif(ROOT, reason="running as root: chmod does not stop root from reading")
def test_read_table_unreadable(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text(HEADER + row(0))
    path.chmod(0)
    try:
        with pytest.raises(FileOperationError, match="cannot read .*: permission denied"):
            read_table(path)
    finally:
        path.chmod(0o600)


def read_fuzzed(data: bytes) -> None:
    """read_table on ``data`` gives a DataFrame or a one-line InputError, nothing else."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "fuzz.csv"
        path.write_bytes(data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                df = read_table(path)
            except InputError as exc:
                assert "\n" not in str(exc)
            else:
                assert isinstance(df, pd.DataFrame)


@FUZZ
@given(st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_fuzz_read_table_raises_only_input_error(data):
    read_fuzzed(data)


@FUZZ
@given(st.lists(st.sampled_from([row(0), row(1), row(1.5), row("nan"), "\n", "x,y\n",
                                 "1,2\n", '"a,b",c\n', "\ufeff", "\r\n"]), max_size=6),
       st.booleans())  # fmt: skip
def test_fuzz_read_table_on_record_like_text(lines, truncate):
    text = HEADER + "".join(lines)
    read_fuzzed((text[:-1] if truncate else text).encode())
