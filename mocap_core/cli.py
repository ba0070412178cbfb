"""Command line: ``python -m mocap_core <command> [--help]``.

Each command lives in a module of ``commands/`` exposing ``register(subparsers)``; the function
registered as the parser's ``func`` runs it. Every error the user can cause is one line on stderr
starting ``error:`` and exit status 2, without a traceback: a :class:`MocapError`, an
:class:`OSError` (``error: <file>: <reason>``) and a bad argument.
"""

import argparse
import sys

from .errors import MocapError
from .terminal import printable

#: The program name shown in help texts.
PROG = "python -m mocap_core"


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, ``error: <command>: <message>`` (exit 2),
    instead of the usage text and the message (a parser of another program, a product script,
    names itself: ``error: <prog>: <message>``)."""

    def error(self, message):
        command = self.prog[len(PROG):].strip() if self.prog.startswith(PROG) else self.prog
        where = f"{command}: " if command else ""
        self.exit(2, f"error: {where}{printable(message)} (see --help)\n")


def build_parser():
    """The top-level parser with every command registered."""
    from .commands import COMMAND_MODULES

    parser = OneLineParser(
        prog=PROG,
        description="Low-cost motion capture: Wii Remote accelerometers to full-body animation.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMAND_MODULES:
        module.register(subparsers)
    return parser


def os_error_message(error):
    """``<file>: <reason>`` of an OSError (the reason alone if it names no file)."""
    reason = error.strerror or str(error)
    return reason if error.filename is None else f"{error.filename}: {reason}"


def main(argv=None):
    """Run one command; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return guarded(args.func, args)


def guarded(function, *args):
    """Run ``function(*args)`` as a command does (the product scripts use it too): a
    :class:`MocapError` or an :class:`OSError` becomes the one-line error and exit status 2,
    Ctrl+C exit status 130; otherwise the exit status is its return value (None: 0)."""
    try:
        status = function(*args)
    except MocapError as error:
        return _fail(str(error))
    except OSError as error:
        return _fail(os_error_message(error))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0 if status is None else int(status)


def _fail(message):
    """Print ``error: <message>`` as one line on stderr -> exit status 2."""
    print(f"error: {printable(message)}", file=sys.stderr)
    return 2
