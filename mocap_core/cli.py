"""Command line: ``python -m mocap_core <command> [--help]``.

Each command lives in a module of ``commands/`` exposing ``register(subparsers)``; the function
registered as the parser's ``func`` runs it. Every error the user can cause is one line on stderr
starting ``error:`` and exit status 2, without a traceback: a bad argument (:class:`OneLineParser`)
and what :func:`~.errors.guarded` reports (a :class:`~.errors.MocapError`, an :class:`OSError`).
"""

import argparse
import contextlib
import signal
import sys
import threading

from .errors import ERROR_PREFIX, INTERRUPTED_STATUS, USER_ERROR_STATUS, guarded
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
    """Run one command; returns the process exit status. Ctrl+C while the commands' modules are
    imported (the first second) is held until they are, then ends the run as Ctrl+C during a
    command does (``interrupted``, exit status 130): an interrupted import of numpy or scipy
    would otherwise be a traceback, or an ImportError naming the wrong cause."""
    with _interrupts_held() as interrupted:
        parser = build_parser()
    if interrupted:
        print("interrupted", file=sys.stderr)
        return INTERRUPTED_STATUS
    args = parser.parse_args(argv)
    return guarded(args.func, args)


@contextlib.contextmanager
def _interrupts_held():
    """Hold SIGINT during the block (on the main thread; elsewhere nothing is held) -> a list
    that holds ``True`` after the block if one arrived."""
    arrived = []
    if threading.current_thread() is not threading.main_thread():
        yield arrived
        return
    previous = signal.signal(signal.SIGINT, lambda *_: arrived.append(True))
    try:
        yield arrived
    finally:
        signal.signal(signal.SIGINT, previous)
