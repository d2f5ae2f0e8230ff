"""glibc allocator settings for the per-decision tensors (measured: ``tools/bench/learn_speed.py``).

A lookahead decision allocates and frees the same few ~0.3-1 MB tensors every time (81 candidates x 15
humans x 150 features). glibc serves blocks above its mmap threshold with fresh ``mmap`` pages, which
the kernel must fault in and zero on every decision, and it hands freed heap tops back to the kernel
above its trim threshold. Raising both keeps those blocks in the heap for reuse: MeSA's traced lookahead
at 15 humans went from 3.25 to 2.6 ms median on this machine (four alternating runs each). The cost is
that a process keeps up to ``trim_threshold`` bytes of freed memory instead of returning it.

:func:`tune` is idempotent, does nothing off glibc (macOS, musl), and is called by every entry point
that runs policies: the CLI, the nodes, the benchmarks.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1  # glibc <malloc.h>
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 64 * 1024 * 1024  # blocks below this come from the heap
TRIM_THRESHOLD_BYTES = 128 * 1024 * 1024  # free heap top kept before it is returned to the kernel

_done = False


def tune() -> bool:
    """Apply the settings once; True if glibc accepted them."""
    global _done
    if _done:
        return True
    if not sys.platform.startswith("linux"):
        return False
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    ok = (
        mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
        and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1
    )
    _done = ok
    return ok
