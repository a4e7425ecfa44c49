#!/usr/bin/env bash
# Rigid walls against YADE: the drained triaxial test of a prepared N=1000 packing between six rigid
# walls (bench/yade/triax_walls.py: TriaxialStressController, frictionless lateral walls, platens of
# friction angle phi_p, HM without rolling/twisting moments, 0.1 % per loading step relaxed to
# unbalanced < 1e-3 and lateral stresses within 0.1 %, 50 steps = 5 %) beside demcal's
# dem.boundary=walls on the same packing and parameters (the authors' HM set with beta_m = eta_m = 0).
# Conventions shared by both codes: bench/walls/README.md.
#
# Usage (from anywhere; one run at a time, YADE about 2 min a run on one core):
#   bench/walls_yade.sh DIR "0 20" "1"
# writes DIR/{yade,demcal}_phi<phi_p>_seed<k>.{csv,json} (+ yade_*.log) and prints
# bench/walls/compare.py's table (also written to DIR/table.md). YADE runs whose JSON is already
# in DIR are skipped (bench/walls/out holds the seed-1 runs for phi_p 0 and 20).
set -euo pipefail
cd "$(dirname "$0")/.."
DEMCAL=${DEMCAL:-target/release/demcal}
[ -x "$DEMCAL" ] || { echo "no demcal binary at $DEMCAL: run cargo build --release first" >&2; exit 2; }
command -v yade > /dev/null || { echo "yade not installed (bench/yade/install.sh)" >&2; exit 2; }
DIR=${1:-bench/walls/out}; PHIS=${2:-"0 20"}; SEEDS=${3:-"1"}
mkdir -p "$DIR"
for phi in $PHIS; do
  for seed in $SEEDS; do
    pack=bench/yade/out/pack_N1000_seed${seed}_e0.68.txt
    y=$DIR/yade_phi${phi}_seed$seed
    if [ ! -s "$y.json" ]; then
      nice -n 10 yade -j1 -n -x bench/yade/triax_walls.py --law HM --Ec 4.12e9 --nu 0.064 \
        --mu 30.387 --beta_m 0 --eta_m 0 --conf 2e5 --strain 0.05 --nInc 50 --phi_p "$phi" \
        --seed "$seed" --pack "$pack" --out "$y.csv" > "$y.log" 2>&1 \
        || echo "YADE phi_p=$phi seed $seed failed: see $y.log" >&2
      sed -i "s#$(pwd)/##g" "$y.json" "$y.log" 2>/dev/null || true
    fi
    rm -f "$DIR/demcal_phi${phi}_seed$seed.csv" "$DIR/demcal_phi${phi}_seed$seed.json"   # no stale curve
    "$DEMCAL" --set experiment.axial_strain_per_step=0.001 --set experiment.confining_stress_pa=2e5 \
      --set dem.unbalanced_tolerance=1e-3 \
      --set dem.moment_law=yade --set dem.boundary=walls --set dem.platen_friction_deg="$phi" \
      triax --law hm --param Ec=4.12e9 --param nu=0.064 --param mu=30.387 --param beta_m=0 \
      --param eta_m=0 --packing "$pack" --steps 50 --csv "$DIR/demcal_phi${phi}_seed$seed.csv" \
      --json > "$DIR/demcal_phi${phi}_seed$seed.json" \
      || { echo "demcal phi_p=$phi seed $seed failed" >&2; rm -f "$DIR/demcal_phi${phi}_seed$seed.json"; }
  done
done
python3 bench/walls/compare.py "$DIR" | tee "$DIR/table.md"
