"""Scenes: the validated description of a system to simulate.

A scene is a small YAML document (see ``docs/scenes.md``)::

    name: thermal-walls-300
    dimension: 2
    box: [20.0, 20.0]
    periodic: [true, false]
    particles: {count: 300, diameter: 1.0, mass: 1.0}
    restitution: 0.98            # or inelasticity: 0.01 (q = (1 - alpha)/2), not both
    walls:
      y_low:  {kind: thermal, temperature: 1.0}
      y_high: {kind: thermal, temperature: 5.0}
    initial: {kind: lattice, temperature: 1.0, seed: 1}
    time: {equilibrate: 100.0, end: 1100.0, snapshot_every: 0.1}
    log_events: true
    collapse: {tc: 0.0, elastic_below: 0.0}  # max_events_per_particle_per_time: default from the predicted rate

Every key is checked when the scene is loaded; an error names the key
(dotted path) and says what is wrong.
"""

from __future__ import annotations

import copy
import difflib
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = ["Scene", "SceneError", "embedded_scenes", "load_scene", "FACES"]

#: libyaml's emitter and parser where PyYAML has them (5-9 times faster than PyYAML's own: a run
#: file's scene is read and written at every coarse-graining; the same text and objects for
#: every embedded scene, tests/test_scene.py)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

AXES = ("x", "y", "z")
FACES = tuple(f"{a}_{s}" for a in AXES for s in ("low", "high"))

# densest packings: hexagonal discs, fcc spheres
MAX_PACKING = {2: math.pi / (2.0 * math.sqrt(3.0)), 3: math.pi / (3.0 * math.sqrt(2.0))}
# random sequential insertion is offered for dilute systems only
MAX_RANDOM_PACKING = {2: 0.35, 3: 0.25}
# overlaps pushed apart from uniform positions: below random close packing (0.82 discs, 0.64
# spheres) with a margin; it needed 24 (2D, 0.5), 59 (2D, 0.6) and 47 (3D, 0.5) sweeps
MAX_DISORDERED_PACKING = {2: 0.75, 3: 0.58}


class SceneError(ValueError):
    """A scene that cannot be simulated; the message names the offending key."""


def _err(path: str, msg: str) -> SceneError:
    return SceneError(f"{path}: {msg}" if path else msg)


def _check_keys(d: Any, path: str, required: set[str], optional: set[str]) -> dict:
    if not isinstance(d, dict):
        raise _err(path, f"must be a mapping, got {type(d).__name__} {d!r}")
    allowed = required | optional
    for key in d:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), sorted(allowed), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            where = f"{path}.{key}" if path else str(key)
            raise _err(where, f"unknown key{hint}; allowed: {', '.join(sorted(allowed))}")
    for key in sorted(required):
        if key not in d:
            where = f"{path}.{key}" if path else key
            raise _err(where, "is required but missing")
    return d


