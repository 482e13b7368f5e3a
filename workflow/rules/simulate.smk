rule simulate:
    """Stage 1: one event-driven run (snapshots + full event log) per configured run."""
    output:
        "results/simulate/{run}.h5md",
    log:
        "logs/simulate/{run}.log",
    params:
        scene=lambda wc: run_config(wc.run)["scene"],
        updates=lambda wc: run_config(wc.run).get("set", {}),
    threads: 1
    conda:
        "../envs/granpost.yaml"
    resources:
        mem_mb=2000,
        runtime=120,
    script:
        "../scripts/simulate.py"
