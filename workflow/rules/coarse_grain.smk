rule coarse_grain_chunk:
    """Stage 2: one time chunk of a run on its grid (independent jobs: a long run splits)."""
    input:
        "results/simulate/{run}.h5md",
    output:
        temp("results/coarse_grain/chunks/{run}_{k}.nc"),
    log:
        "logs/coarse_grain/{run}_{k}.log",
    params:
        cells=lambda wc: cells_of(wc.run),
        quantities=lambda wc: quantities_of(wc.run),
        chunks=CHUNKS,
    threads: 2
    conda:
        "../envs/granpost.yaml"
    resources:
        mem_mb=4000,
        runtime=120,
    script:
        "../scripts/coarse_grain.py"


rule coarse_grain:
    """Stage 2: the run's fields, balances, temperatures and stresses (chunks joined)."""
    input:
        expand("results/coarse_grain/chunks/{{run}}_{k}.nc", k=range(CHUNKS)),
    output:
        "results/coarse_grain/{run}.nc",
    log:
        "logs/coarse_grain/{run}.log",
    threads: 1
    conda:
        "../envs/granpost.yaml"
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/combine.py"


rule coarse_grain_grid:
    """Fig. 4.25: a run's stresses on n x n cells; fig. 4.31 b: the periodic run's, with its box viscosity."""
    input:
        "results/simulate/{run}.h5md",
    output:
        "results/coarse_grain/grids/{run}_{n}.nc",
    log:
        "logs/coarse_grain/grids_{run}_{n}.log",
    params:
        cells=lambda wc: [int(wc.n)] * len(cells_of(wc.run)),
        quantities=lambda wc: "pressure,viscosity" if wc.run == RUN_ALIAS.get(GK_RUN) else "pressure",
    threads: 2
    conda:
        "../envs/granpost.yaml"
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/coarse_grain.py"


rule coarse_grain_dt:
    """Figs. 4.13, 4.17, 4.20: a run's balances every k-th snapshot (both estimators)."""
    input:
        "results/simulate/{run}.h5md",
    output:
        "results/coarse_grain/dt/{run}_step{k}.nc",
    log:
        "logs/coarse_grain/dt_{run}_step{k}.log",
    params:
        cells=lambda wc: cells_of(wc.run),
        quantities="balance",
        step=lambda wc: int(wc.k),
    threads: 2
    conda:
        "../envs/granpost.yaml"
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/coarse_grain.py"
