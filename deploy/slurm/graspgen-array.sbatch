#!/usr/bin/env bash
# One shard of a graspgen batch per array task (issue 22). Submit with
# submit.sh, or by hand:
#   sbatch --array=0-3 --export=ALL,MESHES=meshes/,DB=/shared/grasp-db deploy/slurm/graspgen-array.sbatch
# Environment: MESHES (a folder or list file), DB (a folder every node
# sees), RESOLUTION (m, default 0.002), AEROGRASP (the binary, default
# `aerograsp` on PATH). Task I of N writes DB/manifest-I-of-N.json; its
# database files land in DB, written atomically, so shards that meet the
# same mesh content write one file.
#SBATCH --job-name=graspgen
#SBATCH --cpus-per-task=2
#SBATCH --output=graspgen-%A_%a.out
set -euo pipefail
n=$(( ${SLURM_ARRAY_TASK_MAX:?run as a job array} + 1 ))
exec "${AEROGRASP:-aerograsp}" graspgen "${MESHES:?}" --resolution "${RESOLUTION:-0.002}" \
    --db "${DB:?}" --shard "${SLURM_ARRAY_TASK_ID}/${n}" --json
