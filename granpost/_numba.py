"""The one place where granpost chooses its numba compilation flags.

Every kernel is compiled through :func:`jit`; no kernel passes flags of its own.

* ``FASTMATH`` is off: event-driven dynamics needs the exact IEEE order of
  operations, otherwise predicted collision times (and hence the order of
  events) change with the compiler's reassociation choices.
* ``CACHE`` is on so that tests and CLI calls reuse compiled kernels, in
  ``~/.cache/granpost/numba/<hash of the kernel sources>`` (or ``NUMBA_CACHE_DIR``).
* ``NOGIL`` lets the event loop run while another thread compresses and
  writes the event log.
* ``ERROR_MODEL = "numpy"``: a division by zero gives ``inf`` (a velocity
  component of zero means "never reaches that wall") instead of raising.

Set ``NUMBA_DISABLE_JIT=1`` to run every kernel as plain Python (coverage).

Threads on shared machines
--------------------------
The ``prange`` kernels run on numba's OpenMP threading layer.  By default OpenMP
threads spin-wait between parallel regions; on a machine whose cores are busy with
other work (a cluster node shared by several jobs) every kernel call then waits for a
descheduled spinning thread, about 20 ms a call.  granpost therefore sets
``OMP_WAIT_POLICY=PASSIVE`` (idle threads sleep) before numba loads OpenMP, unless the
user has set it; ``benchmarks/coarse_grain.py`` measures it with a second process
loading the machine.  :func:`set_threads` limits the threads a call uses (the
workflow's ``threads``, ``granpost coarse-grain --threads``).
"""

from __future__ import annotations

import contextlib
import os
import threading
import types

# read by the OpenMP runtime when numba first loads it: must precede the first parallel call
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("KMP_BLOCKTIME", "0")  # the same for Intel's OpenMP runtime



def _kernel_cache_dir() -> str:
    """Where compiled kernels are cached: a folder named by a hash of every kernel source.

    numba keys its on-disk cache by the modification time of the file that defines a kernel,
    not of the helpers it inlines from other files: editing ``predict.py`` alone would leave
    ``ed.run_events`` loading its stale build. A folder per source hash makes any edit (or a
    new version) compile afresh. ``NUMBA_CACHE_DIR`` set by the user wins.
    """
    import hashlib
    from pathlib import Path

    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted([here / "_numba.py", *(here / "_kernels").glob("*.py")]):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return str(base / "granpost" / "numba" / h.hexdigest()[:16])


if "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = _kernel_cache_dir()

import numba  # noqa: E402

if numba.config.CACHE_DIR != os.environ["NUMBA_CACHE_DIR"]:
    # numba was imported before granpost: point its cache here all the same
    numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]

FASTMATH = False
CACHE = True
NOGIL = True
ERROR_MODEL = "numpy"
BOUNDSCHECK = False
#: the geometry/coarse-graining kernels loop over independent particles in
#: ``prange`` blocks; the event loop is inherently serial and never uses it.
#: ``GRANPOST_NUMBA_PARALLEL=0`` compiles them serial (one job per core on a
#: cluster; numba's own NUMBA_NUM_THREADS limits the threads otherwise).
PARALLEL = os.environ.get("GRANPOST_NUMBA_PARALLEL", "1") != "0"


#: small helpers of the event loop are inlined at numba-IR level: a call would
#: pass every array argument by struct and reference-count it (atomic ops),
#: which costs more than the helper itself.
INLINE_HELPERS = "always"


def jit_inline(func):
    """Compile a small hot-loop helper, inlined into its callers."""
    return jit(func, inline=INLINE_HELPERS)


#: the event-loop kernels allocate nothing, so they are compiled without numba's
#: runtime (NRT). With it, every array handed to an inlined helper is
#: reference-counted on entry and exit (an atomic increment and decrement each);
#: in the event loop that was most of the cost of a prediction (190 ns of a
#: 200 ns prediction with no neighbours). ``_nrt`` is numba's flag for that.
NRT_FREE = {"_nrt": False}


def jit_kernel(func):
    """Compile an allocation-free hot kernel without reference counting."""
    return jit(func, **NRT_FREE)


#: below this many items (particles, segments) a parallel kernel runs on the calling thread
#: alone: waking sleeping worker threads costs more than the work. Measured on a 2-core
#: machine, grid_overlaps at phi = 0.5 with one-diameter cells, serial/parallel time (the serial
#: build then): 300 discs 0.67, 1000 discs 1.2, 3000 discs 1.7, 10^4 discs 1.9 (so about 1000
#: is the crossover)
PARALLEL_MIN_ITEMS = int(os.environ.get("GRANPOST_PARALLEL_MIN_ITEMS", "1000"))

#: per thread: whether this thread runs every parallel kernel on itself alone (the worker
#: threads of a coarse-graining split in time, one core each: :func:`serial_only`)
_LOCAL = threading.local()

