"""Ctrl-C as a flag the simulation loops poll, so that they stop between steps (or blocks) with
their state and output consistent (a KeyboardInterrupt could land mid-write)."""

from __future__ import annotations

import contextlib
import signal
import threading


class StopFlag:
    """Truthy once Ctrl-C (SIGINT) was received."""

    def __init__(self) -> None:
        self.set = False

    def __bool__(self) -> bool:
        return self.set


@contextlib.contextmanager
def sigint_flag():
    """A :class:`StopFlag` set by SIGINT while the block runs. Outside the main thread the
    default behaviour stays."""
    flag = StopFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        flag.set = True

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)
