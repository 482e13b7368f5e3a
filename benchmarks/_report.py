"""What every benchmark writes next to its printed table: a JSON file with the machine."""

from __future__ import annotations

import json
import platform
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
