# granpost workflow: simulate -> coarse_grain -> figures (+ benchmarks).
#   snakemake -c2                 every figure of the thesis's chapters 2, 4 and 5
#   snakemake -c2 fig_4_27        one figure
#   snakemake -c2 crosscheck      the LAMMPS cross-check's figure and table
#   snakemake --report results/report.html
#   snakemake --profile profiles/slurm --jobs 50    on a cluster
configfile: "config/config.yaml"


wildcard_constraints:
    run="[A-Za-z0-9_-]+",
    k=r"\d+",
    n=r"\d+",


include: "workflow/rules/common.smk"
include: "workflow/rules/simulate.smk"
include: "workflow/rules/coarse_grain.smk"
include: "workflow/rules/figures.smk"
include: "workflow/rules/crosscheck.smk"
include: "workflow/rules/structure.smk"
include: "workflow/rules/benchmarks.smk"


rule all:
    default_target: True
    input:
        expand("results/figures/{name}.png", name=FIGURES),
        expand("results/coarse_grain/{run}.nc", run=RUNS),
        ["results/figures/fig_crosscheck.png", "results/crosscheck/crosscheck.csv"] if CROSSCHECK else [],
        ["results/figures/fig_structure.png"] if ST_RUNS else [],
