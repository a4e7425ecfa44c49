#!/usr/bin/env bash
# DEM twins for `demcal diagnose` (issue 6): a small real calibration, then recordings made by
# the DEM from its best particle with one hidden measurement-level mechanism (or none), each
# diagnosed from the stored trajectories. Run by hand from the repository root:
#   [HIDDEN='none membrane=0.3 ...'] bench/diagnose_dem_twins.sh [SEEDS] [WORKDIR]
# Prints one line per twin: hidden, verdict, mechanism added, ln BF, the added value's 95 %.
set -euo pipefail
SEEDS=${1:-3}
W=${2:-$(mktemp -d)}
B=${DEMCAL:-$PWD/target/release/demcal}
[ -x "$B" ] || cargo build --release >/dev/null
mkdir -p "$W"; cp pipeline.yaml "$W/"; cp -r data "$W/"
cd "$W"
S=(--set 'packings.grains=[200]' --set filter.particles=24 --set experiment.steps=20
   --set experiment.axial_strain_per_step=0.0025 --set 'experiment.masked_steps=[]'
   --set 'diagnose.predict={}')
"$B" "${S[@]}" run > run.log 2>&1
best=$("$B" "${S[@]}" diagnose --json 2>/dev/null | python3 -c 'import json,sys; print(json.load(sys.stdin)["best_particle"])')
echo "# calibration: 200 grains, 24 particles, 20 steps of 0.25 %; twins of particle $best; $(cut -d' ' -f1-3 /proc/loadavg)"
for hidden in ${HIDDEN:-none membrane=0.3 compliance=4 localisation=0.4,3 localisation=0.8,2 end_artefact=6 end_artefact=12}; do
  for seed in $(seq 1 "$SEEDS"); do
    f="twin_${hidden//[=,.]/_}_$seed.dat"
    m=(); [ "$hidden" = none ] || m=(--mechanism "$hidden")
    "$B" "${S[@]}" synth --model dem --particle "$best" "${m[@]}" --seed "$seed" --out "$f" > /dev/null
    "$B" "${S[@]}" --set "experiment.recording=$f" diagnose --json 2>/dev/null | python3 -c '
import json, sys
r = json.load(sys.stdin)["report"]
ci = "; ".join("%s %.3g [%.3g, %.3g]" % (q["name"], q["mean"], q["q025"], q["q975"]) for q in r["added_parameters"])
bf = r["ln_bayes_factor"]
print("%20s seed %s: %-15s added %-13s ln BF %6s  %s" % (sys.argv[1], sys.argv[2], r["verdict"],
      r["mechanism_added"] or "-", "-" if bf is None else "%.1f" % bf, ci))
' "$hidden" "$seed"
  done
done
