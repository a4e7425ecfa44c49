# -*- coding: utf-8 -*-
"""
demcal reference peer: YADE drained triaxial compression (DTC) of a periodic
polydisperse sphere packing, following the setup of Cheng, Shuku, Thoeni,
Yamamoto (Powders & Grains 2017) as published in the authors' own YADE scripts
(grainLearning repo: mcTriaxCL.py / mcTriaxHM.py): periodic cell,
PeriTriaxController servo, density scaling 1e3, local damping 0.2,
strain rate 0.1/s, 100 strain increments each ending in quasi-static
equilibrium (unbalanced force < 1e-3).

Run headless:
    yade -n -x triax.py --law CL --N 1000 --out out/cl_1000.csv
    yade -j2 -n -x triax.py --law HM ...
Every option can also be given as an env var DEMCAL_<NAME> (e.g. DEMCAL_LAW=HM).
"""
import sys, os, time, math, json, argparse
import yade.config
from yade import pack

# ----------------------------------------------------------------- parameters
def env(name, default):
    return type(default)(os.environ.get('DEMCAL_' + name.upper(), default)) if not isinstance(default, bool) \
        else os.environ.get('DEMCAL_' + name.upper(), str(default)).lower() in ('1', 'true', 'yes')

ap = argparse.ArgumentParser(prog='yade -n -x triax.py')
ap.add_argument('--law', default=env('law', 'CL'), choices=['CL', 'HM'],
                help='CL: classical linear + rolling/twisting (CohFrictMat, Law2_ScGeom6D_CohFrictPhys_CohesionMoment); '
                     'HM: Hertz-Mindlin + rolling/twisting (Ip2_FrictMat_FrictMat_MindlinPhys, Law2_ScGeom_MindlinPhys_Mindlin includeMoment)')
ap.add_argument('--N', type=int, default=env('N', 1000), help='number of spheres')
ap.add_argument('--Ec', type=float, default=env('Ec', 4.0e9), help="particle Young's modulus [Pa]")
ap.add_argument('--nu', type=float, default=env('nu', 0.33), help="CL: ks/kn ratio ('poisson' of FrictMat); HM: true Poisson ratio")
ap.add_argument('--mu', type=float, default=env('mu', 29.0), help='Coulomb friction angle [deg] (shear phase)')
ap.add_argument('--beta_m', type=float, default=env('beta_m', 0.13),
                help='rolling/twisting stiffness. CL: alphaKr=alphaKtw (kr = beta_m*ks*R1*R2); HM: krot=ktwist [N.m/rad] ABSOLUTE (as in the authors scripts)')
ap.add_argument('--eta_m', type=float, default=env('eta_m', 0.13),
                help='max rolling moment factor. CL: etaRoll=etaTwist (Mr_max = eta*min(R1,R2)*Fn); HM: eta (Mb_max = eta*Rmean*Fn, twist unlimited)')
ap.add_argument('--conf', type=float, default=env('conf', 2.0e5), help='confining stress [Pa]')
ap.add_argument('--e0', type=float, default=env('e0', 0.68), help='target void ratio of the loose-confined (0.1*conf) packing')
ap.add_argument('--size', type=float, nargs=3, default=[0.05, 0.05, 0.10], help='target specimen size [m] (at e0)')
ap.add_argument('--rho', type=float, default=env('rho', 2650.0), help='grain density [kg/m3]')
ap.add_argument('--dscale', type=float, default=env('dscale', 1.0e3), help='density scaling factor (authors: 1e3)')
ap.add_argument('--rate', type=float, default=env('rate', 0.1), help='axial strain rate [1/s] (lateral max 10x)')
ap.add_argument('--damp', type=float, default=env('damp', 0.2), help='NewtonIntegrator local damping (shear)')
ap.add_argument('--compDamp', type=float, default=env('compDamp', 0.9), help='NewtonIntegrator damping during friction-reduction compaction')
ap.add_argument('--stab', type=float, default=env('stab', 1.0e-3), help='unbalanced-force threshold (quasi-static criterion)')
ap.add_argument('--stressTol', type=float, default=env('stressTol', 1.0e-3), help='PeriTriaxController.relStressTol')
ap.add_argument('--tsc', type=float, default=env('tsc', 0.8), help='GlobalStiffnessTimeStepper safety coefficient')
ap.add_argument('--strain', type=float, default=env('strain', 0.10), help='final axial strain (authors: 0.1)')
ap.add_argument('--nInc', type=int, default=env('nInc', 100), help='number of strain increments / output rows')
ap.add_argument('--stopAt', type=float, default=env('stopAt', -1.0), help='stop early at this axial strain (for timing extrapolation)')
ap.add_argument('--muFactor', type=float, default=env('muFactor', 0.75), help='friction reduction factor per preparation cycle (authors: 0.99)')
ap.add_argument('--prepStab', type=float, default=env('prepStab', 1.0e-2), help='unbalanced-force threshold during the one-time preparation')
ap.add_argument('--prepStressTol', type=float, default=env('prepStressTol', 1.0e-2), help='relStressTol during the one-time preparation')
ap.add_argument('--pack', default=env('pack', ''), help='prepared packing file (x y z r + cell); created if missing. Default: <outdir>/pack_N<N>_seed<seed>_e<e0>.txt')
ap.add_argument('--seed', type=int, default=env('seed', 1))
ap.add_argument('--out', default=env('out', 'out/triax.csv'), help='CSV output (a .json summary is written next to it)')
ap.add_argument('--savePack', default=env('savePack', ''), help='optional: save confined packing (O.save) to this file')
args, _unknown = ap.parse_known_args(sys.argv[1:])

