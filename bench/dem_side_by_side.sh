#!/usr/bin/env bash
# Side-by-side DEM speed: YADE 2023.02a vs demcal on the same packing, law and machine, one core
# each (issue 3). Run by hand, not in CI. YADE comes from the Debian package (see
# ../shared/peers/yade/install.sh). Usage:
#   bench/dem_side_by_side.sh PACK.txt [STEPS] [LAW]      (LAW: HM or CL, default HM)
# demcal runs at YADE's time-step safety 0.8 (pipeline.yaml's is 1.0), so both codes take the
# same time step. Prints one BENCH json line per code (demcal also with --portable-code) and the ratio of
# grain-steps per second (wall and CPU).
set -euo pipefail
PACK=${1:?usage: $0 PACK.txt [STEPS] [HM|CL]}
STEPS=${2:-3000}
LAW=${3:-HM}
law_lc=$(echo "$LAW" | tr 'A-Z' 'a-z')
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
echo "# machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), load: $(cut -d' ' -f1-3 /proc/loadavg)"
yade_line=$(yade -n -x bench/dem_yade_bench.py --pack "$PACK" --law "$LAW" --steps "$STEPS" 2>/dev/null | grep '^BENCH ' | sed 's/^BENCH //')
echo "YADE   $yade_line"
if [ -x target/release/demcal ] && target/release/demcal bench --help >/dev/null 2>&1; then
  demcal_line=$(target/release/demcal --set dem.timestep_safety=0.8 bench --packing "$PACK" --law "$law_lc" --steps "$STEPS" --json)
  # The same engine with the hot loops in the portable x86-64 code, for the AVX2 gain.
  portable_line=$(target/release/demcal --set dem.timestep_safety=0.8 bench --portable-code --packing "$PACK" --law "$law_lc" --steps "$STEPS" --json)
  echo "demcal-portable $portable_line"
else
  cargo test --release --lib --no-run >/dev/null 2>&1
  bin=$(ls -t target/release/deps/demcal-* | grep -v '\.d$' | head -1)
  demcal_line=$(DEMCAL_YADE_PACK="$PACK" DEMCAL_BENCH_STEPS="$STEPS" DEMCAL_LAW="$law_lc" \
    "$bin" dem::tests::yade_peer::bench_on_yade_packing --ignored --nocapture 2>/dev/null | grep '^BENCH ' | sed 's/^BENCH //')
fi
echo "demcal $demcal_line"
python3 - "$yade_line" "$demcal_line" <<'PY'
import json, sys
y, d = json.loads(sys.argv[1]), json.loads(sys.argv[2])
print("ratio demcal/YADE grain-steps/s: wall %.2f, CPU %.2f (YADE %.2fM wall %.2fM CPU; demcal %.2fM wall %.2fM CPU)" % (
    d["grain_steps_per_s"] / y["grain_steps_per_s"], d["grain_steps_per_cpu_s"] / y["grain_steps_per_cpu_s"],
    y["grain_steps_per_s"] / 1e6, y["grain_steps_per_cpu_s"] / 1e6, d["grain_steps_per_s"] / 1e6, d["grain_steps_per_cpu_s"] / 1e6))
PY
