rule benchmarks:
    """The generator, geometry, coarse-graining and pressure benchmarks, and a cost-versus-error figure."""
    output:
        generator="results/benchmarks/generator.json",
        geometry="results/benchmarks/geometry.json",
        coarse_grain="results/benchmarks/coarse_grain.json",
        pressure="results/benchmarks/pressure.json",
        figure=report("results/benchmarks/cost_vs_error.png", caption="../report/cost_vs_error.rst", category="benchmarks"),
    log:
        "logs/benchmarks/benchmarks.log",
    threads: 2
    conda:
        "../envs/granpost.yaml"
    resources:
        mem_mb=8000,
        runtime=120,
    script:
        "../scripts/benchmarks.py"
