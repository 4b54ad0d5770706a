"""Bit-identical runs: the process settings the numerics depend on.

proxsuite's vectorised kernels round differently depending on where its workspace buffers start
relative to a 64-byte boundary. Heap addresses vary from run to run (ASLR, earlier allocations,
even the string-hash seed through allocation order), so the same QP gave solutions differing by
~1e-11 between two processes. With glibc serving large allocations by mmap (page-aligned) the
runs are bit-identical; glibc reads the setting only at start-up, hence an exec (same pid).
"""

from __future__ import annotations

import os
import sys

ALIGNED_HEAP_ENV = {"MALLOC_MMAP_THRESHOLD_": "65536"}


def reexec_with_aligned_heap() -> None:
    """Restart this process once with ALIGNED_HEAP_ENV (Linux only; a no-op when already set)."""
    if sys.platform != "linux" or all(k in os.environ for k in ALIGNED_HEAP_ENV):
        return
    os.execve(sys.executable, list(sys.orig_argv), dict(os.environ, **ALIGNED_HEAP_ENV))
