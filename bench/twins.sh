#!/usr/bin/env bash
# DEM twins of known parameters, calibrated from the prior as a user would (issue 12): for
# each twin, `demcal synth --model dem --param ...` makes a recording on the default
# packing with the recording's noise, then the default calibration (pipeline.yaml) runs on it
# and the true values are set beside the posterior means, sds and 90 % intervals.
# Run by hand from the repository root (about 10-15 minutes a twin on this 2-core machine):
#   bench/twins.sh [WORKDIR] [TWIN ...]        TWIN: a, b or c (default: all three)
set -euo pipefail
W=${1:-$(mktemp -d)}
shift || true
TWINS=${*:-a b c}
B=${DEMCAL:-$PWD/target/release/demcal}
[ -x "$B" ] || cargo build --release >/dev/null
mkdir -p "$W"; cp pipeline.yaml "$W/"; cp -r data "$W/"
cd "$W"
# Inside the prior, off the Halton points, near where sands are calibrated.
declare -A P=(
  [a]="--param Ec=3.5e9 --param nu=0.30 --param beta_m=0.15 --param eta_m=0.40 --param mu=25"
  [b]="--param Ec=8.0e8 --param nu=0.20 --param beta_m=0.40 --param eta_m=0.60 --param mu=32"
  [c]="--param Ec=2.0e9 --param nu=0.35 --param beta_m=0.05 --param eta_m=0.80 --param mu=20"
)
for t in $TWINS; do
  echo "# twin $t: ${P[$t]} ($(date -u +%FT%TZ), load $(cut -d' ' -f1-3 /proc/loadavg))"
  "$B" --run-dir "twin_$t" prepare 2> "twin_$t.prepare.log"
  "$B" --run-dir "twin_$t" synth --model dem ${P[$t]} --seed 7 --out "twin_$t.dat" 2> "twin_$t.synth.log"
  /usr/bin/time -f "%e s wall" "$B" --run-dir "twin_$t" --force --set "experiment.recording=twin_$t.dat" \
    run --json > "twin_$t.summary.json" 2> "twin_$t.log"
  tail -1 "twin_$t.log"
  python3 - "$t" "${P[$t]}" <<'PY'
import json, math, sys
t, args = sys.argv[1], sys.argv[2].split()
truth = dict(a.split("=") for a in args if "=" in a)
names = {"Ec": "log10_young_pa", "nu": "poisson", "beta_m": "rolling_stiffness",
         "eta_m": "rolling_strength", "mu": "friction_deg"}
s = json.load(open(f"twin_{t}/summary.json"))
c = s["calibrations"][0]
print(f"  {len(c['iterations'])} passes, {c['dem_runs']} DEM runs, ESS {c['ess']:.1f}; best RMSE {c['rmse']['stress_ratio']:.4f}, {100*c['rmse']['volumetric_strain']:.4f} %")
inside = 0
for k, n in names.items():
    v = float(truth[k]); v = math.log10(v) if k == "Ec" else v
    q = c["posterior"][n]; lo, hi = q["interval_90"]
    ok = lo <= v <= hi; inside += ok
    z = (q["mean"] - v) / q["sd"] if q["sd"] > 0 else float("inf")
    print(f"  {n:<18} true {v:.4g}  mean {q['mean']:.4g}  sd {q['sd']:.3g}  90 % [{lo:.4g}, {hi:.4g}]  {'inside' if ok else 'OUTSIDE'}  (mean - true)/sd {z:+.2f}")
print(f"  {inside} of 5 true values inside their 90 % intervals; converged: {c['converged']}")
idn = c.get("identification")
if idn:
    print("  linearised sd / prior sd: " + ", ".join(f"{n} {r:.2f}" for n, r in idn["sd_ratio"].items()))
    print("  weakly identified: " + (", ".join(idn["weak"]) or "none"))
    for comb in idn["combinations"]:
        terms = " ".join(f"{v:+.2f} {n}" for n, v in comb["coefficients"].items())
        print(f"  identified combination (logit units): [{terms}] sd {comb['sd_ratio']:.2f} of the prior's")
PY
done
