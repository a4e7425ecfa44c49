#!/usr/bin/env bash
# What density scaling (dem.adaptive_density: {inertial_number: I}) does to the curve and to the
# cost (issue 8, "Speed"; docs/performance.md, "Density scaling"). Run by hand from the
# repository root:
#   bench/density_scaling.sh [PARTICLES] [STEPS]
# 1. The authors' HM set on YADE's three seed packings, 100 increments of 0.001: the fixed x1000
#    (I = 2.3e-3 at 0.1/s), the inertial number 1e-3 (the quasi-static option), and on seed 1
#    the mass-scaling check: x1000/9 at rate caps x3 must give the x1000 curve.
# 2. The first STEPS loading steps of PARTICLES particles of the default prior, fixed x1000
#    against the inertial number 1e-3: total DEM steps (compaction and shear) and wall time.
set -euo pipefail
P=${1:-16}
S=${2:-10}
B=${DEMCAL:-target/release/demcal}
[ -x "$B" ] || { nice -n 10 cargo build --release >/dev/null; }
QS='dem.adaptive_density={inertial_number: 1.0e-3}'
tmp=$(mktemp -d)
echo "# load at start: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "## 1. The authors' HM set, YADE's seed packings, 100 increments of 0.001"
triax() { # label seed set...
  local label=$1 seed=$2; shift 2
  nice -n 10 "$B" --set experiment.axial_strain_per_step=0.001 --set dem.moment_law=yade "$@" \
    triax --law hm --packing "bench/yade/out/pack_N1000_seed${seed}_e0.68.txt" \
    --param Ec=4.12e9 --param nu=0.064 --param mu=30.387 --param beta_m=0.148 \
    --param eta_m=0.202 --steps 100 --json > "$tmp/t.json"
  python3 - "$label" "$seed" "$tmp/t.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[3]))
print(f"{sys.argv[1]:>22} seed {sys.argv[2]}: x{d['density_scaling']:.1f}, I {d['inertial_number']:.2e}, "
      f"peak {d['peak_stress_ratio']:.3f} at {100*d['axial_strain_at_peak']:.1f} %, "
      f"eps_v(10 %) {100*d['final_volumetric_strain']:.2f} %, DEM steps {d['compaction_dem_steps']} + "
      f"{d['shear_dem_steps']}, shear {d['shear_wall_s']:.1f} s")
PY
}
for seed in 1 2 3; do
  triax "fixed x1000" $seed
  triax "inertial number 1e-3" $seed --set "$QS"
done
triax "x1000/9, rates x3" 1 --set dem.density_scaling=111.111111 --set dem.strain_rate_per_s=0.3
echo "## 2. The first $S loading steps of $P particles of the default prior"
for mode in fixed inertial_1e-3; do
  extra=(); [ $mode = inertial_1e-3 ] && extra=(--set "$QS")
  run="$tmp/run_$mode"
  nice -n 10 "$B" --run-dir "$run" --set filter.particles=$P --set "experiment.steps=$S" "${extra[@]}" prepare >/dev/null
  start=$(date +%s.%N)
  nice -n 10 "$B" --run-dir "$run" --set filter.particles=$P --set "experiment.steps=$S" "${extra[@]}" assimilate >/dev/null 2>&1
  end=$(date +%s.%N)
  steps=0
  for f in "$run"/compact/N1000/step_*.h5 "$run"/shear/N1000/step_*.h5; do
    n=$("$B" inspect --json "$f" | python3 -c 'import json,sys; print(json.load(sys.stdin)["step"]["dem_steps"])')
    steps=$((steps + n))
  done
  echo "$mode: $steps DEM steps over all particles, $(python3 -c "print(round($end-$start,1))") s wall, load $(cut -d' ' -f1-3 /proc/loadavg)"
done
rm -rf "$tmp"
