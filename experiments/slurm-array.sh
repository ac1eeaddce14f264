#!/bin/bash
# One Slurm array task per run of a manifest. Every run is a plain deterministic command with its
# own directory, so tasks are independent; a task that is preempted and requeued resumes from its
# newest checkpoint, and a task whose run is already complete exits at once.
#
#   sbatch --array=0-29 experiments/slurm-array.sh experiments/paper-5seed-5000.toml
#
# (0-29: the 30 runs of the five-seed manifest; `host-trainer sweep FILE --dry-run` lists them
# with their indices.) Run it from the repository root so runs_dir resolves the same way as on
# a workstation: a task starts in the directory sbatch was called from, and writes its
# slurm-<job>_<task>.out there. `host-trainer` must be on the PATH sbatch is called with (sbatch
# passes the caller's environment on by default; at a site that sets SBATCH_EXPORT=NONE, submit
# with --export=ALL or --export=ALL,PATH=<dir of host-trainer>:$PATH). Options on the sbatch
# command line override the #SBATCH lines below (e.g. --mem, --time, --partition).
# host-trainer/tests/slurm_cluster.rs runs this script on a single-node Slurm and checks that
# the array's runs and report equal those of `host-trainer sweep MANIFEST --jobs 1`.
#SBATCH --job-name=mambpo-sweep
#SBATCH --cpus-per-task=1
#SBATCH --mem=4G
#SBATCH --time=48:00:00
#SBATCH --requeue
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
manifest="${1:?usage: sbatch --array=0-N experiments/slurm-array.sh MANIFEST.toml}"
exec host-trainer sweep "$manifest" --index "${SLURM_ARRAY_TASK_ID:?not inside a Slurm array job}" --jobs 1
