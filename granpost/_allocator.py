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
huge pages from 4 MiB on).  The peak memory of a run does not change.  It is called when a
coarse-graining starts, once per process; ``GRANPOST_KEEP_FREED_MEMORY=0`` leaves the
allocator as it is.  Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os

#: glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 << 20
TRIM_THRESHOLD = 256 << 20


@functools.cache
def keep_freed_memory() -> bool:
    """Set the thresholds (once per process: the first call's answer is kept); whether they are set."""
    if os.environ.get("GRANPOST_KEEP_FREED_MEMORY", "1").strip() in ("0", "no", "false"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl, macOS, Windows): nothing to set
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
