#!/usr/bin/env bash
# LAMMPS vs demcal DEM speed on the same packing, one core each, round-robin (issue 13, item 4).
# Run by hand from anywhere, not in CI; it installs nothing. Usage:
#   bench/lammps_side_by_side.sh OUTDIR [STEPS] [REPEAT]        (STEPS 20000, REPEAT 3 by default)
# Needs `lmp` (Debian: apt-get install -y --no-install-recommends lammps), python3 with numpy,
# and target/release/demcal (or DEMCAL=/path/to/demcal). Every file it writes goes under OUTDIR,
# which must lie outside the repository (or under its ignored target/).
# What each row measures and why the states differ: bench/lammps/README.md.
# Optional environment: PACK (the YADE text packing), DEMCAL, LMP, CORE (the core to pin to, 1),
# LIKE_DT (LAMMPS's like-for-like dt; default: demcal's own dt, from an untimed 100-step demcal
# run after its compaction),
# WARMUP (untimed LAMMPS steps before each timed run, 2000), PREP_DRAG / PREP_FREE (prep.in's
# relaxation steps with / without the viscous drag, 10000 / 5000).
set -euo pipefail
OUTDIR=${1:?usage: $0 OUTDIR [STEPS] [REPEAT]}
STEPS=${2:-20000}
REPEAT=${3:-3}
root=$(cd "$(dirname "$0")/.." && pwd -P)
cd "$root"
PACK=${PACK:-bench/yade/out/pack_N1000_seed1_e0.68.txt}
DEMCAL=${DEMCAL:-target/release/demcal}
LMP=${LMP:-lmp}
CORE=${CORE:-1}
WARMUP=${WARMUP:-2000}
PREP_DRAG=${PREP_DRAG:-10000}
PREP_FREE=${PREP_FREE:-5000}
MOMENT_LAW=yade     # demcal runs with --set dem.moment_law=yade; LAMMPS's SDS rolling is fitted to it

if ! command -v "$LMP" >/dev/null 2>&1; then
  echo "error: '$LMP' (LAMMPS) not found. On Debian/Ubuntu: apt-get install -y --no-install-recommends lammps" >&2
  exit 2
fi
lmp_help=$("$LMP" -h 2>/dev/null || true)
if ! grep -q 'gran/hooke/history' <<<"$lmp_help"; then
  echo "error: '$LMP' has no GRANULAR package (pair styles granular, gran/hooke/history)" >&2
  exit 2
fi
[ -x "$DEMCAL" ] || { echo "error: $DEMCAL not found or not executable (build it: cargo build --release, or set DEMCAL)" >&2; exit 2; }
python3 -c 'import numpy' 2>/dev/null || { echo "error: python3 with numpy is needed (bench/lammps/make_data.py)" >&2; exit 2; }
[ -f "$PACK" ] || { echo "error: packing $PACK not found" >&2; exit 2; }

OUT=$(realpath -m "$OUTDIR")
case "$OUT/" in
  "$root/target/"*) ;;
  "$root/"*) echo "error: OUTDIR $OUT is inside the repository; give a directory outside it (or under target/)" >&2; exit 2 ;;
esac
mkdir -p "$OUT/runs"
export OMP_NUM_THREADS=1

pin=()
if command -v taskset >/dev/null 2>&1 && [ "$(nproc --all)" -gt "$CORE" ]; then pin=(taskset -c "$CORE"); fi

demcal_cmd=("$DEMCAL" --set dem.moment_law=$MOMENT_LAW bench --packing "$PACK" --law hm
  --param Ec=4.12e9 --param nu=0.064 --param mu=30.387 --param beta_m=0.148 --param eta_m=0.202 --json)

{
  echo "# machine: $(nproc --all) cores,$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2); pinned: ${pin[*]:-no}"
  echo "# LAMMPS: $(grep -m1 'Large-scale' <<<"$lmp_help" | sed 's/.*Simulator - //'); demcal: $(git -C "$root" rev-parse --short HEAD 2>/dev/null || echo '?') $(git -C "$root" diff --quiet HEAD -- src 2>/dev/null || echo '(src modified)')"
  echo "# packing: $PACK; steps $STEPS; repeats $REPEAT; load before: $(cut -d' ' -f1-3 /proc/loadavg)"
} | tee "$OUT/header.txt"

