"""Output safety: what granpost writes never replaces an input or an existing result silently.

* :func:`check_output` refuses an output that is one of the inputs, or that exists (unless
  the caller asked to overwrite it), and checks that its folder can be written, before any
  work starts;
* :func:`publish` moves a finished temporary file into place with the permissions the
  user's umask gives a new file (``tempfile.mkstemp`` creates files readable by their
  owner alone);
* :class:`WriterLock` marks a run file as being written (``OUT.lock`` holds the writer's
  PID), so that a second writer fails at once instead of silently replacing the first
  one's run.  A lock whose process is gone is stale and taken over.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

__all__ = ["OutputError", "check_output", "publish", "WriterLock", "temporary", "remove_pending"]

#: temporaries and locks of this process, removed by :func:`remove_pending` when a signal ends it
_PENDING: set[Path] = set()


class OutputError(ValueError):
    """An output that would replace an input or an existing file, or that cannot be written."""


def _same(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_output(out: str | os.PathLike, inputs: Iterable = (), *, overwrite: bool = False,
                 option: str = "--out", hint: str = "") -> Path:
    """Check ``out`` before any work: not an input, not existing (unless ``overwrite``), writable.

    Parameters
    ----------
    out : path
        The file about to be written.
    inputs : iterable of path
        Files the work reads; ``out`` may be none of them.
    overwrite : bool
        Whether an existing ``out`` may be replaced.
    option : str
        The option or argument that named ``out`` (for the message).
    hint : str
        Added to the message when ``out`` exists (what else the user can do).

    Returns
    -------
    pathlib.Path
        ``out``, its folder created.

    Raises
    ------
    OutputError
    """
    out = Path(out)
    for inp in inputs:
        if inp is None:
            continue
        inp = Path(inp)
        if _same(out, inp) or out.resolve() == inp.resolve():
            raise OutputError(f"{option}: {out} is an input of this command; write the output elsewhere")
    if out.is_dir():
        raise OutputError(f"{option}: {out} is a folder; give a file name")
    if out.exists() and not overwrite:
        raise OutputError(f"{option}: {out} exists; pass --overwrite (overwrite=True) to replace it"
                          + (f", {hint}" if hint else ""))
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{option}: cannot create the folder {out.parent}: {exc.strerror}") from None
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option}: the folder {out.parent} is not writable")
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def temporary(final: str | os.PathLike, suffix: str = ".tmp") -> Path:
    """A new temporary file beside ``final`` (registered: :func:`remove_pending` deletes it)."""
    final = Path(final)
    fd, tmp = tempfile.mkstemp(prefix=final.name + ".", suffix=suffix, dir=final.parent)
    os.close(fd)
    _PENDING.add(Path(tmp))
    return Path(tmp)


def discard(tmp: str | os.PathLike) -> None:
    """Delete a temporary that will not be published."""
    Path(tmp).unlink(missing_ok=True)
    _PENDING.discard(Path(tmp))


def publish(tmp: str | os.PathLike, final: str | os.PathLike) -> Path:
    """Give ``tmp`` a new file's permissions (``0o666`` less the umask) and move it to ``final``."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, final)
    _PENDING.discard(Path(tmp))
    return Path(final)


def remove_pending() -> None:
    """Delete this process's temporaries and locks (a signal handler calls it before exiting)."""
    for path in list(_PENDING):
        try:
            path.unlink(missing_ok=True)
        except OSError:
            pass
    _PENDING.clear()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class WriterLock:
    """``OUT.lock`` while ``OUT`` is being written; a second writer gets an :class:`OutputError`.

    Parameters
    ----------
    path : path
        The file being written.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.lock = self.path.with_name(self.path.name + ".lock")
        self._held = False

    def acquire(self) -> WriterLock:
        """Take the lock (a stale one, whose process is gone, is taken over)."""
        self.lock.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    pid = int(self.lock.read_text().strip() or "0")
                except (OSError, ValueError):
                    pid = 0
                if pid and pid != os.getpid() and _alive(pid):
                    raise OutputError(f"{self.path} is being written by process {pid} (lock {self.lock}); "
                                      "wait for it, or write elsewhere") from None
                self.lock.unlink(missing_ok=True)  # stale: its writer is gone
                continue
            with os.fdopen(fd, "w") as fh:
                fh.write(f"{os.getpid()}\n")
            self._held = True
            _PENDING.add(self.lock)
            return self
        raise OutputError(f"{self.path}: cannot take the lock {self.lock}")

    def release(self) -> None:
        """Drop the lock."""
        if self._held:
            self.lock.unlink(missing_ok=True)
            _PENDING.discard(self.lock)
            self._held = False

    def __enter__(self) -> WriterLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
