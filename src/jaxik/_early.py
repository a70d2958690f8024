"""A program's first lines: keep SIGINT and SIGTERM from its start until its handlers
are in place (`_jobs.interrupts.deliver_early` delivers the first kept). Imports only
`signal`, so that the console script holds them a few milliseconds after Python's own
start; a signal before that is the interpreter's, which no program can catch."""

import signal

#: The signals kept since `hold`, first first.
EARLY: list[int] = []


def hold() -> None:
    """Keep SIGINT and SIGTERM (unless ignored) until `deliver_early`."""
    for s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(s) != signal.SIG_IGN:
            signal.signal(s, lambda signum, _: EARLY.append(signum))
