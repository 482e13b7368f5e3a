"""Coarse-grained continuum fields of a granular trajectory (docs/fields.md, docs/pressure.md).

The layers, from the trajectory to the Dataset (docs/architecture.md):

* :mod:`~granpost.coarse.source` — what a trajectory gives (run files, MDAnalysis);
* :mod:`~granpost.coarse.plan` — what to compute, resolved once;
* :mod:`~granpost.coarse.eventlog` — the event log, read and checked against the snapshots;
* :mod:`~granpost.coarse.fields` — cell fields at one snapshot;
* :mod:`~granpost.coarse.balance`, :mod:`~granpost.coarse.stress`,
  :mod:`~granpost.coarse.temperature` — per-interval and time-mean quantities;
* :mod:`~granpost.coarse.registry` — every variable's dims, units, equation and aggregation;
* :mod:`~granpost.coarse.dataset`, :mod:`~granpost.coarse.derived`,
  :mod:`~granpost.coarse.netcdf` — Datasets, derived quantities, files;
* :mod:`~granpost.coarse.analysis` — :class:`CoarseGrain`, the frame loop.
"""

from __future__ import annotations

from .analysis import CoarseGrain, coarse_grain, coarse_grain_to_netcdf, make_grid
from .dataset import combine
from .derived import derived, error_measures
from .errors import CoarseGrainError, EventLogError
from .netcdf import to_netcdf
from .plan import ESTIMATORS, KERNELS, QUANTITIES, Plan, resolve_plan
from .source import Source, open_source

__all__ = ["CoarseGrain", "CoarseGrainError", "EventLogError", "Plan", "Source", "QUANTITIES", "ESTIMATORS",
           "KERNELS", "coarse_grain", "coarse_grain_to_netcdf", "combine", "derived", "error_measures",
           "make_grid", "open_source", "resolve_plan", "to_netcdf"]
