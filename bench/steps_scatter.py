#!/usr/bin/env python3
"""DEM steps of a 100-step test against the curve's deviation from YADE's seed scatter (issue 13).

Reads the demcal runs that bench/steps_scatter.sh wrote, one folder per variant
(`<dir>/<variant>/{cl,hm}_seed<k>.csv`), and YADE's reference runs on the same three packings
(bench/yade/out/{cl,hm}_N1000_seed<k>.csv, envelope_{cl,hm}_N1000.csv). Prints, per law, variant
and seed: the DEM steps of the shear, their ratio to the first variant's, the peak stress ratio,
the axial strain at the peak, eps_v at the end, the share of the 100 steps at which demcal's
stress ratio and eps_v lie inside YADE's three-seed min-max, and the RMS gap to YADE on the same
packing. YADE's own rows come first: its min-max of the scalars, and its RMS gaps seed against
seed, the scatter a change must stay within. Writes the same as markdown to `<dir>/table.md`.

Usage: python3 bench/steps_scatter.py DIR VARIANT [VARIANT ...]   (the first variant is the baseline)
"""
import csv
import os
import sys

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
YADE = os.path.join(ROOT, "bench", "yade", "out")
SEEDS = (1, 2, 3)


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def curve(path, ratio="stress_ratio", ev="volumetric_strain", steps="dem_steps"):
    r = rows(path)
    return dict(
        q=[float(x[ratio]) for x in r],
        ev=[float(x[ev]) for x in r],
        ea=[float(x["axial_strain" if "axial_strain" in x else "e_a"]) for x in r],
        steps=sum(int(x[steps]) for x in r),
    )


def yade(law, k):
    """YADE's run; its `iters` column counts DEM steps cumulatively from the start of shear."""
    r = rows(os.path.join(YADE, "%s_N1000_seed%d.csv" % (law, k)))
    return dict(
        q=[float(x["stress_ratio"]) for x in r],
        ev=[float(x["e_v"]) for x in r],
        ea=[float(x["e_a"]) for x in r],
        steps=int(r[-1]["iters"]),
    )


def scalars(c):
    ip = max(range(len(c["q"])), key=lambda i: c["q"][i])
    return c["q"][ip], 100 * c["ea"][ip], 100 * c["ev"][-1]


def rms(a, b):
    n = min(len(a), len(b))
    return (sum((a[i] - b[i]) ** 2 for i in range(n)) / n) ** 0.5


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    base, variants = sys.argv[1], sys.argv[2:]
    out = ["| law | run | seed | DEM steps (shear) | baseline steps / these | peak ratio | e_a at peak [%] "
           "| e_v at end [%] | ratio in YADE band [%] | e_v in band [%] | RMS gap to YADE same seed: "
           "ratio | e_v [%] |", "|" + "---|" * 12]
    for law in ("hm", "cl"):
        env = rows(os.path.join(YADE, "envelope_%s_N1000.csv" % law))
        lo_q = [float(x["stress_ratio_min"]) for x in env]
        hi_q = [float(x["stress_ratio_max"]) for x in env]
        lo_v = [float(x["e_v_min"]) for x in env]
        hi_v = [float(x["e_v_max"]) for x in env]
        ys = {k: yade(law, k) for k in SEEDS}
        sc = [scalars(ys[k]) for k in SEEDS]
        mm = ["%.3f .. %.3f" % (min(s[i] for s in sc), max(s[i] for s in sc)) for i in range(3)]
        pairs = [(a, b) for a in SEEDS for b in SEEDS if a < b]
        gq = [rms(ys[a]["q"], ys[b]["q"]) for a, b in pairs]
        gv = [100 * rms(ys[a]["ev"], ys[b]["ev"]) for a, b in pairs]
        out.append("| %s | YADE min-max | 1-3 | %d .. %d | - | %s | %s | %s | - | - | seed vs seed: "
                   "%.3f .. %.3f | %.3f .. %.3f |" % (
                       law, min(ys[k]["steps"] for k in SEEDS), max(ys[k]["steps"] for k in SEEDS),
                       mm[0], mm[1], mm[2], min(gq), max(gq), min(gv), max(gv)))
        base_steps = {}
        for v in variants:
            for k in SEEDS:
                p = os.path.join(base, v, "%s_seed%d.csv" % (law, k))
                if not os.path.exists(p):
                    continue
                c = curve(p)
                if len(c["q"]) < len(lo_q):
                    out.append("| %s | %s | %d | failed after %d steps | | | | | | | | |" % (
                        law, v, k, len(c["q"])))
                    continue
                base_steps.setdefault(k, c["steps"])
                pk, ep, ev = scalars(c)
                n = len(lo_q)
                inq = sum(lo_q[i] <= c["q"][i] <= hi_q[i] for i in range(n)) * 100 // n
                inv = sum(lo_v[i] <= c["ev"][i] <= hi_v[i] for i in range(n)) * 100 // n
                out.append("| %s | %s | %d | %d | %.2f | %.3f | %.1f | %.2f | %d | %d | %.3f | %.3f |" % (
                    law, v, k, c["steps"], base_steps[k] / c["steps"], pk, ep, ev, inq, inv,
                    rms(c["q"], ys[k]["q"]), 100 * rms(c["ev"], ys[k]["ev"])))
    text = "\n".join(out) + "\n"
    print(text)
    with open(os.path.join(base, "table.md"), "w") as f:
        f.write(text)


if __name__ == "__main__":
    main()
