#!/usr/bin/env bash
# Dobrany sand (issue 15, item 5; data/SOURCES.md, section 3: Masi & Einav 2024 and the ALERT
# school's lab protocol, MIT): the default pipeline.yaml's calibration on the 100 kPa test
# (40 steps of 0.2 %, to 8 %, past every peak: 2.7 to 6.3 %), then `demcal diagnose --json`,
# which reads the fit, tries the candidates and predicts the 50 and 200 kPa tests.
# Run by hand from the repository root (measured: about 12 minutes on this 2-core machine beside other runs):
#   bench/dobrany.sh [WORKDIR] [--set KEY=VALUE ...]
# What this model cannot hold, stated before any fit:
# - the grading. The lab's grading sheet was not extracted (D50 about 0.46 mm, a well graded
#   sand with gravel and 6-7 % fines); the packing keeps the default scaled Toyoura grading;
# - each test's own density. The specimens start shear at e0 0.524, 0.545 and 0.588; one
#   packing serves all three, densified towards the calibrated test's 0.545 (demcal's own
#   packing: YADE's is Toyoura's, at 0.68).
# Leaves WORKDIR/summary.stdout, WORKDIR/diagnosis.json and WORKDIR/stages/diagnose/N1000/.
set -euo pipefail
W=${1:-$(mktemp -d)}
shift || true
B=${DEMCAL:-$PWD/target/release/demcal}
[ -x "$B" ] || cargo build --release >/dev/null
test_of() { # test_id stress_pa [more keys]
  echo "{recording: data/dobrany_sand_CID_drained_triaxial.csv, columns: {axial_strain: axial_strain_pct, deviator_stress: q_kPa, volumetric_strain: vol_strain_pct_dilation_negative}, select: {column: test_id, equals: $1}, strain_unit: percent, volumetric_sign: contraction_positive, stress_unit: kpa, confining_stress_pa: $2, axial_strain_per_step: 0.002, steps: 40, masked_steps: []${3:+, $3}}"
}
sets=(--set "experiment=$(test_of CID-REC-2 1.0e5)"
      --set packings.target_void_ratio=0.545
      --set packings.from_yade=null
      --set "diagnose.predict={dobrany_50kPa: $(test_of CID-REC-1 5.0e4), dobrany_200kPa: $(test_of CID-REC-3 2.0e5 'axial_strain_decreases: drop')}")
mkdir -p "$W"; cp pipeline.yaml "$W/"; cp -r data "$W/"
cd "$W"
echo "# $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg); run directory $W/stages"
/usr/bin/time -f "%e s wall, %U s user (calibration)" "$B" "${sets[@]}" "$@" run --json > summary.stdout 2> run.log
tail -1 run.log
# The 200 kPa test's axial strain steps back once (line 427, a logger's jitter): that row is
# dropped (experiment.axial_strain_decreases).
/usr/bin/time -f "%e s wall, %U s user (diagnosis)" "$B" "${sets[@]}" "$@" diagnose --json > diagnosis.json 2> diagnose.log
tail -1 diagnose.log
python3 - <<'PY'
import json
s = json.load(open("stages/summary.json"))
for c in s["calibrations"]:
    print(f"N{c['grains']}: {len(c['iterations'])} passes, {c['dem_runs']} DEM runs, converged {c.get('converged')}, ESS {c['ess']:.1f}")
    print(f"  best: RMSE {c['rmse']['stress_ratio']:.4f} in stress ratio, {100*c['rmse']['volumetric_strain']:.4f} % in eps_v")
    for name, q in c["posterior"].items():
        lo, hi = q["interval_90"]
        print(f"  {name:<20} mean {q['mean']:.4g} 90 % [{lo:.4g}, {hi:.4g}]  best {c['best']['parameters'][name]:.4g}")
PY
sed -n '1,/^Every candidate/p' stages/diagnose/N1000/diagnosis.txt | head -40
grep -A3 '^Prediction' stages/diagnose/N1000/diagnosis.txt || true
