# -*- coding: utf-8 -*-
"""
demcal reference: YADE drained triaxial compression of a prepared sphere packing between SIX RIGID
WALLS (the wall-bounded counterpart of triax.py, for demcal's `dem.boundary: walls`).

Same options, tolerances, damping, density scaling, CSV columns and JSON summary as triax.py; what
differs is the boundary:

* the packing file (YADE text format, `##PERIODIC:: Sx Sy Sz` + `x y z r -1`, as triax.py --pack
  reads it) is loaded, every centre is wrapped into [0, S_i) per axis, and a NON-periodic scene is
  built (O.periodic = False);
* six rigid walls are fixed `utils.box` bodies of thickness --wallThickness whose inner faces are at
  -Rmax and S_i + Rmax (Rmax = the largest radius), so at the start no sphere touches a wall;
  walls x- x+ y- y+ z- z+ are bodies 0..5, spheres follow;
* wall material: the grains' Young modulus and Poisson ratio; the four lateral walls (x, y)
  frictionless; the two platens (z) with friction angle --phi_p [deg];
  YADE's Ip2 functors take min(grain, wall) friction angle, so phi_p must be <= mu;
* sphere-wall contacts: Ig2_Box_Sphere_ScGeom (ScGeom6D for CL), which sets radius1 = radius2 =
  the sphere's radius: the wall acts as a virtual sphere of the grain's radius (HM: R* = R/2,
  E* = E/(2(1-nu^2)); CL: kn = E R);
* no rolling/twisting moments anywhere (HM: includeMoment=False, krot=ktwist=0; CL:
  momentRotationLaw=False), because demcal has no moments at wall contacts: --beta_m and --eta_m
  must be 0;
* servo: TriaxialStressController (internalCompaction=False, thickness = the wall thickness,
  max_vel chosen so that each axis can strain at 10*rate at most, as triax.py's maxStrainRate):
  isotropic compaction with stressMask=7 and goal -conf on the three axes until every wall's
  stress is within --stressTol of conf and unbalanced < --stab; shear with stressMask=3 (lateral
  walls held at conf) and the z platens strain-driven, both moving symmetrically (TSC's strain
  mode: each platen at 0.5*rate*depth, strainDamping=0), the rate set each step by a PyRunner so
  that the platens stop exactly on each increment's target (like PeriTriaxController's
  (exp(goal-eps)-1)/dt, capped at --rate);
* each increment is relaxed: a row is written when the axial strain is on target (1e-6 relative,
  PeriTriaxController's tolerance), the four lateral walls' stresses are each within --stressTol
  of conf and unbalanced < --stab;
* stress = wall force / current inner face area (TriaxialStressController's definition:
  width = x_right - x_left - thickness, etc.), s_a = mean of the two platens, s_r = mean of the
  four lateral walls; strains logarithmic from the inner box dimensions, relative to the start of
  shear, compression positive; e_v from the inner box volume (= e_x + e_y + e_z); void ratio =
  V_box / V_solid - 1; coordination = 2 * sphere-sphere contacts / N (wall contacts in the JSON).

Run headless (from the repository root):
    yade -j1 -n -x bench/yade/triax_walls.py --law HM --Ec 4.12e9 --nu 0.064 --mu 30.387 \\
        --beta_m 0 --eta_m 0 --pack bench/yade/out/pack_N1000_seed1_e0.68.txt \\
        --strain 0.05 --nInc 50 --phi_p 20 --out bench/walls/out/yade_phi20_seed1.csv
Every option can also be given as an env var DEMCAL_<NAME>, as in triax.py.
"""
import sys, os, time, math, json, argparse
import yade.config
from yade import pack, utils


def env(name, default):
    return type(default)(os.environ.get('DEMCAL_' + name.upper(), default)) if not isinstance(default, bool) \
        else os.environ.get('DEMCAL_' + name.upper(), str(default)).lower() in ('1', 'true', 'yes')


