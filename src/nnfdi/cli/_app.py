"""The ``nnfdi`` app, its global options, and the output and errors of every command.

Commands register on ``app`` (``@app.command()``, then ``@handle_errors``); ``note``,
``warn`` and the progress bars write to stderr, results to stdout (``out``).
"""

from __future__ import annotations

import functools
import sys
import warnings
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

app = typer.Typer(
    name="nnfdi",
    help="Fault detection and isolation with neural models; DAMADICS actuator simulator.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    # help texts are plain: units such as [s] must not be read as Rich markup
    rich_markup_mode=None,
)
# Piped output gets a wide console so that tables are not squeezed to 80 columns.
out = Console(width=None if sys.stdout.isatty() else 160)
err = Console(stderr=True, soft_wrap=True)


#: Global options of the invocation (set by ``_main``).
_OPTIONS = {"quiet": False}


def note(message: str) -> None:
    """An informational line on stderr (files written, stages), silenced by ``--quiet``."""
    if not _OPTIONS["quiet"]:
        err.print(message, highlight=False)


def _print_version(value: bool) -> None:
    if value:
        from nnfdi import __version__

        print(f"nnfdi {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_print_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
    quiet: Annotated[
        bool,
        typer.Option(
            "--quiet", "-q", help="No progress bars or notes on stderr; results and errors only."
        ),
    ] = False,
) -> None:
    """Fault detection and isolation with neural models; DAMADICS actuator simulator."""
    _OPTIONS["quiet"] = quiet


def _plain(message) -> str:
    """A message for the terminal: numbers plain, on one line, Rich markup escaped."""
    from nnfdi._io import plain_numbers

    return escape(" ".join(plain_numbers(str(message)).split()))


def _fail(message: str) -> None:
    err.print(f"[bold red]Error:[/] {_plain(message)}", highlight=False)
    raise typer.Exit(code=2)


def warn(message: str) -> None:
    """A warning line on stderr (shown also with ``--quiet``): ``warning: ...``."""
    err.print(f"warning: {_plain(message)}", highlight=False)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    warn(str(message))


def handle_errors(func: Callable) -> Callable:
    """Turn library and operating-system errors into a message and exit code 2.

    Ctrl-C ends the command with code 130; Python warnings are printed as one line.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from nnfdi._io import describe_os_error

        try:
            with warnings.catch_warnings():
                warnings.showwarning = _show_warning
                return func(*args, **kwargs)
        except KeyboardInterrupt:
            err.print("interrupted", highlight=False)
            raise typer.Exit(code=130) from None
        except KeyError as exc:
            # str(KeyError) quotes its argument; the message is the argument itself
            _fail(str(exc.args[0]) if exc.args else str(exc))
        except BrokenPipeError:
            _broken_pipe()
        except OSError as exc:
            _fail(describe_os_error(exc))
        except ValueError as exc:
            message = str(exc)
            # the library names its own function; on the command line the command is the way
            # (a NotCalibratedError comes from a module already loaded: no import for an error)
            base = sys.modules.get("nnfdi.fdi.base")
            not_calibrated = base is not None and isinstance(exc, base.NotCalibratedError)
            if not_calibrated and "nnfdi calibrate" not in message:
                message += "; on the command line: nnfdi calibrate --bank BANK"
            _fail(message)

    return wrapper


def _broken_pipe() -> None:
    """The reader of stdout went away (``nnfdi ... | head``): stop quietly."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real stdout (tests)
        pass
    raise typer.Exit(code=1)


def _writable(path: Path | None, directory: bool = False) -> None:
    """Refuse an output that cannot be written before any work is done."""
    from nnfdi._io import check_writable

    if path is not None:
        check_writable(path, directory=directory)


def _save_bank(bank, path: Path) -> None:
    from nnfdi._io import file_operation
    from nnfdi.nn import ComposedBank

    with file_operation("write", path):
        bank.save(path)
        if not isinstance(bank, ComposedBank):
            # the folder holds one kind of bank: a composed bank's manifest would shadow it
            from nnfdi.nn._composed import COMPOSED_MANIFEST

            (path / COMPOSED_MANIFEST).unlink(missing_ok=True)


@contextmanager
def progress_bar(description: str, enabled: bool = True):
    """A Rich progress bar on stderr; yields ``update(done, total)``."""
    if not enabled or _OPTIONS["quiet"] or not err.is_terminal and not _force_progress():
        yield lambda done, total: None
        return
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err,
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=None)

        def update(done: float, total: float) -> None:
            bar.update(task, completed=done, total=total)

        yield update


def _force_progress() -> bool:
    import os

    return os.environ.get("NNFDI_PROGRESS", "") == "1"


def load_bank(path: Path):
    """The bank in folder ``path`` (``nnfdi.nn.load_bank``, imported when first needed)."""
    from nnfdi.nn import load_bank as load

    return load(path)


def _print_frame(df, title: str | None = None, shared_caption: str | None = None) -> None:
    """Print ``df`` as a table. With ``shared_caption`` (say ``"every model"``), the columns
    whose value is the same on every row of two or more move to one line under it, so that the
    columns that tell the rows apart fit a terminal."""
    cells = [[_fmt(v) for v in row] for row in df.itertuples(index=False)]
    columns = [str(c) for c in df.columns]
    keep = list(range(len(columns)))
    caption = None
    if shared_caption is not None and len(cells) > 1:
        shared = [j for j in keep if len({row[j] for row in cells}) == 1]
        if shared and len(shared) < len(columns):  # rows all alike: the table as it is
            keep = [j for j in keep if j not in shared]
            caption = f"{shared_caption}: " + ", ".join(
                f"{columns[j]} {cells[0][j]}" if cells[0][j] else f"{columns[j]} (none)"
                for j in shared
            )
    table = Table(
        *[escape(columns[j]) for j in keep], title=None if title is None else escape(title)
    )
    for row in cells:
        table.add_row(*(escape(row[j]) for j in keep))
    out.print(table)
    if caption is not None:  # a line of its own: a caption would wrap to the table's width
        out.print(escape(caption))


def _fmt(v) -> str:
    if isinstance(v, float):
        return "" if v != v else f"{v:.4g}"
    return str(v)


def _json_default(v):
    import numpy as np

    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, tuple | set):
        return list(v)
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


@contextmanager
def stage_progress(enabled: bool = True):
    """Rich progress with one bar per stage; yields ``progress(stage, done, total)``."""
    if not enabled or _OPTIONS["quiet"] or not err.is_terminal and not _force_progress():

        def log(stage: str, done: int, total: int) -> None:
            if done == 0:
                note(f"- {escape(stage)}")

        yield log
        return
    with Progress(
        TextColumn("{task.description:<28}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
        console=err,
    ) as bar:
        tasks: dict[str, int] = {}

        def update(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=max(total, 1))
            bar.update(tasks[stage], completed=done, total=max(total, 1))

        yield update
