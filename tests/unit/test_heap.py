"""training.heap: glibc keeps a request's freed blocks in the heap (no fresh pages per request)."""

from __future__ import annotations

import platform
import resource
import sys

import numpy as np
import pytest

from training.heap import retain_freed_memory


def test_retain_freed_memory_is_idempotent():
    first = retain_freed_memory()
    assert retain_freed_memory() is first
    if sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc":
        assert first


@pytest.mark.skipif(not (sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"),
                    reason="glibc only")
def test_freed_blocks_are_reused_without_page_faults():
    assert retain_freed_memory()

    def churn() -> None:
        for _ in range(20):
            a = np.ones(1 << 20)  # 8 MB: above glibc's default mmap threshold
            del a

    churn()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    churn()
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    assert faults < 20 * 2048 // 4  # without the thresholds: about 2,048 faults (4 KiB pages) per block