ap = argparse.ArgumentParser(prog='yade -n -x triax_walls.py')
ap.add_argument('--law', default=env('law', 'HM'), choices=['CL', 'HM'],
                help='HM: Hertz-Mindlin (FrictMat, Ip2_FrictMat_FrictMat_MindlinPhys, Law2_ScGeom_MindlinPhys_Mindlin, '
                     'includeMoment=False); CL: classical linear (CohFrictMat, Law2_ScGeom6D_CohFrictPhys_CohesionMoment, no moments)')
ap.add_argument('--Ec', type=float, default=env('Ec', 4.12e9), help="particle (and wall) Young's modulus [Pa]")
ap.add_argument('--nu', type=float, default=env('nu', 0.064), help="HM: Poisson ratio; CL: ks/kn ratio (grains and walls)")
ap.add_argument('--mu', type=float, default=env('mu', 30.387), help='grain friction angle [deg] (compaction and shear)')
ap.add_argument('--phi_p', type=float, default=env('phi_p', 0.0),
                help='friction angle of the two z platens [deg] (lateral walls: 0). YADE uses min(mu, phi_p) at a '
                     'grain-platen contact, so phi_p must be <= mu')
ap.add_argument('--beta_m', type=float, default=env('beta_m', 0.0), help='must be 0: no rolling/twisting moments in this test')
ap.add_argument('--eta_m', type=float, default=env('eta_m', 0.0), help='must be 0: no rolling/twisting moments in this test')
ap.add_argument('--conf', type=float, default=env('conf', 2.0e5), help='confining stress [Pa]')
ap.add_argument('--rho', type=float, default=env('rho', 2650.0), help='grain density [kg/m3]')
ap.add_argument('--dscale', type=float, default=env('dscale', 1.0e3), help='density scaling factor (authors: 1e3)')
ap.add_argument('--rate', type=float, default=env('rate', 0.1), help='axial strain rate [1/s] (lateral and compaction max 10x)')
ap.add_argument('--damp', type=float, default=env('damp', 0.2), help='NewtonIntegrator local damping')
ap.add_argument('--stab', type=float, default=env('stab', 1.0e-3), help='unbalanced-force threshold (quasi-static criterion)')
ap.add_argument('--stressTol', type=float, default=env('stressTol', 1.0e-3), help='relative tolerance on each wall stress')
ap.add_argument('--tsc', type=float, default=env('tsc', 0.8), help='GlobalStiffnessTimeStepper safety coefficient')
ap.add_argument('--strain', type=float, default=env('strain', 0.10), help='final axial strain')
ap.add_argument('--nInc', type=int, default=env('nInc', 100), help='number of strain increments / output rows')
ap.add_argument('--stopAt', type=float, default=env('stopAt', -1.0), help='stop early at this axial strain')
ap.add_argument('--wallThickness', type=float, default=env('wallThickness', 0.01), help='box thickness [m]')
ap.add_argument('--pack', default=env('pack', ''), help='prepared packing file (YADE text format, required)')
ap.add_argument('--seed', type=int, default=env('seed', 1), help='only recorded (the packing fixes the seed)')
ap.add_argument('--out', default=env('out', 'out/triax_walls.csv'), help='CSV output (a .json summary is written next to it)')
args, _unknown = ap.parse_known_args(sys.argv[1:])
print('demcal-yade params:', vars(args)); sys.stdout.flush()
if not args.pack or not os.path.exists(args.pack):
    sys.exit('--pack: no packing file %r' % args.pack)
if args.beta_m != 0 or args.eta_m != 0:
    sys.exit('--beta_m/--eta_m: this test has no rolling/twisting moments (demcal has none at wall contacts); pass 0')
if args.phi_p > args.mu:
    print('WARNING: phi_p %.3f > mu %.3f: YADE uses min(mu, phi_p) = mu at grain-platen contacts' % (args.phi_p, args.mu))

