"""Granular temperatures per cell, as time averages over snapshots (docs/fields.md, "Temperatures";
thesis 2.29–2.39, 6.27–6.33).

The averages are kept as sums (:class:`TemperatureSums`), so time chunks join by adding
them; :func:`temperatures` is the one formula that turns sums into ``T1``, ``T2`` (and
their in-plane and vertical parts in 3D), used for a whole run and after
:func:`granpost.combine` alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._kernels.snapshots import temperature_sums
from ._arrays import _floats
from .fields import CellFields

__all__ = ["TemperatureSums", "temperatures"]


@dataclass
class TemperatureSums:
    """Per-cell sums over snapshots for one kernel (flat cells).

    ``samples``: snapshots with the cell non-empty; ``t1``: ``Σ_t Σ δ (v_a - V_a)² I / N``
    per component; ``ke``: ``Σ_t 2K_a / N``; ``velocity``: ``Σ_t V_c``; ``number``:
    ``Σ_t N_c``; ``count``: snapshots added.
    """

    samples: np.ndarray
    t1: np.ndarray
    ke: np.ndarray
    velocity: np.ndarray
    number: np.ndarray
    count: int = 0

    @classmethod
    def zeros(cls, nc: int, d: int) -> TemperatureSums:
        """Empty sums for ``nc`` cells in ``d`` dimensions."""
        return cls(samples=np.zeros(nc), t1=np.zeros((nc, d)), ke=np.zeros((nc, d)), velocity=np.zeros((nc, d)),
                   number=np.zeros(nc))

    def add(self, f: CellFields, start: int = 0) -> None:
        """Add one snapshot's fields, or those of each snapshot of a block (a leading snapshot
        axis) from ``start`` on, one snapshot after the other (an empty cell adds nothing).

        Each snapshot's terms are added to the sums in snapshot order, in one kernel pass
        (:func:`granpost._kernels.snapshots.temperature_sums`): the sums are those of adding its
        snapshots one by one, to the bit."""
        one = f.number.ndim == 1  # one snapshot: a block of one
        arrays = [_floats(a[None] if one else a) for a in (f.number, f.mass, f.momentum, f.ke_components,
                                                           f.number_velocity)]
        start = 0 if one else int(start)
        temperature_sums(*arrays, start, self.samples, self.number, self.t1, self.ke, self.velocity)
        self.count += arrays[0].shape[0] - start


def temperatures(samples, ke_sum, t1_sum, velocity_mean, mean_mass: float, d: int) -> dict[str, np.ndarray]:
    """``T1``, ``T2`` (and ``*_xy``, ``*_z`` in 3D) from the sums over snapshots.

    ``T1 = ⟨Σ δ C² I / (d N)⟩`` and ``T2 = ⟨Σ δ v² I / (d N)⟩ − (m/d) |⟨V_c⟩|²``, the
    averages over the ``samples`` snapshots at which the cell holds anything; a cell
    empty at every instant is NaN.

    Parameters
    ----------
    samples : array, shape (...)
        Non-empty snapshots per cell.
    ke_sum, t1_sum : array, shape (..., d)
        Sums over snapshots of ``2K_a/N`` and of the ``T1`` numerator.
    velocity_mean : array, shape (..., d)
        Time mean of the cell velocity.
    mean_mass : float
        Mean grain mass.
    d : int
        Dimension.

    Returns
    -------
    dict of numpy.ndarray
        ``T1``, ``T2`` and, in 3D, ``T1_xy``, ``T1_z``, ``T2_xy``, ``T2_z``, shape (...).
    """
    samples = np.asarray(samples)
    empty = samples == 0
    n = np.where(empty, 1.0, samples)[..., None]
    t1 = np.asarray(t1_sum) / n
    t2c = np.asarray(ke_sum) / n - mean_mass * velocity_mean * velocity_mean
    out = {"T1": t1.sum(-1) / d, "T2": t2c.sum(-1) / d}
    if d == 3:
        out.update(T1_xy=t1[..., :2].sum(-1) / 2, T1_z=t1[..., 2], T2_xy=t2c[..., :2].sum(-1) / 2, T2_z=t2c[..., 2])
    return {k: np.where(empty, np.nan, v) for k, v in out.items()}


def temperature_variables(acc: TemperatureSums, mean_mass: float, d: int) -> dict[str, np.ndarray]:
    """Every per-cell temperature variable of one kernel (registry names, without suffix, flat cells)."""
    n = np.where(acc.samples > 0, acc.samples, 1.0)
    v = acc.velocity / n[:, None]
    out = temperatures(acc.samples, acc.ke, acc.t1, v, mean_mass, d)
    out["number_time_mean"] = acc.number / max(acc.count, 1)
    out["temperature_samples"] = acc.samples.astype(np.int64)
    out["velocity_time_mean"] = v
    out["kinetic_temperature_sum"] = acc.ke
    out["t1_sum"] = acc.t1
    return out
