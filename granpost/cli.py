"""Command line: ``granpost scenes``, ``granpost simulate``, ``granpost info``."""

from __future__ import annotations

import argparse
import sys

from . import __version__


def _cmd_scenes(args) -> int:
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
                       updates=updates)
    print(summary)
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


def main(argv=None) -> int:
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
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("info", help="describe a run file")
    p.add_argument("run")
    p.set_defaults(func=_cmd_info)

    args = parser.parse_args(argv)
    from .engine import EngineError
    from .io import RunFileError
    from .scene import SceneError

    try:
        return args.func(args)
    except (SceneError, EngineError, RunFileError) as exc:
        print(f"granpost: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
