#!/bin/bash
# A jamkit study as a Slurm array job: every array task runs its share of the members
# (task I of C runs members I, I+C, I+2C, … of the study's fixed order) into one shared
# output directory, then `jamkit report DIR` (run once every task is done, e.g. as a
# dependent job) writes the report from the stored tables.
#
#   sbatch --array=0-99 examples/slurm/study.sh studies/paper-first-change.toml /scratch/paper
#   sbatch --dependency=afterok:JOBID --wrap "jamkit report /scratch/paper"
#
# jamkit reads its task number from $SLURM_ARRAY_TASK_ID (minus $SLURM_ARRAY_TASK_MIN) and
# the number of tasks from $SLURM_ARRAY_TASK_COUNT, so the array range alone sets the split.
# A task that was killed or timed out is resubmitted alone with its number I and the
# original number of tasks C: `JAMKIT_ARGS="--tasks C" sbatch --export=ALL --array=I ...`
# (with an explicit --tasks the array id is the task number). Finished members are never run
# twice; a killed task loses only the members in flight.
#SBATCH --job-name=jamkit-study
#SBATCH --cpus-per-task=1
#SBATCH --output=jamkit-study-%A_%a.log
set -euo pipefail
STUDY=${1:?usage: study.sh STUDY.toml OUTDIR}
OUT=${2:?usage: study.sh STUDY.toml OUTDIR}
JAMKIT=${JAMKIT:-jamkit}
# shellcheck disable=SC2086
"$JAMKIT" study "$STUDY" --out "$OUT" --threads "${SLURM_CPUS_PER_TASK:-1}" --quiet ${JAMKIT_ARGS:-}
