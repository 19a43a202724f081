#!/usr/bin/env bash
# A `swarmrank sweep` as a Slurm job array: task K of the array runs shard K/N of the
# experiment into DIR/shards/K-of-N (DIR on a file system every node sees), and a merge joins
# the shards into DIR/merged: the same runs.csv, summary.csv and figures as one unsharded sweep.
#
#   scripts/slurm-sweep.sh --submit EXPERIMENT.toml DIR N   # sbatch the array 0-(N-1) and a
#                                                           # merge job that waits for it (afterok)
#   sbatch --array=0-7 scripts/slurm-sweep.sh EXPERIMENT.toml DIR 8  # the array by hand, then
#   scripts/slurm-sweep.sh --merge DIR                               # the merge (or sbatch it)
#   scripts/slurm-sweep.sh EXPERIMENT.toml DIR N   # no Slurm (SLURM_ARRAY_TASK_ID unset): the N
#                                                  # shards one after another here, then the merge
#
# Shards are numbered from 0, as the array's task ids (without N, the array must be 0-(N-1)
# with step 1 and gives N). A task that dies is resumed by running it again (`sbatch --array=K
# scripts/slurm-sweep.sh EXPERIMENT.toml DIR N`): its finished runs are kept. The merge refuses a missing, duplicated or foreign shard, naming the folder.
# SWARMRANK names the binary (default: `swarmrank` on PATH, else target/release/swarmrank of
# the folder sbatch was called from); each task uses SLURM_CPUS_PER_TASK worker threads.
#
#SBATCH --job-name=swarmrank-sweep
#SBATCH --array=0-3
#SBATCH --cpus-per-task=4
#SBATCH --output=slurm-sweep-%A_%a.out
set -euo pipefail

usage() {
    sed -n '2,18p' "$0" >&2
    exit 2
}

swarmrank_bin() {
    if [ -n "${SWARMRANK:-}" ]; then
        echo "$SWARMRANK"
    elif command -v swarmrank >/dev/null; then
        echo swarmrank
    else
        echo "${SLURM_SUBMIT_DIR:-.}/target/release/swarmrank"
    fi
}
SR=$(swarmrank_bin)

threads=()
[ -n "${SLURM_CPUS_PER_TASK:-}" ] && threads=(--jobs "$SLURM_CPUS_PER_TASK")

# Shard K of N into DIR/shards/K-of-N.
run_shard() {
    local exp=$1 dir=$2 k=$3 n=$4
    "$SR" sweep "$exp" --shard "$k/$n" --out "$dir/shards/$k-of-$n" "${threads[@]}"
}

# Every shard folder under DIR/shards into DIR/merged (the merge checks that they are all there).
merge() {
    local dir=$1
    shopt -s nullglob
    local shards=("$dir"/shards/*-of-*)
    shopt -u nullglob
    if [ ${#shards[@]} -eq 0 ]; then
        echo "slurm-sweep: no shard folders in $dir/shards" >&2
        exit 1
    fi
    "$SR" sweep --merge "${shards[@]}" --out "$dir/merged"
}

case "${1:-}" in
    --submit)
        [ $# -eq 4 ] || usage
        exp=$2 dir=$3 n=$4
        mkdir -p "$dir"
        array=$(sbatch --parsable --array="0-$((n - 1))" "$0" "$exp" "$dir" "$n")
        array=${array%%;*}
        merged=$(sbatch --parsable --dependency="afterok:$array" --array=0 "$0" --merge "$dir")
        echo "slurm-sweep: shards in job array $array, merge in job ${merged%%;*} -> $dir/merged"
        ;;
    --merge)
        [ $# -eq 2 ] || usage
        # sbatch'd without --array, the #SBATCH line above makes it an array: one task merges.
        if [ -n "${SLURM_ARRAY_TASK_ID:-}" ] && [ "$SLURM_ARRAY_TASK_ID" != "${SLURM_ARRAY_TASK_MIN:-0}" ]; then
            echo "slurm-sweep: task $SLURM_ARRAY_TASK_ID: the merge runs in task ${SLURM_ARRAY_TASK_MIN:-0}"
            exit 0
        fi
        merge "$2"
        ;;
    -h | --help | "")
        usage
        ;;
    *)
        if [ $# -lt 2 ] || [ $# -gt 3 ]; then
            usage
        fi
        exp=$1 dir=$2
        if [ -n "${SLURM_ARRAY_TASK_ID:-}" ]; then
            if [ $# -eq 3 ]; then
                n=$3
            else
                # N from the array itself, which must then be 0-(N-1) with step 1.
                n=$((SLURM_ARRAY_TASK_MAX + 1))
                if [ "$SLURM_ARRAY_TASK_MIN" -ne 0 ] || [ "$SLURM_ARRAY_TASK_COUNT" -ne "$n" ]; then
                    echo "slurm-sweep: without N the array must be 0-(N-1) with step 1 (got $SLURM_ARRAY_TASK_MIN-$SLURM_ARRAY_TASK_MAX, $SLURM_ARRAY_TASK_COUNT tasks); give N" >&2
                    exit 2
                fi
            fi
            run_shard "$exp" "$dir" "$SLURM_ARRAY_TASK_ID" "$n"
        else
            n=${3:-4}
            for ((k = 0; k < n; k++)); do
                run_shard "$exp" "$dir" "$k" "$n"
            done
            merge "$dir"
        fi
        ;;
esac
