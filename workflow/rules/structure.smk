# The static structure factor (thesis appendix C; granpost.structure) of configured runs, and
# its figure: one panel per run.
STRUCTURE = config.get("structure") or {}
ST_RUNS = [RUN_ALIAS.get(r, r) for r in STRUCTURE.get("runs", [])]


rule structure:
    """S(k) with the point and the volume kernel of one run."""
    input:
        "results/simulate/{run}.h5md",
    output:
        "results/structure/{run}.nc",
    log:
        "logs/structure/{run}.log",
    params:
        kmax=STRUCTURE.get("kmax", 10.0),
    threads: 1
    conda:
        "../envs/granpost.yaml"
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/structure.py"


rule fig_structure:
    """The structure factors of the configured runs, one panel each."""
    input:
        expand("results/structure/{run}.nc", run=ST_RUNS),
    output:
        report("results/figures/fig_structure.png", category="appendix C", caption="../report/structure.rst"),
    log:
        "logs/figures/fig_structure.log",
    params:
        titles=[f"{RUNS[r]['scene']} ({r})" for r in ST_RUNS],
    threads: 1
    conda:
        "../envs/granpost.yaml"
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/structure.py"