law = args.law
conf = args.conf
rho = args.rho * args.dscale
mu = args.mu
ctrMu = args.mu                   # friction used while reaching e0 (reduced progressively)
dstrain = args.strain / args.nInc
rate = args.rate
print('demcal-yade params:', vars(args)); sys.stdout.flush()

T0 = time.time()
# ----------------------------------------------------------------- material
if law == 'CL':
    mat = CohFrictMat(young=args.Ec, poisson=args.nu, frictionAngle=radians(ctrMu), density=rho,
                      isCohesive=False, normalCohesion=0, shearCohesion=0,
                      alphaKr=args.beta_m, alphaKtw=args.beta_m, momentRotationLaw=True,
                      etaRoll=args.eta_m, etaTwist=args.eta_m)
else:
    mat = FrictMat(young=args.Ec, poisson=args.nu, frictionAngle=radians(ctrMu), density=rho)
spMat = O.materials.append(mat)

# ----------------------------------------------------------------- packing
# Scaled Toyoura-like grading used by the authors (sieve diameters [m], cumulative MASS fractions).
sizes = [.00575, .00685, .00816, .00969, .01150, .01369, .01626]
cumm = [.013, .021, .058, .174, .811, .927, 1.0]
O.periodic = True
sp = pack.SpherePack()
L = Vector3(*args.size)
packFile = args.pack or os.path.join(os.path.dirname(os.path.abspath(args.out)), 'pack_N%d_seed%d_e%.2f.txt' % (args.N, args.seed, args.e0))
havePack = os.path.exists(packFile)
if havePack:
    sp.load(packFile)
    cell0 = sp.cellSize
    print('loaded prepared packing %s (%d spheres, cell %s)' % (packFile, len(sp), cell0))
else:
    # Loose cloud in a box of the specimen aspect ratio; afterwards everything is scaled so that
    # solid volume = |size|*(1-n0), n0 = e0/(1+e0), i.e. the specimen is |size| when it reaches e0.
    vmean_guess = 4.0 / 3.0 * math.pi * (0.5 * 0.0105) ** 3 * 0.55
    box_vol = args.N * vmean_guess / 0.25
    s0 = (box_vol / (L[0] * L[1] * L[2])) ** (1.0 / 3.0)
    mx0 = Vector3(L[0] * s0, L[1] * s0, L[2] * s0)
    nmade = sp.makeCloud(minCorner=Vector3.Zero, maxCorner=mx0, psdSizes=sizes, psdCumm=cumm,
                         distributeMass=True, porosity=0.7, seed=args.seed, num=args.N, periodic=True)
    Vs = sum(4.0 / 3.0 * math.pi * r ** 3 for c, r in sp)
    n0 = args.e0 / (1.0 + args.e0)
    scale = (L[0] * L[1] * L[2] * (1.0 - n0) / Vs) ** (1.0 / 3.0)
    sp.scale(scale)
    cell0 = Vector3(mx0[0] * scale, mx0[1] * scale, mx0[2] * scale)
    print('generated cloud: %d spheres, cloud solid fraction %.3f' % (nmade, Vs * scale ** 3 / (cell0[0] * cell0[1] * cell0[2])))
