"""Guards shared by tests that probe for hangs (FIFOs, damaged files)."""

from __future__ import annotations

import signal
from contextlib import contextmanager


@contextmanager
def no_hang(seconds: int = 60):
    """Fail (instead of hanging the suite) if the block takes longer than ``seconds``."""
    def alarm(*_):
        raise TimeoutError(f"hung for {seconds} s")
    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
