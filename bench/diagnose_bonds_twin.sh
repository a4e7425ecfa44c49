#!/usr/bin/env bash
# A DEM twin with a hidden DEM-level mechanism for `demcal diagnose` (issue 15): cohesive
# bonds of C MPa (default), or MECH (e.g. MECH=initial_density=0.05, a denser start; MECH=none,
# a control): a recording made by the DEM (200 grains, 20 steps of 0.25 %) from a fixed
# parameter set, calibrated from the prior as a user would (the default iterative filter, no
# pruning), then diagnosed: the DEM-level candidates ranked from DEM runs at the best particle,
# the one tried recalibrated through the stage pipeline under diagnose/N200/extend_<name>/.
# JOINT=1: the twin and the calibration at 0.2 and 0.5 MPa at once (a second test `high`, 20
# steps of 0.25 % at 0.5 MPa; the twin's recording of it is twin_high.dat).
# Run by hand from the repository root:
#   [MECH=name=value] [JOINT=1] [EXTRA='--set KEY=VALUE ...'] bench/diagnose_bonds_twin.sh [C_MPA] [SEED] [WORKDIR]
# (EXTRA's overrides come after the script's own, e.g. a model error in the filter and in the
# diagnosis: EXTRA='--set filter.noise.stress_ratio.model_error=0.12 --set diagnose.with_model_error=true')
# Prints the base calibration's and the extension's best fits, the ranking and the verdict.
set -euo pipefail
C=${1:-1}
SEED=${2:-3}
W=${3:-$(mktemp -d)}
B=${DEMCAL:-$PWD/target/release/demcal}
[ -x "$B" ] || cargo build --release >/dev/null
mkdir -p "$W"; grep -v 'from_yade:' pipeline.yaml > "$W/pipeline.yaml"; cp -r data "$W/"
cd "$W"
S=(--set 'packings.grains=[200]' --set filter.particles=24 --set experiment.steps=20
   --set experiment.axial_strain_per_step=0.0025 --set 'experiment.masked_steps=[]'
   --set 'diagnose.predict={}' --set filter.noise.stress_ratio.model_error=0
   --set filter.noise.volumetric_strain.model_error=0 --set filter.pruning=null
   --set dem.moment_law=scaled --set filter.proposal.ess_fraction=0.3)
if [ -n "${JOINT:-}" ]; then
  # The real 0.5 MPa file stands in for the recording until the twin's exists: synth uses
  # only the test's loading.
  S+=(--set 'experiment.joint={high: {recording: data/toyoura_dtc_0.5MPa_obs100.dat, confining_stress_pa: 5.0e5, axial_strain_per_step: 0.0025, steps: 20, masked_steps: []}}')
fi
# shellcheck disable=SC2206
S+=(${EXTRA:-})
P=(--param Ec=2e9 --param nu=0.25 --param beta_m=0.3 --param eta_m=0.4 --param mu=28)
"$B" "${S[@]}" prepare > prepare.log 2>&1
MECH=${MECH:-bonds=$C}
M=(); [ "$MECH" = none ] || M=(--mechanism "$MECH")
"$B" "${S[@]}" synth --model dem "${P[@]}" "${M[@]}" --seed "$SEED" --out twin.dat > synth.log 2>&1
R=(--set experiment.recording=twin.dat)
[ -z "${JOINT:-}" ] || R+=(--set experiment.joint.high.recording=twin_high.dat)
start=$(date +%s)
"$B" "${S[@]}" "${R[@]}" --force run > run.log 2>&1
mid=$(date +%s)
"$B" "${S[@]}" "${R[@]}" diagnose --json > diagnosis.json 2> diagnose.log
end=$(date +%s)
echo "# DEM twin${JOINT:+ at 0.2 and 0.5 MPa}: hidden $MECH, seed $SEED, truth Ec 2e9 nu 0.25 beta_m 0.3 eta_m 0.4 mu 28; run $((mid - start)) s, diagnose $((end - mid)) s; $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - <<'PY'
import json, os
def cal(path):
    c = json.load(open(path))["calibrations"][0]
    b = c["best"]; it = [i for i in c["iterations"] if i["iteration"] == b["iteration"]][0]
    return "%d runs, ESS %.1f, best RMSE %.3f / %.3f %%, best %s" % (c["dem_runs"], c["ess"],
        it["best_rmse_stress_ratio"], 100 * it["best_rmse_volumetric_strain"],
        {k: round(v, 4) for k, v in b["parameters"].items()})
print("base:      " + cal("stages/summary.json"))
import glob
for sub in sorted(glob.glob("stages/diagnose/N*/extend_*/summary.json")):
    print("extension %s: %s" % (sub.split("/")[-2], cal(sub)))
d = json.load(open("diagnosis.json")); r = d["report"]
print("adequacy converged %s; DEM level %s; verdict %s, added %s" % (d["adequacy"]["converged"],
      d["dem_level"], r["verdict"], r["mechanism_added"]))
for c in r["candidates"]:
    print("  candidate %-12s score %8.1f log-odds %7.1f estimate %s" % (c["mechanism"], c["score"], c["log_odds"], c["estimate"]))
for e in d["extensions"]:
    q = "; ".join("%s %.3g [%.3g, %.3g]" % (p["name"], p["mean"], p["q025"], p["q975"]) for p in e["added_params"])
    print("  tried %-12s ln BF %7.1f flagged excess energy -%3.0f %%  %s  %s" % (e["mechanism"], e["ln_bayes_factor"],
          100 * e["excess_energy_drop"], q, "accepted" if e["accepted"] else "; ".join(e["reasons"])))
PY
