# Stage 3: one rule per thesis figure, named after it (snakemake fig_4_27).
for _name in FIGURES:

    rule:
        name:
            _name
        input:
            **figure_inputs(_name),
        output:
            png=report(
                f"results/figures/{_name}.png",
                caption=str(CAPTIONS[_name].resolve()),
                category=(f"chapter {_name.split('_')[1]}" if _name.split("_")[1].isdigit()
                          else f"appendix {_name.split('_')[1]}"),
            ),
            data=f"results/figures/{_name}.nc",
        log:
            f"logs/figures/{_name}.log",
        params:
            name=_name,
            overrides=figure_overrides(_name),
        threads: 1
        conda:
            "../envs/granpost.yaml"
        resources:
            mem_mb=2000,
            runtime=20,
        script:
            "../scripts/figure.py"
