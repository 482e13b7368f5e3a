"""granpost: coarse-grained continuum fields from event-driven simulations of granular matter."""

from __future__ import annotations

from ._version import __version__

from .scene import Scene, SceneError, embedded_scenes, load_scene  # noqa: E402
from .io import open_run  # noqa: E402
from .generate import simulate  # noqa: E402
from . import geometry  # noqa: E402
from .coarse import CoarseGrain, CoarseGrainError, coarse_grain, coarse_grain_to_netcdf, combine, error_measures  # noqa: E402
from . import transport  # noqa: E402
from .current import transverse_current_viscosity, viscosity_profile  # noqa: E402
from ._files import OutputError  # noqa: E402

__all__ = ["Scene", "SceneError", "embedded_scenes", "load_scene", "simulate", "open_run",
           "geometry", "transport", "transverse_current_viscosity", "viscosity_profile", "CoarseGrain", "coarse_grain", "coarse_grain_to_netcdf", "combine", "error_measures",
           "CoarseGrainError", "OutputError", "__version__"]
