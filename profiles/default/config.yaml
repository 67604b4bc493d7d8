# Default Snakemake profile (picked up automatically from profiles/default beside the Snakefile).
cores: 2                 # the machine this project targets; override with --cores
show-failed-logs: true   # print a failed job's log: bad-input errors name the file and problem
rerun-incomplete: true   # after a kill, redo the jobs that were running instead of stopping
