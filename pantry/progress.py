"""Progress that reads well in a terminal and in a log file.

On a terminal a tqdm bar redraws in place; anywhere else (a log file, a pipe, CI,
a SLURM job) redraws would pile up as `\\r`-joined junk on one line, so progress
becomes one plain line every `every` steps and one at the end. `progress=auto`
(the default) picks by whether stderr is a terminal; `true` and `false` force it.

Parallel sweep jobs share one output: `prefix_lines` puts a tag such as `[job 3]`
before every line a job writes, and their progress is plain lines then.
"""

from __future__ import annotations

import io
import sys
import time
from typing import TextIO

MODES = ("auto", "true", "false")
_PREFIX: list[str] = [""]  # set once per process by prefix_lines


def progress_mode(value: object) -> str:
    """`value` (a bool, or a string as Hydra passes it) as one of MODES; ValueError otherwise."""
    text = str(value).strip().lower()
    text = {"1": "true", "0": "false", "yes": "true", "no": "false", "none": "false"}.get(text, text)
    if text not in MODES:
        raise ValueError(f"progress must be one of true, false, auto, got {value!r}")
    return text


def bars_wanted(mode: str, stream: TextIO | None = None) -> bool:
    """True when progress should be a redrawn bar: forced on, or auto on a terminal."""
    mode = progress_mode(mode)
    if mode != "auto":
        return mode == "true"
    stream = stream or sys.stderr
    return not _PREFIX[0] and bool(getattr(stream, "isatty", lambda: False)())


class Progress:
    """A counter shown as a tqdm bar (terminal) or as plain lines (logs); `mode=false`: silent.

    `every`: steps between plain lines (0: about ten lines over `total`).
    """

    def __init__(
        self,
        total: int,
        desc: str,
        unit: str,
        mode: str = "auto",
        every: int = 0,
        stream: TextIO | None = None,
    ) -> None:
        self.total, self.desc, self.unit = total, desc, unit
        self.stream = stream or sys.stderr
        self.n = 0
        self.postfix: dict[str, str] = {}
        self.silent = progress_mode(mode) == "false"
        self.bar = None
        if not self.silent and bars_wanted(mode, self.stream):
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit=unit, leave=False, file=self.stream)
        self.every = every or max(1, total // 10)
        self._next_line = self.every
        self._start = time.perf_counter()
        self._closed = False

    def update(self, n: int = 1, **postfix: str) -> None:
        self.n += n
        self.postfix = {k: str(v) for k, v in postfix.items()} or self.postfix
        if self.bar is not None:
            if postfix:
                self.bar.set_postfix(self.postfix, refresh=False)
            self.bar.update(n)
        elif not self.silent and self.n >= self._next_line and self.n < self.total:
            self._line()
            while self._next_line <= self.n:
                self._next_line += self.every

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.bar is not None:
            self.bar.close()
        elif not self.silent:
            self._line()

    def _line(self) -> None:
        shown = "".join(f" {k}={v}" for k, v in self.postfix.items())
        seconds = time.perf_counter() - self._start
        print(f"{self.desc}: {self.n}/{self.total} {self.unit}{shown} ({seconds:.1f} s)", file=self.stream)
        self.stream.flush()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _PrefixedStream(io.TextIOBase):
    """A text stream that writes `prefix` at the start of every line to `inner`."""

    def __init__(self, inner: TextIO, prefix: str) -> None:
        self.inner, self.prefix = inner, prefix
        self._at_line_start = True

    def write(self, text: str) -> int:
        out = []
        for piece in text.splitlines(keepends=True):
            if self._at_line_start:
                out.append(self.prefix)
            out.append(piece)
            self._at_line_start = piece.endswith("\n")
        self.inner.write("".join(out))
        return len(text)

    def flush(self) -> None:
        self.inner.flush()

    def isatty(self) -> bool:
        return False  # prefixed lines are for logs: no bars


def prefix_lines(prefix: str) -> None:
    """From now on, every line this process writes to stdout and stderr starts with `prefix`.

    Called again (the next job of a sweep run in the same process), it changes the tag.
    """
    _PREFIX[0] = prefix
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if isinstance(stream, _PrefixedStream):
            stream.prefix = prefix
        else:
            setattr(sys, name, _PrefixedStream(stream, prefix))