def _number(d: dict, key: str, path: str, *, default=None, positive=False,
            nonneg=False, lo=None, hi=None) -> float:
    where = f"{path}.{key}" if path else key
    if key not in d:
        if default is None:
            raise _err(where, "is required but missing")
        return float(default)
    v = d[key]
    if isinstance(v, str):
        # PyYAML reads 1.0e6 (no sign in the exponent) as a string
        try:
            v = float(v)
        except ValueError:
            raise _err(where, f"must be a number, got {v!r}") from None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(where, f"must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise _err(where, f"must be finite, got {v!r}")
    if positive and v <= 0:
        raise _err(where, f"must be positive, got {v!r}")
    if nonneg and v < 0:
        raise _err(where, f"must not be negative, got {v!r}")
    if lo is not None and v < lo:
        raise _err(where, f"must be at least {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise _err(where, f"must be at most {hi}, got {v!r}")
    return v


def _plain(obj):
    """``obj`` with numpy scalars as Python numbers and numpy arrays as lists (recursively)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj


def _integer(d: dict, key: str, path: str, *, default=None, minimum=None) -> int:
    where = f"{path}.{key}" if path else key
    if key not in d:
        if default is None:
            raise _err(where, "is required but missing")
        return int(default)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int):
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        else:
            raise _err(where, f"must be an integer, got {v!r}")
    if minimum is not None and v < minimum:
        raise _err(where, f"must be at least {minimum}, got {v!r}")
    return int(v)


def _boolean(d: dict, key: str, path: str, default: bool) -> bool:
    v = d.get(key, default)
    if not isinstance(v, bool):
        where = f"{path}.{key}" if path else key
        raise _err(where, f"must be true or false, got {v!r}")
    return v


@dataclass(frozen=True)
class Wall:
    """One non-periodic face of the box.

    ``kind`` is ``hard`` (restitution ``alpha_p``), ``thermal`` (outgoing
    normal speed from the flux Maxwellian at ``temperature``, thesis 4.1;
    tangential velocity kept, or redrawn from N(0, T/m) when
    ``tangential == "diffusive"``) or ``vibrating`` (a plate oscillating along its
    axis with ``amplitude`` A, angular frequency ``omega`` and ``phase``, about a mean
    position A inside the box's face, so that it sweeps ``[0, 2A]`` of the box; the
    velocity relative to the plate is reflected with restitution ``alpha_p``).
    """

    kind: str
    temperature: float = 0.0
    restitution: float = 1.0
    tangential: str = "keep"
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0


@dataclass(frozen=True)
class Scene:
    """A validated scene. Build it with :meth:`from_dict` or :meth:`from_yaml` (docs/scenes.md).

    Attributes
    ----------
    name : str
    dimension : int
        2 or 3.
    box : tuple of float
        Box lengths; the box is ``[0, box]``.
    periodic : tuple of bool
        Periodic axes (the others have walls).
    count : int
        Number of particles.
    diameter, mass : float
        Of every particle.
    restitution : float
        Pair restitution ``α``.
    walls : dict
        Face name -> wall (kind, temperature, restitution, tangential rule).
    gravity : float
        Acceleration along ``-z`` (the last axis).
    initial : dict
        The initial state (kind, temperature, seed).
    equilibrate, end, snapshot_every, checkpoint_every : float
        Times of the run.
    log_events : bool
        Whether the event log is written.
    snapshot_precision : str
        ``"float64"`` (default) or ``"float32"``: how snapshot positions and velocities are
        stored (the event log is always float64).
    tc : float
        The TC collapse model's ``t_c``.
    elastic_below : float
        ``collapse.elastic_below``: a pair or hard-wall collision whose normal speed (relative
        to the partner or the plate) is below it is elastic (0: never; docs/generator.md).
    max_event_rate : float or None
        The runaway guard's events per particle per unit time (None: :attr:`event_rate_limit`
        from the rate the scene predicts).
    shell : float or None
        The neighbour-list shell (None: chosen by the engine).
    description : str
    raw : dict
        The mapping it was built from.
    """

    name: str
    dimension: int
    box: tuple[float, ...]
    periodic: tuple[bool, ...]
    count: int
    diameter: float
    mass: float
    restitution: float
    walls: dict[str, Wall]
    gravity: float
    initial: dict[str, Any]
    equilibrate: float
    end: float
    snapshot_every: float
    checkpoint_every: float
    log_events: bool
    tc: float
    elastic_below: float
    max_event_rate: float | None
    shell: float | None
    snapshot_precision: str = "float64"
    description: str = ""
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    # ------------------------------------------------------------------ derived
    @property
    def inelasticity(self) -> float:
        """q = (1 - alpha)/2 (thesis B.4)."""
        return (1.0 - self.restitution) / 2.0

    @property
    def radius(self) -> float:
        return self.diameter / 2.0

    @property
    def particle_volume(self) -> float:
        """Area (2D) or volume (3D) of one particle."""
        r = self.radius
        return math.pi * r * r if self.dimension == 2 else 4.0 / 3.0 * math.pi * r**3

    @property
    def box_volume(self) -> float:
        """The box's mean free volume: ``prod(box)``, less on each axis the mean inset of its
        vibrating plates (a plate of amplitude A moves about A inside its face)."""
        return math.prod(self.box[k] - self.plate_inset(k) for k in range(self.dimension))

    @property
    def plates(self) -> dict[str, Wall]:
        """The vibrating walls, by face."""
        return {f: w for f, w in self.walls.items() if w.kind == "vibrating"}

    def plate_inset(self, axis: int) -> float:
        """Sum of the amplitudes of the vibrating plates on ``axis`` (their mean insets)."""
        return sum(self.walls[f].amplitude for f in (f"{AXES[axis]}_low", f"{AXES[axis]}_high")
                   if f in self.walls and self.walls[f].kind == "vibrating")

    def plate_centre(self, face: str) -> float:
        """The mean position of the vibrating plate on ``face``: its amplitude A inside the face
        (``A`` on a low face, ``L - A`` on a high one), so that it sweeps ``[0, 2A]`` of the box."""
        w = self.walls[face]
        axis = AXES.index(face[0])
        return self.box[axis] - w.amplitude if face.endswith("high") else w.amplitude

    def wall_position(self, face: str, t: float) -> float:
        """Where face ``face`` (e.g. ``"z_low"``) is at time ``t``: 0 or the box length for a
        fixed wall, ``z0 + A sin(omega t + phase)`` for a plate (``z0 = A`` on the low face,
        ``L - A`` on the high face)."""
        w = self.walls.get(face)
        if w is None or w.kind != "vibrating":
            return self.box[AXES.index(face[0])] if face.endswith("high") else 0.0
        return self.plate_centre(face) + w.amplitude * math.sin(w.omega * t + w.phase)

    @property
    def packing_fraction(self) -> float:
        return self.count * self.particle_volume / self.box_volume

    #: the runaway guard's default: this many times the event rate the scene predicts
    GUARD_FACTOR = 100.0

    @property
    def energy_scale(self) -> float:
        """The largest kinetic energy per grain the scene can give, ``k_B T``: the initial and wall
        temperatures, and under gravity the fall through the box height (``m g L_z``)."""
        temps = [self.initial.get("temperature", 1.0)] + [w.temperature for w in self.walls.values()
                                                         if w.kind == "thermal"]
        fall = self.mass * self.gravity * self.box[-1] if self.gravity else 0.0
        return max(max(temps), fall, 1e-12)

    @property
    def predicted_event_rate(self) -> float:
        """Events per particle per unit time the scene predicts: Enskog's collision frequency at the
        mean packing fraction and :attr:`energy_scale` (Henderson's / Carnahan-Starling's contact
        value), plus the wall events of a dilute gas at that temperature (docs/physics.md §7)."""
        phi = min(self.packing_fraction, 0.9 if self.dimension == 2 else 0.7)
        n = self.count / self.box_volume
        T, m, s = self.energy_scale, self.mass, self.diameter
        if self.dimension == 2:
            g = (1 - 7 * phi / 16) / (1 - phi) ** 2
            pair = 2 * n * s * g * math.sqrt(math.pi * T / m)
        else:
            g = (1 - phi / 2) / (1 - phi) ** 3
            pair = 4 * n * s * s * g * math.sqrt(math.pi * T / m)
        walls = sum(2 * math.sqrt(T / (2 * math.pi * m)) / L for L, p in zip(self.box, self.periodic) if not p)
        return pair + walls

    @property
    def event_rate_limit(self) -> float:
        """The runaway guard: ``collapse.max_events_per_particle_per_time``, or
        :attr:`GUARD_FACTOR` times :attr:`predicted_event_rate`."""
        if self.max_event_rate is not None:
            return self.max_event_rate
        return self.GUARD_FACTOR * self.predicted_event_rate

    @property
    def n_snapshots(self) -> int:
        return int(round((self.end - self.equilibrate) / self.snapshot_every)) + 1

    def snapshot_time(self, k: int) -> float:
        """Time of snapshot ``k`` (k = 0 is the end of the equilibration)."""
        return self.equilibrate + k * self.snapshot_every

    def to_dict(self) -> dict:
        """The scene as a plain mapping (round-trips through :meth:`from_dict`)."""
        return copy.deepcopy(self.raw)

    def to_yaml(self) -> str:
        """The scene as YAML (what the run file stores)."""
        return yaml.dump(self.to_dict(), Dumper=_DUMPER, sort_keys=False)

    @classmethod
    def from_stored_yaml(cls, text: str) -> Scene:
        """The scene of a run file's stored :meth:`to_yaml` text (libyaml's parser where PyYAML
        has it; text that is not YAML raises PyYAML's own error, whose message says what it
        expected where)."""
        try:
            d = yaml.load(text, Loader=_LOADER)
        except yaml.YAMLError:
            d = yaml.safe_load(text)  # raises again, with PyYAML's message
        return cls.from_dict(d)

    def with_updates(self, updates: dict[str, Any]) -> Scene:
        """A new scene with the dotted-path ``updates`` applied, e.g. ``{"time.end": 200}``."""
        d = self.to_dict()
        for key, value in updates.items():
            _set_dotted(d, key, value)
        return Scene.from_dict(d)

    # ---------------------------------------------------------------- loading
    @classmethod
    def from_yaml(cls, path: str | Path) -> Scene:
        """Load and validate a scene file."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise SceneError(f"cannot read scene file {path}: {exc.strerror}") from None
        try:
            d = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise SceneError(f"{path}: not valid YAML: {exc}") from None
        if not isinstance(d, dict):
            raise SceneError(f"{path}: a scene must be a YAML mapping")
        try:
            return cls.from_dict(d)
        except SceneError as exc:
            raise SceneError(f"{path}: {exc}") from None

    @classmethod
    def from_dict(cls, d: dict) -> Scene:
        """Validate a mapping ``d`` and build the scene (numpy scalars and arrays count as numbers and lists)."""
        d = _plain(copy.deepcopy(d))
        _check_keys(
            d, "",
            {"name", "dimension", "box", "particles", "time"},
            {"periodic", "restitution", "inelasticity", "walls", "initial", "log_events",
             "collapse", "gravity", "description", "engine", "snapshot_precision"},
        )
        name = d["name"]
        if not isinstance(name, str) or not name:
            raise _err("name", f"must be a non-empty string, got {name!r}")
        dim = _integer(d, "dimension", "")
        if dim not in (2, 3) or isinstance(dim, bool):
            raise _err("dimension", f"must be 2 or 3, got {dim!r}")

        box = d["box"]
        if not isinstance(box, (list, tuple)) or len(box) != dim:
            raise _err("box", f"must be a list of {dim} lengths, got {box!r}")
        box_t = []
        for k, v in enumerate(box):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise _err(f"box[{k}]", f"must be a positive length, got {v!r}")
            box_t.append(float(v))

        periodic = d.get("periodic", [False] * dim)
        if (not isinstance(periodic, (list, tuple)) or len(periodic) != dim
                or not all(isinstance(p, bool) for p in periodic)):
            raise _err("periodic", f"must be a list of {dim} booleans, got {periodic!r}")
        periodic = tuple(periodic)

        p = _check_keys(d["particles"], "particles", {"count", "diameter"}, {"mass"})
        count = _integer(p, "count", "particles", minimum=1)
        diameter = _number(p, "diameter", "particles", positive=True)
        mass = _number(p, "mass", "particles", default=1.0, positive=True)

        if "restitution" in d and "inelasticity" in d:
            raise _err("restitution", "give either restitution (alpha) or inelasticity "
                       "(q = (1 - alpha)/2), not both")
        if "inelasticity" in d:
            q = _number(d, "inelasticity", "", lo=0.0, hi=0.5)
            alpha = 1.0 - 2.0 * q
        else:
            alpha = _number(d, "restitution", "", default=1.0, lo=0.0, hi=1.0)

        gravity = _number(d, "gravity", "", default=0.0, nonneg=True)
        if gravity > 0 and periodic[-1]:
            raise _err("gravity", f"acts along -{AXES[dim - 1]}, which must have walls, "
                       f"but periodic[{dim - 1}] is true")

        walls_in = d.get("walls", {}) or {}
        if not isinstance(walls_in, dict):
            raise _err("walls", f"must be a mapping of faces, got {walls_in!r}")
        faces = FACES[: 2 * dim]
        walls: dict[str, Wall] = {}
        for face in walls_in:
            if face not in faces:
                close = difflib.get_close_matches(str(face), faces, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise _err(f"walls.{face}", f"unknown face{hint}; faces: {', '.join(faces)}")
        for k in range(dim):
            for side in ("low", "high"):
                face = f"{AXES[k]}_{side}"
                if periodic[k]:
                    if face in walls_in:
                        raise _err(f"walls.{face}", f"axis {AXES[k]} is periodic, so it "
                                   "has no walls")
                    continue
                if face not in walls_in:
                    raise _err(f"walls.{face}", f"axis {AXES[k]} is not periodic, so face "
                               f"{face} needs a wall (kind: hard, thermal or vibrating)")
                walls[face] = _parse_wall(walls_in[face], f"walls.{face}")

        init = _check_keys(d.get("initial", {"kind": "lattice"}), "initial", {"kind"},
                           {"temperature", "seed", "positions", "velocities"})
        kind = init["kind"]
        if kind not in ("lattice", "random", "disordered", "explicit"):
            raise _err("initial.kind", f"must be lattice, random, disordered or explicit, got {kind!r}")
        t_init = _number(init, "temperature", "initial", default=1.0, nonneg=True)
        seed = _integer(init, "seed", "initial", default=1, minimum=0)
        initial: dict[str, Any] = {"kind": kind, "temperature": t_init, "seed": seed}
        if kind == "explicit":
            initial.update(_parse_explicit(init, count, dim))
        elif "positions" in init or "velocities" in init:
            raise _err("initial.positions", "positions/velocities are only read with "
                       "kind: explicit")

        tm = _check_keys(d["time"], "time", {"end", "snapshot_every"},
                         {"equilibrate", "checkpoint_every"})
        equilibrate = _number(tm, "equilibrate", "time", default=0.0, nonneg=True)
        end = _number(tm, "end", "time", positive=True)
        dt = _number(tm, "snapshot_every", "time", positive=True)
        if end <= equilibrate:
            raise _err("time.end", f"must be after time.equilibrate ({equilibrate}), got {end}")
        n_int = (end - equilibrate) / dt
        if abs(n_int - round(n_int)) > 1e-6 * max(1.0, n_int):
            raise _err("time.snapshot_every", f"must divide end - equilibrate = "
                       f"{end - equilibrate} into whole intervals, got {dt}")
        n_int = int(round(n_int))
        ck_default = dt * max(1, n_int // 20)
        checkpoint_every = _number(tm, "checkpoint_every", "time", default=ck_default,
                                   positive=True)
        ratio = checkpoint_every / dt
        if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
            raise _err("time.checkpoint_every", f"must be a whole multiple of "
                       f"time.snapshot_every ({dt}), got {checkpoint_every}")

        log_events = _boolean(d, "log_events", "", True)
        precision = d.get("snapshot_precision", "float64")
        if precision not in ("float64", "float32"):
            raise _err("snapshot_precision", f"must be float64 or float32, got {precision!r}")
        col = _check_keys(d.get("collapse", {}) or {}, "collapse", set(),
                          {"tc", "elastic_below", "max_events_per_particle_per_time"})
        tc = _number(col, "tc", "collapse", default=0.0, nonneg=True)
        elastic_below = _number(col, "elastic_below", "collapse", default=0.0, nonneg=True)
        max_rate = (_number(col, "max_events_per_particle_per_time", "collapse", positive=True)
                    if "max_events_per_particle_per_time" in col else None)
        eng = _check_keys(d.get("engine", {}) or {}, "engine", set(), {"shell"})
        if eng.get("shell", "auto") == "auto":
            shell = None
        else:
            shell = _number(eng, "shell", "engine", lo=0.05, hi=2.0)
        description = d.get("description", "")
        if not isinstance(description, str):
            raise _err("description", f"must be a string, got {description!r}")

        scene = cls(
            name=name, dimension=dim, box=tuple(box_t), periodic=periodic, count=count,
            diameter=diameter, mass=mass, restitution=alpha, walls=walls, gravity=gravity,
            initial=initial, equilibrate=equilibrate, end=end, snapshot_every=dt,
            checkpoint_every=checkpoint_every, log_events=log_events, tc=tc, elastic_below=elastic_below,
            max_event_rate=max_rate, shell=shell, snapshot_precision=precision, description=description, raw=d,
        )
        scene._check_fits()
        return scene

    def _check_plates(self) -> None:
        """A plate needs the gap it leaves the grains to stay wider than a diameter at all times."""
        for k in range(self.dimension):
            lo, hi = self.walls.get(f"{AXES[k]}_low"), self.walls.get(f"{AXES[k]}_high")
            if not any(w is not None and w.kind == "vibrating" for w in (lo, hi)):
                continue
            gap = _plate_gap(lo, hi, self.box[k])
            if gap <= self.diameter:
                face = f"{AXES[k]}_high" if hi is not None and hi.kind == "vibrating" else f"{AXES[k]}_low"
                raise _err(f"walls.{face}.amplitude", f"the plates on axis {AXES[k]} come within {gap:.6g} of "
                           f"each other (box[{k}] = {self.box[k]:g}; a plate of amplitude A sweeps [0, 2A] "
                           f"inside its face), which leaves no room for a grain of diameter {self.diameter:g}: "
                           "use smaller amplitudes, a longer box, or plates moving together (equal omega and "
                           "phase)")

    def _check_fits(self) -> None:
        d = self.dimension
        for k in range(d):
            if self.box[k] < self.diameter:
                raise _err(f"box[{k}]", f"{self.box[k]} is smaller than one diameter "
                           f"({self.diameter})")
            if self.periodic[k] and self.box[k] <= 2.0 * self.diameter:
                raise _err(f"box[{k}]", f"a periodic axis must be longer than two "
                           f"diameters ({2 * self.diameter}), got {self.box[k]}")
        self._check_plates()
        phi = self.packing_fraction
        if phi >= MAX_PACKING[d]:
            raise _err("particles.count", f"{self.count} particles of diameter "
                       f"{self.diameter} fill phi = {phi:.4f} of the box, beyond the densest "
                       f"packing ({MAX_PACKING[d]:.4f}); use fewer particles or a larger box")
        if self.initial["kind"] == "random" and phi > MAX_RANDOM_PACKING[d]:
            raise _err("initial.kind", f"random insertion is for dilute systems "
                       f"(phi <= {MAX_RANDOM_PACKING[d]}), this scene has phi = {phi:.3f}; "
                       "use kind: disordered or lattice")
        if self.initial["kind"] == "disordered" and phi > MAX_DISORDERED_PACKING[d]:
            raise _err("initial.kind", f"a disordered start is for phi <= {MAX_DISORDERED_PACKING[d]} "
                       f"(random close packing lies near), this scene has phi = {phi:.3f}; use kind: lattice")


def _plate_gap(lo: Wall | None, hi: Wall | None, length: float) -> float:
    """The least distance between the two faces of an axis of ``length`` over all times."""
    a_lo = lo.amplitude if lo is not None and lo.kind == "vibrating" else 0.0
    a_hi = hi.amplitude if hi is not None and hi.kind == "vibrating" else 0.0
    if (a_lo and a_hi and lo.omega == hi.omega and math.remainder(lo.phase - hi.phase, 2 * math.pi) == 0.0):
        # moving together: the gap L - a_lo - a_hi + (a_hi - a_lo) sin(.) is least at |a_hi - a_lo|
        return length - a_lo - a_hi - abs(a_hi - a_lo)
    return length - 2.0 * a_lo - 2.0 * a_hi  # their extremes can meet


def _parse_wall(w: Any, path: str) -> Wall:
    _check_keys(w, path, {"kind"}, {"temperature", "restitution", "tangential",
                                    "amplitude", "omega", "phase"})
    kind = w["kind"]
    if kind not in ("hard", "thermal", "vibrating"):
        raise _err(f"{path}.kind", f"must be hard, thermal or vibrating, got {kind!r}")
    if kind == "thermal":
        if "temperature" not in w:
            raise _err(f"{path}.temperature", "a thermal wall needs a temperature")
        temp = _number(w, "temperature", path, positive=True)
        tang = w.get("tangential", "keep")
        if tang not in ("keep", "diffusive"):
            raise _err(f"{path}.tangential", f"must be keep or diffusive, got {tang!r}")
        for key in ("restitution", "amplitude", "omega", "phase"):
            if key in w:
                raise _err(f"{path}.{key}", "is not a property of a thermal wall")
        return Wall(kind="thermal", temperature=temp, tangential=tang)
    if kind == "vibrating":
        for key in ("temperature", "tangential"):
            if key in w:
                raise _err(f"{path}.{key}", "is not a property of a vibrating wall")
        for key in ("amplitude", "omega"):
            if key not in w:
                raise _err(f"{path}.{key}", "a vibrating wall needs an amplitude and an omega "
                           "(angular frequency)")
        amp = _number(w, "amplitude", path, positive=True)
        omega = _number(w, "omega", path, positive=True)
        phase = _number(w, "phase", path, default=0.0)
        alpha = _number(w, "restitution", path, default=1.0, lo=0.0, hi=1.0)
        return Wall(kind="vibrating", restitution=alpha, amplitude=amp, omega=omega, phase=phase)
    for key in ("temperature", "tangential", "amplitude", "omega", "phase"):
        if key in w:
            raise _err(f"{path}.{key}", "is not a property of a hard wall")
    alpha = _number(w, "restitution", path, default=1.0, lo=0.0, hi=1.0)
    return Wall(kind="hard", restitution=alpha)


def _parse_explicit(init: dict, count: int, dim: int) -> dict:
    out = {}
    for key in ("positions", "velocities"):
        if key not in init:
            raise _err(f"initial.{key}", "is required with kind: explicit")
        arr = init[key]
        if not isinstance(arr, (list, tuple)) or len(arr) != count:
            raise _err(f"initial.{key}", f"must list {count} vectors (particles.count), "
                       f"got {len(arr) if isinstance(arr, (list, tuple)) else arr!r}")
        rows = []
        for n, row in enumerate(arr):
            if (not isinstance(row, (list, tuple)) or len(row) != dim
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                               and math.isfinite(x) for x in row)):
                raise _err(f"initial.{key}[{n}]", f"must be {dim} finite numbers, got {row!r}")
            rows.append([float(x) for x in row])
        out[key] = rows
    return out


def _set_dotted(d: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    cur = d
    for p in parts[:-1]:
        if p not in cur or not isinstance(cur[p], dict):
            cur[p] = {}
        cur = cur[p]
    cur[parts[-1]] = value


def parse_set(items: list[str]) -> dict[str, Any]:
    """Parse ``key=value`` strings (values in YAML syntax) into an update mapping."""
    out = {}
    for item in items:
        if "=" not in item:
            raise SceneError(f"--set {item!r}: expected key=value, e.g. time.end=200")
        key, value = item.split("=", 1)
        out[key.strip()] = yaml.safe_load(value)
    return out


def embedded_scenes() -> dict[str, Path]:
    """Names and paths of the scenes shipped with granpost."""
    base = resources.files("granpost") / "scenes"
    return {p.name[:-5]: Path(str(p)) for p in sorted(base.iterdir(), key=lambda p: p.name)
            if p.name.endswith(".yaml")}


def load_scene(name_or_path: str | Path | Scene | dict) -> Scene:
    """A scene from ``name_or_path``: an embedded name, a YAML path, a mapping or a Scene."""
    if isinstance(name_or_path, Scene):
        return name_or_path
    if isinstance(name_or_path, dict):
        return Scene.from_dict(name_or_path)
    s = str(name_or_path)
    scenes = embedded_scenes()
    if s in scenes:
        return Scene.from_yaml(scenes[s])
    p = Path(s)
    if p.exists():
        return Scene.from_yaml(p)
    close = difflib.get_close_matches(s, list(scenes), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise SceneError(f"no scene file or embedded scene named {s!r}{hint} "
                     f"(embedded: {', '.join(scenes)})")
