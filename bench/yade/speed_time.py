# -*- coding: utf-8 -*-
"""Time a fixed number of YADE DEM steps on a saved confined state (made by triax.py --savePack).

    yade -j1 -n -x speed_time.py STATE.yade.gz LAW [STEPS]

The state is the packing after isotropic compression to sigma_c. Two timings, one line each:
  SPEED mode=hold : STEPS steps with PeriTriaxController holding sigma_c on all axes (stressMask=7),
                    the situation `demcal bench` times;
  SPEED mode=shear: then STEPS steps of triax.py's shear protocol (stressMask=3, lateral stress held,
                    axial strain in increments of 0.1 % at up to 0.1/s, each increment relaxed to
                    stress within 0.1 % and unbalanced force < 1e-3 before the next; the goal is moved
                    by a Python hook once per increment, i.e. every few hundred steps).
Each after 200 warm-up steps; wall and CPU (time.process_time, whole process) rates are printed.
"""
import sys, time
state, law = sys.argv[1], sys.argv[2]
nsteps = int(sys.argv[3]) if len(sys.argv) > 3 else 10000
O.load(state)
triax = [e for e in O.engines if isinstance(e, PeriTriaxController)][0]
triax.doneHook = ''              # triax.py's hook function does not exist in this script
triax.maxUnbalanced = -1.0       # never "done": the servo keeps acting, no hook, the engine never stops
n = len(O.bodies)

def timed(mode):
    O.run(200, True)             # warm-up (collider, caches)
    it0 = O.iter
    w0, c0 = time.time(), time.process_time()
    O.run(nsteps, True)
    w, c = time.time() - w0, time.process_time() - c0
    k = O.iter - it0
    nc = sum(1 for i in O.interactions if i.isReal)
    print('SPEED mode=%s law=%s N=%d threads=%d steps=%d wall_s=%.3f cpu_s=%.3f steps_per_s=%.1f '
          'grain_steps_per_s=%.0f grain_steps_per_cpu_s=%.0f contacts_per_grain=%.2f dt=%.3e unbalanced=%.2e e_a=%.5f'
          % (mode, law, n, O.numThreads, k, w, c, k / w, n * k / w, n * k / c, 2.0 * nc / n, O.dt,
             unbalancedForce(), -triax.strain[2]))
    sys.stdout.flush()

timed('hold')
conf = -triax.goal[0]
O.cell.trsf = Matrix3.Identity
O.cell.velGrad = Matrix3.Zero
setRefSe3()
triax.stressMask = 3
triax.globUpdate = 1
triax.maxStrainRate = Vector3(1.0, 1.0, 0.1)
triax.maxUnbalanced = 1e-3
triax.relStressTol = 1e-3
triax.goal = Vector3(-conf, -conf, -0.001)
def next_increment():
    g = triax.goal
    triax.goal = Vector3(g[0], g[1], g[2] - 0.001)
triax.doneHook = 'next_increment()'
timed('shear')
