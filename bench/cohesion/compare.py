"""Table of bench/cohesion_yade.sh: per cohesion and seed, YADE beside demcal (peak stress
ratio, strain at peak, eps_v at the end, bonds after the first and the last loading step, the
first step whose stress ratios differ by more than 1 %), with the runs without cohesion of
bench/yade/out (YADE) for reference.

Usage: python3 bench/cohesion/compare.py DIR
"""
import csv
import glob
import json
import os
import re
import sys


def yade_curve(path):
    rows = list(csv.DictReader(open(path)))
    return [float(r['stress_ratio']) for r in rows], [float(r['e_v']) for r in rows]


def demcal_curve(path):
    rows = list(csv.DictReader(l for l in open(path) if not l.startswith('#')))
    return [float(r['stress_ratio']) for r in rows], [float(r['volumetric_strain']) for r in rows]


def summary(q, ev):
    k = max(range(len(q)), key=lambda i: q[i])
    return q[k], 0.1 * (k + 1), 100 * ev[-1]


def main(d):
    print('| C [Pa] | seed | code | peak stress ratio | e_a at peak [%] | e_v at 10 % [%] | bonds after step 1 | bonds at the end | first step with a stress-ratio gap > 1 % |')
    print('|---|---|---|---|---|---|---|---|---|')
    runs = sorted(glob.glob(os.path.join(d, 'yade_c*_seed*.json')))
    for yj in runs:
        c, seed = re.search(r'yade_c([^_]+)_seed(\d+)\.json', yj).groups()
        y = json.load(open(yj))
        yq, yev = yade_curve(yj[:-5] + '.csv')
        dc = os.path.join(d, 'demcal_c%s_seed%s' % (c, seed))
        if not os.path.exists(dc + '.csv'):
            continue
        dj = json.load(open(dc + '.json'))
        dq, dev = demcal_curve(dc + '.csv')
        gap = next((i + 1 for i, (a, b) in enumerate(zip(yq, dq)) if abs(a - b) > 0.01 * a), '-')
        for code, q, ev, bonds in (('YADE', yq, yev, y['bonds']), ('demcal', dq, dev, dj['bonds'][1:])):
            p, ea, evf = summary(q, ev)
            print('| %s | %s | %s | %.3f | %.1f | %.2f | %d | %d | %s |' % (c, seed, code, p, ea, evf, bonds[0], bonds[-1], gap))
        base = 'bench/yade/out/cl_N1000_seed%s.csv' % seed
        if os.path.exists(base):
            p, ea, evf = summary(*yade_curve(base))
            print('| 0 | %s | YADE, no bonds | %.3f | %.1f | %.2f | - | - | - |' % (seed, p, ea, evf))


if __name__ == '__main__':
    main(sys.argv[1] if len(sys.argv) > 1 else 'bench/cohesion/out')
