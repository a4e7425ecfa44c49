#!/usr/bin/env bash
# Cohesive bonds against YADE (issue 15, "the mechanisms in the engine"): the CL reference test
# of bench/validate_yade.sh (YADE's prepared N=1000 packings, RESULTS.md's CL set, 0.1 % per
# loading step, 100 steps) with fragile bonds of cohesion C on the contacts present at the end
# of the isotropic compression: YADE's CohFrictMat (isCohesive, normalCohesion = shearCohesion
# = C, Ip2 setCohesionNow; bench/yade/triax.py --cohesion) beside demcal's (--param C=...).
# YADE's Mindlin law has no such bonds, so only CL is compared.
#
# Usage (from the repository root; one run at a time, YADE ~2 min and demcal ~20 s a run):
#   bench/cohesion_yade.sh DIR "2e5 2e6" "1 2 3"
# writes DIR/{yade,demcal}_c<C>_seed<k>.{csv,json} and prints bench/cohesion/compare.py's table.
set -euo pipefail
cd "$(dirname "$0")/.."
DEMCAL=${DEMCAL:-target/release/demcal}
[ -x "$DEMCAL" ] || { echo "no demcal binary at $DEMCAL: run cargo build --release first" >&2; exit 2; }
command -v yade > /dev/null || { echo "yade not installed (bench/yade/install.sh)" >&2; exit 2; }
DIR=$1; CS=${2:-"2e5 2e6"}; SEEDS=${3:-"1 2 3"}
mkdir -p "$DIR"
for c in $CS; do
  for seed in $SEEDS; do
    pack=bench/yade/out/pack_N1000_seed${seed}_e0.68.txt
    [ -s "$DIR/yade_c${c}_seed$seed.json" ] || nice -n 10 yade -j1 -n -x bench/yade/triax.py \
      --law CL --Ec 4e9 --nu 0.33 --mu 29 --beta_m 0.13 --eta_m 0.13 --N 1000 --seed "$seed" \
      --pack "$pack" --cohesion "$c" --out "$DIR/yade_c${c}_seed$seed.csv" \
      > "$DIR/yade_c${c}_seed$seed.log" 2>&1 || echo "YADE C=$c seed $seed failed: see its log" >&2
    sed -i "s#$(pwd)/##g" "$DIR/yade_c${c}_seed$seed.json" "$DIR/yade_c${c}_seed$seed.log" 2>/dev/null || true
    "$DEMCAL" --set experiment.axial_strain_per_step=0.001 --set dem.moment_law=yade \
      --set dem.mean_overlap_bound=0.25 triax --law cl --param Ec=4e9 --param nu=0.33 \
      --param mu=29 --param beta_m=0.13 --param eta_m=0.13 --param "C=$c" --packing "$pack" \
      --steps 100 --csv "$DIR/demcal_c${c}_seed$seed.csv" --json > "$DIR/demcal_c${c}_seed$seed.json" \
      || echo "demcal C=$c seed $seed failed" >&2
  done
done
python3 bench/cohesion/compare.py "$DIR" | tee "$DIR/table.md"