# 1. Data file and the moment-law stand-ins; 2. demcal's dt (untimed); 3. LAMMPS prep (untimed).
python3 bench/lammps/make_data.py "$PACK" "$OUT" --moment-law $MOMENT_LAW | tee "$OUT/make_data.txt"
read -r KROLL MUROLL SKIN_LIKE < <(python3 -c 'import json,sys; i=json.load(open(sys.argv[1]))
print(i["kroll_n_per_m"], i["muroll"], "%.3g" % i["demcal_skin_m"])' "$OUT/pack_info.json")
if [ -z "${LIKE_DT:-}" ]; then
  "${pin[@]}" "${demcal_cmd[@]}" --steps 100 > "$OUT/demcal_dt_probe.json"
  LIKE_DT=$(python3 -c 'import json,sys; l=[l for l in open(sys.argv[1]) if l.startswith("{")][-1]
print("%.3g" % json.loads(l)["dt_s"])' "$OUT/demcal_dt_probe.json")
fi
echo "# like-for-like LAMMPS run: dt $LIKE_DT s (demcal's), skin $SKIN_LIKE m (demcal's, 0.1 x mean radius); SDS k_roll $KROLL N/m, mu_roll $MUROLL"
"${pin[@]}" "$LMP" -nocite -log none -in bench/lammps/prep.in -var out "$OUT" -var kroll "$KROLL" -var muroll "$MUROLL" \
  -var drag_steps "$PREP_DRAG" -var free_steps "$PREP_FREE" > "$OUT/prep.txt" 2>&1 \
  || { echo "error: prep.in failed, see $OUT/prep.txt" >&2; tail -5 "$OUT/prep.txt" >&2; exit 1; }
grep '^PREP ' "$OUT/prep.txt" | sed 's/^/# relaxed: /'

lmp_run() {  # law skin dt
  "${pin[@]}" "$LMP" -nocite -log none -in bench/lammps/bench.in -var out "$OUT" -var law "$1" -var skin "$2" \
    -var dt "$3" -var nsteps "$STEPS" -var warmup "$WARMUP" -var kroll "$KROLL" -var muroll "$MUROLL"
}
run_case() {
  case $1 in
    lmp_hm_like) lmp_run hm "$SKIN_LIKE" "$LIKE_DT" ;;
    lmp_hm_own) lmp_run hm 0.00064 1.9e-4 ;;
    lmp_hooke) lmp_run hooke 0.00064 1.9e-4 ;;
    demcal_hm) "${pin[@]}" "${demcal_cmd[@]}" --steps "$STEPS" ;;
  esac
}
cases=(lmp_hm_like lmp_hm_own lmp_hooke demcal_hm)
: > "$OUT/timings.jsonl"
for ((rnd = 1; rnd <= REPEAT; rnd++)); do
  for c in "${cases[@]}"; do
    f="$OUT/runs/${c}_$rnd.txt"
    load=$(cut -d' ' -f1 /proc/loadavg)
    run_case "$c" > "$f" 2>&1 || { echo "error: $c failed, see $f" >&2; tail -5 "$f" >&2; exit 1; }
    python3 - "$c" "$rnd" "$f" "$load" >> "$OUT/timings.jsonl" <<'PY'
import json, re, sys
case, rnd, path, load = sys.argv[1], int(sys.argv[2]), sys.argv[3], float(sys.argv[4])
out = open(path).read()
r = dict(case=case, round=rnd, load1_before=load)
if case.startswith('lmp'):
    loop = re.findall(r'Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms', out)[-1]
    t, procs, steps, atoms = float(loop[0]), int(loop[1]), int(loop[2]), int(loop[3])
    z, p = re.findall(r'^BENCH Z (\S+) p_Pa (\S+)', out, re.M)[-1]
    r.update(loop_s=t, procs=procs, steps=steps, grains=atoms, gsps=atoms * steps / t,
             cpu_pct=float(re.findall(r'([\d.]+)% CPU use', out)[-1]),
             rebuilds=int(re.findall(r'Neighbor list builds = (\d+)', out)[-1]),
             pairs_per_grain=float(re.findall(r'Ave neighs/atom = ([\d.eE+-]+)', out)[-1]),
             Z=float(z), p_end_pa=float(p))
else:
    j = json.loads([l for l in out.splitlines() if l.startswith('{')][-1])
    r.update(steps=j['steps'], grains=j['grains'], gsps=j['grain_steps_per_s'],
             cpu_pct=100 * j['cpu_s'] / j['wall_s'] if j.get('cpu_s') else None,
             rebuilds=j['rebuilds'], pairs_per_grain=j['pairs_per_grain'],
             Z=2 * j['contacts_per_grain'], dt_s=j['dt_s'], void_ratio=j['void_ratio'],
             machine_code=j['machine_code'], compaction_steps=j['compaction_steps'])
