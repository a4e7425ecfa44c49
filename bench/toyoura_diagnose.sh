#!/usr/bin/env bash
# Real data (issue 15, item 5): the default main job on the Toyoura 0.2 MPa recording
# (bench/main_job.sh), then `demcal diagnose --json` in its run directory, which checks the
# calibration has converged, ranks the measurement- and DEM-level candidates, tries the
# leaders and predicts the 0.5 MPa test. Run by hand from the repository root (about 15 min):
#   bench/toyoura_diagnose.sh [WORKDIR] [--set KEY=VALUE ...]
# With JOINT=1 the calibration is on both stresses at once (the 0.5 MPa test joins it and is
# no longer predicted): 69 min measured beside other runs. Leaves WORKDIR/diagnosis.json and
# WORKDIR/stages/diagnose/N1000/diagnosis.txt.
set -euo pipefail
W=${1:-$(mktemp -d)}
shift || true
B=${DEMCAL:-$PWD/target/release/demcal}
sets=("$@")
if [ "${JOINT:-0}" = 1 ]; then
  sets+=(--set 'experiment.joint={toyoura_0.5MPa: {recording: data/toyoura_dtc_0.5MPa_obs100.dat, confining_stress_pa: 5.0e5, axial_strain_per_step: 0.001, masked_steps: []}}'
         --set 'diagnose.predict={}')
fi
DEMCAL="$B" bench/main_job.sh "$W" "${sets[@]}"
cd "$W"
# No --set: diagnose reads the configuration the calibration recorded.
/usr/bin/time -f "%e s wall, %U s user (diagnosis)" "$B" diagnose --json > diagnosis.json 2> diagnose.log
tail -1 diagnose.log
sed -n '1,/^Every candidate/p' stages/diagnose/N1000/diagnosis.txt | head -40
grep -A3 '^Prediction' stages/diagnose/N1000/diagnosis.txt || true
