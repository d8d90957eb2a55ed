"""Worker processes that are safe beside Arrow's and torch's thread pools.

A process forked while Arrow's (or torch's) worker threads exist gets the pools'
locks and queues but not their threads: its first threaded read waits forever (the
`AsyncScanner::ToTable` -> `FutureImpl::Wait` hang, with no Arrow threads in the
child). So every pool of pantry's workers starts them from a fork server, which has
imported what the workers need and run nothing else, or spawns them where there is
none; and a bare `os.fork` happens only while this process has one thread in all.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections.abc import Iterable
from multiprocessing.context import BaseContext


def worker_context(preload: Iterable[str] = ()) -> BaseContext:
    """The start method for pantry's worker pools: forkserver (with `preload` imported
    once in the server), else spawn; never a fork of this process."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        if preload:
            context.set_forkserver_preload(list(preload))
        return context
    return multiprocessing.get_context("spawn")


def only_thread() -> bool:
    """True when this process has no thread but the calling one, native threads included
    (Arrow's and torch's pools are not Python threads: `threading` does not see them)."""
    try:
        return len(os.listdir("/proc/self/task")) == 1
    except OSError:  # no /proc: Python's own count, the best there is
        return threading.active_count() == 1