#: the threading layers that let several threads run parallel kernels at the same time
#: (numba's workqueue layer does not: a second thread's launch aborts the process)
SHARED_LAYERS = ("omp", "tbb")
_ONE_THREAD_PARALLEL = None


def one_thread_parallel() -> bool:
    """Whether a parallel kernel that should run on its calling thread alone runs its parallel
    build limited to one thread (rather than its serial build).

    The parallel build is the faster one even on one thread: numba compiles the ``prange``
    body into a function of its own, which LLVM optimises better than the serial build's one
    large loop nest.  On one thread, 200 000 discs on 19 x 19 cells, ``fill_cells`` took
    14.5 ms parallel and 39 ms serial; 300 discs, ``count_cells`` 17.8 us against 23.1 us
    (docs/fields.md, "Stop 34").  It needs a threading layer that lets several threads
    launch kernels at once (:data:`SHARED_LAYERS`), compiled parallel builds
    (``GRANPOST_NUMBA_PARALLEL`` not ``0``) and the JIT on.
    """
    global _ONE_THREAD_PARALLEL
    if _ONE_THREAD_PARALLEL is None:
        ok = PARALLEL and not numba.config.DISABLE_JIT
        if ok:
            try:
                numba.get_num_threads()  # starts the threading layer, so that it can be named
                ok = numba.threading_layer() in SHARED_LAYERS
            except (ValueError, RuntimeError):
                ok = False
        _ONE_THREAD_PARALLEL = ok
    return _ONE_THREAD_PARALLEL


def serial_only() -> None:
    """Run every parallel kernel on the calling thread alone from now on: the parallel build
    limited to one thread in this thread (:func:`one_thread_parallel`), else the serial build."""
    _LOCAL.serial = True
    if one_thread_parallel():
        numba.set_num_threads(1)  # numba's thread count is the calling thread's own


class ParallelKernel:
    """A ``prange`` kernel compiled parallel (and serial where needed); a call picks by size.

    ``kernel(n, *args)`` runs the parallel build on the threads set (:func:`set_threads`) when
    ``n >= PARALLEL_MIN_ITEMS``, and on the calling thread alone otherwise, or in a thread of
    :func:`serial_only`: the parallel build limited to one thread where
    :func:`one_thread_parallel` allows, else the serial build (also with
    ``GRANPOST_NUMBA_PARALLEL=0``).  numba's on-disk cache is keyed by the function's qualified
    name and signature, not by its flags, so the serial build is compiled from a copy of the
    function under a name of its own: otherwise a cached parallel build would be loaded in its
    place.  A build is compiled at its first call.
    """

    def __init__(self, func):
        copy = types.FunctionType(func.__code__, func.__globals__, func.__name__, func.__defaults__,
                                  func.__closure__)
        copy.__qualname__ = func.__qualname__ + "__serial"
        copy.__module__ = func.__module__
        self.serial = jit(copy, parallel=False)
        self.parallel = jit(func, parallel=True) if PARALLEL else self.serial
        self.__doc__ = func.__doc__
        self.__name__ = func.__name__

    def __call__(self, n_items: int, *args):
        alone = getattr(_LOCAL, "serial", False)
        if n_items >= PARALLEL_MIN_ITEMS and not alone:
            return self.parallel(*args)
        if not one_thread_parallel():
            return self.serial(*args)
        if numba.get_num_threads() == 1:  # a thread of serial_only, or threads=1
            return self.parallel(*args)
        with threads(1):
            return self.parallel(*args)


def jit_parallel(func) -> ParallelKernel:
    """Compile a kernel whose outer loop is a ``numba.prange`` over blocks (see :class:`ParallelKernel`)."""
    return ParallelKernel(func)


def set_threads(n: int | None) -> int:
    """Use at most ``n`` threads in the parallel kernels (None: all numba allows).

    Parameters
    ----------
    n : int or None
        Threads wanted; capped at ``NUMBA_NUM_THREADS`` (the cores, unless set).

    Returns
    -------
    int
        The threads the kernels will use.
    """
    top = numba.config.NUMBA_NUM_THREADS
    k = top if n is None else max(1, min(int(n), top))
    numba.set_num_threads(k)
    return k


def jit(func=None, **overrides):
    """Compile ``func`` with the project's numba settings.

    ``overrides`` is for the documented variants above (``inline``,
    ``parallel``, ``_nrt``) only.
    """
    options = dict(
        cache=CACHE,
        fastmath=FASTMATH,
        nogil=NOGIL,
        error_model=ERROR_MODEL,
        boundscheck=BOUNDSCHECK,
    )
    options.update(overrides)
    if func is None:
        return lambda f: numba.njit(**options)(f)
    return numba.njit(**options)(func)


@contextlib.contextmanager
def threads(n: int | None):
    """Run the enclosed kernels on at most ``n`` threads (None: leave the setting alone)."""
    if n is None or getattr(_LOCAL, "serial", False):
        yield
        return
    before = numba.get_num_threads()
    set_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(before)
