from pathlib import Path

from snakemake.utils import validate

from granpost.config import check_config, run_note
from granpost.figures.specs import DT_RUN, GK_RUN, GRIDS_RUN, SPECS as FIGURE_SPECS, write_captions


validate(config, schema="../schemas/config.schema.yaml")


def _input_run(key):
    """The configured run behind a figure's input key (a run, run_NAME, or a series of one run)."""
    return {"grids": GRIDS_RUN, "dt": DT_RUN, "gk_grids": GK_RUN}.get(key) or (key[4:] if key.startswith("run_") else key)


def _figure_runs():
    """(run, figure) for every run a figure reads."""
    for name, spec in FIGURE_SPECS.items():
        for key in spec["inputs"]:
            yield _input_run(key), name


# scenes, `set:` keys, cells against the dimension, run names: at load time (snakemake -n)
check_config(config, _figure_runs())

# in the thesis's order: chapters by number, then the appendices (fig_B_1 after fig_7_26)
FIGURES = sorted(FIGURE_SPECS, key=lambda n: tuple(int(x) if x.isdigit() else 100 + ord(x) for x in n.split("_")[1:]))
CHUNKS = int(config.get("chunks", 1))


def _expand_runs(runs):
    """One run per entry, or per seed: `seeds: [1, 2, 3]` makes runs NAME_s1, NAME_s2, ...
    (independent jobs); the figures read the first seed's run under the entry's name."""
    out, alias = {}, {}
    for name, r in runs.items():
        seeds = r.get("seeds")
        if not seeds:
            out[name], alias[name] = r, name
            continue
        for s in seeds:
            rr = {k: v for k, v in r.items() if k != "seeds"}
            rr["set"] = dict(r.get("set", {}), **{"initial.seed": int(s)})
            out[f"{name}_s{s}"] = rr
        alias[name] = f"{name}_s{seeds[0]}"
    return out, alias


RUNS, RUN_ALIAS = _expand_runs(config["runs"])


_NOTES = {}


def _figure_note(name):
    """The caption's sentence on what this configuration ran for figure ``name``: each run's
    system, cells and time window (granpost.config.run_note, once per run and cells)."""
    series = {"grids": "pressure_grids", "gk_grids": "gk_grids"}
    notes = []
    for key in FIGURE_SPECS[name]["inputs"]:
        if key in series:
            cells = "n x n cells, n in " + ", ".join(map(str, config[series[key]]))
        else:
            cells = "snapshots" if key.startswith("run_") else None
        run = _input_run(key)
        if (run, cells) not in _NOTES:
            _NOTES[run, cells] = run_note(config, run, cells)
        if _NOTES[run, cells] not in notes:
            notes.append(_NOTES[run, cells])
    return " ".join(notes)


# the report's captions come from granpost.figures.specs, the one place they are written, with
# what this configuration ran
CAPTIONS = write_captions(Path(workflow.basedir) / "results" / "report" / "captions",
                          {name: _figure_note(name) for name in FIGURE_SPECS})


def run_config(run):
    if run not in RUNS:
        raise ValueError(f"config: no run named {run!r} under runs (have {', '.join(RUNS)})")
    return RUNS[run]


def cells_of(run):
    return run_config(run).get("cells", config["cells"])


def quantities_of(run):
    return run_config(run).get("quantities", config["quantities"])


def figure_overrides(name):
    """What a figure takes from the configuration: the cells of the run whose grid it draws."""
    spec = FIGURE_SPECS[name]
    return {"cells": [int(c) for c in cells_of(RUN_ALIAS[spec["grid"]])]} if "grid" in spec else {}


def figure_inputs(name):
    """The files a figure reads, by the keys granpost.figures expects."""
    out = {}
    for key in FIGURE_SPECS[name]["inputs"]:
        if key == "grids":
            out[key] = expand("results/coarse_grain/grids/{run}_{n}.nc", run=RUN_ALIAS[GRIDS_RUN],
                              n=config["pressure_grids"])
        elif key == "gk_grids":
            out[key] = expand("results/coarse_grain/grids/{run}_{n}.nc", run=RUN_ALIAS[GK_RUN],
                              n=config["gk_grids"])
        elif key == "dt":
            out[key] = expand("results/coarse_grain/dt/{run}_step{k}.nc", run=RUN_ALIAS[DT_RUN],
                              k=config["dt_steps"])
        elif key.startswith("run_"):
            out[key] = f"results/simulate/{RUN_ALIAS[key[4:]]}.h5md"
        else:
            out[key] = f"results/coarse_grain/{RUN_ALIAS[key]}.nc"
    return out
