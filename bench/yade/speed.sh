#!/usr/bin/env bash
# YADE grain-steps per second on the seed-1 N=1000 packing at 0.2 MPa, HM and CL, one core.
# Run by hand (not in CI), side by side with `demcal bench` in the same session, e.g.
#   bench/yade/speed.sh              # both laws, 10000 timed steps each
#   STEPS=20000 bench/yade/speed.sh hm
# Needs YADE 2023.02a (bench/yade/install.sh). For each law:
#   A. triax.py loads out/pack_N1000_seed1_e0.68.txt, compresses isotropically to 0.2 MPa
#      (stress within 0.1 %, unbalanced < 1e-3), saves that state (--savePack) and shears to 1 %
#      axial strain (--stopAt 0.01, 10 increments): its JSON gives the shear-phase rate.
#   B. speed_time.py reloads the saved 0.2 MPa state and times STEPS DEM steps (after 200 warm-up
#      steps) twice: mode=hold, the servo holding 0.2 MPa on all axes (what `demcal bench` times),
#      then mode=shear, continuous axial compression at 0.1/s with the lateral stress held.
# Prints grain-steps/s (wall, and per CPU second of the process); the load before and after.
# On a loaded machine compare the per-CPU-second rates, and run demcal bench right beside it.
# NICE="nice -n 10" bench/yade/speed.sh  to be polite on a shared machine.
set -eu
cd "$(dirname "$0")"
STEPS=${STEPS:-10000}
PACK=${PACK:-out/pack_N1000_seed1_e0.68.txt}
[ -f "$PACK" ] || { echo "missing $PACK" >&2; exit 2; }
CL="--law CL --Ec 4e9 --nu 0.33 --mu 29 --beta_m 0.13 --eta_m 0.13"
HM="--law HM --Ec 4.12e9 --nu 0.064 --mu 30.387 --beta_m 0.148 --eta_m 0.202"
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
echo "machine: $(nproc) cores, $(uname -srm); yade $(dpkg-query -W -f='${Version}' yade 2>/dev/null || echo '?')"
echo "load before: $(uptime)"
for law in ${*:-hm cl}; do
  case $law in hm) P=$HM;; cl) P=$CL;; *) echo "law hm|cl" >&2; exit 2;; esac
  ${NICE:-} yade -j1 -n -x triax.py $P --N 1000 --pack "$PACK" --stopAt 0.01 \
       --savePack "$tmp/$law.yade.gz" --out "$tmp/$law.csv" > "$tmp/$law.log" 2>&1 \
    || { tail -20 "$tmp/$law.log" >&2; exit 1; }
  python3 - "$tmp/$law.json" "$law" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1])); c, sh = s['compaction'], s['shear']
print('TRIAX  law=%s N=%d compaction_steps=%d shear_steps(0-1%%)=%d wall_s=%.2f steps_per_s=%.0f grain_steps_per_s=%.0f'
      % (sys.argv[2], s['N'], c['iters'], sh['iters'], sh['wall_s'], sh['steps_per_s'], sh['particle_steps_per_s']))
EOF
  ${NICE:-} yade -j1 -n -x speed_time.py "$tmp/$law.yade.gz" "$law" "$STEPS" 2>&1 | grep "^SPEED"
done
echo "load after:  $(uptime)"
