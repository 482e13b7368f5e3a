"""Drawing the thesis's figures (chapters 2, 4-7, appendix B) from coarse-grained datasets.

Each figure is a :data:`SPECS` entry: a drawing *kind*, the inputs it needs (keys of
the workflow's coarse-grained files), the variable(s) and the thesis's caption.
:func:`draw` writes the PNG and the data behind it (netCDF).  The workflow calls it;
nothing here simulates.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle
from matplotlib.ticker import NullFormatter

from .. import geometry as G
from .._files import publish, temporary
from ..coarse.derived import error_measures
from .. import transport
from ..current import transverse_current_viscosity, viscosity_profile
from ..transport import carnahan_starling, henderson
from .specs import SPECS, figure_number

__all__ = ["draw"]


def _subplots(*args, figsize=None, layout="constrained", **kw):
    """A figure and its axes, without pyplot (no backend is chosen at import or draw); the
    constrained layout keeps panel titles, axis labels and the figure title apart and inside."""
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(*args, **kw)



def texts_outside(fig) -> list[str]:
    """The texts of ``fig`` (titles, labels, tick labels, legends, annotations) that reach beyond
    its canvas once laid out, as matplotlib draws them (window extents against the figure's box)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    canvas = FigureCanvasAgg(fig)  # a Figure made without pyplot has no renderer of its own
    canvas.draw()
    renderer = canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    # tick labels exist for ticks beyond the view limits too, and those are never drawn
    ticks, drawn = set(), []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            pad = 1e-9 * max(abs(lo), abs(hi), 1.0)
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                labels = (tick.label1, tick.label2)
                ticks.update(id(t) for t in labels)
                if lo - pad <= tick.get_loc() <= hi + pad:
                    drawn.extend(labels)
    texts = [t for t in fig.findobj(Text) if id(t) not in ticks] + drawn
    out = []
    for t in texts:
        if not t.get_visible() or not t.get_text().strip():
            continue
        bb = t.get_window_extent(renderer)
        if bb.x0 < -1 or bb.y0 < -1 or bb.x1 > W + 1 or bb.y1 > H + 1:
            out.append(t.get_text()[:40])
    return out


#: resolution of the PNG figures
DPI = 110


def _save(fig, png: Path, data: xr.Dataset, caption: str, title: str) -> None:
    png = Path(png)
    panels = sum(1 for a in fig.axes if a.get_label() != "<colorbar>")
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.suptitle(title, fontsize=9)  # short, never cut: the caption is in the report and the .nc
    # laid out at the resolution it is saved at: at another dpi the tick locators may choose
    # other ticks (fig. B.5 at 100 dpi has a "22.5" that the 110-dpi PNG does not draw)
    fig.set_dpi(DPI)
    outside = texts_outside(fig)
    if outside:
        warnings.warn(f"{png.name}: text outside the canvas: {'; '.join(outside)}", UserWarning, stacklevel=2)
    tmp = temporary(png, suffix=".png")
    fig.savefig(tmp, dpi=DPI)
    publish(tmp, png)
    nc = png.with_suffix(".nc")
    data.attrs["caption"] = caption
    data.attrs["panels"] = panels
    data.attrs["text_outside_canvas"] = len(outside)
    tmp = temporary(nc, suffix=".nc")
    data.encoding = {}  # not the unlimited dimensions of the coarse-grained file it was cut from
    data.to_netcdf(tmp)
    publish(tmp, nc)


def _map(ax, xe, ye, values):
    """A cell map: a diverging, symmetric colour scale for signed data (0 in white), a sequential one
    otherwise."""
    v = np.asarray(values, dtype=float)
    lo, hi = (float(np.nanmin(v)), float(np.nanmax(v))) if np.isfinite(v).any() else (0.0, 1.0)
    if lo < 0 < hi:
        top = max(-lo, hi)
        return ax.pcolormesh(xe, ye, v, cmap="RdBu_r", vmin=-top, vmax=top)
    return ax.pcolormesh(xe, ye, v, cmap="viridis")


def _open(inputs, key):
    """A coarse-grained dataset; a 3D one with a single layer of cells in z (the vibrated box,
    measured on cells spanning its height) loses its ``cell_z`` axis, so that it draws as a
    2D one with the horizontal y as its rows (the thesis's chapter 7)."""
    ds = xr.open_dataset(inputs[key]).load()
    if ds.sizes.get("cell_z") == 1:
        ds = ds.isel(cell_z=0, drop=True)
    return ds


def _key(spec):
    return spec["inputs"][0]


def _sel_var(ds, var, component=None):
    if ":" in var:
        var, component = var.split(":")
    da = ds[var]
    if component is not None:
        da = da.sel(component=component)
    return da


def _rows(ds):
    return ds.cell_y.values


#: the stress definitions, as a legend names them
_STRESS = {"thesis": "thesis's collisional stress", "ik_volume": "line of centres, volume kernel",
           "ik": "line of centres"}
#: temperatures T^(1), T^(2) (2.29-2.39), never to be read as the wall temperatures T1, T2
_TEMPERATURE = {"T1": "T⁽¹⁾ (about the cell mean)", "T2": "T⁽²⁾ (kinetic)", "T2_xy": "T⁽²⁾ in the plane (x, y)",
                "T2_z": "T⁽²⁾ vertical (z)", "T1_xy": "T⁽¹⁾ in the plane (x, y)", "T1_z": "T⁽¹⁾ vertical (z)"}


def _human(name: str) -> str:
    """A legend's words for a variable name (``eta_d1_ik`` -> "η from P_xx - P_yy, line of centres")."""
    if name in _TEMPERATURE:
        return _TEMPERATURE[name]
    if name == "eta_theory":  # derived.py: (1 / 2σ) sqrt(m T⁽²⁾ / π), discs
        return "η of the dilute gas (Chapman–Enskog) at the local T⁽²⁾"
    if name == "eta_enskog":  # derived.py: transport.enskog_viscosity at the cell's φ and T⁽²⁾
        return "η of Enskog at the local φ and T⁽²⁾"
    for prefix, words in (("eta_d1_", "η from P_xx − P_yy"), ("eta_d2_", "η from P_xy"),
                          ("eta_gk_unbiased_", "η Green–Kubo"), ("eta_gk_biased_", "η Green–Kubo (biased)"),
                          ("eta_gk_covariance_", "η Green–Kubo (covariance)")):
        if name.startswith(prefix):
            rest = name[len(prefix):]
            return f"{words}, {_STRESS.get(rest, rest)}"
    return name.replace("_", " ")


def _profile(ax, da, label, **kw):
    """Min/mean/max over the cells at one height (the thesis's bars)."""
    y = da.cell_y.values
    mean = da.mean("cell_x").values
    lo = da.min("cell_x").values
    hi = da.max("cell_x").values
    kw.setdefault("ms", 3)
    kw.setdefault("ls", "-")
    ax.errorbar(y, mean, yerr=[mean - lo, hi - mean], fmt="o", capsize=2, label=label, **kw)


# ------------------------------------------------------------------- kinds
def _exact_crossing(spec, _inputs):
    R, V = 0.5, 1.0
    d = spec.get("dimension", 2)
    t = np.linspace(-1.2, 1.2, 241)
    if spec["split"] == 2:
        cells = {"left": ([-5, -5], [0, 5]), "right": ([0, -5], [5, 5])}
        path = lambda s: [V * s, 0.0]  # noqa: E731
    else:
        cells = {"lower left": ([-5, -5], [0, 0]), "lower right": ([0, -5], [5, 0]),
                 "upper left": ([-5, 0], [0, 5]), "upper right": ([0, 0], [5, 5])}
        # through the corner (the thesis's d1 = d2): the two side cells see equal parts
        path = lambda s: [V * s / math.sqrt(2), V * s / math.sqrt(2)]  # noqa: E731
    if d == 3:  # a sphere at constant height, the cells spanning the box's height (6.4)
        cells = {k: (lo + [-5], hi + [5]) for k, (lo, hi) in cells.items()}
        path2 = path
        path = lambda s: path2(s) + [0.0]  # noqa: E731
    full = math.pi * R * R if d == 2 else 4.0 / 3.0 * math.pi * R**3
    vol = {k: np.array([G.overlap_volume(path(s), R, lo, hi) for s in t]) / full
           for k, (lo, hi) in cells.items()}
    fig, ax = _subplots(figsize=(6, 4))
    for k, v in vol.items():
        # on the corner path the two side cells coincide: one dashed, so both show
        ax.plot(t, v, "--" if k == "lower right" else "-", label=k)
    ax.plot(t, sum(vol.values()), "k:", label="sum")
    ax.set_xlabel("t (centre on the wall at t = 0)")
    ax.set_ylabel("I_c / V")
    ax.legend(fontsize=7)
    data = xr.Dataset({k.replace(" ", "_"): ("t", v) for k, v in vol.items()}, coords={"t": t})
    return fig, data


def _exact_single(_spec, _inputs):
    R = V = 1.0
    delta = 1.0
    t = np.linspace(0.0, 2.0, 201)
    centre = lambda s: [-R + V * s, 0.0]  # noqa: E731  # d(t) = R - V t from the wall x = 0
    I = np.array([G.overlap_volume(centre(s), R, [0, -5], [5, 5]) for s in t])
    H = np.array([G.surface_normal_integral(centre(s), R, [0, -5], [5, 5])[0] for s in t])
    g = delta * V * H
    f = np.gradient(delta * I, t)
    f_exact = 2 * delta * V * np.sqrt(np.clip(V * t * (2 * R - V * t), 0, None))
    fig, ax = _subplots(figsize=(6, 4))
    ax.plot(t, g, label="g_rho = delta v.H (exact H)")
    ax.plot(t, f, "--", label="f_rho = d(delta I)/dt (finite difference)")
    ax.plot(t, f_exact, ":", label="2 delta V sqrt(Vt(2R - Vt))")
    ax.set_xlabel("t")
    ax.set_ylabel("rate of mass change")
    ax.legend(fontsize=7)
    return fig, xr.Dataset({"f_rho": ("t", f), "g_rho": ("t", g), "closed_form": ("t", f_exact)}, coords={"t": t})


def _exact_two_disc(_spec, _inputs):
    R = V = delta = 1.0
    alpha = 0.7
    dt = np.linspace(0.0, 1.0, 101)
    x = V * dt / R
    f_p = -delta * V * R**2 * (math.pi * alpha / 2 + np.arccos(x) - x * np.sqrt(1 - x * x))
    # g_p from the geometry kernels: collision term + flux integral of delta v (v.H) dt
    coll = -delta * V * math.pi * R**2 * (alpha + 1) / 2
    g_p = []
    for T in dt:
        s = np.linspace(-T, 0.0, 201)
        H = np.array([G.surface_normal_integral([V * u, 0.0], R, [0, -5], [R, 5])[0] for u in s])
        g_p.append(coll + delta * V * V * np.trapezoid(H, s) if T > 0 else coll)
    g_p = np.array(g_p)
    fig, ax = _subplots(figsize=(6, 4))
    ax.plot(-dt, f_p, label="f_p (change of momentum, closed form)")
    ax.plot(-dt, g_p, "--", label="g_p (collision + flux, geometry kernels)")
    ax.set_xlabel("t - t' = -dt")
    ax.set_ylabel("x momentum change in cell I")
    ax.legend(fontsize=7)
    return fig, xr.Dataset({"f_p": ("dt", f_p), "g_p": ("dt", g_p)}, coords={"dt": dt})


def _snapshot(spec, inputs):
    from ..io import open_run

    run = open_run(inputs[spec["inputs"][0]])
    s = run.snapshots
    k = run.n_snapshots // 2
    pos = s.position[k].values
    vel = s.velocity[k].values
    sc = run.scene
    cells = spec.get("cells", (19, 19))
    fig, ax = _subplots(figsize=(5, 5))
    R = sc.diameter / 2
    for p in pos:
        # a disc crossing a periodic wall shows on both sides (its images within reach)
        shifts = [np.zeros(2)]
        for a in range(2):
            if sc.periodic[a]:
                L = sc.box[a]
                extra = [L] if p[a] < R else [-L] if p[a] > L - R else []
                shifts += [sh + np.eye(2)[a] * e for sh in shifts for e in extra]
        for sh in shifts:
            ax.add_patch(Circle(p[:2] + sh, R, fill=False, lw=0.6))
    ax.plot(pos[:, 0], pos[:, 1], "k.", ms=2)
    if spec.get("arrows"):
        ax.quiver(pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1], color="C3", angles="xy")
    for ax_i, n in enumerate(cells[:2]):  # a 3D box seen from above: its x and y cells
        for e in np.linspace(0, sc.box[ax_i], n + 1):
            (ax.axvline if ax_i == 0 else ax.axhline)(e, ls=":", lw=0.5, color="0.5")
    ax.set_xlim(0, sc.box[0])
    ax.set_ylim(0, sc.box[1])
    ax.set_aspect("equal")
    return fig, xr.Dataset({"position": (("particle", "component"), pos),
                            "velocity": (("particle", "component"), vel)}, attrs={"time": float(s.time[k])})


