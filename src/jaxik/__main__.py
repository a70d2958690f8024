"""``python -m jaxik``. A signal that comes while the command line's modules load, before
`_cli.main` has its handlers in place, is kept and delivered once they are."""

from . import _early

_early.hold()

from ._cli import entry  # noqa: E402

entry()
