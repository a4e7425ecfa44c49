# -*- coding: utf-8 -*-
"""
YADE side of the DEM speed benchmark (issue 3): the same case as `demcal bench`.
Loads a YADE text packing, applies the HM (or CL) law exactly as ../shared/peers/yade/triax.py,
compresses isotropically to 0.2 MPa (stress within 0.1 %, unbalanced force < 1e-3), then times
N further DEM steps with the servo on. Prints one JSON line: BENCH {...}.

    yade -n -x bench/dem_yade_bench.py --pack PACK.txt --law HM --steps 3000
"""
import sys, time, json, argparse
from yade import pack

ap = argparse.ArgumentParser()
ap.add_argument('--pack', required=True)
ap.add_argument('--law', default='HM', choices=['CL', 'HM'])
ap.add_argument('--steps', type=int, default=3000)
ap.add_argument('--conf', type=float, default=2e5)
args, _ = ap.parse_known_args(sys.argv[1:])

if args.law == 'CL':
    Ec, nu, mu, beta, eta = 4e9, 0.33, 29.0, 0.13, 0.13
    mat = CohFrictMat(young=Ec, poisson=nu, frictionAngle=radians(mu), density=2650e3, isCohesive=False,
                      normalCohesion=0, shearCohesion=0, alphaKr=beta, alphaKtw=beta, momentRotationLaw=True,
                      etaRoll=eta, etaTwist=eta)
    iloop = InteractionLoop([Ig2_Sphere_Sphere_ScGeom6D()], [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
                            [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(always_use_moment_law=True, useIncrementalForm=True)])
else:
    Ec, nu, mu, beta, eta = 4.12e9, 0.064, 30.387, 0.148, 0.202
    mat = FrictMat(young=Ec, poisson=nu, frictionAngle=radians(mu), density=2650e3)
    iloop = InteractionLoop([Ig2_Sphere_Sphere_ScGeom()], [Ip2_FrictMat_FrictMat_MindlinPhys(krot=beta, ktwist=beta, eta=eta)],
                            [Law2_ScGeom_MindlinPhys_Mindlin(includeMoment=True)])
O.periodic = True
sp = pack.SpherePack()
sp.load(args.pack)
cell0 = sp.cellSize
m = O.materials.append(mat)
sp.toSimulation(material=m)
O.cell.hSize = Matrix3(cell0[0], 0, 0, 0, cell0[1], 0, 0, 0, cell0[2])
state = {'done': False}
def mark_done():
    state['done'] = True
O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb()]), iloop,
             GlobalStiffnessTimeStepper(timestepSafetyCoefficient=0.8),
             PeriTriaxController(label='triax', stressMask=7, dynCell=True, maxUnbalanced=1e-3, relStressTol=1e-3,
                                 goal=Vector3(-args.conf, -args.conf, -args.conf), maxStrainRate=Vector3(1, 1, 1),
                                 doneHook='mark_done()'),
             NewtonIntegrator(damping=0.2)]
t0 = time.time(); c0 = time.process_time(); it0 = O.iter
while True:
    O.run(200, True)
    if state['done'] and unbalancedForce() < 1e-3:
        break
comp_wall = time.time() - t0; comp_steps = O.iter - it0
n = len(O.bodies)
t1 = time.time(); c1 = time.process_time(); it1 = O.iter
O.run(args.steps, True)
wall = time.time() - t1; cpu = time.process_time() - c1; steps = O.iter - it1
res = dict(code='yade ' + yade.config.version, law=args.law.lower(), grains=n, steps=steps, wall_s=wall, cpu_s=cpu,
           grain_steps_per_s=n * steps / wall, grain_steps_per_cpu_s=n * steps / cpu,
           contacts_per_grain=2.0 * sum(1 for i in O.interactions if i.isReal) / 2.0 / n,
           dt_s=O.dt, compaction_steps=comp_steps, compaction_wall_s=comp_wall, void_ratio=porosity() / (1 - porosity()),
           threads=O.numThreads)
print('BENCH ' + json.dumps(res)); sys.stdout.flush()
