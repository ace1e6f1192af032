"""Imported by the readers' forkserver only, as the first module of its preload
(:func:`avdb.corpus.workers.reader_pool`): from here on the forkserver ignores Ctrl-C, and its
children start with the handlers it had before it set up its own, so every worker forked from it
ignores Ctrl-C from its first instruction. (An initializer of the workers left a few
milliseconds after each fork in which a terminal's Ctrl-C printed a worker's traceback.)

It also unblocks SIGTERM, which the forkserver inherits blocked when avdb starts it (see below).
Importing it anywhere else does nothing.
"""

from __future__ import annotations

import signal
import sys

if sys.argv[:1] == ["-c"] and "multiprocessing.forkserver" in sys.modules:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # started while avdb deferred Ctrl-C and SIGTERM (workers.signals_deferred), the forkserver
    # inherited them blocked: its workers must still end on a SIGTERM of their own
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
