#!/usr/bin/env bash
# The default main job against the incumbent (issue 12): `demcal run --json` on the default
# pipeline.yaml in a fresh run directory, timed, then the figures with the incumbent's points.
# Run by hand from the repository root (about 15 minutes on this 2-core machine):
#   bench/main_job.sh [WORKDIR] [--set KEY=VALUE ...]
# Prints the summary a script reads (best RMSE, ESS at the stated noise, wall time, DEM runs)
# beside GrainLearning's measured 120-run result (data/incumbent_grainlearning.json).
set -euo pipefail
W=${1:-$(mktemp -d)}
shift || true
B=${DEMCAL:-$PWD/target/release/demcal}
[ -x "$B" ] || cargo build --release >/dev/null
mkdir -p "$W"; cp pipeline.yaml "$W/"; cp -r data "$W/"
cd "$W"
echo "# $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg); run directory $W/stages"
/usr/bin/time -f "%e s wall, %U s user" "$B" "$@" run --json > summary.stdout 2> run.log
tail -1 run.log
"$B" plot --reference data/incumbent_grainlearning.json > /dev/null 2>&1 || true
python3 - <<'PY'
import json
s = json.load(open("stages/summary.json"))
gl = json.load(open("data/incumbent_grainlearning.json"))
for c in s["calibrations"]:
    print(f"N{c['grains']}: {len(c['iterations'])} passes, {c['dem_runs']} DEM runs, {c['dem_steps']} DEM steps, {c['wall_s']:.0f} s of stage work")
    print(f"  best: RMSE {c['rmse']['stress_ratio']:.4f} in stress ratio, {100*c['rmse']['volumetric_strain']:.4f} % in eps_v; ESS {c['ess']:.1f} at the stated noise ({c['weighting']})")
    for p in gl["points"]:
        print(f"  incumbent {p['label']}: RMSE {p['rmse_stress_ratio']:.3f}, {100*p['rmse_volumetric_strain']:.3f} %, {p['wall_s']/60:.1f} min")
    for name, q in c["posterior"].items():
        lo, hi = q["interval_90"]
        print(f"  {name:<20} mean {q['mean']:.4g} sd {q['sd']:.3g} 90 % [{lo:.4g}, {hi:.4g}]  best {c['best']['parameters'][name]:.4g}")
PY
echo "# figures: $W/stages/figures (calibration_progress_*, iteration_proposals_*)"
