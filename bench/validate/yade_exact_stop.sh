#!/usr/bin/env bash
# YADE with the isotropic compaction stopped at the first equilibrium, as demcal stops it.
# bench/yade/triax.py runs the compaction in chunks of 200 DEM steps (O.run(200)) and checks
# the equilibrium only between chunks, so YADE's compaction counts are multiples of 200 (800,
# 1000, 1200) and it relaxes up to 199 steps longer than demcal before the shear starts. This
# script runs a copy of triax.py with O.run(1) there (nothing else changed) on seed 1, both laws,
# for the first 5 loading steps (--stopAt 0.005), into bench/validate/out/exact_stop/ (the
# patched copy is made there each run and not committed: triax.py is the one source).
# Usage: bench/validate/yade_exact_stop.sh     (needs yade; ~1 min CPU per law, slow Python loop)
set -euo pipefail
cd "$(dirname "$0")/../.."
D=bench/validate/out/exact_stop
mkdir -p "$D"
sed 's/^    O.run(200, True)$/    O.run(1, True)/' bench/yade/triax.py > "$D/triax_exact_stop.py"
[ "$(diff bench/yade/triax.py "$D/triax_exact_stop.py" | grep -c '^>')" = 1 ] || { echo "patch did not apply once" >&2; exit 1; }
for law in CL HM; do
  case $law in
    CL) P="--Ec 4e9 --nu 0.33 --mu 29 --beta_m 0.13 --eta_m 0.13" ;;
    HM) P="--Ec 4.12e9 --nu 0.064 --mu 30.387 --beta_m 0.148 --eta_m 0.202" ;;
  esac
  l=$(echo $law | tr A-Z a-z)
  # shellcheck disable=SC2086
  nice -n 10 yade -j1 -n -x "$D/triax_exact_stop.py" --law $law $P --N 1000 --seed 1 \
    --pack bench/yade/out/pack_N1000_seed1_e0.68.txt --stopAt 0.005 --out "$D/yade_${l}_seed1.csv" \
    > "$D/yade_${l}_seed1.log" 2>&1
  sed -i "s#$(pwd)/##g" "$D/yade_${l}_seed1.json" "$D/yade_${l}_seed1.log"
  grep "isotropic state" "$D/yade_${l}_seed1.log"
done
