"""SIGINT and SIGTERM during a run: brake the arm, then write the log, instead of dying.

:func:`interruptible` installs handlers for the duration of a run (in the main thread only;
elsewhere signals cannot be caught and nothing changes). The first signal sets
:attr:`Interrupt.requested`; the loop sees it at the end of the tick, stops the arm as for a
fault (``interrupted``), brakes it to rest and the run is written in full. A second signal
raises :class:`KeyboardInterrupt` at once: the run is then left incomplete, its partial log
readable.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupt:
    """Whether a stop was requested, and by which signal.

    Attributes
    ----------
    requested : bool
    signal_name : str
        ``"SIGINT"`` or ``"SIGTERM"`` once requested.
    """

    def __init__(self) -> None:
        self.requested = False
        self.signal_name = ""

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt(f"second {signal.Signals(signum).name}: not braking")
        self.requested = True
        self.signal_name = signal.Signals(signum).name


@contextlib.contextmanager
def interruptible() -> Iterator[Interrupt]:
    """Catch SIGINT and SIGTERM while the block runs (main thread only); restore on exit."""
    flag = Interrupt()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = {s: signal.signal(s, flag._handle) for s in _SIGNALS}
    try:
        yield flag
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


__all__ = ["Interrupt", "interruptible"]
