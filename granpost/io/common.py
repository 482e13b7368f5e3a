"""What the run file's writer and reader share: names, chunking, attributes, opening."""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

from .._files import publish
from ..scene import FACES


EVENT_FIELDS = ("time", "i", "j", "position_i", "position_j", "velocity_i_before",
                "velocity_i_after", "velocity_j_before", "velocity_j_after")
_VECTOR_FIELDS = EVENT_FIELDS[3:]
_EVENT_CHUNK = 1 << 14  # events per log buffer and per chunk of the vectors (see below)
_COMPRESSION = dict(compression="lzf", shuffle=True)
#: the event log is written without compression work in the writer thread, which on a
#: machine whose every core is busy takes its time from the engine: positions and
#: velocities unfiltered (lzf + shuffle shrank them by only 3-7 % at about 130 MB/s,
#: slower than the engine logs them), ``time`` unfiltered (lzf shrank it 1.45x and was
#: half the writer's CPU time with i and j), ``i`` and ``j`` through HDF5's lossless
#: integer scale-offset filter (each chunk stored with the bits its range needs: 1.1 bytes
#: per index for 300 grains, against 1.4-1.7 with lzf, at the cost of an unfiltered write).
#: The writer's CPU time per 3·10^6 events fell from 0.65-0.74 s to 0.45-0.50 s on an idle
#: machine and from 0.60-0.67 s to 0.34-0.35 s on a loaded one (docs/generator.md, "How it is
#: fast"). Files written with lzf read as before.
_INDEX_FILTER = dict(scaleoffset=0)
_EVENT_COMPRESSION = {name: (_INDEX_FILTER if name in ("i", "j") else {}) for name in EVENT_FIELDS}
#: time, i and j keep the small chunks of when they were compressed: a checkpoint writes
#: the events logged since the last one, and HDF5 rewrites (decodes, encodes) the partial
#: chunk a filtered field ends in. Unfiltered chunks are written in place. A log buffer of
#: 2^14 events (2-3 MB) stays in cache while the writer takes it and the engine
#: reuses it: the log cost 4-7 % with it and 12-26 % with 2^16 (2D, phi = 0.6).
_EVENT_CHUNKS = {name: (_EVENT_CHUNK if name in _VECTOR_FIELDS else 1 << 13)
                 for name in EVENT_FIELDS}
UNITS_NOTE = ("reduced units: length = particle diameter, mass = particle mass, energy = "
              "k_B T_ref; 'Angstrom'/'ps' unit labels are placeholders so that MDAnalysis "
              "reads the numbers unchanged")

_EVENT_ATTRS = {
    "time": ("time of the event", "1"),
    "i": ("index of the first particle", "1"),
    "j": ("index of the second particle; a wall -(face+1), faces "
          + ", ".join(f"{f}={-(n + 1)}" for n, f in enumerate(FACES)), "1"),
    "position_i": ("position of particle i at contact (wrapped into the box)", "diameter"),
    "position_j": ("position of particle j at contact (wrapped; NaN for walls)", "diameter"),
    "velocity_i_before": ("velocity of particle i before the event", "diameter/time"),
    "velocity_i_after": ("velocity of particle i after the event", "diameter/time"),
    "velocity_j_before": ("velocity of particle j before the event (NaN for walls)",
                          "diameter/time"),
    "velocity_j_after": ("velocity of particle j after the event (NaN for walls)",
                         "diameter/time"),
}


class RunFileError(ValueError):
    """A run file that is missing, malformed, or does not match its checkpoint."""


_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _stored_eof(path: Path) -> tuple[int, int] | None:
    """``(base address, end-of-file address)`` of an HDF5 file's version 2/3 superblock, or None.

    The superblock sits at offset 0 or at a power of two from 512 (after a user block):
    signature (8 bytes), version, size of offsets, size of lengths, flags, then the base,
    superblock-extension and end-of-file addresses.
    """
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        offset = 0
        while offset + 16 <= size:
            fh.seek(offset)
            head = fh.read(12)
            if head[:8] == _SIGNATURE:
                version, n = head[8], head[9]
                if version < 2 or n not in (4, 8):
                    return None
                fields = fh.read(3 * n)
                if len(fields) < 3 * n:
                    return None
                base = int.from_bytes(fields[:n], "little")
                eof = int.from_bytes(fields[2 * n: 3 * n], "little")
                return base, eof
            offset = 512 if offset == 0 else offset * 2
    return None


def h5open(path, **options) -> h5py.File:
    """Open a run file for reading, also one whose writer was killed (SWMR read); ``options``
    go to :class:`h5py.File` (``rdcc_nbytes=0``: no chunk cache, for one read of whole chunks).

    Never hangs on a damaged file: a file shorter than its superblock records (truncated,
    or copied only in part) is refused at once, and the SWMR fallback is used only for the
    one error it exists for, a file its killed writer left marked as open for writing.

    Raises
    ------
    RunFileError
        Naming what is wrong with the file.
    """
    path = Path(path)
    try:
        stored = _stored_eof(path)
    except OSError as exc:
        raise RunFileError(f"{path}: cannot be read ({exc.strerror})") from None
    size = path.stat().st_size
    if stored is not None and stored[0] + stored[1] > size:
        raise RunFileError(f"{path} is truncated: it has {size} bytes, but its HDF5 superblock records "
                           f"{stored[0] + stored[1]} (a copy or a transfer that did not finish?); it cannot be read")
    try:
        return h5py.File(path, "r", **options)
    except OSError as exc:
        msg = str(exc)
        if "already open for write" not in msg:
            raise RunFileError(f"{path} cannot be opened as an HDF5 run file: {msg}") from None
    # a killed writer's file: the SWMR reader skips the consistency flags it left set
    return h5py.File(path, "r", swmr=True, **options)


def atomic_save_npz(path: str | Path, **arrays) -> None:
    """Write an ``.npz`` via a temporary file and rename (never a half-written file)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    publish(tmp, path)