radii = sorted(r for c, r in sp)
print('r_min %.3e r_50(number) %.3e r_max %.3e m, cell %s' % (radii[0], radii[len(radii) // 2], radii[-1], cell0))
sp.toSimulation(material=spMat)
O.cell.hSize = Matrix3(cell0[0], 0, 0, 0, cell0[1], 0, 0, 0, cell0[2])   # toSimulation may reset the cell

# ----------------------------------------------------------------- engines
if law == 'CL':
    iloop = InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom6D()],
        [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
        [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(always_use_moment_law=True, useIncrementalForm=True, label='law')])
else:
    iloop = InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom()],
        [Ip2_FrictMat_FrictMat_MindlinPhys(krot=args.beta_m, ktwist=args.beta_m, eta=args.eta_m)],
        [Law2_ScGeom_MindlinPhys_Mindlin(includeMoment=True, label='law')])

O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb()]),
    iloop,
    GlobalStiffnessTimeStepper(timestepSafetyCoefficient=args.tsc, label='ts'),
    PeriTriaxController(label='triax', stressMask=7, dynCell=True,
                        maxUnbalanced=args.stab, relStressTol=args.stressTol),
    NewtonIntegrator(damping=args.damp, label='newton'),
]

def void_ratio():
    n = porosity()
    return n / (1.0 - n)

def set_friction(deg):
    t = tan(radians(deg))
    for i in O.interactions:
        if i.isReal:
            i.phys.tangensOfFrictionAngle = t
    O.materials[spMat].frictionAngle = radians(deg)

# ----------------------------------------------------------------- phase 0/1: compaction
state = {'done': False}
def mark_done():
    state['done'] = True

triax.maxStrainRate = Vector3(10 * rate, 10 * rate, 10 * rate)
triax.doneHook = 'mark_done()'
ncycles = 0
prep = dict(iters=0, wall_s=0.0, friction_cycles=0, mu_c_final=None, e=None, file=packFile, reused=havePack)
if not havePack:
    # one-time preparation (cached in packFile, reused by all later runs, as the authors did):
    # isotropic compression to 0.1*conf, then friction reduced by muFactor per cycle until e <= e0
    t_p0 = time.time()
    triax.goal = Vector3(-0.1 * conf, -0.1 * conf, -0.1 * conf)
    triax.relStressTol = args.prepStressTol
    triax.maxUnbalanced = args.prepStab
    newton.damping = args.damp        # authors: 0.2 until the first equilibrium, then compDamp (0.9)
    while True:
        O.run(500, True)
        if state['done']:
            newton.damping = args.compDamp
            e = void_ratio()
            if e > args.e0:
                ctrMu *= args.muFactor
                set_friction(ctrMu)
                state['done'] = False
                ncycles += 1
                print('  prep: iter %d, mu_c %.2f deg, e %.4f, unb %.2e, dt %.3e' % (O.iter, ctrMu, e, unbalancedForce(), O.dt)); sys.stdout.flush()
            else:
                break
        if time.time() - t_p0 > 3 * 3600:
            raise RuntimeError('preparation did not converge')
    e_low = void_ratio()
    print('prepared: e=%.4f at %.0f Pa with mu_c=%.2f deg after %d iters, %.1f s' % (e_low, 0.1 * conf, ctrMu, O.iter, time.time() - t_p0)); sys.stdout.flush()
    spo = pack.SpherePack(); spo.fromSimulation(); spo.save(packFile)
    prep.update(iters=O.iter, wall_s=time.time() - t_p0, friction_cycles=ncycles, mu_c_final=ctrMu, e=e_low)
    triax.relStressTol = args.stressTol
    triax.maxUnbalanced = args.stab
t_comp0 = time.time(); it_comp0 = O.iter
e_low = void_ratio()
# isotropic compression to conf with the shearing friction
set_friction(mu)
newton.damping = args.damp
state['done'] = False
triax.goal = Vector3(-conf, -conf, -conf)
triax.doneHook = 'mark_done()'
while True:
    O.run(1, True)
    if state['done'] and unbalancedForce() < args.stab:
        break
newton.damping = args.damp
t_comp1 = time.time(); it_comp1 = O.iter
e_conf = void_ratio()
cellConf = O.cell.size
print('isotropic state: e=%.4f, n=%.4f, cell %s, stress %s, iters %d, wall %.1f s'
      % (e_conf, porosity(), cellConf, triax.stress, it_comp1 - it_comp0, t_comp1 - t_comp0)); sys.stdout.flush()
