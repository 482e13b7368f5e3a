# granpost workflow: simulate -> coarse_grain -> figures (stages arrive with their issues).
# For now the workflow runs the generator on the scenes listed in config/config.yaml.
configfile: "config/config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/simulate.smk"


rule all:
    default_target: True
    input:
        expand("results/simulate/{scene}.h5md", scene=config["scenes"]),