law = args.law
conf = args.conf
rho = args.rho * args.dscale
rate = args.rate
dstrain = args.strain / args.nInc
T0 = time.time()

# ----------------------------------------------------------------- materials
def material(phi_deg, dens):
    if law == 'CL':
        return CohFrictMat(young=args.Ec, poisson=args.nu, frictionAngle=radians(phi_deg), density=dens,
                           isCohesive=False, momentRotationLaw=False)
    return FrictMat(young=args.Ec, poisson=args.nu, frictionAngle=radians(phi_deg), density=dens)
spMat = O.materials.append(material(args.mu, rho))
latMat = O.materials.append(material(0.0, rho))
platMat = O.materials.append(material(args.phi_p, rho))

# ----------------------------------------------------------------- packing
sp = pack.SpherePack()
sp.load(args.pack)
S = Vector3(sp.cellSize)
if min(S) <= 0:
    sys.exit('--pack: %s has no periodic cell (##PERIODIC:: line)' % args.pack)
spheres = []
for c, r in sp:
    w = Vector3(*[c[i] - S[i] * math.floor(c[i] / S[i]) for i in range(3)])     # periodic wrap into [0, S)
    spheres.append((w, r))
Rmax = max(r for c, r in spheres)
Vs = sum(4.0 / 3.0 * math.pi * r ** 3 for c, r in spheres)
print('loaded %s: %d spheres, cell %s, r %.3e..%.3e m, periodic e %.4f'
      % (args.pack, len(spheres), S, min(r for c, r in spheres), Rmax, S[0] * S[1] * S[2] / Vs - 1)); sys.stdout.flush()

O.periodic = False
t = args.wallThickness
lo = Vector3(-Rmax, -Rmax, -Rmax)                   # inner faces
hi = Vector3(S[0] + Rmax, S[1] + Rmax, S[2] + Rmax)
mid = 0.5 * (lo + hi)
span = 0.75 * (hi - lo) + Vector3(t, t, t)          # half-extents along the faces: 1.5x the inner box
walls = []
for ax in range(3):
    for side, face in ((0, lo[ax]), (1, hi[ax])):
        ctr = Vector3(mid)
        ctr[ax] = face - 0.5 * t if side == 0 else face + 0.5 * t
        ext = Vector3(span)
        ext[ax] = 0.5 * t
        walls.append(O.bodies.append(utils.box(center=ctr, extents=ext, fixed=True, wire=True,
                                               material=platMat if ax == 2 else latMat)))
assert walls == [0, 1, 2, 3, 4, 5]
sphIds = [O.bodies.append(utils.sphere(c, r, material=spMat)) for c, r in spheres]
N = len(sphIds)

# ----------------------------------------------------------------- engines
if law == 'CL':
    iloop = InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom6D(), Ig2_Box_Sphere_ScGeom6D()],
        [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
        [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(always_use_moment_law=False, useIncrementalForm=True, label='law')])
else:
    iloop = InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
        [Ip2_FrictMat_FrictMat_MindlinPhys(krot=0, ktwist=0, eta=0)],
        [Law2_ScGeom_MindlinPhys_Mindlin(includeMoment=False, label='law')])

# TSC names: x = left(-)/right(+), y = bottom(-)/top(+), z = back(-)/front(+); goal1..3 = x, y, z
box0 = hi - lo
triax = TriaxialStressController(
    label='triax', internalCompaction=False, thickness=t, stressMask=7,
    wall_left_id=0, wall_right_id=1, wall_bottom_id=2, wall_top_id=3, wall_back_id=4, wall_front_id=5,
    goal1=-conf, goal2=-conf, goal3=-conf, strainDamping=0.0,
    # TSC caps wall i's speed at 3*L_i/(Lx+Ly+Lz)*max_vel: this max_vel lets each axis strain at 10*rate
    max_vel=10 * rate * (box0[0] + box0[1] + box0[2]) / 6.0)
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
    iloop,
    GlobalStiffnessTimeStepper(timestepSafetyCoefficient=args.tsc, label='ts'),
    PyRunner(iterPeriod=1, command='control()', label='ctl'),
    triax,
    NewtonIntegrator(damping=args.damp, label='newton'),
]

