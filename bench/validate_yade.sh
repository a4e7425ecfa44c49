#!/usr/bin/env bash
# demcal against YADE (issue 8, "Check against YADE"): the six demcal runs of the YADE
# reference (bench/yade/summary.md): both laws (CL, HM) on YADE's three prepared N=1000
# packings (seeds 1-3), with the parameter sets of RESULTS.md and YADE's controls
# (0.1 % axial strain per loading step, 100 steps, YADE's HM moment law).
#
# Writes bench/validate/out/{cl,hm}_seed<k>.{csv,json,time} and run.log (load averages), then
# draws docs/figures/validation_{cl,hm}.png and prints the tables (bench/validate/compare.py).
#
# Usage (from anywhere; runs in the repository root, where pipeline.yaml is):
#   bench/validate_yade.sh                 # all six runs, then the figures and tables
#   bench/validate_yade.sh hm 2            # only HM on seed 2 (then the figures and tables)
#   DEMCAL=target/debug/demcal bench/validate_yade.sh   # another binary (default: release)
#   NICE="" bench/validate_yade.sh         # without nice (default: nice -n 10)
#   PLOT=0 bench/validate_yade.sh          # no figures/tables
#   bench/validate_yade.sh speed           # speed, back to back on the same machine and load:
#        YADE (-j1) then demcal on seed 1, CL then HM, REPEAT times (default 1), into out/speed/;
#        demcal twice: under YADE's relaxation controls and under pipeline.yaml's (demcal_default_*)
# One run at a time, one thread (a demcal simulation is single-threaded). Time on the CPU
# seconds of /usr/bin/time -v: the machine is shared, so wall times depend on the load.
set -euo pipefail
cd "$(dirname "$0")/.."

DEMCAL=${DEMCAL:-target/release/demcal}
NICE=${NICE-nice -n 10}
PYTHON=${PYTHON:-python3}
OUT=${OUT:-bench/validate/out}   # compare.py reads bench/validate/out
PACKS=bench/yade/out
MODE=runs
if [ "${1:-}" = speed ]; then MODE=speed; shift; fi
LAWS=${1:-"cl hm"}
SEEDS=${2:-"1 2 3"}
mkdir -p "$OUT"
[ -x "$DEMCAL" ] || { echo "no demcal binary at $DEMCAL: run cargo build --release first" >&2; exit 2; }
[ -x /usr/bin/time ] || { echo "/usr/bin/time missing (apt-get install time)" >&2; exit 2; }

# YADE's controls: 0.1 % per loading step (YADE's dstrain), YADE's HM moment law (krot = ktwist
# = beta_m N m/rad, twist uncapped; CL is the same in both modes). the overlap bound is raised
# to 0.25 so that the physical-validity bound (0.05 by default) does not stop a run YADE
# completes; the time-step safety and the unbalanced-force tolerance are set to YADE's (0.8,
# 1e-3; pipeline.yaml's faster 1.0 and 2.5e-3 are checked against YADE's scatter by
# bench/steps_scatter.sh); every other dem.* key is the default of pipeline.yaml, which is YADE's
# set-up (damping 0.2, rho x 1000, stress tolerance 1e-3, rate 0.1/s).
DEFAULT_CONTROLS=(--set experiment.axial_strain_per_step=0.001 --set dem.moment_law=yade
        --set dem.mean_overlap_bound=0.25)
YADE_CONTROLS=(--set dem.timestep_safety=0.8 --set dem.unbalanced_tolerance=1e-3)
params() {
  case $1 in
    cl) echo "--law cl --param Ec=4e9 --param nu=0.33 --param mu=29 --param beta_m=0.13 --param eta_m=0.13" ;;
    hm) echo "--law hm --param Ec=4.12e9 --param nu=0.064 --param mu=30.387 --param beta_m=0.148 --param eta_m=0.202" ;;
    *) echo "unknown law $1 (cl or hm)" >&2; exit 2 ;;
  esac
}

