"""Command line: ``granpost scenes | simulate | info | check | coarse-grain``."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

from ._version import __version__
from .coarse.plan import QUANTITIES


def _terminate(signum, _frame):
    # no unwinding from an arbitrary point (it could leave a library's lock held and hang the
    # exit): delete this process's temporaries and locks and leave; a run file is as readable
    # as after a kill, and --resume continues it
    from ._files import remove_pending

    remove_pending()
    os._exit(128 + signum)


def _cmd_scenes(_args) -> int:
    from .scene import Scene, embedded_scenes

    for name, path in embedded_scenes().items():
        sc = Scene.from_yaml(path)
        desc = sc.description.strip().splitlines()[0] if sc.description else ""
        print(f"{name:<28} {sc.dimension}D N={sc.count:<6} phi={sc.packing_fraction:.3f}  {desc}")
    return 0


def _cmd_simulate(args) -> int:
    from .scene import load_scene, parse_set
    from .generate import simulate

    scene = load_scene(args.scene)
    updates = parse_set(args.set or [])
    out = args.out or f"results/simulate/{scene.name}.h5md"
    summary = simulate(scene, out, resume=args.resume, progress=not args.quiet,
                       updates=updates, overwrite=args.overwrite)
    print(summary)
    return 0


def _cmd_lammps(args) -> int:
    from .lammps import SoftSpheres, run_lammps
    from .scene import load_scene, parse_set

    scene = load_scene(args.scene)
    updates = parse_set(args.set or [])
    if updates:
        scene = scene.with_updates(updates)
    out = args.out or f"results/lammps/{scene.name}.h5md"
    soft = SoftSpheres(contact_time=args.contact_time, steps_per_contact=args.steps_per_contact)
    print(run_lammps(scene, out, soft=soft, ranks=args.ranks, overwrite=args.overwrite, progress=not args.quiet))
    return 0


def _cmd_info(args) -> int:
    from .io import open_run

    run = open_run(args.run)
    print(run)
    for k in ("n_collisions", "n_wall_events", "temperature", "pressure_virial",
              "compressibility", "wall_time"):
        if k in run.attrs:
            print(f"  {k}: {run.attrs[k]}")
    return 0


def _cmd_check(args) -> int:
    from .check import verify_run

    print(verify_run(args.run, progress=not args.quiet))
    return 0


def _slice(text: str | None):
    if not text:
        return None
    try:
        parts = [int(p) if p else None for p in text.split(":")]
    except ValueError:
        raise SystemExit(f"granpost: error: --snapshots: expected START:STOP[:STEP], got {text!r}") from None
    if len(parts) not in (2, 3):
        raise SystemExit(f"granpost: error: --snapshots: expected START:STOP[:STEP], got {text!r}")
    return slice(*parts)


def _flag(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "p"):
        return True
    if text.lower() in ("0", "false", "no", "f"):
        return False
    from .coarse import CoarseGrainError

    raise CoarseGrainError(f"--periodic: expected 1 or 0 per axis, got {text!r}")


def _cmd_coarse_grain(args) -> int:
    from .coarse import coarse_grain_to_netcdf

    out = args.out or f"results/coarse_grain/{__import__('pathlib').Path(args.run).stem}.nc"
    path = coarse_grain_to_netcdf(args.run, out, args.cells, args.quantities, estimator=args.estimator,
                                  kernel=args.kernel, snapshots=_slice(args.snapshots), chunk=args.chunk,
                                  progress=not args.quiet, threads=args.threads, overwrite=args.overwrite,
                                  dt=args.dt, dimension=args.dimension, diameter=args.diameter,
                                  format=args.format, topology=args.topology, box=args.box,
                                  periodic=None if args.periodic is None else [_flag(x) for x in args.periodic])
    print(f"wrote {path}")
    return 0


def main(argv=None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit status (2: bad input)."""
    parser = argparse.ArgumentParser(
        prog="granpost", description="Event-driven granular simulations and coarse-grained fields.")
    parser.add_argument("--version", action="version", version=f"granpost {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("scenes", help="list the embedded scenes")
    p.set_defaults(func=_cmd_scenes)

    p = sub.add_parser("simulate", help="run a scene (embedded name or YAML file)")
    p.add_argument("scene", help="embedded scene name or path to a scene YAML file")
    p.add_argument("--out", help="run file to write (default results/simulate/NAME.h5md)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set time.end=200 (repeatable)")
    p.add_argument("--resume", action="store_true",
                   help="continue a killed run from its checkpoint (OUT.ckpt)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("lammps", help="run a scene as LAMMPS soft spheres (the cross-check; needs granpost[lammps])")
    p.add_argument("scene", help="embedded scene name or path to a scene YAML file")
    p.add_argument("--out", help="run file to write (default results/lammps/NAME.h5md)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set time.end=200 (repeatable)")
    p.add_argument("--contact-time", type=float, default=1e-3, help="duration of a contact t_c (default 1e-3)")
    p.add_argument("--steps-per-contact", type=int, default=25, help="time steps per contact (default 25)")
    p.add_argument("--ranks", type=int, default=1, help="MPI ranks (default 1; more run under MPICH's mpiexec)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_lammps)

    p = sub.add_parser("info", help="describe a run file")
    p.add_argument("run")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("check", help="verify a run file end to end (every chunk, the counts, the event log)")
    p.add_argument("run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("coarse-grain", help="coarse-grain a run into a netCDF file of cell fields")
    p.add_argument("run", help="run file (RUN.h5md), LAMMPS text dump, or any trajectory MDAnalysis reads")
    p.add_argument("--format", help="MDAnalysis's format of the trajectory (e.g. XYZ, H5MD, GSD)")
    p.add_argument("--topology", help="MDAnalysis's topology file for the trajectory")
    p.add_argument("--box", type=float, nargs="+", metavar="L", help="box lengths, where the trajectory has none")
    p.add_argument("--periodic", nargs="+", metavar="0|1", help="periodic axes, e.g. --periodic 1 0 (default: "
                   "a dump's boundary flags, else every axis)")
    p.add_argument("--dt", type=float, help="a LAMMPS dump's timestep (time = timestep x dt)")
    p.add_argument("--dimension", help="a LAMMPS dump's dimension, 2 or 3 (default: 2 if every z is equal)")
    p.add_argument("--diameter", type=float, help="grain diameter, for a dump without a radius/diameter column")
    p.add_argument("--cells", type=int, nargs="+", required=True, metavar="N",
                   help="cells per axis, e.g. --cells 19 19")
    p.add_argument("--quantities", default="fields",
                   help="comma-separated, any of: " + ", ".join(QUANTITIES) + " (default fields)")
    p.add_argument("--estimator", default="exact", choices=["exact", "euler", "both"],
                   help="time integrals of the balance terms (default exact)")
    p.add_argument("--kernel", default="volume", choices=["volume", "point", "both"],
                   help="how a grain is spread over cells (default volume)")
    p.add_argument("--snapshots", help="START:STOP[:STEP] of the snapshots (a time chunk, or every k-th)")
    p.add_argument("--chunk", type=int, default=256, help="snapshots held in memory at a time")
    p.add_argument("--threads", type=int, help="cores: 2 or more coarse-grain time chunks side by side, one "
                   "thread each (default: the parallel kernels' threads, the cores)")
    p.add_argument("--out", help="netCDF file to write (default results/coarse_grain/RUN.nc)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing netCDF file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_coarse_grain)

    args = parser.parse_args(argv)
    from ._files import OutputError
    from .limits import ResourceError
    from .coarse import CoarseGrainError
    from .engine import EngineError
    from .io import RunFileError
    from .lammps import LammpsError
    from .scene import SceneError

    # a SIGTERM (a scheduler's kill, `timeout`): temporary files and locks are removed
    previous = signal.signal(signal.SIGTERM, _terminate) if threading.current_thread() is threading.main_thread() else None
    try:
        return args.func(args)
    except (SceneError, EngineError, RunFileError, CoarseGrainError, OutputError, ResourceError,
            LammpsError) as exc:
        print(f"granpost: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
