"""Command line: ``python -m mocap_core <command> [--help]``.

Each command lives in a module of ``commands/`` exposing ``register(subparsers)``; the function
registered as the parser's ``func`` runs it. A :class:`MocapError` becomes one line on stderr and
exit status 2, without a traceback.
"""

import argparse
import sys

from .errors import MocapError


def build_parser():
    """The top-level parser with every command registered."""
    from .commands import COMMAND_MODULES

    parser = argparse.ArgumentParser(
        prog="python -m mocap_core",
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
    try:
        status = args.func(args)
    except MocapError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0 if status is None else int(status)
