"""What every benchmark writes next to its printed table: a JSON file with the machine."""

from __future__ import annotations

import contextlib
import json
import platform
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np


def write_json(path: str | Path, **sections) -> Path:
    """Write ``sections`` and the machine's description (``meta``) to ``path``."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = dict(machine=platform.node(), processor=platform.processor() or platform.machine(),
                python=platform.python_version(), numba=numba.__version__,
                numpy=np.__version__, threads=numba.get_num_threads())
    out.write_text(json.dumps(dict(meta={**meta, **sections.pop("meta", {})}, **sections),
                              indent=1))
    print(f"\nwrote {out}")
    return out


@contextlib.contextmanager
def spinning(count: int = 1):
    """Load the machine with ``count`` processes that spin on a core each (0: none), for the
    "loaded" rows; they are killed on exit."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()
