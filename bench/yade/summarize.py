#!/usr/bin/env python3
"""Per law, the response of each seed and mean / min-max over seeds, from out/{cl,hm}_N1000_seed<k>.json.
Prints a Markdown table (pasted into summary.md). Usage: python3 bench/yade/summarize.py"""
import glob, json, os, re
d = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'out')
# whole-process user CPU [s] and %CPU from /usr/bin/time -v in out/<run>.log; seed 1 has no log here:
# its figures are those of ../shared/peers/yade/RESULTS.md (runs cl_N1000_j1, hm_N1000_j1)
SEED1_TIME = {'CL': (54.27, 99), 'HM': (66.29, 99)}
def cpu(s, f):
    log = f[:-5] + '.log'
    if os.path.exists(log):
        t = open(log).read()
        return (float(re.search(r'User time \(seconds\): ([\d.]+)', t).group(1)),
                float(re.search(r'Percent of CPU this job got: (\d+)%', t).group(1)))
    return SEED1_TIME[s['law']]
cols = [('peak stress ratio', lambda s: s['response']['peak_stress_ratio'], '%.3f'),
        ('e_a at peak [%]', lambda s: 100 * s['response']['e_a_at_peak'], '%.1f'),
        ('e_v at 10 % [%]', lambda s: 100 * s['response']['e_v_final'], '%.2f'),
        ('max contraction e_v [%]', lambda s: 100 * s['response']['e_v_max_contraction'], '%.3f'),
        ('e at 0.2 MPa', lambda s: s['compaction']['e_at_conf'], '%.3f'),
        ('DEM steps compaction', lambda s: s['compaction']['iters'], '%.0f'),
        ('DEM steps shear', lambda s: s['shear']['iters'], '%.0f'),
        ('wall shear [s]', lambda s: s['shear']['wall_s'], '%.1f'),
        ('wall total [s]', lambda s: s['total_wall_s'], '%.1f'),
        ('user CPU total [s]', lambda s: s['_cpu'][0], '%.1f'),
        ('%CPU', lambda s: s['_cpu'][1], '%.0f'),
        ('grain-steps/s (shear, wall)', lambda s: s['shear']['particle_steps_per_s'] / 1e6, '%.2fM')]
def table(cols):
    print('| law | seed | ' + ' | '.join(c[0] for c in cols) + ' |')
    print('|---|---|' + '---|' * len(cols))
    for law in ('cl', 'hm'):
        runs = []
        for f in sorted(glob.glob(os.path.join(d, '%s_N1000_seed*.json' % law))):
            k = int(re.search(r'seed(\d+)', f).group(1))
            s = json.load(open(f)); s['_cpu'] = cpu(s, f)
            runs.append((k, s))
        for k, s in runs:
            print('| %s | %d | ' % (law.upper(), k) + ' | '.join(fmt % g(s) for _, g, fmt in cols) + ' |')
        if len(runs) > 1:
            vals = [[g(s) for _, s in runs] for _, g, _ in cols]
            print('| %s | **mean** | ' % law.upper() + ' | '.join(fmt % (sum(v) / len(v)) for v, (_, _, fmt) in zip(vals, cols)) + ' |')
            print('| %s | **min-max** | ' % law.upper() + ' | '.join((fmt + ' .. ' + fmt) % (min(v), max(v)) for v, (_, _, fmt) in zip(vals, cols)) + ' |')
    print()
table(cols[:5])
table(cols[5:])

# Per-increment envelope over the seeds (for overlaying demcal's curve on YADE's scatter):
# out/envelope_<law>_N1000.csv with min / mean / max of stress_ratio and e_v at each increment.
import csv
for law in ('cl', 'hm'):
    files = sorted(glob.glob(os.path.join(d, '%s_N1000_seed*.csv' % law)))
    curves = [list(csv.DictReader(open(f))) for f in files]
    n = min(len(c) for c in curves)
    with open(os.path.join(d, 'envelope_%s_N1000.csv' % law), 'w') as o:
        o.write('# YADE 2023.02a %s, N=1000, seeds %s; strains as fractions, compression positive\n'
                % (law.upper(), ','.join(re.search(r'seed(\d+)', f).group(1) for f in files)))
        o.write('inc,e_a,stress_ratio_min,stress_ratio_mean,stress_ratio_max,e_v_min,e_v_mean,e_v_max\n')
        for i in range(n):
            q = [float(c[i]['stress_ratio']) for c in curves]
            v = [float(c[i]['e_v']) for c in curves]
            o.write('%d,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g\n' % (i + 1, float(curves[0][i]['e_a']),
                    min(q), sum(q) / len(q), max(q), min(v), sum(v) / len(v), max(v)))
