"""Signals, one way for every command: while a run or a sweep is active, SIGINT and SIGTERM ask it to
stop after what it is doing (everything written so far stays valid); the exit status of a run
stopped by a signal is 128 + its number, as a shell reports a process killed by it."""
from __future__ import annotations

import signal
from contextlib import contextmanager

#: the signals that ask a run or a sweep to stop
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def on_signals(handler, signals=STOP_SIGNALS):
    """While active, each of ``signals`` calls ``handler(name)`` (``"SIGINT"``, ...) instead of its
    previous handler; the previous handlers are restored afterwards. Outside the main thread (where
    Python cannot install handlers) nothing changes and Ctrl-C raises as usual."""
    def received(signum, frame):
        handler(signal.Signals(signum).name)

    previous = {}
    try:
        for s in signals:
            previous[s] = signal.signal(s, received)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


def exit_status(name):
    """The exit status of a run a signal stopped: 128 + the signal's number (130 for SIGINT)."""
    return 128 + int(getattr(signal, name, signal.SIGINT))
