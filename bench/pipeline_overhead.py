#!/usr/bin/env python3
"""Filter and I/O overhead of an assimilation, and the parallel efficiency of its DEM stages,
from the timing sidecars a run leaves (`*.timing.json`, see stages/README.md).

    python3 bench/pipeline_overhead.py stages/ N1000

DEM compute = the particles' own wall time (per-particle clocks inside the workers, around
              the DEM work only).
Stage wall  = the whole compact/shear stage (reading inputs, computing, writing files; in a
              local `demcal assimilate` the states are written only at the steps that keep
              them, `states_written` in the sidecar).
overhead    = (shear + compact stage wall - DEM compute / threads) + filter wall, over the total.
parallel efficiency = DEM compute / (threads x stage wall).
"""
import json, sys, pathlib

run = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "stages")
grains = sys.argv[2] if len(sys.argv) > 2 else "N1000"
dem = stage = filt = 0.0
threads = None
steps = 0
for kind in ("compact", "shear"):
    for f in sorted((run / kind / grains).glob("step_*.timing.json")):
        t = json.loads(f.read_text())
        stage += t["wall_s"]
        dem += sum(t["particle_wall_s"])
        threads = t.get("threads") or threads
        steps += 1
for f in sorted((run / "filter" / grains).glob("step_*.timing.json")):
    filt += json.loads(f.read_text())["wall_s"]
import os
threads = threads or os.cpu_count()
total = stage + filt
io = stage - dem / threads
print(f"loading steps timed: {steps} (incl. compaction), threads: {threads}")
print(f"DEM compute (sum over particles): {dem:.1f} s; DEM stage wall: {stage:.1f} s; filter wall: {filt:.2f} s")
print(f"filter + I/O + scheduling overhead: {100 * (io + filt) / total:.2f} % of {total:.1f} s "
      f"(filter alone {100 * filt / total:.2f} %)")
print(f"parallel efficiency of the DEM stages: {100 * dem / (threads * stage):.1f} %")
