# The LAMMPS soft-sphere cross-check (docs/lammps.md): the configured run's scene and window
# in LAMMPS at each contact time, compared with the generator's run.
#   snakemake -c2 crosscheck      the figure and the table
CROSSCHECK = config.get("crosscheck") or {}
CC_RUN = RUN_ALIAS.get(CROSSCHECK.get("run", "main"), CROSSCHECK.get("run", "main"))
CC_TIMES = [f"{float(t):g}" for t in CROSSCHECK.get("contact_times", [])]


rule lammps:
    """Stage 1b: a configured run's scene and window as a LAMMPS soft-sphere run at contact time tc."""
    output:
        "results/lammps/{run}_tc{tc}.h5md",
    log:
        "logs/lammps/{run}_tc{tc}.log",
    wildcard_constraints:
        tc=r"[0-9.e+-]+",
    params:
        scene=lambda wc: run_config(wc.run)["scene"],
        updates=lambda wc: run_config(wc.run).get("set", {}),
        contact_time=lambda wc: float(wc.tc),
        steps_per_contact=CROSSCHECK.get("steps_per_contact", 25),
    threads: CROSSCHECK.get("ranks", 1)
    conda:
        "../envs/lammps.yaml"
    resources:
        mem_mb=2000,
        runtime=240,
    script:
        "../scripts/lammps.py"


rule crosscheck_data:
    """The cross-check's dataset and the report's table (granpost.crosscheck)."""
    input:
        generator=f"results/simulate/{CC_RUN}.h5md",
        lammps=expand("results/lammps/{run}_tc{tc}.h5md", run=CC_RUN, tc=CC_TIMES),
    output:
        data="results/crosscheck/crosscheck.nc",
        table=report("results/crosscheck/crosscheck.csv", category="cross-check",
                     caption="../report/crosscheck.rst"),
    log:
        "logs/crosscheck/data.log",
    params:
        rows=CROSSCHECK.get("rows", 19),
        blocks=CROSSCHECK.get("blocks", 8),
    threads: 1
    conda:
        "../envs/granpost.yaml"
    resources:
        mem_mb=2000,
        runtime=30,
    script:
        "../scripts/crosscheck.py"


rule fig_crosscheck:
    """The cross-check figure: row profiles from both engines, convergence in t_c, run time against error."""
    input:
        "results/crosscheck/crosscheck.nc",
    output:
        report("results/figures/fig_crosscheck.png", category="cross-check", caption="../report/crosscheck.rst"),
    log:
        "logs/figures/fig_crosscheck.log",
    threads: 1
    conda:
        "../envs/granpost.yaml"
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/crosscheck.py"


localrules:
    crosscheck,


rule crosscheck:
    """Target: the cross-check's figure and table."""
    input:
        "results/figures/fig_crosscheck.png",
        "results/crosscheck/crosscheck.csv",
