"""The ``doorlog`` command line.

Each stage keeps its commands in its own module under ``doorlog.cli`` exposing
``register(app: typer.Typer) -> None``; list the module in ``COMMAND_MODULES``.
"""

from __future__ import annotations

import importlib
import logging
import os
import sys

import typer

from doorlog import __version__
from doorlog.cli import exitcodes
from doorlog.errors import DoorlogError

COMMAND_MODULES: tuple[str, ...] = (
    "doorlog.cli.logs",
    "doorlog.cli.run",
    "doorlog.cli.articulation",
    "doorlog.cli.detect",
    "doorlog.cli.simulate",
    "doorlog.cli.grasp",
    "doorlog.cli.manip",
)

app = typer.Typer(
    name="doorlog",
    help="Turn recorded HSR door-opening logs into door, handle, grasp and articulation knowledge.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"doorlog {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Only warnings and errors."),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Debug logging."),
) -> None:
    """doorlog: offline analysis of mobile-manipulator door-opening logs."""
    level = logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", force=True)
    logging.getLogger("numexpr").setLevel(logging.WARNING)  # pandas' accelerator says hello
    if quiet:
        os.environ["DOORLOG_QUIET"] = "1"


for _name in COMMAND_MODULES:
    importlib.import_module(_name).register(app)


def main() -> None:
    """Entry point: errors become one line on stderr and an exit code of
    :mod:`doorlog.cli.exitcodes`, never a traceback."""
    try:
        code = app(standalone_mode=False)
        if isinstance(code, int) and code:  # typer returns e.g. 130 after Ctrl-C
            if code == exitcodes.INTERRUPTED:
                print("doorlog: interrupted", file=sys.stderr)
            sys.exit(code)

    except DoorlogError as exc:
        print(f"doorlog: error: {exc}", file=sys.stderr)
        sys.exit(exitcodes.BAD_INPUT)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        print("doorlog: aborted", file=sys.stderr)
        sys.exit(exitcodes.INTERRUPTED)
    except KeyboardInterrupt:
        print("doorlog: interrupted", file=sys.stderr)
        sys.exit(exitcodes.INTERRUPTED)
    except typer.TyperException as exc:  # usage errors: typer's own message
        show = getattr(exc, "show", None)
        if callable(show):
            show()
        else:
            print(f"doorlog: usage error: {exc}", file=sys.stderr)
        sys.exit(getattr(exc, "exit_code", exitcodes.USAGE))
    except Exception as exc:  # noqa: BLE001 - last line of defence against tracebacks
        if os.environ.get("DOORLOG_DEBUG"):
            raise
        print(
            f"doorlog: internal error: {type(exc).__name__}: {exc} (set DOORLOG_DEBUG=1 for a traceback)",
            file=sys.stderr,
        )
        sys.exit(exitcodes.INTERNAL)