def _com(spec, inputs):
    ds = _open(inputs, _key(spec))
    fig, axs = _subplots(1, 2, figsize=(9, 3.5), sharey=True)
    for ax, v, title in ((axs[0], "center_of_mass_point", "(a) point particles (4.5)"),
                         (axs[1], "center_of_mass", "(b) discs with a mass density (4.6)")):
        for c, style in (("x", "-"), ("y", "--")):
            ax.plot(ds.time, ds[v].sel(component=c), style, lw=0.7, label=f"{c} (periodic)" if c == "x" else
                    f"{c} (between walls)")
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("t")
    axs[0].legend(fontsize=7)
    axs[0].set_ylabel("centre of mass")
    return fig, ds[["center_of_mass", "center_of_mass_point"]]


def _cells_of_interest(ds):
    nx, ny = ds.sizes["cell_x"], ds.sizes["cell_y"]
    return {"central": dict(cell_x=nx // 2, cell_y=ny // 2), "upper": dict(cell_x=nx // 2, cell_y=(5 * ny) // 6),
            "bottom": dict(cell_x=nx // 2, cell_y=0), "mid": dict(cell_x=nx // 2, cell_y=ny // 2)}


def _cell_series(spec, inputs):
    ds = _open(inputs, _key(spec))
    where = _cells_of_interest(ds)
    fig, axs = _subplots(1, 2, figsize=(9, 3.5))
    data = {}
    grain = "spheres" if ds.attrs.get("dimension") == 3 else "discs"
    for ax, (name, tag) in zip(axs, zip(spec.get("cells", ("central", "upper")), ("(a)", "(b)"))):
        for sfx, label in (("", f"{grain} (volume kernel)"), ("_point", "point particles")):
            da = _sel_var(ds, spec["var"] + sfx, spec.get("component")).isel(**where[name])
            ax.plot(ds.time, da, lw=0.7, label=label)
            data[f"{name}{sfx}"] = da.drop_vars([c for c in da.coords if c != "time"])
        ax.set_title(f"{tag} {name} cell", fontsize=8)
        ax.set_xlabel("t")
    if spec["var"] == "mass" and int(ds.attrs.get("dimension", 2)) == 2:
        # the thesis's M_Δ: the most mass a cell can hold, at the density of a triangular packing
        # of the discs (phi = pi / (2 sqrt 3)): 1.279 on the 19 x 19 cells of 4.3
        area = float(np.prod(ds.attrs["cell_size"]))
        m_delta = area * float(ds.attrs["mean_grain_mass"]) / float(ds.attrs["grain_volume"]) * math.pi / (2 * math.sqrt(3))
        for ax in axs:
            ax.axhline(m_delta, color="k", ls="--", lw=0.8, label=f"M_Δ = {m_delta:.3f} (triangular packing)")
        data["M_delta"] = xr.DataArray(m_delta, attrs={"long_name": "mass of a cell at the density of a "
                                                        "triangular packing"})
    axs[0].legend(fontsize=7)
    axs[0].set_ylabel(spec["var"] + (f" ({spec['component']})" if spec.get("component") else ""))
    return fig, xr.Dataset(data)


def _profile_stats(spec, inputs):
    ds = _open(inputs, _key(spec))
    fig, axs = _subplots(1, 2, figsize=(9, 3.5))
    data = {}
    grain = "spheres" if ds.attrs.get("dimension") == 3 else "discs"
    for sfx, label in (("", grain), ("_point", "points")):
        da = _sel_var(ds, spec["var"] + sfx, spec.get("component"))
        m, s = da.mean("time"), da.std("time")
        _profile(axs[0], m, label)
        _profile(axs[1], s, label)
        data["mean" + sfx], data["std" + sfx] = m, s
    # the thesis's dotted line: the mean over every cell (M_prom of 7.4)
    axs[0].axhline(float(data["mean"].mean()), color="k", ls=":", lw=0.8, label="mean over all cells")
    axs[0].set_title("(a) time mean", fontsize=8)
    axs[1].set_title("(b) standard deviation", fontsize=8)
    for ax in axs:
        ax.set_xlabel("y (cell centre)")
    axs[0].legend(fontsize=7)
    return fig, xr.Dataset(data)


def _quiver(spec, inputs):
    ds = _open(inputs, spec["inputs"][0])
    vs = spec["var"]
    fig, axs = _subplots(1, len(vs), figsize=(4.5 * len(vs), 4), squeeze=False)
    X, Y = np.meshgrid(ds.cell_x, ds.cell_y, indexing="ij")
    data = {}
    xe = ds.cell_x_bounds[:, 0].values.tolist() + [float(ds.cell_x_bounds[-1, 1])]
    ye = ds.cell_y_bounds[:, 0].values.tolist() + [float(ds.cell_y_bounds[-1, 1])]
    titles = spec.get("titles", vs)
    for ax, v, title in zip(axs[0], vs, titles):
        da = ds[v]
        if "time" in da.dims:
            da = da.mean("time")
        if "interval" in da.dims:
            da = da.mean("interval")
        if "component" in da.dims:
            u, w = da.sel(component="x").values, da.sel(component="y").values
            q = ax.quiver(X, Y, u, w, angles="xy")
            # the key: an arrow of the largest magnitude, rounded to one significant digit
            top = float(np.nanmax(np.hypot(u, w))) if np.isfinite(u).any() else 0.0
            key = float(f"{top:.0e}") if top > 0 else 1.0
            # above the axes' right end, the title going to the left end
            ax.quiverkey(q, 0.86, 1.035, key, f"{key:g}", labelpos="E", coordinates="axes",
                         fontproperties={"size": 7})
            # the cell lines, as the thesis's quiver plots
            for x in xe:
                ax.axvline(x, color="0.85", lw=0.4, zorder=0)
            for y in ye:
                ax.axhline(y, color="0.85", lw=0.4, zorder=0)
            ax.set(xlim=(xe[0], xe[-1]), ylim=(ye[0], ye[-1]))
        else:
            m = _map(ax, xe, ye, da.values.T)
            fig.colorbar(m, ax=ax)
        ax.set_title(title, fontsize=8, loc="left")
        ax.set_aspect("equal")
        data[v] = da
    return fig, xr.Dataset(data)


#: a balance's terms, in the thesis's order, with the words of the legend
_BALANCE_TERMS = (("flux", "flux (advection through the cell's faces)"), ("collision", "collisions"),
                  ("wall", "walls"), ("gravity", "gravity"))


def _window(ds, spec, default=5.0):
    """The intervals of the figure's window: ``spec["window"]`` time units (default 5, a few as the
    thesis draws) from the first interval."""
    t = ds.interval_start.values
    span = float(spec.get("window", default))
    return np.flatnonzero(t < t[0] + span)


def _terms(ds, b, comp, cell, sel, euler=False):
    """``{words: series}`` of balance ``b``'s terms in ``cell`` over the intervals ``sel`` (one flux
    estimator: the exact one, or Euler's), the terms that are zero throughout left out, and their
    sum; the change apart."""
    out = {}
    for key, words in _BALANCE_TERMS:
        name = f"{b}_{key}" + ("_euler" if euler and key in ("flux", "gravity") else "")
        if name not in ds:
            continue
        da = _sel_var(ds, name, comp).isel(**cell).isel(interval=sel)
        if np.any(da.values != 0):
            out[words] = da
    total = sum(out.values()) if out else None
    return out, total


def _balance_terms(spec, inputs):
    ds = _open(inputs, _key(spec))
    cell = _cells_of_interest(ds)[spec["row"]]
    b = spec["balance"]
    comp = spec.get("component")
    sel = _window(ds, spec)
    t = ds.interval_start.values[sel]
    panels = [("exact estimator (free flights)", False)]
    if f"{b}_flux_euler" in ds:
        panels.append(("Euler estimator (the thesis's)", True))
    fig, axs = _subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False, sharey=True)
    data = {}
    ch = _sel_var(ds, f"{b}_change", comp).isel(**cell).isel(interval=sel)
    data["change"] = ch
    for ax, (title, euler) in zip(axs[0], panels):
        ax.plot(t, ch, "k", lw=1.4, label="change")
        terms, total = _terms(ds, b, comp, cell, sel, euler)
        for words, da in terms.items():
            ax.plot(t, da, lw=0.8, label=words)
            data[("euler " if euler else "") + words] = da
        if total is not None:
            ax.plot(t, total, "--", color="C3", lw=1.0, label="sum of the terms")
            data[("euler " if euler else "") + "sum of the terms"] = total
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("t (interval start)")
    axs[0, 0].set_ylabel(f"{b}" + (f", {comp} component" if comp else "") + " per interval")
    axs[0, 0].legend(fontsize=7)
    return fig, xr.Dataset({k.replace(" ", "_"): v.drop_vars([c for c in v.coords if c not in ("interval",)])
                            for k, v in data.items()})


def _balance_error_series(spec, inputs):
    """4.12: the thesis's two curves in a cell at mid height, the change of the mass and the flux term
    (Euler's and the exact one), over a window; below, their differences (the errors)."""
    ds = _open(inputs, _key(spec))
    cell = _cells_of_interest(ds)["mid"]
    b = spec["balance"]
    sel = _window(ds, spec)
    fig, (ax, ax2) = _subplots(2, 1, figsize=(8, 5.5), sharex=True, height_ratios=[2, 1])
    t = ds.interval_start.values[sel]
    ch = ds[f"{b}_change"].isel(**cell).isel(interval=sel)
    ax.plot(t, ch, "k", lw=1.4, label="change of the mass in the cell")
    ax.plot(t, ds[f"{b}_flux_euler"].isel(**cell).isel(interval=sel), "C1", lw=0.9, label="flux term, Euler (thesis)")
    ax.plot(t, ds[f"{b}_flux"].isel(**cell).isel(interval=sel), "C0--", lw=0.9, label="flux term, exact (granpost)")
    ax.set_ylabel(b + " per interval")
    ax.legend(fontsize=7)
    e = ds[f"{b}_residual_euler"].isel(**cell).isel(interval=sel)
    x = ds[f"{b}_residual"].isel(**cell).isel(interval=sel)
    ax2.plot(t, e, "C1", lw=0.8, label="Euler (thesis)")
    ax2.plot(t, x, "C0--", lw=0.8, label="exact (granpost)")
    ax2.set_xlabel("t (interval start)")
    ax2.set_ylabel("change - flux")
    ax2.legend(fontsize=7)
    drop = lambda da: da.drop_vars([c for c in da.coords if c != "interval"])  # noqa: E731
    return fig, xr.Dataset({"euler": drop(e), "exact": drop(x), "change": drop(ch)})


def _slope(x, y) -> float:
    """The slope of log y against log x (a least-squares line), NaN where it cannot be fitted."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 2 or not np.all(y > 0):
        return math.nan
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def _error_dt(spec, inputs):
    paths = inputs["dt"] if isinstance(inputs["dt"], (list, tuple)) else [inputs["dt"]]
    b = spec["balance"]
    comps = ["x", "y"] if b == "momentum" else [None]
    rows = {c: [] for c in comps}
    for p in paths:
        ds = xr.open_dataset(p)
        dt = float((ds.interval_end - ds.interval_start).mean())
        for c in comps:
            ch = _sel_var(ds, f"{b}_change", c)
            # A = change (left side), B = sum of the terms = change - residual (4.7-4.9), per cell,
            # then averaged over the cells
            eul = error_measures(ch, ch - _sel_var(ds, f"{b}_residual_euler", c))
            exa = error_measures(ch, ch - _sel_var(ds, f"{b}_residual", c))
            rows[c].append((dt, float(eul.Er_mean), float(eul.ECM_mean), float(eul.Er2_mean), float(exa.Er_mean)))
        ds.close()
    fig, axs = _subplots(1, len(comps), figsize=(5 * len(comps), 4), squeeze=False)
    data = {}
    for ax, c, tag in zip(axs[0], comps, ("(a) ", "(b) ")):
        dt, eu, ecm, er2, ex = (np.array(v) for v in zip(*sorted(rows[c])))
        ax.loglog(dt, eu, "o-", label=f"Er, Euler (thesis): slope {_slope(dt, eu):.2f}")
        ax.loglog(dt, np.abs(er2), "^-", label="|Er2|, Euler")
        ax.loglog(dt, ecm, "v-", label=f"ECM, Euler: slope {_slope(dt, ecm):.2f}")
        floor = 1e-16 * float(eu.max())  # an exact zero is drawn at round-off level
        ax.loglog(dt, np.maximum(ex, floor), "s-", label="Er, exact (granpost; 0 drawn at 1e-16 max Er)")
        ax.loglog(dt, eu[0] * dt / dt[0], "k:", label="~ dt")
        ax.set_xlabel("dt")
        ax.set_xticks(dt, [f"{x:g}" for x in dt])  # the intervals drawn (log minor labels ran together)
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_ylabel(f"error of the {b} balance" + (f", {c}" if c else "") + " (mean over cells)")
        if c is not None:
            ax.set_title(f"{tag}{c} momentum", fontsize=8)
        ax.legend(fontsize=7)
        sfx = f"_{c}" if c else ""
        data.update({f"Er_euler{sfx}": ("dt", eu), f"Er2_euler{sfx}": ("dt", er2), f"ECM_euler{sfx}": ("dt", ecm),
                     f"Er_exact{sfx}": ("dt", ex)})
    return fig, xr.Dataset(data, coords={"dt": dt})


def _wall_line(ds):
    """The linear temperature profile between two thermal walls (the elastic gas's, docs/physics.md §4)."""
    import yaml

    try:
        sc = yaml.safe_load(ds.attrs["scene"])
        lo, hi = sc["walls"]["y_low"], sc["walls"]["y_high"]
        if lo["kind"] != "thermal" or hi["kind"] != "thermal":
            return None
        L = float(sc["box"][1])
        return [0.0, L], [float(lo["temperature"]), float(hi["temperature"])]
    except (KeyError, TypeError, ValueError, yaml.YAMLError):
        return None


def _temperature_profile(spec, inputs):
    fig, axs = _subplots(1, len(spec["inputs"]), figsize=(4.5 * len(spec["inputs"]), 3.5), squeeze=False)
    data = {}
    titles = spec.get("titles", spec["inputs"])
    for ax, key, title in zip(axs[0], spec["inputs"], titles):
        ds = _open(inputs, key)
        for v in spec.get("var", ["T1", "T2"]):
            _profile(ax, ds[v], _human(v))
            data[f"{v}_{key}"] = ds[v]
        line = _wall_line(ds)
        if line is not None:
            ax.plot(*line, "k:", label="linear profile between the walls")
        if spec.get("row_error"):
            # the error of a row's mean: its cells' spread over sqrt(cells in the row), relative
            rel = {v: (ds[v].std("cell_x") / np.sqrt(ds.sizes["cell_x"]) / ds[v].mean("cell_x")) for v in
                   spec.get("var", ["T1", "T2"])}
            for v, r in rel.items():
                data[f"{v}_row_error_{key}"] = r.assign_attrs(long_name=f"relative error of the row mean of {v}")
            worst = max(float(r.max()) for r in rel.values())
            ax.text(0.98, 0.03, f"rows' means within ± {100 * worst:.1f} %", transform=ax.transAxes,
                    ha="right", fontsize=7, color="0.3")
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("y")
        ax.legend(fontsize=7)
    return fig, xr.Dataset({k: v.rename({d: f"{d}_{k}" for d in v.dims}) for k, v in data.items()})


def _temperature_map(spec, inputs):
    ds = _open(inputs, _key(spec))
    fig, ax = _subplots(figsize=(5, 4.5))
    m = _map(ax, np.r_[ds.cell_x_bounds[:, 0], ds.cell_x_bounds[-1, 1]],
             np.r_[ds.cell_y_bounds[:, 0], ds.cell_y_bounds[-1, 1]], ds.T2.values.T)
    fig.colorbar(m, ax=ax, label=_human("T2"))
    ax.set_aspect("equal")
    return fig, ds[["T2"]]


def _pressure_grids(_spec, inputs):
    paths = inputs["grids"] if isinstance(inputs["grids"], (list, tuple)) else [inputs["grids"]]
    fig, axs = _subplots(1, 2, figsize=(9, 3.5), sharey=True)
    data = {}
    for p in paths:
        ds = xr.open_dataset(p)
        n = ds.sizes["cell_x"]
        for ax, name in zip(axs, ("thesis", "ik")):
            da = ds[f"pressure_total_{name}"].sel(component="x", component2="x").mean("interval")
            _profile(ax, da, f"{n} x {n}")
            data[f"{name}_{n}"] = da.rename(cell_x=f"cell_x_{n}", cell_y=f"cell_y_{n}").drop_vars(
                [c for c in da.coords], errors="ignore")
        ds.close()
    axs[0].set_title("thesis definition", fontsize=8)
    axs[1].set_title("line of centres (granpost)", fontsize=8)
    axs[0].set_ylabel("P_xx")
    for ax in axs:
        ax.set_xlabel("y")
    axs[1].legend(fontsize=6)
    return fig, xr.Dataset(data)


def _gk_cells(spec, inputs):
    """Per-cell Green–Kubo against cell size (a periodic system on n x n cells): the running
    integral of each cell's stress autocorrelation, and its short-time plateau and the thesis's
    value (summed to half the series) against the cell size, beside the box's viscosities."""
    paths = inputs["gk_grids"] if isinstance(inputs["gk_grids"], (list, tuple)) else [inputs["gk_grids"]]
    fig, axs = _subplots(1, 2, figsize=(10, 4))
    data, rows = {}, []
    for p in paths:
        with xr.open_dataset(p) as ds:
            n = ds.sizes["cell_x"]
            P = ds["pressure_total_ik"]
            series = 0.5 * (P.sel(component="x", component2="y") + P.sel(component="y", component2="x"))
            x = series.transpose("interval", ...).values.reshape(ds.sizes["interval"], -1)
            dt = float((ds.interval_end - ds.interval_start).mean())
            T = float(ds.attrs["kinetic_temperature"])
            Vc = float(np.prod(ds.attrs["cell_size"]))
            run = transport.running_green_kubo(x, dt, Vc, T)
            lag = np.arange(run.size) * dt
            if "eta_box" not in ds:
                raise ValueError(f"inputs: {p} has no eta_box: gk_cells needs a fully periodic run "
                                 "coarse-grained with viscosity")
            tau = float(ds.eta_box.attrs["mean_free_time"])
            eta_box = float(ds.eta_box)
            h = float(ds.attrs["cell_size"][0])
        keep = (lag > 0) & (lag <= 0.25 * lag[-1])
        axs[0].plot(lag[keep], run[keep], lw=1, label=f"{n} x {n} cells (side {h:.2g})")
        # the plateau: the largest running integral within 20 mean free times; the thesis's
        # value: the sum to half the series (kappa = 0.5)
        short = lag <= 20 * tau
        plateau = float(run[short].max())
        thesis = float(run[run.size // 2])
        rows.append((h, n, plateau, thesis))
        data[f"running_gk_{n}"] = xr.DataArray(run[keep], dims=(f"lag_{n}",),
                                               coords={f"lag_{n}": lag[keep]},
                                               attrs={"long_name": f"running Green-Kubo integral, {n} x {n} cells"})
    rows.sort()
    h, n, plateau, thesis = (np.array(c) for c in zip(*rows))
    axs[1].plot(h, plateau, "o-", label="plateau of the running integral (within 20 mean free times)")
    axs[1].plot(h, thesis, "s--", label="summed to half the series (the thesis's κ = 0.5)")
    run_key = spec.get("transverse")
    lines = [(eta_box, "η of the box (Einstein–Helfand)", "k")]
    if run_key:
        tc = transverse_current_viscosity(inputs[run_key])
        lines.append((float(tc.eta_transverse), "η from the transverse current", "C3"))
        data["eta_transverse"] = tc.eta_transverse
    for v, label, color in lines:
        for ax in axs:
            ax.axhline(v, color=color, ls=":", lw=1, label=label if ax is axs[1] else None)
    values = np.r_[plateau, thesis, [v for v, _, _ in lines]]
    axs[1].set_ylim(min(0.0, 1.1 * values.min()), 1.15 * values.max())
    axs[0].set_xscale("log")
    axs[0].set_xlabel("lag")
    axs[0].set_ylabel("η(lag), per cell")
    axs[0].set_title("(a) running Green–Kubo integral, line of centres", fontsize=8)
    axs[1].set_xscale("log")
    axs[1].set_xlabel("cell side")
    axs[1].set_title("(b) per-cell Green–Kubo against cell size", fontsize=8)
    axs[0].legend(fontsize=6)
    axs[1].legend(fontsize=6)
    data["cell_side"] = xr.DataArray(h, dims=("grid",), attrs={"units": "diameter"})
    data["cells_per_side"] = xr.DataArray(n, dims=("grid",))
    data["eta_gk_plateau"] = xr.DataArray(plateau, dims=("grid",))
    data["eta_gk_half_series"] = xr.DataArray(thesis, dims=("grid",))
    data["eta_box"] = xr.DataArray(eta_box)
    return fig, xr.Dataset(data)


def _pressure_components(spec, inputs):
    ds = _open(inputs, spec["inputs"][0])
    comps = spec.get("components", ["xx", "xy", "yx", "yy"])
    shape = (2, 2) if len(comps) == 4 else (1, len(comps))
    fig, axs = _subplots(*shape, figsize=(9, 7) if len(comps) == 4 else (4.5 * len(comps), 3.8), squeeze=False)
    data = {}
    for ax, tag, (a, b) in zip(axs.ravel(), "abcd", comps):
        for v, label in (("pressure_kinetic_flow", "kinetic"), ("pressure_collisional_thesis", "collisional, thesis"),
                         ("pressure_collisional_ik", "collisional, line of centres")):
            da = ds[v].sel(component=a, component2=b).mean("interval").drop_vars(["component", "component2"])
            _profile(ax, da, label)
            data[f"{v}_{a}{b}"] = da
        ax.set_title(f"({tag}) {a}{b}", fontsize=8)
        ax.set_xlabel("y")
    axs.ravel()[0].legend(fontsize=6)
    return fig, xr.Dataset(data)


def _eos(spec, inputs):
    ds = _open(inputs, spec["inputs"][0])
    Ac = float(np.prod(ds.attrs["cell_size"]))
    n = ds.number_time_mean / Ac
    nT = n * ds.T2
    fig, axs = _subplots(1, 2, figsize=(9, 3.8))
    data = {"nT2": nT, "eos_reference": ds.eos_reference}
    for name, label in (("thesis", "thesis"), ("ik", "line of centres (granpost)")):
        p = ds[f"p_{name}"].mean("interval")
        axs[0].plot(nT.values.ravel(), p.values.ravel(), ".", label=label)
        axs[1].plot((n * float(ds.attrs["grain_volume"])).values.ravel(), ds[f"eos_{name}"].values.ravel(), ".", label=label)
        data[f"p_{name}"], data[f"eos_{name}"] = p, ds[f"eos_{name}"]
    if int(ds.attrs.get("dimension", 2)) == 3:
        phi = np.linspace(0.01, 0.6, 100)
        axs[1].plot(phi, carnahan_starling(phi), "k-", label="Carnahan–Starling")
    else:
        phi = np.linspace(0.01, 0.8, 100)
        axs[1].plot(phi, henderson(phi), "k-", label="Henderson H(phi)")
    lim = float(nT.max())
    axs[0].plot([0, lim], [0, lim], "k:", label="p = n T2")
    axs[0].set_xlabel("n T2")
    axs[0].set_ylabel("p")
    axs[1].set_xlabel("phi (cell)")
    axs[1].set_ylabel("p / (n T2)")
    for ax in axs:
        ax.legend(fontsize=6)
    return fig, xr.Dataset(data)


def _eta_profile(spec, inputs):
    ds = _open(inputs, spec["inputs"][0])
    fig, ax = _subplots(figsize=(10, 4) if spec.get("transverse") else (7, 4))
    data = {}
    for v in spec["var"]:
        names = [v] if v in ds else [f"{v}_{d}" for d in ("thesis", "ik") if f"{v}_{d}" in ds]
        for name in names:
            _profile(ax, ds[name], _human(name))
            data[name] = ds[name]
    clip = [da.values for da in data.values()]
    run = spec.get("transverse")
    if run:
        # the transverse-current viscosity of the channel (granpost.current): one number, the
        # average over its profile, drawn as a band over the channel's rows
        tc = transverse_current_viscosity(inputs[run], modes=spec.get("modes", (1, 2, 3, 4)))
        if spec.get("transverse_mode"):
            # a box too small for hydrodynamics: the apparent viscosity of its longest wave, not a k -> 0 limit
            m = tc.sel(mode=spec["transverse_mode"])
            eta, err = m.eta_k.reset_coords(drop=True), m.eta_k_error.reset_coords(drop=True)
            what = f"η(k = {float(m.k):.2f}) from the transverse current, whole channel (granpost)"
        else:
            eta, err = tc.eta_transverse, tc.eta_transverse_error
            what = "η from the transverse current, whole channel (granpost)"
        # what is drawn is what is stored
        data["eta_transverse"], data["eta_transverse_error"] = eta, err
        data["eta_k"] = tc.eta_k
        eta, err = float(eta), float(err)
        y = ds.cell_y.values
        ax.fill_between([y[0], y[-1]], eta - err, eta + err, color="C3", alpha=0.25, lw=0)
        ax.plot([y[0], y[-1]], [eta, eta], color="C3", lw=1.5, label=f"{what}:\n{eta:.2f} ± {err:.2f}")
        clip.append(np.array([eta - err, eta + err]))
        if spec.get("profile"):
            # the profile from the same run's momentum modes, each row drawn at its window's peak
            vp = viscosity_profile(inputs[run], rows=int(spec.get("profile_rows", ds.sizes["cell_y"])),
                                   mirror=bool(spec.get("mirror")), modes=spec.get("profile_modes"),
                                   extrapolate=bool(spec.get("profile_extrapolate", True)))
            width = float(np.median(vp.kernel_width))
            side = vp.kernel_outside.values
            ax.errorbar(vp.kernel_centre.values, vp.eta_profile.values, yerr=vp.eta_profile_error.values, fmt="D",
                        ms=3, capsize=2, color="C9",
                        label=f"η(y) from the momentum modes (granpost): each an average over a window\n"
                              f"{width:.1f} wide at half maximum, {100 * side.min():.0f}–{100 * side.max():.0f} % "
                              f"of its weight in side lobes")
            data["eta_profile"] = vp.eta_profile.rename(row="row_y")
            data["eta_profile_error"] = vp.eta_profile_error.rename(row="row_y")
            data["kernel_centre"] = vp.kernel_centre.rename(row="row_y")
            data["kernel_width"] = vp.kernel_width.rename(row="row_y")
            clip.append(vp.eta_profile.values)
    ax.set_xlabel("y")
    ax.set_ylabel("η")
    _clip_outliers(ax, clip)
    if run:  # many curves: the legend beside the axes
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    else:
        ax.legend(fontsize=6)
    return fig, xr.Dataset(data)


def _eta_profile_check(spec, inputs):
    """The viscosity profile of a uniform fluid (a periodic box), against Enskog's viscosity and
    the k -> 0 transverse current of the same run, and the windows its rows average over."""
    path = inputs[spec["inputs"][0]]
    vp = viscosity_profile(path, rows=spec.get("rows", 10))
    tc = transverse_current_viscosity(path, modes=(1, 2, 3))
    from ..coarse.source import open_source

    src = open_source(path)
    d = src.dimension
    phi = float(src.volume.sum()) / float(np.prod(src.box))
    _, v = src.block(np.linspace(0, len(src.times) - 1, min(len(src.times), 200)).astype(int))
    T = float((src.mass[None, :, None] * v * v).mean())  # the kinetic temperature, m <v_a^2>
    m, sigma = float(src.mass.mean()), float(2.0 * src.radius.mean())
    eta_e = float(transport.enskog_viscosity(phi, T, m, sigma, d))
    fig, axs = _subplots(1, 2, figsize=(10, 4))
    ax = axs[0]
    ax.errorbar(vp.kernel_centre.values, vp.eta_profile.values, yerr=vp.eta_profile_error.values, fmt="D", ms=3,
                capsize=2, color="C4", label="η(y) from the momentum modes (granpost)")
    e, de = float(tc.eta_transverse), float(tc.eta_transverse_error)
    span = [0.0, float(src.box[1])]
    ax.fill_between(span, e - de, e + de, color="C3", alpha=0.25, lw=0)
    ax.plot(span, [e, e], color="C3", label=f"transverse current of the box, k → 0: {e:.2f} ± {de:.2f}")
    ax.plot(span, [eta_e, eta_e], "k:", label=f"Enskog at φ = {phi:.2f}, T = {T:.2f}: {eta_e:.2f}")
    ax.set_ylim(0.0, 1.6 * max(float(vp.eta_profile.max()), e, eta_e))
    ax.set_xlabel("y")
    ax.set_ylabel("η")
    ax.set_title("(a) profile of a uniform fluid", fontsize=8)
    ax.legend(fontsize=6, loc="lower center")
    for r in range(0, vp.sizes["row"], max(1, vp.sizes["row"] // 4)):
        axs[1].plot(vp.position.values, vp.averaging_kernel.isel(row=r).values, lw=1,
                    label=f"row at y = {float(vp.row[r]):.1f}: width {float(vp.kernel_width[r]):.1f}, "
                          f"{100 * float(vp.kernel_outside[r]):.0f} % in side lobes")
    axs[1].axhline(0.0, color="0.6", lw=0.5)
    axs[1].set_xlabel("y")
    axs[1].set_ylabel("window (1/diameter)")
    axs[1].set_title("(b) the windows the rows average η over", fontsize=8)
    axs[1].legend(fontsize=6)
    data = {"eta_profile": vp.eta_profile, "eta_profile_error": vp.eta_profile_error,
            "averaging_kernel": vp.averaging_kernel, "kernel_width": vp.kernel_width,
            "eta_transverse": tc.eta_transverse, "eta_transverse_error": tc.eta_transverse_error,
            "eta_enskog": xr.DataArray(eta_e, attrs={"long_name": "Enskog viscosity at the box's phi and T"})}
    return fig, xr.Dataset(data)


def _clip_outliers(ax, arrays, factor=3.0):
    """Limit the y axis to the bulk of the data when a few cells lie far outside it (4.28: the
    xx - yy estimator divides by a near-zero shear rate in some cells, ±1000), and say so."""
    v = np.concatenate([np.ravel(a) for a in arrays])
    v = v[np.isfinite(v)]
    if v.size < 10:
        return
    lo, hi = np.percentile(v, [5, 95])
    pad = factor * max(hi - lo, 1e-12)
    inside = (v >= lo - pad) & (v <= hi + pad)
    if inside.all():
        return
    ax.set_ylim(lo - pad, hi + pad)
    ax.text(0.01, 0.02, f"{int((~inside).sum())} of {v.size} cell values beyond the axis (clipped)",
            transform=ax.transAxes, fontsize=6, color="0.4")


def _maps(spec, inputs):
    ds = _open(inputs, spec["inputs"][0])
    vs = spec["var"]
    fig, axs = _subplots(1, len(vs), figsize=(3.6 * len(vs), 3.4), squeeze=False)
    data = {}
    for ax, v, tag in zip(axs[0], vs, "abcdef"):
        da = _sel_var(ds, v)
        if "time" in da.dims:
            da = da.mean("time")
        m = _map(ax, np.r_[ds.cell_x_bounds[:, 0], ds.cell_x_bounds[-1, 1]],
                 np.r_[ds.cell_y_bounds[:, 0], ds.cell_y_bounds[-1, 1]], da.values.T)
        fig.colorbar(m, ax=ax)
        name, _, comp = v.partition(":")
        ax.set_title(f"({tag}) {_human(name)}" + (f", {comp}" if comp else ""), fontsize=8)
        ax.set_aspect("equal")
        data[v.replace(":", "_")] = da.drop_vars([c for c in da.coords if c == "component"], errors="ignore")
    return fig, xr.Dataset(data)


def _balance_panels(spec, inputs):
    ds = _open(inputs, spec["inputs"][0])
    cell = _cells_of_interest(ds)["mid"]
    fig, axs = _subplots(2, 2, figsize=(10, 7))
    data = {}
    sel = _window(ds, spec, default=0.5)  # 5.4: t in [200, 200.5]
    t = ds.interval_start.values[sel]
    for ax, (b, comp, tag) in zip(axs.ravel(), (("mass", None, "(a) mass"), ("energy", None, "(b) energy"),
                                                ("momentum", "x", "(c) x momentum"), ("momentum", "y", "(d) y momentum"))):
        ch = _sel_var(ds, f"{b}_change", comp).isel(**cell).isel(interval=sel)
        ax.plot(t, ch, "k", lw=1.4, label="change")
        terms, total = _terms(ds, b, comp, cell, sel)
        for words, da in terms.items():
            ax.plot(t, da, lw=0.8, label=words)
        if total is not None:
            ax.plot(t, total, "--", color="C3", lw=1.0, label="sum of the terms")
        ax.set_title(tag, fontsize=8)
        ax.set_xlabel("t (interval start)")
        ax.legend(fontsize=6)
        key = f"{b}{comp or ''}"
        data[f"{key}_change"] = ch.drop_vars([c for c in ch.coords if c != "interval"])
        if total is not None:
            data[f"{key}_terms"] = total.drop_vars([c for c in total.coords if c != "interval"])
    return fig, xr.Dataset(data)


def _side_view(spec, inputs):
    """The vibrated box from the side (x, z): the spheres of a snapshot, both plates where they are
    at that instant (solid) and the band each sweeps (shaded)."""
    from ..io import open_run

    run = open_run(inputs[_key(spec)])
    sc = run.scene
    s = run.snapshots
    k = run.n_snapshots // 2
    t = float(s.time[k])
    pos = s.position[k].values
    R = sc.diameter / 2
    fig, ax = _subplots(figsize=(9, 2.6))
    band = np.abs(pos[:, 1] - sc.box[1] / 2) < 2.0  # a slab of the box, 4 diameters thick
    for p in pos[band]:
        ax.add_patch(Circle((p[0], p[2]), R, fill=False, lw=0.6))
    Lz = sc.box[2]
    for face in ("z_low", "z_high"):
        w = sc.walls[face]
        z = sc.wall_position(face, t)
        ax.axhline(z, color="k", lw=1.5)
        if w.kind == "vibrating":
            ax.add_patch(Rectangle((0, sc.plate_centre(face) - w.amplitude), sc.box[0], 2 * w.amplitude, color="C0",
                                   alpha=0.3, lw=0))
    ax.set_xlim(0, sc.box[0])
    ax.set_ylim(-0.05, Lz + 0.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("z")
    ax.set_title(f"a slab |y - Ly/2| < 2 at t = {t:g}; shaded: the band each plate sweeps", fontsize=8)
    return fig, xr.Dataset({"position": (("particle", "component"), pos[band])},
                           attrs={"time": t, "floor": sc.wall_position("z_low", t),
                                  "ceiling": sc.wall_position("z_high", t)})


def _balance_split(spec, inputs):
    """A balance in one cell over a window, its terms in groups (one panel each), the change in every
    panel (7.21, 7.22)."""
    ds = _open(inputs, _key(spec))
    cell = _cells_of_interest(ds)[spec.get("row", "central")]
    comp = spec.get("component")
    t0 = float(ds.interval_start[0])
    win = ds.interval_start.values < t0 + spec.get("window", 10.0)
    t = ds.interval_start.values[win]
    fig, axs = _subplots(1, len(spec["groups"]), figsize=(4.8 * len(spec["groups"]), 3.6), squeeze=False)
    data = {}
    single = len(spec["groups"]) == 1  # one panel: no (a) tag, as the thesis
    for ax, tag, group, title in zip(axs[0], "abcd", spec["groups"], spec["titles"]):
        for k, (var, label) in enumerate(group):
            da = _sel_var(ds, var, comp if "momentum" in var else None).isel(**cell).isel(interval=win)
            ax.plot(t, da, "k" if k == 0 else f"C{k}", lw=1.2 if k == 0 else 0.7, label=label)
            data[var] = da.drop_vars([c for c in da.coords if c != "interval"])
        ax.set_title(title if single else f"({tag}) {title}", fontsize=8)
        ax.set_xlabel("t")
        ax.legend(fontsize=6)
    return fig, xr.Dataset(data)


def _eta_components(spec, inputs):
    """Shear viscosity per cell from single off-diagonal stress components (7.26)."""
    ds = _open(inputs, _key(spec))
    fig, axs = _subplots(1, len(spec["pairs"]), figsize=(4.8 * len(spec["pairs"]), 3.8), squeeze=False)
    data = {}
    for ax, tag, pairs in zip(axs[0], "ab", spec["pairs"]):
        for k, ab in enumerate(pairs):
            for stress, words in (("thesis", "thesis's stress"), ("ik", "line of centres")):
                v = f"eta_gk_component_{spec.get('estimator', 'unbiased')}_{stress}_{ab}"
                # shifted a little sideways, as the thesis does, so that the bars do not hide each other
                da = ds[v].assign_coords(cell_y=ds.cell_y + 0.12 * (k - 1))
                _profile(ax, da, f"{ab}, {words}", ls="-" if stress == "thesis" else "--")
                data[v] = ds[v]
        ax.set_title(f"({tag}) " + ", ".join(pairs), fontsize=8)
        ax.set_xlabel("y")
        ax.set_ylabel("eta")
        ax.legend(fontsize=6)
    return fig, xr.Dataset(data)


def _split_profiles(spec, inputs):
    """Time-mean collision terms and stresses with their elastic and inelastic parts, by row
    (appendix B: B.1-B.5)."""
    ds = _open(inputs, _key(spec))
    panels = spec["panels"]
    shape = (2, (len(panels) + 1) // 2) if len(panels) > 3 else (1, len(panels))
    fig, axs = _subplots(*shape, figsize=(4.6 * shape[1], 3.6 * shape[0]), squeeze=False)
    data = {}
    for ax, tag, (title, var, comp) in zip(axs.ravel(), "abcdef", panels):
        for part, label, kw in (("_elastic", "elastic part", {}), ("_inelastic", "inelastic part", {}),
                                ("", "total (= elastic + inelastic)", dict(color="k", ls="--", ms=2))):
            da = ds[var + part]
            if comp is not None:
                da = da.sel(component=comp[0]) if len(comp) == 1 else da.sel(component=comp[0], component2=comp[1])
            da = da.mean("interval")
            _profile(ax, da.drop_vars(["component", "component2"], errors="ignore"), label, **kw)
            data[f"{var}{part}{'_' + comp if comp else ''}"] = da.drop_vars(["component", "component2"],
                                                                             errors="ignore")
        ax.set_title(title if len(panels) == 1 else f"({tag}) {title}", fontsize=8)
        ax.set_xlabel("y")
    axs.ravel()[0].legend(fontsize=6)
    for ax in axs.ravel()[len(panels):]:
        ax.set_visible(False)
    return fig, xr.Dataset(data)


def _kernel_transform(spec, _inputs):
    from scipy import integrate

    from ..structure import kernel_transform

    d = spec["dimension"]
    x = np.linspace(0.0, 20.0, 801)
    g = kernel_transform(x, d)
    # the integrals of C.7 (and their 3D twins), on unit pieces to kR = 2000
    pieces = np.arange(0.0, 2000.0, 1.0)
    one = sum(integrate.quad(lambda u: float(kernel_transform(u, d)), a, a + 1)[0] for a in pieces)
    two = sum(integrate.quad(lambda u: float(kernel_transform(u, d)) ** 2, a, a + 1)[0] for a in pieces)
    fig, ax = _subplots(figsize=(6, 4))
    ax.plot(x, g, label=f"G_{d}D(kR)")
    ax.plot(x, g * g, "--", label=f"G_{d}D(kR)^2")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("kR")
    ax.set_ylabel(f"G_{d}D")
    ax.legend(fontsize=8, title=f"integral {one:.4f}, of the square {two:.4f}", title_fontsize=7)
    data = xr.Dataset({"G": ("kR", g), "G_squared": ("kR", g * g)}, coords={"kR": x})
    data.attrs.update(integral=one, integral_of_square=two)
    return fig, data


_KINDS = {
    "exact_crossing": _exact_crossing, "exact_single": _exact_single, "exact_two_disc": _exact_two_disc,
    "snapshot": _snapshot, "com": _com, "cell_series": _cell_series, "profile_stats": _profile_stats,
    "quiver": _quiver, "balance_terms": _balance_terms, "balance_error_series": _balance_error_series,
    "error_dt": _error_dt, "temperature_profile": _temperature_profile, "temperature_map": _temperature_map,
    "pressure_grids": _pressure_grids, "pressure_components": _pressure_components, "eos": _eos,
    "eta_profile": _eta_profile, "maps": _maps, "balance_panels": _balance_panels, "side_view": _side_view,
    "balance_split": _balance_split, "eta_components": _eta_components, "split_profiles": _split_profiles,
    "kernel_transform": _kernel_transform, "gk_cells": _gk_cells,
    "eta_profile_check": _eta_profile_check,
}


def draw(name: str, inputs: dict, png: str | Path, **overrides) -> Path:
    """Draw figure ``name`` from ``inputs`` (key -> file or list of files) into ``png`` (+ ``.nc``)."""
    if name not in SPECS:
        raise ValueError(f"name: no figure {name!r}; known: {', '.join(sorted(SPECS))}")
    spec = dict(SPECS[name], **overrides)
    missing = [k for k in spec["inputs"] if k not in inputs]
    if missing:
        raise ValueError(f"inputs: figure {name} needs {', '.join(missing)}")
    fig, data = _KINDS[spec["kind"]](spec, inputs)
    _save(fig, Path(png), data, spec["caption"], spec.get("title") or f"Figure {figure_number(name)} of the thesis")
    return Path(png)
