#!/usr/bin/env bash
# DEM steps per test against YADE's seed scatter (issue 13, "DEM steps per test"): runs
# YADE's reference test (both laws, YADE's three prepared packings, the parameter sets of
# bench/validate_yade.sh, 100 steps of 0.1 %) once per variant, each variant a set of
# `--set` overrides, then prints bench/steps_scatter.py's table (steps against the first
# variant, peak, strain at peak, eps_v at the end, share of steps in YADE's band, RMS gap to
# YADE on the same packing; YADE's own min-max and seed-to-seed gaps first).
#
# Usage (from the repository root; two runs at a time, about a minute per variant):
#   bench/steps_scatter.sh DIR yade:dem.timestep_safety=0.8,dem.unbalanced_tolerance=1e-3 default:
# Each argument after DIR is NAME:KEY=VALUE[,KEY=VALUE...] (NAME: alone is pipeline.yaml's
# dem.* keys: safety 1.0 and unbalanced tolerance 2.5e-3 since issue 13; the line above compares
# them with YADE's controls); the first is the baseline. Step counts are deterministic, so the load does not matter.
set -euo pipefail
cd "$(dirname "$0")/.."
DEMCAL=${DEMCAL:-target/release/demcal}
[ -x "$DEMCAL" ] || { echo "no demcal binary at $DEMCAL: run cargo build --release first" >&2; exit 2; }
DIR=$1; shift
[ $# -ge 1 ] || { echo "give at least one variant NAME:KEY=VALUE,..." >&2; exit 2; }
params() {
  case $1 in
    cl) echo "--law cl --param Ec=4e9 --param nu=0.33 --param mu=29 --param beta_m=0.13 --param eta_m=0.13" ;;
    hm) echo "--law hm --param Ec=4.12e9 --param nu=0.064 --param mu=30.387 --param beta_m=0.148 --param eta_m=0.202" ;;
  esac
}
one() { # one VARIANT_DIR LAW SEED SETS...
  local out=$1 law=$2 seed=$3; shift 3
  # shellcheck disable=SC2046
  "$DEMCAL" --set experiment.axial_strain_per_step=0.001 --set dem.moment_law=yade \
    --set dem.mean_overlap_bound=0.25 "$@" triax $(params "$law") \
    --packing "bench/yade/out/pack_N1000_seed${seed}_e0.68.txt" --steps 100 \
    --csv "$out/${law}_seed$seed.csv" --json > "$out/${law}_seed$seed.json" \
    || echo "$law seed $seed failed (exit $?): see $out/${law}_seed$seed.json" >&2
}
names=()
for v in "$@"; do
  name=${v%%:*}; spec=${v#*:}; names+=("$name")
  sets=()
  IFS=, read -ra kv <<< "$spec"
  for s in "${kv[@]}"; do [ -n "$s" ] && sets+=(--set "$s"); done
  mkdir -p "$DIR/$name"
  for law in hm cl; do
    one "$DIR/$name" "$law" 1 "${sets[@]}" & one "$DIR/$name" "$law" 2 "${sets[@]}"; wait
    one "$DIR/$name" "$law" 3 "${sets[@]}"
  done
done
python3 bench/steps_scatter.py "$DIR" "${names[@]}"
