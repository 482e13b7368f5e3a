"""granpost: coarse-grained continuum fields from event-driven simulations of granular matter."""

from __future__ import annotations

__version__ = "0.1.0"

from .scene import Scene, SceneError, embedded_scenes, load_scene  # noqa: E402

__all__ = ["Scene", "SceneError", "embedded_scenes", "load_scene", "simulate", "open_run",
           "__version__"]


def __getattr__(name):
    # keep `import granpost` light: numba kernels load on first use
    if name == "simulate":
        from .simulate import simulate
        return simulate
    if name == "open_run":
        from .io import open_run
        return open_run
    raise AttributeError(f"module 'granpost' has no attribute {name!r}")
