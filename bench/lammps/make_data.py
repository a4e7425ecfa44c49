#!/usr/bin/env python3
"""YADE text packing -> LAMMPS data file (atom_style sphere) for the LAMMPS benchmark.

Usage (from the repository root):
    python3 bench/lammps/make_data.py PACK.txt OUTDIR [--s0 0.99625] [--moment-law yade|scaled]
                                      [--beta-m 0.148] [--eta-m 0.202] [--kroll-scaled 3.7e5]

Writes OUTDIR/pack.data (positions wrapped into [0, L), density 2650 kg/m3 x 1000 as demcal's
default density scaling) and OUTDIR/pack_info.json: grain sizes, the Rayleigh time step, demcal's
Verlet skin (0.1 x mean radius, demcal's fixed skin ratio) and the constant SDS rolling
parameters that stand in for demcal's moment law in bench/lammps/pair_hm.lmp:

  LAMMPS SDS rolling: torque = R* k_roll xi with xi ~ R* theta, capped at R* mu_roll Fn
  (R* = R1 R2 / (R1 + R2)), so a per-contact rolling stiffness kr [N m/rad] maps to
  k_roll = kr / R*^2 and a moment cap Mmax = c Fn maps to mu_roll = c / R*.

  --moment-law yade   (demcal --set dem.moment_law=yade): kr = beta_m [N m/rad],
                      cap eta_m (R1 + R2)/2 Fn  ->  k_roll = beta_m / R*^2, mu_roll = eta_m (R1+R2) / (2 R*)
  --moment-law scaled (demcal's default): kr = beta_m ks R1 R2, cap eta_m min(R1, R2) Fn
                      ->  mu_roll = eta_m min(R) / R*; k_roll = beta_m ks (R1+R2)^2/(R1 R2) needs the
                      contact's tangential stiffness ks, so it is not computed here: --kroll-scaled
                      (default 3.7e5 N/m, the contact average measured on the relaxed packing by the
                      project's earlier LAMMPS comparison).

Both are averaged over the pairs that touch after the affine scaling by s0 (the one prep.in applies).
LAMMPS takes one constant per pair style, so this is an approximation of demcal's law.
Nothing is written outside OUTDIR.
"""
import argparse
import json
import os
import sys

import numpy as np

RHO = 2650.0 * 1000.0        # grain density x density scaling (demcal's dem.density_kg_m3 x dem.density_scaling)
E, NU = 4.12e9, 0.064        # the authors' HM posterior (Ec, nu), as in pair_hm.lmp


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('pack')
    ap.add_argument('outdir')
    ap.add_argument('--s0', type=float, default=0.99625, help='affine scale per axis that prep.in applies')
    ap.add_argument('--moment-law', choices=['yade', 'scaled'], default='yade')
    ap.add_argument('--beta-m', type=float, default=0.148)
    ap.add_argument('--eta-m', type=float, default=0.202)
    ap.add_argument('--kroll-scaled', type=float, default=3.7e5)
    a = ap.parse_args()

    with open(a.pack) as f:
        head = f.readline().split()
    if not head or not head[0].startswith('##PERIODIC'):
        sys.exit(f'{a.pack}: expected a YADE periodic text packing (first line "##PERIODIC:: Lx Ly Lz")')
    L = np.array(head[1:4], float)
    d = np.loadtxt(a.pack, skiprows=1, ndmin=2)
    x = d[:, :3] % L
    r = d[:, 3]
    n = len(r)

    os.makedirs(a.outdir, exist_ok=True)
    with open(os.path.join(a.outdir, 'pack.data'), 'w') as f:
        f.write(f'{os.path.basename(a.pack)} (YADE text), positions wrapped into [0, L)\n\n')
        f.write(f'{n} atoms\n1 atom types\n\n')
        f.write(f'0 {L[0]:.10g} xlo xhi\n0 {L[1]:.10g} ylo yhi\n0 {L[2]:.10g} zlo zhi\n\nAtoms # sphere\n\n')
        for i in range(n):
            f.write(f'{i + 1} 1 {2 * r[i]:.10g} {RHO:.6g} {x[i, 0]:.10g} {x[i, 1]:.10g} {x[i, 2]:.10g}\n')

    # Pairs touching after the affine scaling (minimum image in the periodic box).
    xs, Ls = x * a.s0, L * a.s0
    i, j = np.triu_indices(n, 1)
    dx = xs[i] - xs[j]
    dx -= Ls * np.round(dx / Ls)
    dist = np.sqrt((dx * dx).sum(1))
    touch = dist < r[i] + r[j]
    r1, r2 = r[i][touch], r[j][touch]
    rstar = r1 * r2 / (r1 + r2)
    if a.moment_law == 'yade':
        kroll = float(np.mean(a.beta_m / rstar ** 2))
        muroll = float(np.mean(a.eta_m * (r1 + r2) / (2 * rstar)))
    else:
        kroll = a.kroll_scaled
        muroll = float(np.mean(a.eta_m * np.minimum(r1, r2) / rstar))

    G = E / (2 * (1 + NU))
    t_rayleigh = np.pi * r.min() * np.sqrt(RHO / G) / (0.1631 * NU + 0.8766)
    info = dict(pack=os.path.basename(a.pack), grains=n, cell_m=L.tolist(), r_min_m=float(r.min()),
                r_max_m=float(r.max()), r_mean_m=float(r.mean()), density_kg_m3=RHO,
                rayleigh_dt_s=float(t_rayleigh), demcal_skin_m=float(0.1 * r.mean()),
                s0=a.s0, touching_pairs_after_s0=int(touch.sum()), moment_law=a.moment_law,
                beta_m=a.beta_m, eta_m=a.eta_m, kroll_n_per_m=float('%.4g' % kroll),
                muroll=float('%.4g' % muroll))
    with open(os.path.join(a.outdir, 'pack_info.json'), 'w') as f:
        json.dump(info, f, indent=1)
    print(f'N {n}, cell {L.tolist()}, d_mean {2 * r.mean():.5g} m, r_min {r.min():.5g} m')
    print(f'Rayleigh dt (r_min) = {t_rayleigh:.4e} s, 0.8x = {0.8 * t_rayleigh:.4e} s')
    print(f'{int(touch.sum())} pairs touch after s0 = {a.s0}; SDS rolling for the {a.moment_law} moment law: '
          f'k_roll = {info["kroll_n_per_m"]:.4g} N/m, mu_roll = {info["muroll"]:.4g}')


if __name__ == '__main__':
    main()
