from snakemake.utils import validate

from granpost.figures import SPECS as FIGURE_SPECS


validate(config, schema="../schemas/config.schema.yaml")

FIGURES = sorted(FIGURE_SPECS, key=lambda n: tuple(int(x) for x in n.split("_")[1:]))
CHUNKS = int(config.get("chunks", 1))


def run_config(run):
    if run not in config["runs"]:
        raise ValueError(f"config: no run named {run!r} under runs (have {', '.join(config['runs'])})")
    return config["runs"][run]


def cells_of(run):
    return run_config(run).get("cells", config["cells"])


def quantities_of(run):
    return run_config(run).get("quantities", config["quantities"])


def figure_inputs(name):
    """The files a figure reads, by the keys granpost.figures expects."""
    out = {}
    for key in FIGURE_SPECS[name]["inputs"]:
        if key == "grids":
            out[key] = expand("results/coarse_grain/grids/main_{n}.nc", n=config["pressure_grids"])
        elif key == "dt":
            out[key] = expand("results/coarse_grain/dt/main_step{k}.nc", k=config["dt_steps"])
        elif key.startswith("run_"):
            out[key] = f"results/simulate/{key[4:]}.h5md"
        else:
            out[key] = f"results/coarse_grain/{key}.nc"
    return out
