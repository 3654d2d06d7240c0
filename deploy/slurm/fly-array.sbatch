#!/usr/bin/env bash
# One shard of a fly Monte Carlo per array task (issue 22):
#   sbatch --array=0-3 --export=ALL,SCENARIO=datasets/scenarios/clamp_moving.toml,RUNS=200,OUT=/shared/fly deploy/slurm/fly-array.sbatch
# Environment: SCENARIO, RUNS, SEED (default 1), VISION (default: the
# scenario's), OUT (a folder every node sees: OUT/part-I.json), DB (the
# contact database folder, default OUT/grasp-db), AEROGRASP.
#SBATCH --job-name=fly
#SBATCH --cpus-per-task=2
#SBATCH --output=fly-%A_%a.out
set -euo pipefail
n=$(( ${SLURM_ARRAY_TASK_MAX:?run as a job array} + 1 ))
args=(fly --scenario "${SCENARIO:?}" --runs "${RUNS:?}" --seed "${SEED:-1}"
      --db-dir "${DB:-${OUT:?}/grasp-db}" --shard "${SLURM_ARRAY_TASK_ID}/${n}"
      --report "${OUT}/part-${SLURM_ARRAY_TASK_ID}.json")
if [ -n "${VISION:-}" ]; then args+=(--vision "$VISION"); fi
exec "${AEROGRASP:-aerograsp}" "${args[@]}"
