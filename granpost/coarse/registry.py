"""The variable registry: every variable the coarse-graining writes, in one table.

Each :class:`Variable` says its dimensions, units, long name, the equation it
implements (thesis numbers; the formulas are in docs/fields.md and docs/pressure.md),
the plan item (quantity) that produces it and how time chunks join
(:attr:`Variable.aggregate`).  The netCDF attributes, :func:`granpost.combine` and
the variable table of docs/fields.md all read it.

Units are reduced (diameter ``D = 1``, grain mass ``m = 1``, ``k_B T_ref = 1``) and
written UDUNITS-style from three base units, ``grain_mass``, ``diameter`` and
``time`` (``"grain_mass diameter time-1"``); a density's length exponent depends on
the dimension and is resolved by :func:`units`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Variable", "VARIABLES", "units", "unit_string", "attrs", "lookup", "markdown_table"]

#: how a variable joins across time chunks (``combine``, a parallel backend)
AGGREGATIONS = ("time", "interval", "recompute", "weighted_mean", "static")


def unit_string(mass: int, length: int, time: int) -> str:
    """``grain_mass^a diameter^b time^c`` written UDUNITS-style (``"1"`` when dimensionless)."""
    parts = []
    for name, e in (("grain_mass", mass), ("diameter", length), ("time", time)):
        if e == 1:
            parts.append(name)
        elif e:
            parts.append(f"{name}{e}")
    return " ".join(parts) or "1"


@dataclass(frozen=True)
class Variable:
    """One coarse-grained variable.

    Attributes
    ----------
    long_name : str
        CF ``long_name``.
    dims : str
        ``"time"`` (per snapshot and cell), ``"interval"`` (per interval and cell),
        ``"cells"`` (per cell, a time mean), ``"system"`` (one value per snapshot),
        ``"wall"`` (per interval and cell along a wall), ``"box"`` (per interval, the whole
        box) or ``"scalar"``.
    rank : int
        0 scalar, 1 vector (``component``), 2 tensor (``component``, ``component2``).
    dimension : tuple of int
        Exponents ``(mass, length, length per spatial dimension, time)``: the length
        exponent is ``length + d * per_dimension``.
    equation : str
        The equation it implements (thesis numbers; docs/fields.md, docs/pressure.md).
    quantity : str
        The plan item that produces it.
    aggregate : str
        How time chunks join: concatenated along ``time`` or ``interval``, recomputed
        from summed accumulators (``recompute``), averaged weighted by snapshots, or
        recomputed from the joined dataset by :func:`granpost.coarse.derived` (``static``).
    """

    long_name: str
    dims: str
    rank: int
    dimension: tuple[int, int, int, int]
    equation: str
    quantity: str
    aggregate: str


def units(var: Variable, d: int) -> str:
    """The units of ``var`` in ``d`` dimensions."""
    m, l0, ld, t = var.dimension
    return unit_string(m, l0 + ld * d, t)


MASS = (1, 0, 0, 0)
MOM = (1, 1, 0, -1)
EN = (1, 2, 0, -2)
VEL = (0, 1, 0, -1)
ONE = (0, 0, 0, 0)
LEN = (0, 1, 0, 0)
PRESSURE = (1, 2, -1, -2)  # force per length (2D) / area (3D); also an energy density
HEAT = (1, 3, -1, -3)  # energy per time and length (2D) / area (3D)
VISC = (1, 2, -1, -1)


def _v(long_name, dims, rank, dim, eq, q, agg=None):
    agg = agg or {"time": "time", "system": "time", "interval": "interval", "wall": "interval", "box": "interval",
                  "cells": "recompute", "scalar": "static"}[dims]
    return Variable(long_name, dims, rank, dim, eq, q, agg)


VARIABLES: dict[str, Variable] = {
    # ------------------------------------------------------------ fields (per snapshot)
    "mass": _v("mass in the cell", "time", 0, MASS, "2.4, 2.11 (M_c)", "fields"),
    "momentum": _v("momentum in the cell", "time", 1, MOM, "2.4, 2.11 (P_c)", "fields"),
    "kinetic_energy": _v("kinetic energy in the cell", "time", 0, EN, "2.4, 2.11 (K_c)", "fields"),
    "potential_energy": _v("gravitational potential energy in the cell", "time", 0, EN, "6.24, with K_z (U_c)",
                           "fields"),
    "number": _v("number of grains in the cell (sum of I/V)", "time", 0, ONE, "2.35 (N_c)", "fields"),
    "velocity": _v("cell mean velocity (number weighted, eq. 2.35; 0 in an empty cell)", "time", 1, VEL, "2.35, 6.30",
                   "fields"),
    "center_of_mass": _v("centre of mass of the system (volume kernel, eq. 4.6)", "system", 1, LEN, "4.6", "fields"),
    "center_of_mass_point": _v("centre of mass of the system (point kernel, eq. 4.5)", "system", 1, LEN, "4.5",
                               "fields"),
    "pressure_kinetic": _v("kinetic pressure tensor (3.16/6.40): Σ δ C C I / A_c", "time", 2, PRESSURE,
                           "3.16, 6.40", "pressure"),
    "heat_flux_kinetic": _v("kinetic heat flux density (3.15): Σ δ (C²/2) C I / A_c", "time", 1, HEAT, "3.15",
                            "heat_flux"),
    "momentum_flux_kinetic_snapshot": _v("kinetic momentum flux density Σ δ v v I / A_c (lab frame) at the snapshot",
                                         "time", 2, PRESSURE, "docs/pressure.md", "pressure"),
    # ------------------------------------------------------------ balance (per interval)
    "mass_change": _v("change of the cell mass over the interval", "interval", 0, MASS, "2.12", "balance"),
    "mass_flux": _v("mass advected into the cell over the interval", "interval", 0, MASS, "2.12, 4.11", "balance"),
    "mass_residual": _v("mass change minus the sum of the terms", "interval", 0, MASS, "2.12", "balance"),
    "momentum_change": _v("change of the cell momentum over the interval", "interval", 1, MOM, "2.17", "balance"),
    "momentum_collision": _v("momentum given by pair collisions in the cell", "interval", 1, MOM, "2.17, 4.15",
                             "balance"),
    "momentum_flux": _v("momentum advected into the cell", "interval", 1, MOM, "2.17, 4.14", "balance"),
    "momentum_wall": _v("momentum given by wall events in the cell", "interval", 1, MOM, "3.1, 6.16", "balance"),
    "momentum_gravity": _v("impulse of gravity on the cell's content", "interval", 1, MOM, "6.15", "balance"),
    "momentum_residual": _v("momentum change minus the sum of the terms", "interval", 1, MOM, "2.17",
                            "balance"),
    "energy_change": _v("change of the cell kinetic energy over the interval", "interval", 0, EN, "2.25",
                        "balance"),
    "energy_collision": _v("kinetic energy change by pair collisions in the cell", "interval", 0, EN, "2.19, 2.25",
                           "balance"),
    "energy_flux": _v("kinetic energy advected into the cell", "interval", 0, EN, "2.25, 4.17", "balance"),
    "energy_wall": _v("kinetic energy given by wall events in the cell", "interval", 0, EN, "3.1, 6.16", "balance"),
    "energy_gravity": _v("work of gravity on the cell's content", "interval", 0, EN, "6.26", "balance"),
    "energy_residual": _v("kinetic energy change minus the sum of the terms", "interval", 0, EN, "2.25",
                          "balance"),
    "potential_energy_change": _v("change of the cell potential energy over the interval", "interval", 0, EN,
                                  "6.21", "balance"),
    "potential_energy_flux": _v("potential energy advected into the cell", "interval", 0, EN, "6.26", "balance"),
    "potential_energy_gravity": _v("kinetic energy turned into potential energy in the cell", "interval", 0, EN,
                                   "6.21", "balance"),
    "potential_energy_residual": _v("potential energy change minus the sum of the terms", "interval", 0, EN,
                                    "6.21", "balance"),
    # ------------------------------------------------------------ stresses (per interval)
    "pressure_collisional_thesis": _v("collisional pressure tensor, thesis definition (3.10/6.39, first moment K)",
                                      "interval", 2, PRESSURE, "3.10, 6.39", "pressure"),
    "pressure_collisional_ik": _v("collisional pressure tensor, line-of-centres (Irving-Kirkwood) segments",
                                  "interval", 2, PRESSURE, "docs/pressure.md (line of centres)", "pressure"),
    "pressure_collisional_ik_volume": _v("collisional pressure tensor, line-of-centres with the Heaviside kernel",
                                         "interval", 2, PRESSURE, "docs/pressure.md (line of centres, volume)",
                                         "pressure"),
    "pressure_kinetic_mean": _v("kinetic pressure tensor (3.16, about the instantaneous cell mean), mean of the "
                                "interval's two snapshots", "interval", 2, PRESSURE, "3.16", "pressure"),
    "momentum_flux_kinetic": _v("kinetic momentum flux density Σ δ v v I / A_c (lab frame), mean of the interval's "
                                "two snapshots", "interval", 2, PRESSURE, "3.16 (lab frame)", "pressure"),
    "energy_flux_kinetic": _v("kinetic energy flux density Σ δ (v²/2) v I / A_c (lab frame), mean of the "
                              "interval's two snapshots", "interval", 1, HEAT, "3.15 (lab frame)", "heat_flux"),
    "kinetic_energy_density_mean": _v("kinetic energy density of the cell, mean of the interval's two snapshots",
                                      "interval", 0, PRESSURE, "K_c / A_c", "heat_flux"),
    "mass_density_mean": _v("mass density of the cell, mean of the interval's two snapshots", "interval", 0,
                            (1, 0, -1, 0), "M_c / A_c", "pressure"),
    "momentum_density_mean": _v("momentum density of the cell, mean of the interval's two snapshots", "interval", 1,
                                (1, 1, -1, -1), "P_c / A_c", "pressure"),
    "heat_flux_collisional": _v("collisional heat flux density, line-of-centres segments", "interval", 1, HEAT,
                                "docs/pressure.md (collisional heat flux)", "heat_flux"),
    "heat_flux_kinetic_mean": _v("kinetic heat flux density, mean of the interval's two snapshots", "interval", 1,
                                 HEAT, "3.15", "heat_flux"),
    "momentum_collision_elastic": _v("momentum given by pair collisions had they been elastic (B.5, B.12)",
                                     "interval", 1, MOM, "B.5, B.12", "pressure"),
    "momentum_collision_inelastic": _v("inelastic part of the collision momentum (B.6, B.13)", "interval", 1, MOM,
                                       "B.6, B.13", "pressure"),
    "energy_collision_elastic": _v("kinetic energy exchanged by pair collisions had they been elastic (B.9, B.14)",
                                   "interval", 0, EN, "B.9, B.14", "pressure"),
    "energy_collision_inelastic": _v("local energy sink: inelastic part of the collision energy (B.10, B.15)",
                                     "interval", 0, EN, "B.10, B.15", "pressure"),
    "pressure_wall": _v("pressure on the {face} wall: normal momentum delivered per unit time and length/area, over "
                        "each cell along the wall (8.9)", "wall", 0, PRESSURE, "8.9", "pressure"),
    "box_collisions": _v("pair collisions in the interval", "box", 0, ONE, "", "viscosity"),
    "box_stress_integral": _v("time integral over the interval of the box's total stress times its volume (flights "
                              "exact, collisions Δp_i r_ij)", "box", 2, (1, 2, 0, -1), "docs/pressure.md "
                              "(Einstein-Helfand)", "viscosity"),
    # ------------------------------------------------------------ temperatures (time means)
    "T1": _v("granular temperature T1: fluctuations about the instantaneous cell mean", "cells", 0, EN, "2.29-2.39",
             "temperature"),
    "T2": _v("granular temperature T2: <v²> minus the squared time-mean velocity", "cells", 0, EN, "2.29-2.39",
             "temperature"),
    "T1_xy": _v("in-plane T1", "cells", 0, EN, "6.27-6.33", "temperature"),
    "T1_z": _v("vertical T1", "cells", 0, EN, "6.27-6.33", "temperature"),
    "T2_xy": _v("in-plane T2", "cells", 0, EN, "6.27-6.33", "temperature"),
    "T2_z": _v("vertical T2", "cells", 0, EN, "6.27-6.33", "temperature"),
    "number_time_mean": _v("time mean of the number of grains in the cell", "cells", 0, ONE, "2.35 (N_c)", "temperature",
                           "weighted_mean"),
    "temperature_samples": _v("snapshots with the cell non-empty", "cells", 0, ONE, "", "temperature", "recompute"),
    "velocity_time_mean": _v("time mean of the cell velocity", "cells", 1, VEL, "2.35, 6.30", "temperature"),
    "kinetic_temperature_sum": _v("sum over snapshots of 2K_a/N (merging)", "cells", 1, EN, "2.29-2.39", "temperature"),
    "t1_sum": _v("sum over snapshots of the T1 numerator (merging)", "cells", 1, EN, "2.29-2.39", "temperature"),
    # ------------------------------------------------------------ derived (docs/pressure.md)
    "p_kinetic": _v("scalar kinetic pressure Tr(P_kin)/d", "interval", 0, PRESSURE, "3.16", "pressure", "static"),
    "eos_reference": _v("{eos} at the cell's mean packing fraction", "cells", 0, ONE, "4.19-4.20", "pressure", "static"),
    "pressure_kinetic_flow": _v("kinetic pressure tensor about the cell's time-mean velocity", "interval", 2,
                                PRESSURE, "docs/pressure.md", "pressure", "static"),
    "pressure_kinetic_flow_mean": _v("time mean of the kinetic pressure tensor about the cell's time-mean velocity, "
                                     "from the snapshots (trapezoid weights; no event log needed)", "cells", 2,
                                     PRESSURE, "docs/pressure.md", "pressure", "static"),
    "p_kinetic_flow_mean": _v("scalar of pressure_kinetic_flow_mean, Tr/d", "cells", 0, PRESSURE, "docs/pressure.md",
                              "pressure", "static"),
    "pressure_total": _v("kinetic (about the time-mean flow) + collisional ({name}) pressure tensor", "interval", 2,
                         PRESSURE, "3.5-3.18", "pressure", "static"),
    "p": _v("scalar pressure Tr(P)/d, collisional part {name}", "interval", 0, PRESSURE, "3.5-3.18", "pressure",
            "static"),
    "eos": _v("p/(n T2) = 1 + p_col/(n T2) per cell, collisional part {name} (fig. 4.27)", "cells", 0, ONE, "4.19-4.20",
              "pressure", "static"),
    "heat_flux_kinetic_flow": _v("kinetic heat flux density about the cell's time-mean velocity", "interval", 1, HEAT,
                                 "docs/pressure.md", "heat_flux", "static"),
    "heat_flux_total": _v("kinetic (about the time-mean flow) + collisional heat flux density", "interval", 1, HEAT,
                          "docs/pressure.md", "heat_flux", "static"),
    "eta_d1": _v("shear viscosity eta_D1 (3.23), {name} stress", "cells", 0, VISC, "3.23", "viscosity", "static"),
    "eta_d2": _v("shear viscosity eta_D2 (3.24), {name} stress", "cells", 0, VISC, "3.24", "viscosity", "static"),
    "eta_gk_unbiased": _v("shear viscosity per cell, Green-Kubo, thesis's 'unbiased' correlation (3.27), {name} "
                          "stress, kappa = 0.5", "cells", 0, VISC, "3.25, 3.27", "viscosity", "static"),
    # the normalised correlation is dimensionless: eta = A_c / T Σ C Δt
    "eta_gk_biased": _v("shear viscosity per cell, Green-Kubo, thesis's 'biased' normalised correlation (3.28), "
                        "{name} stress, kappa = 0.5", "cells", 0, (-1, -2, 1, 3), "3.25, 3.28", "viscosity",
                        "static"),
    "eta_gk_covariance": _v("shear viscosity per cell, Green-Kubo, mean-subtracted covariance (FFT), half weight at "
                            "lag 0, {name} stress, kappa = 0.5", "cells", 0, VISC, "3.25", "viscosity", "static"),
    "eta_gk_component": _v("shear viscosity per cell, Green-Kubo ({estimator}), from the {pair} component of the "
                           "{name} stress alone, kappa = 0.5 (3D)", "cells", 0, VISC, "7.26", "viscosity", "static"),
    "eta_theory": _v("dilute-gas viscosity at the local T2: discs (1/(2D)) sqrt(m T/pi) (4.21), spheres "
                     "(5/(16 D^2)) sqrt(m T/pi)", "cells", 0, VISC, "4.21", "viscosity", "static"),
    "eta_enskog": _v("Enskog's shear viscosity at the cell's time-mean packing fraction and T2: discs (Gass 1971), "
                     "spheres (Chapman-Cowling), first Sonine approximation", "cells", 0, VISC,
                     "docs/pressure.md (Enskog)", "viscosity", "static"),
    "eta_box": _v("shear viscosity of the periodic box, Einstein-Helfand from the exactly integrated stress, slope of "
                  "the mean square integrated stress over lags of 5-20 mean free times", "scalar", 0, VISC,
                  "docs/pressure.md (Einstein-Helfand)", "viscosity", "static"),
    "helfand_msd": _v("Einstein-Helfand <dG^2>/(2 V T)", "scalar", 0, (1, 2, -1, 0),
                      "docs/pressure.md (Einstein-Helfand)", "viscosity", "static"),
}

#: families whose names carry a part: ``pressure_wall_<face>``, ``p_<name>``, ...
_FAMILIES = ("pressure_wall", "pressure_total", "eos", "eta_d1", "eta_d2", "eta_gk_unbiased", "eta_gk_biased",
             "eta_gk_covariance", "eta_gk_component", "p")
_TAGS = {"_euler": " (Euler estimator)", "_point": " (point kernel)"}
_STRESS_PARTS = {"_elastic": ", elastic part (B.5, B.16)", "_inelastic": ", inelastic part (B.6, B.17)"}


def lookup(name: str) -> tuple[Variable, dict[str, str], str]:
    """The registry entry of a written name, the fill-ins of its long name and its tag.

    Handles the ``_euler`` and ``_point`` twins, the elastic/inelastic parts of the
    collisional pressures and the named families (``pressure_wall_y_low``, ``p_ik``).
    """
    if name in VARIABLES:
        return VARIABLES[name], {}, ""
    tag = ""
    for sfx, text in _TAGS.items():
        if name.endswith(sfx):
            name, tag = name[: -len(sfx)], text
            break
    if name in VARIABLES:
        return VARIABLES[name], {}, tag
    for sfx, text in _STRESS_PARTS.items():
        if name.endswith(sfx) and name[: -len(sfx)] in VARIABLES:
            base = VARIABLES[name[: -len(sfx)]]
            return Variable(base.long_name + text, base.dims, base.rank, base.dimension, base.equation,
                            base.quantity, base.aggregate), {}, tag
    for fam in _FAMILIES:
        if name.startswith(fam + "_"):
            part = name[len(fam) + 1:]
            if fam == "eta_gk_component":  # eta_gk_component_<estimator>_<stress>_<ab>
                est, rest = part.split("_", 1)
                stress, pair = rest.rsplit("_", 1)
                return VARIABLES[fam], {"estimator": est, "name": stress, "pair": pair}, tag
            return VARIABLES[fam], {"face": part, "name": part}, tag
    raise KeyError(f"{name!r} is not in the variable registry (granpost/coarse/registry.py)")


def attrs(name: str, d: int, **fill) -> dict[str, str]:
    """``{"units", "long_name"}`` of a written variable in ``d`` dimensions."""
    var, parts, tag = lookup(name)
    parts.update(fill)
    return {"units": units(var, d), "long_name": var.long_name.format_map(_Fill(parts)) + tag}


class _Fill(dict):
    """Fill-ins of a long name; a missing one stays a ``{placeholder}``."""

    def __missing__(self, key):
        return "{" + key + "}"


def markdown_table() -> str:
    """The variable table of docs/fields.md (regenerate with ``python -m granpost.coarse.registry``)."""
    rows = ["| variable | quantity | dims | units (2D; 3D) | equation | long name |", "|---|---|---|---|---|---|"]
    for name, v in VARIABLES.items():
        u2, u3 = units(v, 2), units(v, 3)
        u = f"`{u2}`" if u2 == u3 else f"`{u2}`; `{u3}`"
        comp = {0: "", 1: ", component", 2: ", component, component2"}[v.rank]
        rows.append(f"| `{name}` | {v.quantity} | {v.dims}{comp} | {u} | {v.equation} | {v.long_name} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(markdown_table())
