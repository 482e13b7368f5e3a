"""LAMMPS text dumps (``dump ... custom``) read directly: indexed once, frames read by offset.

A dump is scanned once for the byte offset, timestep, box and column header of every frame
(:func:`index_dump`); a frame is then one seek and one parse of its atom lines, so selecting
frames costs what the selected frames cost. :func:`granpost.coarse.source.from_lammps_dump`
turns a dump into a trajectory to coarse-grain (time from the timesteps, the dimension, the
boundary flags, radii and masses from the dump where it has them; docs/fields.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["DumpError", "DumpIndex", "index_dump", "is_lammps_dump"]

_MAGIC = b"ITEM: TIMESTEP"


class DumpError(ValueError):
    """A LAMMPS dump that cannot be read, with where and why."""


def is_lammps_dump(path) -> bool:
    """Whether ``path`` starts as a LAMMPS text dump does (``ITEM: TIMESTEP``, or ``ITEM: TIME``
    first when written with ``dump_modify time yes``)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(32)
    except OSError:
        return False
    return head.startswith(_MAGIC) or head.startswith(b"ITEM: TIME")


@dataclass
class DumpIndex:
    """Where each frame of a dump starts and what its header says.

    Attributes
    ----------
    path : pathlib.Path
    offsets : numpy.ndarray
        Byte offset of each frame's first atom line.
    timesteps : numpy.ndarray
        ``ITEM: TIMESTEP`` of each frame.
    times : numpy.ndarray or None
        ``ITEM: TIME`` of each frame (``dump_modify time yes``), else None.
    n : int
        Atoms per frame (the same in every frame).
    lo, hi : numpy.ndarray
        Box bounds of the first frame, shape (3,).
    flags : tuple of str
        Boundary flags per axis (``pp`` periodic; ``ff``, ``ss``, ``fs``, ``fm``, ... not).
    columns : tuple of str
        The ``ITEM: ATOMS`` columns.
    """

    path: Path
    offsets: np.ndarray
    timesteps: np.ndarray
    times: np.ndarray | None
    n: int
    lo: np.ndarray
    hi: np.ndarray
    flags: tuple[str, ...]
    columns: tuple[str, ...]

    def read(self, k: int) -> np.ndarray:
        """The atom lines of frame ``k`` as a ``(n, len(columns))`` float array, in file order."""
        with open(self.path, "rb") as fh:
            fh.seek(int(self.offsets[k]))
            lines = [fh.readline() for _ in range(self.n)]
        try:
            arr = np.array(b" ".join(lines).split(), dtype=np.float64)
        except ValueError:
            raise DumpError(f"{self.path}: frame {k} (timestep {int(self.timesteps[k])}) has a value that is "
                            "not a number in its atom lines") from None
        if arr.size != self.n * len(self.columns):
            raise DumpError(f"{self.path}: frame {k} (timestep {int(self.timesteps[k])}) has "
                            f"{arr.size} values for {self.n} atoms x {len(self.columns)} columns "
                            "(a truncated or irregular dump)")
        return arr.reshape(self.n, len(self.columns))


def index_dump(path) -> DumpIndex:
    """Scan a LAMMPS text dump once: every frame's offset, timestep (and time), the box and columns.

    Raises
    ------
    DumpError
        A header that is not a LAMMPS dump's, a frame with a different number of atoms,
        columns or box size than the first, or a truncated last frame.
    """
    path = Path(path)
    offsets, steps, times = [], [], []
    n = None
    lo = hi = None
    flags = columns = None
    size = path.stat().st_size
    with open(path, "rb") as fh:
        line = fh.readline()
        frame = 0
        while line:
            t = None
            if line.startswith(b"ITEM: TIME") and not line.startswith(_MAGIC):
                t = float(fh.readline())
                line = fh.readline()
            if not line.startswith(_MAGIC):
                raise DumpError(f"{path}: frame {frame}: expected 'ITEM: TIMESTEP', found {line[:40]!r} "
                                "(not a LAMMPS text dump, or a truncated one)")
            step = int(fh.readline())
            head = fh.readline()
            if not head.startswith(b"ITEM: NUMBER OF ATOMS"):
                raise DumpError(f"{path}: frame {frame}: expected 'ITEM: NUMBER OF ATOMS', found {head[:40]!r}")
            nk = int(fh.readline())
            head = fh.readline().decode()
            if not head.startswith("ITEM: BOX BOUNDS"):
                raise DumpError(f"{path}: frame {frame}: expected 'ITEM: BOX BOUNDS', found {head[:40]!r}")
            fl = tuple(head.split()[3:6]) if len(head.split()) >= 6 else ("pp", "pp", "pp")
            if "xy" in head.split():
                raise DumpError(f"{path}: frame {frame}: a triclinic box; granpost needs an orthogonal one")
            bounds = np.array([[float(x) for x in fh.readline().split()[:2]] for _ in range(3)])
            head = fh.readline().decode()
            if not head.startswith("ITEM: ATOMS"):
                raise DumpError(f"{path}: frame {frame}: expected 'ITEM: ATOMS', found {head[:40]!r}")
            cols = tuple(head.split()[2:])
            if n is None:
                n, lo, hi, flags, columns = nk, bounds[:, 0], bounds[:, 1], fl, cols
            else:
                if nk != n:
                    raise DumpError(f"{path}: frame {frame} (timestep {step}) has {nk} atoms, the first frame {n}; "
                                    "granpost needs a fixed set of grains")
                if cols != columns:
                    raise DumpError(f"{path}: frame {frame} (timestep {step}) has columns {' '.join(cols)}, the "
                                    f"first frame {' '.join(columns)}")
                L0, L1 = hi - lo, bounds[:, 1] - bounds[:, 0]
                if np.any(np.abs(L1 - L0) > 1e-9 * np.maximum(np.abs(L0), 1.0)):
                    raise DumpError(f"box: the dump's box changes size at frame {frame} (timestep {step}): "
                                    f"{L0.tolist()} -> {L1.tolist()}; granpost coarse-grains a fixed box")
            offsets.append(fh.tell())
            steps.append(step)
            times.append(t)
            for _ in range(nk):
                if not fh.readline():
                    raise DumpError(f"{path}: frame {frame} (timestep {step}) is truncated: the file ends "
                                    f"after {fh.tell()} of its bytes")
            frame += 1
            line = fh.readline()
            if fh.tell() > size:
                break
    if not offsets:
        raise DumpError(f"{path}: no frame (an empty file?)")
    has_time = all(t is not None for t in times)
    return DumpIndex(path=path, offsets=np.array(offsets, np.int64), timesteps=np.array(steps, np.int64),
                     times=np.array(times, float) if has_time else None, n=int(n), lo=lo, hi=hi, flags=flags,
                     columns=columns)