if args.savePack:
    O.save(args.savePack)

# ----------------------------------------------------------------- phase 2: triaxial shearing
O.cell.trsf = Matrix3.Identity
O.cell.velGrad = Matrix3.Zero
setRefSe3()
triax.stressMask = 3              # x,y stress-controlled (conf), z strain-controlled
triax.globUpdate = 1
triax.maxStrainRate = Vector3(10 * rate, 10 * rate, rate)
triax.goal = Vector3(-conf, -conf, -dstrain)
triax.maxUnbalanced = args.stab
triax.relStressTol = args.stressTol
rows = []
dts = []
t_sh0 = time.time(); it_sh0 = O.iter; simt_sh0 = O.time
nmax = args.nInc if args.stopAt <= 0 else int(round(args.stopAt / dstrain))
def record():
    s = triax.stress
    ex, ey, ez = -triax.strain          # compression positive (log strains)
    ev = ex + ey + ez
    rows.append(dict(inc=len(rows) + 1, e_a=ez, stress_ratio=2.0 * s[2] / (s[0] + s[1]), e_v=ev, e_r=0.5 * (ex + ey),
                     s_a=-s[2], s_r=-0.5 * (s[0] + s[1]), void_ratio=void_ratio(), iters=O.iter - it_sh0,
                     dt=O.dt, wall_s=time.time() - t_sh0, unbalanced=unbalancedForce(),
                     coordination=avgNumInteractions()))
    dts.append(O.dt)
    if len(rows) % 10 == 0:
        r = rows[-1]
        print('  inc %3d e_a %.4f q %.3f e_v %.4f iters %d wall %.1f s' % (r['inc'], r['e_a'], r['stress_ratio'], r['e_v'], r['iters'], r['wall_s'])); sys.stdout.flush()
    if len(rows) >= nmax:
        O.pause()
    else:
        g = triax.goal
        triax.goal = Vector3(g[0], g[1], g[2] - dstrain)
triax.doneHook = 'record()'
O.run()
O.wait()
t_sh1 = time.time(); it_sh1 = O.iter

# ----------------------------------------------------------------- output
out = args.out
os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
cols = ['inc', 'e_a', 'stress_ratio', 'e_v', 'e_r', 's_a', 's_r', 'void_ratio', 'iters', 'dt', 'wall_s', 'unbalanced', 'coordination']
with open(out, 'w') as f:
    f.write(','.join(cols) + '\n')
    for r in rows:
        f.write(','.join(('%d' % r[c]) if c in ('inc', 'iters') else ('%.6g' % r[c]) for c in cols) + '\n')
qs = [r['stress_ratio'] for r in rows]
ip = max(range(len(qs)), key=lambda i: qs[i])
nsh = it_sh1 - it_sh0; wsh = t_sh1 - t_sh0
ncomp = it_comp1 - it_comp0; wcomp = t_comp1 - t_comp0
summary = dict(
    yade=yade.config.version, law=law, N=len(O.bodies), threads=O.numThreads, params=vars(args),
    preparation=prep,
    compaction=dict(iters=ncomp, wall_s=wcomp, steps_per_s=ncomp / wcomp, particle_steps_per_s=ncomp * len(O.bodies) / wcomp,
                    e_start=e_low, e_at_conf=e_conf,
                    porosity_at_conf=e_conf / (1 + e_conf), cell_at_conf=list(cellConf), dt_end=O.dt),
    shear=dict(iters=nsh, wall_s=wsh, steps_per_s=nsh / wsh, particle_steps_per_s=nsh * len(O.bodies) / wsh,
               increments=len(rows), final_e_a=rows[-1]['e_a'], dt_min=min(dts), dt_max=max(dts),
               dt_mean_over_increments=sum(dts) / len(dts), sim_time_s=O.time - simt_sh0),
    response=dict(peak_stress_ratio=qs[ip], e_a_at_peak=rows[ip]['e_a'], final_stress_ratio=qs[-1],
                  e_v_max_contraction=max(r['e_v'] for r in rows), e_v_final=rows[-1]['e_v'],
                  max_dilation=-min(r['e_v'] for r in rows)),
    total_wall_s=time.time() - T0)
with open(os.path.splitext(out)[0] + '.json', 'w') as f:
    json.dump(summary, f, indent=1)
print('SUMMARY', json.dumps(summary)); sys.stdout.flush()
