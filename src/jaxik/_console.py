"""The ``jaxik`` console script. Its first lines keep SIGINT and SIGTERM (`_early.hold`)
before anything else of the command line loads, as ``python -m jaxik`` does; `_cli.main`
delivers a signal kept here once its handlers are in place. Only the console script
imports this module: ``import jaxik`` changes no signal handler."""

from . import _early

_early.hold()

from ._cli import entry as entry  # noqa: E402
