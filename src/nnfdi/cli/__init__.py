"""The ``nnfdi`` command line: thin wrappers over the library.

Every command parses its options, calls one documented library function and
prints or writes the result. Library errors (``ValueError`` and
``FileNotFoundError`` subclasses) and operating-system errors (a file that
cannot be read or written: ``cannot write /x/y.csv: permission denied``) become
a one-line message on stderr and exit code 2; Ctrl-C exits with code 130. No
error prints a traceback, and nothing is written when a command fails.
Warnings are one line each on stderr, ``warning: ...``.

The app, its output and errors are in ``_app``, the options several commands share in
``_options``; the commands, one module per stage of the method: ``_plant`` (simulate,
scenarios), ``_models`` (train, bank-info, select-structure, residuals), ``_decision``
(calibrate, signatures, diagnose, monitor), ``_service`` (serve, opcua-server, events) and
``_evaluation`` (sweep, reproduce, real-data).
"""

from __future__ import annotations

# the command modules register their commands on the app when imported
from nnfdi.cli import _decision, _evaluation, _models, _plant, _service  # noqa: F401
from nnfdi.cli._app import app

__all__ = ["COMMANDS", "app", "main"]

#: The commands in the order ``nnfdi --help`` lists them.
COMMANDS = (
    "simulate",
    "scenarios",
    "train",
    "train-banks",
    "bank-info",
    "select-structure",
    "residuals",
    "calibrate",
    "signatures",
    "diagnose",
    "monitor",
    "serve",
    "opcua-server",
    "sweep",
    "events",
    "reproduce",
    "real-data",
)


def _command_name(info) -> str:
    """The name of a registered command (Typer's: the function's, with dashes)."""
    return info.name or info.callback.__name__.lower().replace("_", "-")


app.registered_commands.sort(key=lambda info: COMMANDS.index(_command_name(info)))


def main() -> None:
    """Entry point of the ``nnfdi`` console script."""
    app(prog_name="nnfdi")
