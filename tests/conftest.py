import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import settings

# property tests: 150 fixed examples in `make test`; HYPOTHESIS_PROFILE=thorough for a random deep search
settings.register_profile("ci", max_examples=150, deadline=None, derandomize=True)  # reproducible in CI
settings.register_profile("thorough", max_examples=3000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

from granpost.scene import Scene

ROOT = Path(__file__).resolve().parents[1]


def compiled_and_interpreted(code):
    """Run ``code`` (which prints JSON) with numba and as plain Python
    (NUMBA_DISABLE_JIT=1); returns the two decoded outputs."""
    env = dict(os.environ)
    outs = []
    for flag in ("0", "1"):
        env["NUMBA_DISABLE_JIT"] = flag
        res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True, cwd=ROOT)
        outs.append(json.loads(res.stdout))
    return outs


def periodic_scene(d, n, phi, *, end=10.0, dt=1.0, seed=1, log=True, **extra):
    v = math.pi / 4 if d == 2 else math.pi / 6
    L = (n * v / phi) ** (1 / d)
    doc = dict(name=f"periodic-{d}d-{phi}", dimension=d, box=[L] * d, periodic=[True] * d,
               particles=dict(count=n, diameter=1.0), restitution=1.0,
               initial=dict(kind="lattice", temperature=1.0, seed=seed),
               time=dict(equilibrate=0.0, end=end, snapshot_every=dt), log_events=log)
    doc.update(extra)
    return Scene.from_dict(doc)


@pytest.fixture
def make_periodic():
    return periodic_scene


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """100 discs between thermal walls, 2 time units after 5 of equilibration: (path, summary)."""
    import granpost

    out = tmp_path_factory.mktemp("run") / "tw.h5md"
    summary = granpost.simulate("thermal-walls-300", out, progress=False,
                                updates={"time.equilibrate": 5.0, "time.end": 7.0,
                                         "particles.count": 100})
    return out, summary
