"""The command modules; each exposes ``register(subparsers)``."""

from . import database, devices, evaluation, model, pipeline

COMMAND_MODULES = (pipeline, database, model, evaluation, devices)
