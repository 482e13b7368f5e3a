rule simulate:
    output:
        "results/simulate/{scene}.h5md",
    log:
        "logs/simulate/{scene}.log",
    params:
        updates=lambda wc: config.get("overrides", {}).get(wc.scene, {}),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    script:
        "../scripts/simulate.py"