# ----------------------------------------------------------------- measurements
def dims():
    p = [O.bodies[i].state.pos for i in walls]
    return Vector3(p[1][0] - p[0][0] - t, p[3][1] - p[2][1] - t, p[5][2] - p[4][2] - t)

def wall_stresses():
    """compressive stress on each wall [Pa] = normal force / current inner face area (TSC's definition)"""
    L = dims()
    area = (L[1] * L[2], L[0] * L[2], L[0] * L[1])
    out = []
    for k, i in enumerate(walls):
        ax = k // 2
        f = O.forces.f(i)[ax]
        out.append((-f if k % 2 == 0 else f) / area[ax])
    return out

def contacts():
    ss = 0; wall = [0] * 6
    for I in O.interactions:
        if not I.isReal:
            continue
        if I.id1 < 6 or I.id2 < 6:
            wall[min(I.id1, I.id2)] += 1
        else:
            ss += 1
    return ss, wall

def void_ratio():
    L = dims()
    return L[0] * L[1] * L[2] / Vs - 1.0

def within(s, axes):
    return all(abs(s[k] - conf) <= args.stressTol * conf for k in range(6) if k // 2 in axes)

# ----------------------------------------------------------------- control (called every step, after the forces)
st = dict(phase='compact', done=False, Lz_target=None)
rows, dts, extra = [], [], []

def control():
    if st['phase'] == 'compact':
        if O.iter % 10 == 0 and within(wall_stresses(), (0, 1, 2)) and unbalancedForce() < args.stab:
            st['done'] = True
            O.pause()
        return
    L = dims()
    if abs(math.log(L[2] / st['Lz_target'])) <= 1e-6 * dstrain and within(wall_stresses(), (0, 1)):
        if unbalancedForce() < args.stab:
            record()
            if st['done']:
                triax.goal3 = 0.0
                O.pause()
                return
    # platen strain rate (TSC strain mode: d ln(depth)/dt = goal3, extension positive)
    triax.goal3 = max(-rate, min(rate, (st['Lz_target'] / L[2] - 1.0) / O.dt))

def record():
    s = wall_stresses()
    L = dims()
    ex, ey, ez = [-math.log(L[i] / st['L0'][i]) for i in range(3)]      # compression positive
    sa = 0.5 * (s[4] + s[5]); sr = 0.25 * (s[0] + s[1] + s[2] + s[3])
    ss, wc = contacts()
    rows.append(dict(inc=len(rows) + 1, e_a=ez, stress_ratio=sa / sr, e_v=ex + ey + ez, e_r=0.5 * (ex + ey),
                     s_a=sa, s_r=sr, void_ratio=void_ratio(), iters=O.iter - st['it0'], dt=O.dt,
                     wall_s=time.time() - st['t0'], unbalanced=unbalancedForce(), coordination=2.0 * ss / N))
    extra.append(dict(inc=len(rows), s_walls=s, box=list(L), wall_contacts=wc, sphere_contacts=ss))
    dts.append(O.dt)
    if len(rows) % 10 == 0:
        r = rows[-1]
        print('  inc %3d e_a %.4f q %.3f e_v %.4f iters %d wall %.1f s' % (r['inc'], r['e_a'], r['stress_ratio'], r['e_v'], r['iters'], r['wall_s'])); sys.stdout.flush()
    if len(rows) >= st['nmax']:
        st['done'] = True
    else:
        st['Lz_target'] = st['L0'][2] * math.exp(-(len(rows) + 1) * dstrain)

# ----------------------------------------------------------------- phase 1: isotropic compaction to conf
e_start = void_ratio()
t_comp0 = time.time(); it_comp0 = O.iter
while not st['done']:
    O.run(20000, True)
    s = wall_stresses()
    print('  compaction: iter %d, e %.4f, wall stresses %s kPa, unb %.2e, dt %.3e'
          % (O.iter, void_ratio(), ' '.join('%.1f' % (x / 1e3) for x in s), unbalancedForce(), O.dt)); sys.stdout.flush()
    if time.time() - t_comp0 > 3600:
        raise RuntimeError('compaction did not converge')
t_comp1 = time.time(); it_comp1 = O.iter
e_conf = void_ratio()
boxConf = dims()
ss, wc = contacts()
print('isotropic state: e=%.4f, box %s, wall stresses %s, coordination %.3f, wall contacts %s, iters %d, wall %.1f s'
      % (e_conf, boxConf, wall_stresses(), 2.0 * ss / N, wc, it_comp1 - it_comp0, t_comp1 - t_comp0)); sys.stdout.flush()

# ----------------------------------------------------------------- phase 2: triaxial shearing
triax.stressMask = 3                # x, y stress-controlled at conf; z platens strain-controlled
triax.goal1 = -conf; triax.goal2 = -conf; triax.goal3 = 0.0
st.update(phase='shear', done=False, L0=dims(), it0=O.iter, t0=time.time(),
          nmax=args.nInc if args.stopAt <= 0 else int(round(args.stopAt / dstrain)))
st['Lz_target'] = st['L0'][2] * math.exp(-dstrain)
simt_sh0 = O.time
t_sh0 = time.time(); it_sh0 = O.iter
while not st['done']:              # O.run(n, True) each time: a pending stop iteration of the
    O.run(100000, True)            # compaction's O.run must not end the shear early
    if time.time() - t_sh0 > 6 * 3600:
        raise RuntimeError('shear did not finish')
t_sh1 = time.time(); it_sh1 = O.iter

# ----------------------------------------------------------------- output (as triax.py)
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
    yade=yade.config.version, law=law, N=N, threads=O.numThreads, params=vars(args),
    boundary=dict(kind='walls', wall_thickness=t, Rmax=Rmax, periodic_cell=list(S),
                  inner_box_initial=[list(lo), list(hi)], phi_p=args.phi_p, phi_lateral=0.0,
                  periodic_void_ratio=S[0] * S[1] * S[2] / Vs - 1, solid_volume=Vs,
                  moments=False, wall_ids='0..5 = x- x+ y- y+ z- z+'),
    preparation=dict(file=args.pack, reused=True),
    compaction=dict(iters=ncomp, wall_s=wcomp, steps_per_s=ncomp / wcomp, particle_steps_per_s=ncomp * N / wcomp,
                    e_start=e_start, e_at_conf=e_conf, porosity_at_conf=e_conf / (1 + e_conf),
                    box_at_conf=list(boxConf), coordination_at_conf=2.0 * ss / N, wall_contacts_at_conf=wc, dt_end=O.dt),
    shear=dict(iters=nsh, wall_s=wsh, steps_per_s=nsh / wsh, particle_steps_per_s=nsh * N / wsh,
               increments=len(rows), final_e_a=rows[-1]['e_a'], dt_min=min(dts), dt_max=max(dts),
               dt_mean_over_increments=sum(dts) / len(dts), sim_time_s=O.time - simt_sh0),
    response=dict(peak_stress_ratio=qs[ip], e_a_at_peak=rows[ip]['e_a'], final_stress_ratio=qs[-1],
                  e_v_max_contraction=max(r['e_v'] for r in rows), e_v_final=rows[-1]['e_v'],
                  max_dilation=-min(r['e_v'] for r in rows)),
    increments=extra,
    total_wall_s=time.time() - T0)
with open(os.path.splitext(out)[0] + '.json', 'w') as f:
    json.dump(summary, f, indent=1)
print('SUMMARY', json.dumps({k: v for k, v in summary.items() if k != 'increments'})); sys.stdout.flush()
