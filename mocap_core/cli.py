"""Command line: ``python -m mocap_core <command> [--help]``.

Each command lives in a module of ``commands/`` exposing ``register(subparsers)``; the function
registered as the parser's ``func`` runs it. Every error the user can cause is one line on stderr
starting ``error:`` and exit status 2, without a traceback: a bad argument (:class:`OneLineParser`)
and what :func:`~.errors.guarded` reports (a :class:`~.errors.MocapError`, an :class:`OSError`).
"""

import argparse

from .errors import ERROR_PREFIX, USER_ERROR_STATUS, guarded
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
        self.exit(USER_ERROR_STATUS, f"{ERROR_PREFIX}{where}{printable(message)} (see --help)\n")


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


def main(argv=None):
    """Run one command; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return guarded(args.func, args)
