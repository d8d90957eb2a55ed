"""Wall and CPU seconds of a command and of every process under it, grandchildren included.

    python benchmarks/descendants_cpu.py pantry reproduce profile=paper out=DIR/runs ...

`/usr/bin/time` counts the CPU of children its command waits for; `pantry reproduce`'s
workers are children of a fork server that nobody waits for, so it misses them. This
makes itself a child subreaper (Linux `PR_SET_CHILD_SUBREAPER`): orphans are handed to
it, it waits for every one, and their CPU adds to its own children's, which it prints.
"""

from __future__ import annotations

import ctypes
import os
import resource
import subprocess
import sys
import time

PR_SET_CHILD_SUBREAPER = 36


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    if ctypes.CDLL(None).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
        print("prctl(PR_SET_CHILD_SUBREAPER) failed: only Linux has it", file=sys.stderr)
        return 2
    start = time.perf_counter()
    code = subprocess.call(sys.argv[1:])
    wall = time.perf_counter() - start
    while True:  # the orphans (a fork server, its workers) are ours now: wait for every one
        try:
            os.wait()
        except ChildProcessError:
            break
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(f"wall {wall:.2f} s, user {usage.ru_utime:.2f} s, sys {usage.ru_stime:.2f} s (every descendant)",
          file=sys.stderr)  # fmt: skip
    return code


if __name__ == "__main__":
    sys.exit(main())
