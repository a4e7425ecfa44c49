"""Table of bench/walls_yade.sh: per platen friction phi_p, one markdown table with YADE
(bench/yade/triax_walls.py) beside demcal (dem.boundary=walls) per seed: peak stress ratio
sigma_a/sigma_r, axial strain at the peak, volumetric strain at the end, and the RMSE between the
two curves (stress ratio, and e_v in %) over the loading steps both have, and the void ratio after
the isotropic compaction (from the JSON summaries; box volume in both codes).

Usage: python3 bench/walls/compare.py [DIR]   (default bench/walls/out)
"""
import csv
import glob
import json
import math
import os
import re
import sys


def yade_curve(path):
    rows = list(csv.DictReader(open(path)))
    return ([float(r['e_a']) for r in rows], [float(r['stress_ratio']) for r in rows],
            [float(r['e_v']) for r in rows])


def demcal_curve(path):
    if not os.path.exists(path) or os.path.getsize(path) == 0:
        return None
    rows = list(csv.DictReader(l for l in open(path) if not l.startswith('#')))
    if not rows:
        return None
    return ([float(r['axial_strain']) for r in rows], [float(r['stress_ratio']) for r in rows],
            [float(r['volumetric_strain']) for r in rows])


def summary(c):
    ea, q, ev = c
    k = max(range(len(q)), key=lambda i: q[i])
    return q[k], 100 * ea[k], 100 * ev[-1], 100 * ea[-1]


def rmse(a, b):
    n = min(len(a), len(b))
    return math.sqrt(sum((a[i] - b[i]) ** 2 for i in range(n)) / n), n


def e_after_compaction(path, code):
    try:
        j = json.load(open(path))
        return '%.4f' % (j['compaction']['e_at_conf'] if code == 'YADE' else j['void_ratio_after_compaction'])
    except (OSError, ValueError, KeyError, TypeError):
        return '-'


def main(d):
    runs = {}
    for yc in glob.glob(os.path.join(d, 'yade_phi*_seed*.csv')):
        phi, seed = re.search(r'yade_phi([^_]+)_seed(\d+)\.csv$', yc).groups()
        runs.setdefault(phi, []).append(seed)
    if not runs:
        sys.exit('no yade_phi*_seed*.csv in %s' % d)
    for phi in sorted(runs, key=float):
        print('\n### phi_p = %s deg\n' % phi)
        print('| seed | code | steps | peak sigma_a/sigma_r | e_a at peak [%] | e_v at the end [%] | '
              'e_a at the end [%] | e after compaction | RMSE stress ratio | RMSE e_v [%] | common steps |')
        print('|---|---|---|---|---|---|---|---|---|---|---|')
        for seed in sorted(runs[phi], key=int):
            yb = os.path.join(d, 'yade_phi%s_seed%s' % (phi, seed))
            db = os.path.join(d, 'demcal_phi%s_seed%s' % (phi, seed))
            y = yade_curve(yb + '.csv')
            dc = demcal_curve(db + '.csv')
            if dc is not None:
                rq, n = rmse(y[1], dc[1])
                rv, _ = rmse([100 * v for v in y[2]], [100 * v for v in dc[2]])
                gap = '%.3f | %.3f | %d' % (rq, rv, n)
            else:
                gap = '- | - | -'
            p, ea, evf, eaf = summary(y)
            print('| %s | YADE | %d | %.3f | %.1f | %.2f | %.1f | %s | %s |'
                  % (seed, len(y[0]), p, ea, evf, eaf, e_after_compaction(yb + '.json', 'YADE'), gap))
            if dc is None:
                print('| %s | demcal | no curve | - | - | - | - | - | %s |' % (seed, gap))
            else:
                p, ea, evf, eaf = summary(dc)
                print('| %s | demcal | %d | %.3f | %.1f | %.2f | %.1f | %s | %s |'
                      % (seed, len(dc[0]), p, ea, evf, eaf, e_after_compaction(db + '.json', 'demcal'), gap))

    scatter(d, runs)


def late_mean(c):
    """Mean stress ratio over 2 to 5 % axial strain (the curves jump: a mean is steadier)."""
    v = [q for e, q in zip(c[0], c[1]) if 0.02 <= e <= 0.05 + 1e-9]
    return sum(v) / len(v) if v else float('nan')


def scatter(d, runs):
    """demcal against YADE's seed-to-seed scatter: per phi_p, each measure's YADE min-max over the
    seeds and demcal's min-max, and whether every demcal seed lies within YADE's range; the
    platens' effect (phi_p minus 0) in each code."""
    measures = [('peak sigma_a/sigma_r', lambda c: summary(c)[0]),
                ('mean ratio, 2-5 %', late_mean),
                ('e_v at the end [%]', lambda c: summary(c)[2])]
    print('\n### demcal within YADE\'s seed-to-seed scatter\n')
    print('| phi_p | measure | YADE min-max (%s seeds) | demcal min-max | demcal inside |' % '/'.join(
        str(len(v)) for v in runs.values()))
    print('|---|---|---|---|---|')
    means = {}
    for phi in sorted(runs, key=float):
        ys, ds = [], []
        for seed in sorted(runs[phi], key=int):
            ys.append(yade_curve(os.path.join(d, 'yade_phi%s_seed%s.csv' % (phi, seed))))
            dc = demcal_curve(os.path.join(d, 'demcal_phi%s_seed%s.csv' % (phi, seed)))
            if dc is not None:
                ds.append(dc)
        for name, f in measures:
            yv = [f(c) for c in ys]
            dv = [f(c) for c in ds]
            inside = all(min(yv) <= x <= max(yv) for x in dv) if dv else False
            print('| %s | %s | %.3f - %.3f | %s | %s |' % (
                phi, name, min(yv), max(yv),
                '%.3f - %.3f' % (min(dv), max(dv)) if dv else '-', 'yes' if inside else 'no'))
        means[phi] = (sum(late_mean(c) for c in ys) / len(ys),
                      sum(late_mean(c) for c in ds) / len(ds) if ds else float('nan'))
    base = min(means, key=float)
    for phi in sorted(means, key=float):
        if phi != base:
            print('\nThe platens\' effect, mean ratio over 2-5 %% (phi_p %s minus %s, mean over seeds): '
                  'YADE %+.3f, demcal %+.3f' % (phi, base, means[phi][0] - means[base][0],
                                               means[phi][1] - means[base][1]))


if __name__ == '__main__':
    main(sys.argv[1] if len(sys.argv) > 1 else 'bench/walls/out')
