#!/usr/bin/env bash
# Does per-particle density scaling (dem.adaptive_density) leave the curve unchanged, and what
# does it save across the prior? Run by hand from the repository root (issue 8, "Speed").
#   bench/density_scaling.sh [PARTICLES] [STEPS]
set -euo pipefail
P=${1:-16}
S=${2:-10}
B=${DEMCAL:-target/release/demcal}
[ -x "$B" ] || { cargo build --release >/dev/null; }
PACK=bench/yade/out/pack_N1000_seed1_e0.68.txt
BAND='dem.adaptive_density={target_time_step_s: 1.2e-4, max_inertial_number: 1.0e-3}'
tmp=$(mktemp -d)
echo "# load: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "## 1. The authors' HM set on YADE's seed-1 packing, 100 increments of 0.001"
for mode in fixed adaptive; do
  extra=(); [ $mode = adaptive ] && extra=(--set "$BAND")
  "$B" --set experiment.axial_strain_per_step=0.001 --set dem.moment_law=yade "${extra[@]}" \
    triax --law hm --packing "$PACK" --param Ec=4.12e9 --param nu=0.064 --param mu=30.387 \
    --param beta_m=0.148 --param eta_m=0.202 --steps 100 --json > "$tmp/$mode.json"
  python3 - "$mode" "$tmp/$mode.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[2]))
print(f"{sys.argv[1]:>9}: density x{d['density_scaling']:.1f}, peak {d['peak_stress_ratio']:.3f} at {100*d['axial_strain_at_peak']:.1f} %, "
      f"eps_v(10 %) {100*d['final_volumetric_strain']:.2f} %, shear DEM steps {d['shear_dem_steps']}, {d['shear_wall_s']:.1f} s")
PY
done
echo "## 2. The first $S loading steps of $P particles of the default prior"
for mode in fixed adaptive; do
  extra=(); [ $mode = adaptive ] && extra=(--set "$BAND")
  run="$tmp/run_$mode"
  "$B" --run-dir "$run" --set filter.particles=$P --set "experiment.steps=$S" "${extra[@]}" prepare >/dev/null
  start=$(date +%s.%N)
  "$B" --run-dir "$run" --set filter.particles=$P --set "experiment.steps=$S" "${extra[@]}" assimilate >/dev/null 2>&1
  end=$(date +%s.%N)
  steps=0
  for f in "$run"/compact/N1000/step_*.h5 "$run"/shear/N1000/step_*.h5; do
    n=$("$B" inspect --json "$f" | python3 -c 'import json,sys; print(json.load(sys.stdin)["step"]["dem_steps"])')
    steps=$((steps + n))
  done
  echo "$mode: $steps DEM steps over all particles, $(python3 -c "print(round($end-$start,1))") s wall"
done
rm -rf "$tmp"
