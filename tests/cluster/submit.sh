#!/bin/bash
# Submit command of the cluster-generic executor in the tests (as in that plugin's own tests):
# run the job script (the last argument) as its own background process, like a scheduler
# would, and print a job id. Snakemake then waits for the job's "finished" marker file.
# With SUBMIT_LOG set, one line per job (job script name, process id) is appended to it.
jobscript="${@: -1}"
nohup bash "$jobscript" > "$jobscript.out" 2>&1 &
pid=$!
if [ -n "$SUBMIT_LOG" ]; then echo "$(basename "$jobscript") $pid" >> "$SUBMIT_LOG"; fi
echo "$pid"
