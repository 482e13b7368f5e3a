"""How granpost asks the C allocator to keep freed memory for reuse (glibc only).

The coarse-graining works in blocks of snapshots: every block allocates and frees arrays of a
few megabytes (the snapshots read, the fields of each cell, the stacked variables).  glibc
gives each such array fresh pages from the kernel (``mmap`` above its threshold, and a heap
trimmed back once its free top exceeds twice that), and each 4 KiB page then costs a fault when
it is first written: on our virtual machines about 4 µs a page, 1 ms per megabyte, a quarter
to a third of the fields' time on the thesis system (docs/fields.md, "Stop 38").

:func:`keep_freed_memory` sets glibc's ``M_MMAP_THRESHOLD`` to 32 MiB (the ceiling its own
dynamic rule may reach) and ``M_TRIM_THRESHOLD`` to 256 MiB, so arrays below 32 MiB come from
the heap and a freed block's pages serve the next block; at most 256 MiB of freed memory stays
with the process (arrays of 32 MiB or more are still mapped and returned one by one, numpy's
huge pages from 4 MiB on).  The peak memory of a run does not change.

It also sets ``M_ARENA_MAX`` to 1: every thread then allocates from the main heap, which those
thresholds govern.  By default glibc gives each new thread its own arena, whose heaps of 64 MiB
it returns to the kernel as soon as one is wholly free, whatever the thresholds: the time-chunk
workers of a threaded coarse-graining (``threads=2``) each free a chunk's arrays at once, so
every chunk took fresh pages again.  Thermal-walls-300, 3001 snapshots, every quantity in memory
with 2 threads (2-core machine, 2026-12-25, five pairs of fresh processes alternated): 1.74-3.01 s
with one arena against 2.47-4.03 s, median ratio 0.74, and 220 000-261 000 page faults against
250 000-287 000; the 40 time chunks of its long run computed by two workers, nothing written:
4.87 s wall and 9.0 s of CPU (986 000 faults) against 2.76-3.25 s and 5.3-5.9 s (45 000-50 000),
one worker 4.8 s (docs/fields.md, "Stop 40").  The arena
limit applies to threads that start after it (a thread's arena is chosen when it first
allocates, and an exited thread's arena goes to the next new one): in a fresh process, as the
CLI and the workflow run a coarse-graining, that is every worker.

It is called when a coarse-graining starts, once per process; ``GRANPOST_KEEP_FREED_MEMORY=0``
leaves the allocator as it is.  Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os

#: glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_M_ARENA_MAX = -8
MMAP_THRESHOLD = 32 << 20
TRIM_THRESHOLD = 256 << 20
ARENA_MAX = 1


@functools.cache
def keep_freed_memory() -> bool:
    """Set the thresholds and the arena limit (once per process: the first call's answer is
    kept); whether all three are set."""
    if os.environ.get("GRANPOST_KEEP_FREED_MEMORY", "1").strip() in ("0", "no", "false"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl, macOS, Windows): nothing to set
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return all([bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)), bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)),
                bool(mallopt(_M_ARENA_MAX, ARENA_MAX))])
