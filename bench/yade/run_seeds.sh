#!/usr/bin/env bash
# YADE scatter over packing seeds (issue 8), run by hand, not in CI.
# Usage (from the repository root or anywhere): bench/yade/run_seeds.sh [seed...]   (default: 2 3)
# For each seed k:
#   1. prep_seed<k>: one-time preparation of pack_N1000_seed<k>_e0.68.txt (cloud -> e <= 0.68 at
#      20 kPa) with the CL parameter set, exactly as the shared seed-1 pack was made; the run stops
#      after one increment (--stopAt 0.001), its CSV is not a result.
#   2. cl_N1000_seed<k>, hm_N1000_seed<k>: full 100-increment runs that LOAD the prepared pack,
#      as every seed-1 run in ../shared/peers/yade/out did (so all seeds follow one protocol).
# One run at a time, -j1, nice 10 (2-core machine shared with compilers).
# Writes out/<name>.{csv,json,log}; out/run_seeds.log has start/end times and load averages.
set -u
cd "$(dirname "$0")"
mkdir -p out
CL="--law CL --Ec 4e9 --nu 0.33 --mu 29 --beta_m 0.13 --eta_m 0.13"
HM="--law HM --Ec 4.12e9 --nu 0.064 --mu 30.387 --beta_m 0.148 --eta_m 0.202"
TIME=""; [ -x /usr/bin/time ] && TIME="/usr/bin/time -v"
run() { # name args...
  local name=$1; shift
  echo "== $name $(date -Is) load: $(cat /proc/loadavg)" | tee -a out/run_seeds.log
  echo "   cmd: yade -j1 -n -x triax.py $* --out out/$name.csv" | tee -a out/run_seeds.log
  nice -n 10 $TIME yade -j1 -n -x triax.py "$@" --out out/$name.csv > out/$name.log 2>&1
  local rc=$?
  sed -i "s#$(pwd)/##g" out/$name.json out/$name.log 2>/dev/null   # keep files free of machine paths
  echo "   rc=$rc end $(date -Is) load: $(cat /proc/loadavg)" | tee -a out/run_seeds.log
}
for k in ${*:-2 3}; do
  pack=out/pack_N1000_seed${k}_e0.68.txt
  [ -f "$pack" ] || run prep_seed$k $CL --N 1000 --seed $k --stopAt 0.001
  run cl_N1000_seed$k $CL --N 1000 --seed $k
  run hm_N1000_seed$k $HM --N 1000 --seed $k
done
