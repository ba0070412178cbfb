"""Commands: (being written)."""


def register(subparsers):
    """Add this module's commands to ``subparsers``."""