print(json.dumps(r))
PY
    tail -1 "$OUT/timings.jsonl" | python3 -c 'import json,sys; r=json.loads(sys.stdin.read())
print("#  round %d %-12s %.4g M grain-steps/s, CPU %s%%, load %.2f" % (r["round"], r["case"], r["gsps"]/1e6,
      "?" if r["cpu_pct"] is None else "%.1f" % r["cpu_pct"], r["load1_before"]))'
  done
done
echo "# load after: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$OUT/header.txt"

python3 - "$OUT" "$LIKE_DT" "$SKIN_LIKE" "$KROLL" "$MUROLL" "$WARMUP" <<'PY' | tee "$OUT/table.md"
import json, statistics, sys
out, like_dt, like_skin, kroll, muroll, warmup = sys.argv[1:7]
def e(x):  # 1.68e-4
    return ('%.2e' % float(x)).replace('e-0', 'e-')
runs = [json.loads(l) for l in open(out + '/timings.jsonl')]
by = {}
for r in runs:
    by.setdefault(r['case'], []).append(r)
rows = [
    ('lmp_hm_like', 'LAMMPS granular', f'hertz/material + mindlin + rolling sds + twisting marshall, demcal\'s dt {e(like_dt)} s and skin {float(like_skin)*1e3:.2f} mm (like for like)'),
    ('lmp_hm_own', 'LAMMPS granular', 'same law, its own dt 1.9e-4 s and skin 0.64 mm'),
    ('lmp_hooke', 'LAMMPS gran/hooke/history', 'linear spring + history, no moments, dt 1.9e-4 s, skin 0.64 mm'),
    ('demcal_hm', 'demcal', 'HM + rolling/twisting (dem.moment_law=yade), servo at 0.2 MPa, own dt'),
]
med = {k: statistics.median(r['gsps'] for r in v) for k, v in by.items()}
ref = med.get('demcal_hm')
print('| code | law / variant | Z (contacts per grain) | grain-steps/s per run | median | demcal median / this |')
print('|---|---|---|---|---|---|')
for k, code, variant in rows:
    v = by.get(k)
    if not v:
        continue
    z = statistics.mean(r['Z'] for r in v)
    per = ', '.join('%.3f M' % (r['gsps'] / 1e6) for r in v)
    print(f'| {code} | {variant} | {z:.2f} | {per} | {med[k] / 1e6:.3f} M | {ref / med[k]:.2f} |')
print()
print('| run | dt [s] | skin [mm] | neighbour rebuilds | candidate pairs per grain | state at the end | CPU % (min) |')
print('|---|---|---|---|---|---|---|')
skins = {'lmp_hm_like': float(like_skin) * 1e3, 'lmp_hm_own': 0.64, 'lmp_hooke': 0.64, 'demcal_hm': float(like_skin) * 1e3}
for k, code, _ in rows:
    v = by.get(k)
    if not v:
        continue
    reb = '/'.join(str(r['rebuilds']) for r in v)
    pairs = statistics.mean(r['pairs_per_grain'] for r in v)
    cpu = [r['cpu_pct'] for r in v if r['cpu_pct'] is not None]
    if k == 'demcal_hm':
        dt = e(statistics.mean(r['dt_s'] for r in v)) + ' (mean)'
        state = 'servo at 0.2 MPa, e = %.4f, %s code' % (v[0]['void_ratio'], v[0]['machine_code'])
    else:
        dt = e(like_dt) if k == 'lmp_hm_like' else '1.9e-4'
        state = 'fixed box, p = %.0f kPa' % (statistics.mean(r['p_end_pa'] for r in v) / 1e3)
    print(f'| {k} | {dt} | {skins[k]:.2f} | {reb} | {pairs:.2f} | {state} | {min(cpu):.1f} |' if cpu else
          f'| {k} | {dt} | {skins[k]:.2f} | {reb} | {pairs:.2f} | {state} | ? |')
print()
print(f'Rate: LAMMPS = atoms x steps / its last "Loop time" (after {warmup} untimed warm-up steps that rebuild the contact history); demcal = its JSON grain_steps_per_s.')
print(f'LAMMPS SDS rolling stands in for demcal\'s moment law: k_roll = {kroll} N/m, mu_roll = {muroll} (bench/lammps/make_data.py).')
low = [f"{r['case']} round {r['round']} ({r['cpu_pct']:.1f} %)" for r in runs if r['cpu_pct'] is not None and r['cpu_pct'] < 97]
if low:
    print('Warning: runs below 97 % CPU (the machine was busy; rerun on a quiet machine): ' + ', '.join(low))
PY
echo "# files: $OUT (timings.jsonl, table.md, runs/, prep.txt)"
