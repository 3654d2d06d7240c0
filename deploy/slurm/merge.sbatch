#!/usr/bin/env bash
# The merge after an array (submit.sh makes it depend on the array with
# afterany, so a failed shard still gets its manifest merged and the merge
# reports what is missing). Environment: REPORTS (a glob of manifests or
# partial reports), MERGED (the merged file), AEROGRASP.
#SBATCH --job-name=merge
#SBATCH --output=merge-%j.out
set -euo pipefail
# shellcheck disable=SC2086 # REPORTS is a glob on purpose
exec "${AEROGRASP:-aerograsp}" merge ${REPORTS:?} --out "${MERGED:?}" --json
