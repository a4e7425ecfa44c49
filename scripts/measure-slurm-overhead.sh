#!/usr/bin/env bash
# Measures the overhead per loading step of the Slurm executor against the local one
# (docs/slurm.md): the same calibration runs twice from scratch, once with each executor,
# first to step 1 (compaction and step 1), then resumed to step STEPS; the resumed part
# gives the time per loading step. The step files of the two runs are compared byte for byte.
#
#   bash scripts/measure-slurm-overhead.sh [STEPS] [--set KEY=VALUE ...]
#
# Needs a Slurm that accepts jobs from this machine (CI: bash ci/slurm/start-local-slurm.sh)
# and a release build (cargo build --release). The default pipeline.yaml is measured unless
# --set overrides shrink it. Prints one Markdown table row per executor.
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-6}
shift || true
bin=$PWD/target/release/demcal
[ -x "$bin" ] || { echo "build first: cargo build --release" >&2; exit 1; }
work=$(mktemp -d "${TMPDIR:-/tmp}/demcal-overhead.XXXXXX")
trap 'rm -rf "$work"' EXIT
export SOURCE_DATE_EPOCH=1700000000
now() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN{printf "%.1f", b-a}'; }

declare -A first rest
for ex in local slurm; do
  dir=$work/$ex
  args=(--config "$PWD/pipeline.yaml" --run-dir "$dir" "$@")
  "$bin" "${args[@]}" prepare >/dev/null
  t0=$(now)
  "$bin" "${args[@]}" assimilate --executor "$ex" --to-step 1 >"$work/$ex.1.out" 2>"$work/$ex.1.err"
  t1=$(now)
  "$bin" "${args[@]}" assimilate --executor "$ex" --to-step "$steps" >"$work/$ex.2.out" 2>"$work/$ex.2.err"
  t2=$(now)
  first[$ex]=$(secs "$t0" "$t1")
  rest[$ex]=$(secs "$t1" "$t2")
done

same=yes
while IFS= read -r f; do
  cmp -s "$work/local/$f" "$work/slurm/$f" || { same=no; echo "differs: $f" >&2; }
done < <(cd "$work/local" && find . -name '*.h5' | sort)

# Where the Slurm run's time went between jobs, from Slurm's own clock (whole seconds): per
# loading step 3..STEPS (step 2 follows a restart of the driver), the wait from the last
# array task's end to the merge job's start plus the wait from the merge end of the step
# before to this step's first task start.
tag=$(sed -n 's/.*"tag": "\([0-9a-f]*\)".*/\1/p' "$work/slurm/slurm/ledger.json")
timeline=$work/timeline.txt
squeue -h -t all -r -o '%i|%j' | while IFS='|' read -r id name; do
  case $name in demcal-$tag-N*) ;; *) continue ;; esac
  rec=$(scontrol show job -o "$id" 2>/dev/null) || continue
  st=$(grep -o 'StartTime=[^ ]*' <<<"$rec" | cut -d= -f2)
  en=$(grep -o 'EndTime=[^ ]*' <<<"$rec" | cut -d= -f2)
  step=$(sed 's/.*-s\([0-9]*\)-\([tm]\)[0-9]*$/\1 \2/' <<<"$name")
  echo "$step $(date -d "$st" +%s) $(date -d "$en" +%s)"
done >"$timeline"
idle=$(awk -v from=3 -v to="$steps" '
  { s = $1 + 0; k = $2
    if (k == "t") { if (!(s in ts) || $3 < ts[s]) ts[s] = $3; if ($4 > te[s]) te[s] = $4 }
    else { if (!(s in ms) || $3 < ms[s]) ms[s] = $3; if ($4 > me[s]) me[s] = $4 } }
  END { n = 0; sum = 0
    for (s = from; s <= to; s++) if ((s in ts) && (s in ms) && ((s - 1) in me)) {
      sum += (ms[s] - te[s]) + (ts[s] - me[s - 1]); n++ }
    if (n) printf "%.1f", sum / n; else printf "n/a" }' "$timeline")

n=$((steps - 1))
echo "| executor | compaction + step 1 (s) | steps 2..$steps (s) | per loading step (s) |"
echo "|---|---|---|---|"
for ex in local slurm; do
  echo "| $ex | ${first[$ex]} | ${rest[$ex]} | $(awk -v r="${rest[$ex]}" -v n="$n" 'BEGIN{printf "%.1f", r/n}') |"
done
awk -v a="${rest[local]}" -v b="${rest[slurm]}" -v n="$n" \
  'BEGIN{printf "overhead of the Slurm executor per loading step: %.1f s\n", (b-a)/n}'
echo "Slurm idle between the jobs of a loading step (scheduling latency, Slurm's clock): $idle s"
echo "step files byte-identical: $same"
