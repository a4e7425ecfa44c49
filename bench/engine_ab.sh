#!/usr/bin/env bash
# Two builds of demcal, and optionally YADE, on the same packing, round-robin on one pinned core
# (issue 13): the way to measure a change to the engine on a machine whose speed drifts by tens
# of per cent within minutes. Each round runs every code once, back to back; the ratios are
# taken within a round. Run by hand, not in CI.
#   bench/engine_ab.sh BASE_BIN NEW_BIN [ROUNDS] [STEPS] [PACK] [--yade]
# BASE_BIN: the baseline build (e.g. `git worktree add /tmp/base <commit>` and build there).
# Both run HM with YADE's moment law at pipeline.yaml's time-step safety, or at YADE's 0.8 with
# --yade (then YADE runs too, the same packing and steps, `bench/dem_yade_bench.py`).
set -euo pipefail
BASE=${1:?usage: $0 BASE_BIN NEW_BIN [ROUNDS] [STEPS] [PACK] [--yade]}
NEW=${2:?usage: $0 BASE_BIN NEW_BIN [ROUNDS] [STEPS] [PACK] [--yade]}
ROUNDS=${3:-4}
STEPS=${4:-20000}
here=$(cd "$(dirname "$0")/.." && pwd)
PACK=${5:-$here/bench/yade/out/pack_N1000_seed1_e0.68.txt}
WITH_YADE=${6:-}
core=$(($(nproc) - 1))
cd "$here"
echo "# machine: $(nproc) cores,$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), load: $(cut -d' ' -f1-3 /proc/loadavg), core $core"
sets=(--set dem.moment_law=yade)
if [ "$WITH_YADE" = "--yade" ]; then sets+=(--set dem.timestep_safety=0.8); fi
out=$(mktemp)
for r in $(seq "$ROUNDS"); do
  if [ "$WITH_YADE" = "--yade" ]; then
    taskset -c "$core" yade -n -x bench/dem_yade_bench.py --pack "$PACK" --law HM --steps "$STEPS" 2>/dev/null \
      | grep '^BENCH ' | sed "s/^BENCH /$r yade /" >>"$out"
  fi
  for b in base new; do
    bin=$BASE; [ $b = new ] && bin=$NEW
    echo "$r $b $(taskset -c "$core" "$bin" "${sets[@]}" bench --packing "$PACK" --law hm --steps "$STEPS" --json)" >>"$out"
  done
done
python3 - "$out" <<'PY'
import json, sys, statistics
rounds = {}
for line in open(sys.argv[1]):
    r, code, js = line.split(" ", 2)
    rounds.setdefault(r, {})[code] = json.loads(js)
ratios = {"new/base": []}
for r, d in sorted(rounds.items(), key=lambda x: int(x[0])):
    g = {k: v["grain_steps_per_s"] / 1e6 for k, v in d.items()}
    laws = {k: v["laws_s"] for k, v in d.items() if "laws_s" in v}
    line = f"round {r}: " + ", ".join(f"{k} {g[k]:.2f} M grain-steps/s" for k in g)
    line += f"; laws {laws['base']:.2f} s -> {laws['new']:.2f} s"
    ratios["new/base"].append(g["new"] / g["base"])
    if "yade" in g:
        ratios.setdefault("new/yade", []).append(g["new"] / g["yade"])
        ratios.setdefault("base/yade", []).append(g["base"] / g["yade"])
    print(line)
for k, v in ratios.items():
    print(f"{k}: median {statistics.median(v):.2f}, range {min(v):.2f} to {max(v):.2f} ({len(v)} rounds)")
PY
rm -f "$out"
