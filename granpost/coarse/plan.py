"""The plan: what a coarse-graining computes, resolved once at the public entry.

:func:`resolve_plan` takes the user's ``quantities``, ``estimator`` and ``kernel`` and
what the :class:`~granpost.coarse.source.Source` can give (event log, gravity, walls)
and returns a frozen :class:`Plan`: every dependent quantity added (with the reason),
every variable left out recorded with its reason, and the decisions the modules act
on as named fields.  Nothing downstream parses ``quantities`` again.

A new quantity goes here first: its name in :data:`QUANTITIES`, what it needs in
:func:`resolve_plan`, and a field of :class:`Plan` for the modules to test
(docs/architecture.md).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass

from .errors import CoarseGrainError
from .source import Source

__all__ = ["QUANTITIES", "ESTIMATORS", "KERNELS", "Plan", "resolve_plan", "parse_quantities"]

#: what :func:`granpost.coarse_grain` can compute (docs/fields.md, docs/pressure.md)
QUANTITIES = ("fields", "balance", "temperature", "pressure", "heat_flux", "viscosity")
ESTIMATORS = ("exact", "euler", "both")
KERNELS = ("volume", "point", "both")

#: quantity -> (what it needs, why)
_NEEDS = (
    ("viscosity", "pressure", "the viscosities are computed from the pressure tensors"),
    ("pressure", "temperature", "the equation of state compares the pressure with n T2"),
    ("heat_flux", "temperature", "the heat flux about the time-mean flow needs the time-mean velocity"),
)


def parse_quantities(quantities: Iterable[str] | str) -> list[str]:
    """``quantities`` as a list, each checked against :data:`QUANTITIES`."""
    if isinstance(quantities, str):
        quantities = [q.strip() for q in quantities.split(",") if q.strip()]
    quantities = list(quantities)
    for q in quantities:
        if q not in QUANTITIES:
            hint = difflib.get_close_matches(str(q), QUANTITIES, 1)
            raise CoarseGrainError(f"quantities: unknown quantity {q!r}"
                                   + (f" (did you mean {hint[0]!r}?)" if hint else "")
                                   + f"; choose from {', '.join(QUANTITIES)}")
    if not quantities:
        raise CoarseGrainError("quantities: ask for at least one of " + ", ".join(QUANTITIES))
    return quantities


@dataclass(frozen=True)
class Plan:
    """What one coarse-graining computes (build it with :func:`resolve_plan`).

    Attributes
    ----------
    quantities : tuple of str
        The requested quantities followed by those added for them.
    added : tuple of (str, str)
        Each added quantity with the reason.
    skipped : tuple of str
        Each variable left out, ``"names: reason"`` (the dataset's ``skipped`` attribute).
    estimator, kernel : str
        As given (:data:`ESTIMATORS`, :data:`KERNELS`).
    fields, balance, temperature, pressure, heat_flux, viscosity : bool
        Which quantity groups are computed.
    volume_kernel, point_kernel : bool
        Which kernels' cell fields are computed (the balance and the stresses use the volume kernel).
    euler, exact : bool
        Which balance estimators run.
    potential_energy : bool
        Whether the volume-kernel potential energy is computed (gravity, with fields or the exact balance).
    collisional : bool
        Whether the collisional stresses (and heat flux) are computed from the event log.
    eta_box : bool
        Whether the whole-box Einstein–Helfand viscosity is computed (fully periodic, with the log).
    reads_events : bool
        Whether the event log is read.
    suffixes : tuple of str
        Variable suffixes of the kernels computed: ``""`` (volume), ``"_point"``.
    """

    quantities: tuple[str, ...]
    added: tuple[tuple[str, str], ...]
    skipped: tuple[str, ...]
    estimator: str
    kernel: str
    fields: bool
    balance: bool
    temperature: bool
    pressure: bool
    heat_flux: bool
    viscosity: bool
    volume_kernel: bool
    point_kernel: bool
    euler: bool
    exact: bool
    potential_energy: bool
    collisional: bool
    eta_box: bool
    reads_events: bool
    suffixes: tuple[str, ...]

    @property
    def needs_intervals(self) -> bool:
        """Whether the plan needs at least two snapshots."""
        return self.balance or self.pressure or self.heat_flux or self.viscosity


def resolve_plan(quantities: Iterable[str] | str, estimator: str, kernel: str, source: Source) -> Plan:
    """Resolve what to compute for ``source``.

    Parameters
    ----------
    quantities : iterable of str or str
        Any of :data:`QUANTITIES` (a list or a comma-separated string).
    estimator : str
        One of :data:`ESTIMATORS`.
    kernel : str
        One of :data:`KERNELS`.
    source : Source
        The trajectory (whether it has an event log, gravity, walls).

    Returns
    -------
    Plan

    Raises
    ------
    CoarseGrainError
        For an unknown quantity, estimator or kernel, or a quantity the source cannot give.
    """
    q = parse_quantities(quantities)
    if estimator not in ESTIMATORS:
        raise CoarseGrainError(f"estimator: must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
    if kernel not in KERNELS:
        raise CoarseGrainError(f"kernel: must be one of {', '.join(KERNELS)}, got {kernel!r}")
    added = []
    for have, need, why in _NEEDS:
        if have in q and need not in q:
            q.append(need)
            added.append((need, why))
    has = set(q)
    balance = "balance" in has
    has_log = source.has_event_log
    if balance and source.run is None:
        raise CoarseGrainError("quantities: 'balance' needs the event log of a granpost run; this trajectory "
                               "has none (fields and temperature work without it)")
    if balance and not has_log:
        raise CoarseGrainError("quantities: 'balance' needs the event log, but this run was made with "
                               "log_events: false")
    pressure, heat = "pressure" in has, "heat_flux" in has
    euler = balance and estimator in ("euler", "both")
    exact = balance and estimator in ("exact", "both")
    collisional = (pressure or heat) and has_log
    g = bool(source.gravity)
    skipped = []
    if (pressure or heat) and not has_log:
        skipped.append("collisional pressure and heat flux, wall pressure, eta_box, and the interval means "
                       "pressure_kinetic_mean, pressure_kinetic_flow, p_kinetic: the trajectory has no event log "
                       "(given: the kinetic parts per snapshot, and pressure_kinetic_flow_mean / p_kinetic_flow_mean, "
                       "about the time-mean flow, from the snapshots)")
    if "viscosity" in has and not has_log:
        skipped.append("eta_d1, eta_d2, eta_gk_*: the viscosities need the collisional stress, which needs the event "
                       "log (eta_theory only)")
    if balance:
        if not source.walls:
            skipped.append("momentum_wall, energy_wall: the box has no walls")
        if not g:
            skipped.append("momentum_gravity, energy_gravity: the scene has no gravity")
        if g and estimator == "euler":
            skipped.append("potential_energy_*: the potential-energy balance needs the exact estimator")
    if "fields" in has and not g:
        skipped.append("potential_energy: the scene has no gravity")
    return Plan(
        quantities=tuple(q), added=tuple(added), skipped=tuple(skipped), estimator=estimator, kernel=kernel,
        fields="fields" in has, balance=balance, temperature="temperature" in has, pressure=pressure,
        heat_flux=heat, viscosity="viscosity" in has,
        volume_kernel=kernel in ("volume", "both") or balance or pressure or heat,
        point_kernel=kernel in ("point", "both"), euler=euler, exact=exact,
        potential_energy=g and ("fields" in has or exact), collisional=collisional,
        eta_box="viscosity" in has and all(source.periodic) and collisional,
        reads_events=balance or collisional,
        suffixes=(("",) if kernel in ("volume", "both") else ()) + (("_point",) if kernel in ("point", "both") else ()),
    )
