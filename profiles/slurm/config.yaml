# Cluster runs with the Snakemake SLURM executor plugin (snakemake-executor-plugin-slurm, pinned in
# envs/requirements.txt): `snakemake --profile profiles/slurm --configfile config/full.yaml`.
# Each subject is its own job chain; many short per-subject preprocessing jobs are grouped so the
# scheduler is not flooded. Set your partition/account below or with --default-resources.
executor: slurm
jobs: 200
latency-wait: 60
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
default-resources:
  slurm_partition: "batch"
  slurm_account: ""
  mem_mb: 2000
  runtime: 30
  cpus_per_task: 1
# Per-rule resources: the solver rules of each study are added here with their issues.
set-resources:
  preprocess_trial:
    mem_mb: 2000
    runtime: 15
# Bundle short jobs: every preprocess job joins group "preprocess"; ten of them run per SLURM job.
groups:
  preprocess_trial: preprocess
group-components:
  preprocess: 10