yade_params() {
  case $1 in
    cl) echo "--law CL --Ec 4e9 --nu 0.33 --mu 29 --beta_m 0.13 --eta_m 0.13" ;;
    hm) echo "--law HM --Ec 4.12e9 --nu 0.064 --mu 30.387 --beta_m 0.148 --eta_m 0.202" ;;
  esac
}
LOG=$OUT/run.log
log() { echo "$*" | tee -a "$LOG"; }
# demcal_run NAME LAW SEED DIR [--set KEY=VALUE ...]: one demcal simulation, CSV + JSON +
# /usr/bin/time report in DIR; the --set arguments come after DEFAULT_CONTROLS
demcal_run() {
  local name=$1 law=$2 seed=$3 dir=$4 rc=0
  shift 4
  # shellcheck disable=SC2046
  local cmd=($DEMCAL "${DEFAULT_CONTROLS[@]}" "$@" triax $(params "$law") --packing "$PACKS/pack_N1000_seed${seed}_e0.68.txt"
             --steps 100 --csv "$dir/$name.csv" --json)
  log "## $name  load before: $(cut -d' ' -f1-3 /proc/loadavg)"
  log "$ ${cmd[*]}"
  $NICE /usr/bin/time -v -o "$dir/$name.time" "${cmd[@]}" > "$dir/$name.json" || rc=$?
  log "## $name  exit $rc, load after: $(cut -d' ' -f1-3 /proc/loadavg), $(grep -E 'User time|Elapsed' "$dir/$name.time" | sed 's/^\s*//' | tr '\n' ';')"
}
# yade_run NAME LAW SEED DIR: the same test in YADE (bench/yade/triax.py, one thread), as
# bench/yade/run_seeds.sh runs it; CSV + JSON + log (with the /usr/bin/time report) in DIR
yade_run() {
  local name=$1 law=$2 seed=$3 dir=$4 rc=0
  # shellcheck disable=SC2046
  local cmd=(yade -j1 -n -x bench/yade/triax.py $(yade_params "$law") --N 1000 --seed "$seed"
             --pack "$PACKS/pack_N1000_seed${seed}_e0.68.txt" --out "$dir/$name.csv")
  log "## $name  load before: $(cut -d' ' -f1-3 /proc/loadavg)"
  log "$ ${cmd[*]}"
  $NICE /usr/bin/time -v "${cmd[@]}" > "$dir/$name.log" 2>&1 || rc=$?
  sed -i "s#$(pwd)/##g" "$dir/$name.json" "$dir/$name.log" 2>/dev/null || true  # no machine paths
  log "## $name  exit $rc, load after: $(cut -d' ' -f1-3 /proc/loadavg), $(grep -E 'User time|Elapsed' "$dir/$name.log" | sed 's/^\s*//' | tr '\n' ';')"
}

if [ "$MODE" = speed ]; then
  command -v yade > /dev/null || { echo "yade not installed (bench/yade/install.sh)" >&2; exit 2; }
  S=$OUT/speed; mkdir -p "$S"; LOG=$S/run.log
  log "# speed $(date -u '+%Y-%m-%d %H:%M:%S UTC') $($DEMCAL --version 2>/dev/null || echo demcal) ($DEMCAL), $(yade --version 2>/dev/null | head -1), $(nproc) cores"
  for r in $(seq 1 "${REPEAT:-1}"); do
    for law in $LAWS; do
      yade_run "yade_${law}_seed1_r$r" "$law" 1 "$S"
      demcal_run "demcal_${law}_seed1_r$r" "$law" 1 "$S" "${YADE_CONTROLS[@]}"
      # pipeline.yaml's own relaxation controls (safety 1.0, tolerance 2.5e-3)
      demcal_run "demcal_default_${law}_seed1_r$r" "$law" 1 "$S"
    done
  done
else
  log "# $(date -u '+%Y-%m-%d %H:%M:%S UTC') $($DEMCAL --version 2>/dev/null || echo demcal) ($DEMCAL), $(nproc) cores"
  for law in $LAWS; do
    for seed in $SEEDS; do
      demcal_run "${law}_seed${seed}" "$law" "$seed" "$OUT" "${YADE_CONTROLS[@]}"
    done
  done
fi

if [ "${PLOT:-1}" != 0 ]; then
  $PYTHON bench/validate/compare.py
fi
