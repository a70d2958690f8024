"""SIGINT and SIGTERM as exceptions in the main thread, delivered until a job catches one.

Python raises a signal handler's exception wherever the main thread happens to be. Inside
a garbage-collector callback (JAX installs one) or a ``__del__``, the exception is printed
and dropped, and the job ran on to its end as if never interrupted. So the first signal
also starts a thread that delivers it again every half second until the command has
caught it (`catching` ends). Where an interrupt must not fall (the results folder's
swap and clean-up), `held` keeps signals back and delivers them afterwards.
"""

import _thread
import contextlib
import signal
import sys
import threading
from collections.abc import Iterator

from .._early import EARLY as _EARLY

AGAIN_S = 0.5


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that a job cleans up as on Ctrl-C."""


class Delivery:
    """The signal handler of `catching`: ``signum`` is the first signal that came (None
    until one does); `stop` ends the redelivery."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._done = threading.Event()

    def handler(self, signum, frame):
        if self.signum is None:
            self.signum = signum
            threading.Thread(target=self._again, args=(signum,), daemon=True).start()
        raise KeyboardInterrupt if signum == signal.SIGINT else Terminated

    def stop(self) -> None:
        self._done.set()

    def _again(self, signum: int) -> None:
        while not self._done.wait(AGAIN_S):
            _thread.interrupt_main(signal.Signals(signum))  # `handler` again, main thread


def deliver_early() -> None:
    """The first signal `_early.hold` kept, delivered now (to the handlers in place)."""
    if _EARLY:
        signal.raise_signal(_EARLY.pop(0))


def _in_main() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def catching() -> Iterator[Delivery]:
    """SIGINT → KeyboardInterrupt and SIGTERM → `Terminated`, raised again every
    `AGAIN_S` until the block ends or the yielded `Delivery` is stopped (first thing in
    the except clause that catches them). One dropped where Python cannot raise it (a
    callback, a ``__del__``) is not printed: it comes again. Off the main thread: no
    handlers."""
    delivery = Delivery()
    if not _in_main():
        yield delivery
        return
    # a SIGINT ignored by whoever started us (a background job of a shell) stays ignored
    sigs = [s for s in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(s) != signal.SIG_IGN]
    previous = {s: signal.signal(s, delivery.handler) for s in sigs}
    hook = sys.unraisablehook

    def quiet(unraisable):
        if not isinstance(unraisable.exc_value, (KeyboardInterrupt, Terminated)):
            hook(unraisable)

    sys.unraisablehook = quiet
    try:
        yield delivery
    finally:
        delivery.stop()
        sys.unraisablehook = hook
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM during the block; deliver the first that came after it.
    (A signal mask would not do: the kernel hands a signal to any thread.)"""
    if not _in_main():
        yield
        return
    pending: list[int] = []
    previous = {
        s: signal.signal(s, lambda signum, _: pending.append(signum))
        for s in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        if pending:
            signal.raise_signal(pending[0])
