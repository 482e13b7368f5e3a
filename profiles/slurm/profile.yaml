# Snakemake 9 profile for a SLURM cluster (snakemake-executor-plugin-slurm):
#   pip install snakemake-executor-plugin-slurm
#   snakemake --profile profiles/slurm --jobs 50
# Every rule declares threads, mem_mb and runtime (minutes); set your account/partition here.
executor: slurm
jobs: 50
latency-wait: 60
retries: 1
keep-going: true
printshellcmds: true
default-resources:
  slurm_partition: "normal"
  slurm_account: ""
  mem_mb: 2000
  runtime: 60
  cpus_per_task: 1
