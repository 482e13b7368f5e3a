"""Checks of the workflow's configuration, run when Snakemake loads it (so that ``snakemake -n``
fails with the key's name instead of a job failing later with a traceback).

The schema (``workflow/schemas/config.schema.yaml``) checks types and ranges; this module
checks what needs granpost: each run's scene and its ``set:`` overrides (through the scene's
own validation), the cell counts against the scene's dimension, the run names (plain file
names: they become paths under ``results/``), and that every run a figure reads exists.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from .scene import SceneError, load_scene

__all__ = ["ConfigError", "check_config", "scene_summary", "run_note"]

_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


class ConfigError(ValueError):
    """A workflow configuration that cannot run (the message names the key)."""


def check_config(config: dict, needed_runs: Iterable[tuple[str, str]] = ()) -> None:
    """Check the workflow configuration ``config`` (after its schema).

    Parameters
    ----------
    config : dict
        The loaded configuration.
    needed_runs : iterable of (str, str)
        ``(run, figure)`` pairs: the runs the requested figures read.

    Raises
    ------
    ConfigError
        Naming the key (``runs.NAME.set``, ``runs.NAME.cells``, ...) and what is wrong.
    """
    runs = config.get("runs", {})
    for name, run in runs.items():
        if not _SAFE_NAME.match(str(name)) or ".." in str(name):
            raise ConfigError(f"runs.{name}: a run name becomes a file name under results/; use letters, digits "
                              f"and _ . - (got {name!r})")
        try:
            scene = load_scene(run["scene"])
        except SceneError as exc:
            raise ConfigError(f"runs.{name}.scene: {exc}") from None
        updates = dict(run.get("set", {}))
        for seed in run.get("seeds", [])[:1]:
            updates["initial.seed"] = int(seed)
        try:
            scene = scene.with_updates(updates) if updates else scene
        except SceneError as exc:
            raise ConfigError(f"runs.{name}.set: {exc}") from None
        cells = run.get("cells", config.get("cells"))
        key = f"runs.{name}.cells" if "cells" in run else "cells"
        if cells is not None and len(cells) != scene.dimension:
            raise ConfigError(f"{key}: run {name!r} is {scene.dimension}-D ({scene.name}), so give "
                              f"{scene.dimension} cell counts, got {list(cells)}")
    missing: dict[str, list[str]] = {}
    for run, figure in needed_runs:
        if run not in runs:
            missing.setdefault(run, []).append(figure)
    if missing:
        run, figures = next(iter(missing.items()))
        raise ConfigError(f"runs.{run}: missing; {', '.join(sorted(figures)[:5])}"
                          + (" and others" if len(figures) > 5 else "") + " read it (add it under runs:)")
    _check_crosscheck(config)
    for name in (config.get("structure") or {}).get("runs", []):
        if name not in runs:
            raise ConfigError(f"structure.runs: no run named {name!r} under runs (have {', '.join(runs)})")


def _check_crosscheck(config: dict) -> None:
    """``crosscheck``: its run exists, LAMMPS can run its scene at every contact time."""
    import warnings

    from .lammps import LammpsError, LammpsWarning, SoftSpheres, lammps_commands

    cc = config.get("crosscheck")
    if not cc:
        return
    runs = config.get("runs", {})
    name = cc.get("run", "main")
    if name not in runs:
        raise ConfigError(f"crosscheck.run: no run named {name!r} under runs (have {', '.join(runs)})")
    run = runs[name]
    scene = load_scene(run["scene"])
    if run.get("set"):
        scene = scene.with_updates(dict(run["set"]))
    if scene.n_snapshots < 2 * int(cc.get("blocks", 8)):
        raise ConfigError(f"crosscheck.blocks: {cc.get('blocks', 8)} blocks need at least {2 * int(cc.get('blocks', 8))} "
                          f"snapshots; run {name!r} has {scene.n_snapshots}")
    for tc in cc.get("contact_times", []):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", LammpsWarning)
                lammps_commands(scene, SoftSpheres(contact_time=float(tc),
                                                   steps_per_contact=int(cc.get("steps_per_contact", 25))))
        except LammpsError as exc:
            raise ConfigError(f"crosscheck: run {name!r} cannot be a LAMMPS run: {exc}") from None


def scene_summary(scene) -> str:
    """A scene in the words of a caption: grains, packing, walls, gravity and inelasticity.

    Parameters
    ----------
    scene : granpost.Scene

    Returns
    -------
    str
        E.g. ``"300 discs, phi = 0.589, thermal walls T1 = 1 (bottom), T2 = 5 (top), periodic in x,
        q = 0.01"``.
    """
    grains = "discs" if scene.dimension == 2 else "spheres"
    parts = [f"{scene.count} {grains}, phi = {scene.packing_fraction:.3g}"]
    axes = "xyz"[: scene.dimension]
    low, high = ("y_low", "y_high") if scene.dimension == 2 else ("z_low", "z_high")
    w = scene.walls
    if w.get(low) is not None and w.get(high) is not None and w[low].kind == w[high].kind == "thermal":
        parts.append(f"thermal walls T1 = {w[low].temperature:g} (bottom), T2 = {w[high].temperature:g} (top)")
    elif w:
        kinds = sorted({wall.kind for wall in w.values()})
        parts.append(" and ".join(kinds) + " walls" if kinds != ["vibrating"] else "vibrating plates")
    periodic = [a for a, p in zip(axes, scene.periodic) if p]
    if len(periodic) == scene.dimension:
        parts.append("fully periodic")
    elif periodic:
        parts.append("periodic in " + " and ".join(periodic))
    if scene.gravity:
        parts.append(f"g = {scene.gravity:g}")
    parts.append(f"q = {scene.inelasticity:g}" if scene.inelasticity else "elastic")
    return ", ".join(parts)


def run_note(config: dict, run: str, cells: str | None = None) -> str:
    """What a figure's caption says of the run it reads: its system, cells and time window, and
    the thesis's window where the configuration's differs (a scene's own times are the thesis's).

    Parameters
    ----------
    config : dict
        The workflow configuration.
    run : str
        A run under ``runs:`` (a seeded entry's first run reads as the entry).
    cells : str, optional
        The cells in words; default the run's ``cells`` (or the configuration's).
    """
    entry = config["runs"][run]
    base = load_scene(entry["scene"])
    updates = dict(entry.get("set", {}))
    scene = base.with_updates(updates) if updates else base
    if cells is None:
        cells = " x ".join(str(int(c)) for c in entry.get("cells", config.get("cells", ()))) + " cells"
    window = f"t in [{scene.equilibrate:g}, {scene.end:g}]"
    thesis = base.description.lower().startswith("thesis")
    if thesis and (scene.equilibrate, scene.end) != (base.equilibrate, base.end):
        window += f" (the thesis's: [{base.equilibrate:g}, {base.end:g}])"
    return f"Run {run}: {scene_summary(scene)}; {cells}; {window}."
