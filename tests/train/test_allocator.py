"""The training process keeps freed heap memory: no page faults on reused activations."""

from __future__ import annotations

import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# Six arrays of 320-340 kB (a ten-seed stack's activations) made and dropped 100 times;
# the minor page faults this takes before and after keep_freed_memory(), in a fresh process.
CHURN = """
import resource, numpy as np
from pantry.train.allocator import keep_freed_memory

def faults():
    start = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(100):
        held = [np.ones(80_000 + 1000 * k, dtype=np.float32) for k in range(6)]
        del held
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start

before = faults()
kept = keep_freed_memory()
faults()  # the first pass after the call still grows the heap once
print(before, kept, faults())
"""


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt's thresholds are glibc's")
def test_freed_activations_are_reused_without_page_faults() -> None:
    out = subprocess.run([sys.executable, "-c", CHURN], cwd=ROOT, capture_output=True, text=True, check=True)
    before, kept, after = out.stdout.split()
    assert kept == "True"
    # glibc's defaults give back the heap's top after each pass (tens of thousands of
    # faults for 100 passes of 2 MB); kept, the pages are touched once and stay mapped
    assert int(before) > 10_000
    assert int(after) < 100
