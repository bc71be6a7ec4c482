# Local runs: `snakemake --profile profiles/default` (what `make run` uses).
cores: 2
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
default-resources:
  mem_mb: 2000
  runtime: 30
