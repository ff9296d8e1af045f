"""A job stage that runs far longer than any should writes every thread's stack to the worker's
log, and again each time as long again passes, until the stage ends.

A hung job (a lock that is never released, a library waiting on itself) and a slow one look the
same from outside: both are "running" until the time limit. Two dumps with the same stack say
which it is, and where. faulthandler's timer is a C thread that needs no GIL, so it reports a hang
inside C code too. It writes to the process's original stderr (the worker's log; Celery replaces
sys.stderr with a logger that has no file descriptor)."""
from __future__ import annotations

import faulthandler
import logging
import sys

log = logging.getLogger("vpr.worker")


def watch(seconds: int, what: str) -> None:
    """(Re)starts the timer for `what` (a job's stage); 0 seconds: no report."""
    faulthandler.cancel_dump_traceback_later()
    if seconds > 0:
        log.info("%s (its stack goes to this log if it lasts over %d s)", what, seconds)
        faulthandler.dump_traceback_later(seconds, repeat=True, file=sys.__stderr__)


def stop() -> None:
    faulthandler.cancel_dump_traceback_later()
