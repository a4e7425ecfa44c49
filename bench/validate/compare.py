#!/usr/bin/env python3
"""demcal against YADE on the same three packings (bench/validate_yade.sh runs demcal).

Reads demcal's bench/validate/out/{cl,hm}_seed<k>.{csv,json,time} and YADE's
bench/yade/out/{cl,hm}_N1000_seed<k>.{csv,json,log} and envelope_{cl,hm}_N1000.csv; writes
docs/figures/validation_{cl,hm}.png (demcal's curves over YADE's seed envelope) and
bench/validate/out/tables.md (the tables of docs/validation.md), and prints the tables.

Needs numpy and matplotlib (e.g. python3 -m venv VENV && VENV/bin/pip install matplotlib; then
PYTHON=VENV/bin/python bench/validate_yade.sh, or run this file with that python).
Usage: python3 bench/validate/compare.py
"""
import csv
import json
import os
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
DEM = os.path.join(ROOT, "bench", "validate", "out")
YADE = os.path.join(ROOT, "bench", "yade", "out")
FIG = os.path.join(ROOT, "docs", "figures")
# YADE's seed-1 run with two threads (the shared peer's cl/hm_N1000_j2, copied): same packing and
# parameters as seed 1, only the order of the force sums differs, so its gap to the -j1 run is
# the chaos of round-off alone, the yardstick for demcal against YADE on the same packing.
REF = os.path.join(ROOT, "bench", "validate", "ref")
SEEDS = (1, 2, 3)
LAWS = ("cl", "hm")
# YADE seed 1 was run by the shared peer; its /usr/bin/time figures are in its RESULTS.md
# (runs cl_N1000_j1, hm_N1000_j1), there is no log of it here (as in bench/yade/summarize.py).
YADE_SEED1_CPU = {"cl": (54.27, 99.0), "hm": (66.29, 99.0)}


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def timing(path):
    """(user CPU s, elapsed s, %CPU) from a /usr/bin/time -v report (a file or a YADE log)."""
    if not os.path.exists(path):
        return None
    t = open(path).read()
    u = re.search(r"User time \(seconds\): ([\d.]+)", t)
    if not u:
        return None
    el = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", t).group(1)
    secs = 0.0
    for part in el.split(":"):
        secs = 60 * secs + float(part)
    pc = float(re.search(r"Percent of CPU this job got: (\d+)%", t).group(1))
    return float(u.group(1)), secs, pc


def demcal_run(law, k):
    return demcal_run_at(os.path.join(DEM, "%s_seed%d" % (law, k)))


def demcal_run_at(base):
    if not os.path.exists(base + ".csv"):
        return None
    c = rows(base + ".csv")
    try:
        j = json.load(open(base + ".json"))
    except (OSError, ValueError):
        j = {}
    t = timing(base + ".time")
    ea = np.array([float(r["axial_strain"]) for r in c])
    q = np.array([float(r["stress_ratio"]) for r in c])
    ev = np.array([float(r["volumetric_strain"]) for r in c])
    ip = int(np.argmax(q)) if len(q) else 0
    return dict(
        ea=ea, q=q, ev=ev,
        e=np.array([float(r["void_ratio"]) for r in c]),
        z=np.array([float(r["coordination"]) for r in c]),
        ov=np.array([float(r["max_overlap_ratio"]) for r in c]),
        steps=np.array([int(r["dem_steps"]) for r in c]),
        n=len(c),
        peak=q[ip] if len(q) else np.nan, ea_peak=ea[ip] if len(q) else np.nan,
        ev10=ev[-1] if len(c) == 100 else np.nan,
        contraction=max(0.0, ev.max()) if len(c) else np.nan,
        e_comp=j.get("void_ratio_after_compaction", np.nan),
        steps_comp=j.get("compaction_dem_steps", np.nan),
        steps_shear=int(sum(int(r["dem_steps"]) for r in c)),
        wall_shear=j.get("shear_wall_s", np.nan),
        wall_total=(j.get("shear_wall_s", np.nan) + j.get("compaction_wall_s", np.nan)),
        cpu=t[0] if t else np.nan, elapsed=t[1] if t else np.nan, pcpu=t[2] if t else np.nan,
        failure=j.get("failure"),
    )


def yade_run(law, k, base=None):
    base = base or os.path.join(YADE, "%s_N1000_seed%d" % (law, k))
    if not os.path.exists(base + ".csv"):
        return None
    c = rows(base + ".csv")
    j = json.load(open(base + ".json"))
    t = timing(base + ".log")
    cpu = (t[0], t[2]) if t else YADE_SEED1_CPU.get(law, (np.nan, np.nan)) if k == 1 else (np.nan, np.nan)
    ea = np.array([float(r["e_a"]) for r in c])
    q = np.array([float(r["stress_ratio"]) for r in c])
    ev = np.array([float(r["e_v"]) for r in c])
    ip = int(np.argmax(q))
    return dict(
        ea=ea, q=q, ev=ev, n=len(c),
        e=np.array([float(r["void_ratio"]) for r in c]),
        z=np.array([float(r["coordination"]) for r in c]),
        steps=np.diff(np.concatenate([[0], [int(r["iters"]) for r in c]])),
        peak=q[ip], ea_peak=ea[ip], ev10=ev[-1], contraction=max(0.0, ev.max()),
        e_comp=j["compaction"]["e_at_conf"], steps_comp=j["compaction"]["iters"],
        steps_shear=j["shear"]["iters"], wall_shear=j["shear"]["wall_s"],
        wall_total=j["total_wall_s"], cpu=cpu[0], pcpu=cpu[1], failure=None,
        elapsed=t[1] if t else np.nan,
    )


def envelope(law):
    c = rows(os.path.join(YADE, "envelope_%s_N1000.csv" % law))
    return {k: np.array([float(r[k]) for r in c]) for k in c[0]}


COLS = [  # (header, key, scale, format)
    ("peak stress ratio", "peak", 1, "%.3f"),
    ("e_a at peak [%]", "ea_peak", 100, "%.1f"),
    ("e_v at 10 % [%]", "ev10", 100, "%.2f"),
    ("max contraction e_v [%]", "contraction", 100, "%.3f"),
    ("e after compaction", "e_comp", 1, "%.3f"),
    ("DEM steps compaction", "steps_comp", 1, "%.0f"),
    ("DEM steps shear", "steps_shear", 1, "%.0f"),
    ("wall total [s]", "wall_total", 1, "%.1f"),
    ("user CPU [s]", "cpu", 1, "%.1f"),
    ("%CPU", "pcpu", 1, "%.0f"),
]


def fmt(f, v):
    return "-" if v is None or (isinstance(v, float) and np.isnan(v)) else f % v


def table(law, dem, yade):
    out = ["| code | seed | " + " | ".join(c[0] for c in COLS) + " |",
           "|---|---|" + "---|" * len(COLS)]
    j2 = yade_run(law, 1, os.path.join(REF, "%s_N1000_j2" % law))
    for name, runs in (("YADE", yade), ("demcal", dem)):
        ok = [(k, r) for k, r in runs if r is not None]
        if name == "demcal" and j2 is not None:  # round-off variant of YADE seed 1 (2 threads)
            out.append("| YADE -j2 (round-off variant) | 1 | " + " | ".join(
                "-" if key in ("wall_total", "cpu", "pcpu") else fmt(f, j2[key] * s)
                for _, key, s, f in COLS) + " |")
        for k, r in ok:
            out.append("| %s | %d | " % (name, k) + " | ".join(
                fmt(f, r[key] * s) for _, key, s, f in COLS) + " |")
        if len(ok) > 1:
            vals = [[r[key] * s for _, r in ok] for _, key, s, _ in COLS]
            out.append("| %s | **mean** | " % name + " | ".join(
                fmt(f, float(np.mean(v))) for v, (_, _, _, f) in zip(vals, COLS)) + " |")
            out.append("| %s | **min-max** | " % name + " | ".join(
                fmt(f, float(np.min(v))) + " .. " + fmt(f, float(np.max(v)))
                for v, (_, _, _, f) in zip(vals, COLS)) + " |")
    return out


def gaps(a, b):
    """(max |dq|, RMS dq, max |dev| %, RMS dev %, first step with |dq| > 0.01) of two curves."""
    n = min(a["n"], b["n"])
    dq, dv = a["q"][:n] - b["q"][:n], 100 * (a["ev"][:n] - b["ev"][:n])
    off = np.nonzero(np.abs(dq) > 0.01)[0]
    return (np.abs(dq).max(), np.sqrt(np.mean(dq ** 2)), np.abs(dv).max(),
            np.sqrt(np.mean(dv ** 2)), off[0] + 1 if len(off) else None)


def band_stats(law, dem, yade, env):
    """Per seed: share of the loading steps where demcal's value lies in YADE's min-max band, and
    the largest / RMS gap to YADE's same-packing curve, beside YADE's own seed spread and the
    gap between YADE's -j1 and -j2 runs of seed 1 (round-off only)."""
    out = ["| curve against | seed | steps | stress ratio in YADE band [% of steps] | e_v in band "
           "[% of steps] | stress ratio: max gap | RMS gap | e_v: max gap [%] | RMS gap [%] | "
           "first step with stress ratio gap > 0.01 |", "|---|---|---|---|---|---|---|---|---|---|"]
    for (k, r), (_, y) in zip(dem, yade):
        if r is None:
            continue
        n = min(r["n"], len(env["stress_ratio_min"]))
        q, v = r["q"][:n], r["ev"][:n]
        inq = np.mean((q >= env["stress_ratio_min"][:n]) & (q <= env["stress_ratio_max"][:n]))
        inv = np.mean((v >= env["e_v_min"][:n]) & (v <= env["e_v_max"][:n]))
        g = gaps(r, y)
        out.append("| demcal vs YADE, same packing | %d | %d | %.0f | %.0f | %.3f | %.3f | %.2f | %.2f | %s |" % (
            (k, n, 100 * inq, 100 * inv) + g))
    j2 = yade_run(law, 1, os.path.join(REF, "%s_N1000_j2" % law))
    if j2 is not None:
        g = gaps(j2, yade[0][1])
        q, v = j2["q"], j2["ev"]
        inq = np.mean((q >= env["stress_ratio_min"]) & (q <= env["stress_ratio_max"]))
        inv = np.mean((v >= env["e_v_min"]) & (v <= env["e_v_max"]))
        out.append("| YADE -j2 vs YADE -j1 (round-off only) | 1 | %d | %.0f | %.0f | %.3f | %.3f | %.2f | %.2f | %s |" % (
            (j2["n"], 100 * inq, 100 * inv) + g))
    # YADE's own spread, for scale: each seed against the other two, the same statistics
    ys = [y for _, y in yade]
    gq = [ys[i]["q"] - ys[j]["q"] for i in range(3) for j in range(3) if i < j]
    gv = [100 * (ys[i]["ev"] - ys[j]["ev"]) for i in range(3) for j in range(3) if i < j]
    out.append("| YADE seed vs YADE seed (3 pairs) | - | 100 | - | - | %.3f .. %.3f | %.3f .. %.3f | %.2f .. %.2f | %.2f .. %.2f | - |" % (
        min(np.abs(g).max() for g in gq), max(np.abs(g).max() for g in gq),
        min(np.sqrt(np.mean(g ** 2)) for g in gq), max(np.sqrt(np.mean(g ** 2)) for g in gq),
        min(np.abs(g).max() for g in gv), max(np.abs(g).max() for g in gv),
        min(np.sqrt(np.mean(g ** 2)) for g in gv), max(np.sqrt(np.mean(g ** 2)) for g in gv)))
    return out


COLORS = {1: "tab:blue", 2: "tab:orange", 3: "tab:green"}


def figure(law, dem, yade, env):
    """Top: the curves over YADE's seed band. Bottom: demcal minus YADE on the same packing,
    over the spread of YADE seed minus YADE seed, and YADE -j2 minus -j1 (round-off only)."""
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.6), dpi=100, sharex=True,
                           gridspec_kw=dict(height_ratios=[1.6, 1]))
    ea = 100 * env["e_a"]
    ax[0, 0].fill_between(ea, env["stress_ratio_min"], env["stress_ratio_max"], color="0.80",
                          label="YADE seeds 1-3: min-max", lw=0)
    ax[0, 1].fill_between(ea, 100 * env["e_v_min"], 100 * env["e_v_max"], color="0.80", lw=0)
    for k, y in yade:
        ax[0, 0].plot(100 * y["ea"], y["q"], ls=":", lw=1.3, color=COLORS[k],
                      label="YADE seed %d" % k)
        ax[0, 1].plot(100 * y["ea"], 100 * y["ev"], ls=":", lw=1.3, color=COLORS[k])
    for k, r in dem:
        if r is None:
            continue
        lab = "demcal seed %d" % k + ("" if r["n"] == 100 else " (stopped at step %d)" % r["n"])
        ax[0, 0].plot(100 * r["ea"], r["q"], lw=1.5, color=COLORS[k], label=lab)
        ax[0, 1].plot(100 * r["ea"], 100 * r["ev"], lw=1.5, color=COLORS[k])
    # differences
    ys = [y for _, y in yade]
    pq = np.array([a["q"] - b["q"] for a in ys for b in ys if a is not b])
    pv = np.array([100 * (a["ev"] - b["ev"]) for a in ys for b in ys if a is not b])
    ax[1, 0].fill_between(ea, pq.min(0), pq.max(0), color="0.85", lw=0,
                          label="YADE seed i - seed j (all pairs)")
    ax[1, 1].fill_between(ea, pv.min(0), pv.max(0), color="0.85", lw=0)
    j2 = yade_run(law, 1, os.path.join(REF, "%s_N1000_j2" % law))
    if j2 is not None:
        ax[1, 0].plot(100 * j2["ea"], j2["q"] - ys[0]["q"], color="k", lw=0.9,
                      label="YADE -j2 - YADE -j1, seed 1 (round-off only)")
        ax[1, 1].plot(100 * j2["ea"], 100 * (j2["ev"] - ys[0]["ev"]), color="k", lw=0.9)
    for (k, r), (_, y) in zip(dem, yade):
        if r is None:
            continue
        n = min(r["n"], y["n"])
        ax[1, 0].plot(100 * r["ea"][:n], r["q"][:n] - y["q"][:n], lw=1.2, color=COLORS[k],
                      label="demcal - YADE, seed %d" % k)
        ax[1, 1].plot(100 * r["ea"][:n], 100 * (r["ev"][:n] - y["ev"][:n]), lw=1.2,
                      color=COLORS[k])
    ax[0, 0].set_ylabel("stress ratio  $\\sigma_a/\\sigma_r$")
    ax[0, 1].set_ylabel("volumetric strain $\\varepsilon_v$ [%]  (contraction > 0)")
    ax[1, 0].set_ylabel("stress ratio difference")
    ax[1, 1].set_ylabel("$\\varepsilon_v$ difference [% strain]")
    ax[0, 1].axhline(0, color="k", lw=0.5)
    for a in ax[1]:
        a.axhline(0, color="k", lw=0.5)
        a.set_xlabel("axial strain $\\varepsilon_a$ [%]")
    for a in ax.flat:
        a.set_xlim(0, 10)
        a.grid(alpha=0.3)
    ax[0, 0].set_ylim(bottom=1 if law == "hm" else 2)
    # the legend of the top row goes into the empty lower left of the e_v panel
    h, lab = ax[0, 0].get_legend_handles_labels()
    ax[0, 1].legend(h, lab, fontsize=8.5, loc="lower left", ncol=1)
    ax[1, 0].legend(fontsize=7.5, loc="lower left", ncol=2)
    name = {"cl": "CL, linear + moments (Ec 4e9 Pa, nu 0.33, mu 29 deg, beta_m 0.13, eta_m 0.13)",
            "hm": "HM, Hertz-Mindlin, YADE moment law (Ec 4.12e9 Pa, nu 0.064, mu 30.387 deg, "
                  "beta_m 0.148, eta_m 0.202)"}[law]
    fig.suptitle("%s\ndemcal (solid) and YADE 2023.02a (dotted) on the same three N=1000 "
                 "packings, 100 steps of 0.1 %%" % name, fontsize=10)
    fig.tight_layout()
    os.makedirs(FIG, exist_ok=True)
    p = os.path.join(FIG, "validation_%s.png" % law)
    fig.savefig(p)
    plt.close(fig)
    from PIL import Image  # matplotlib's own dependency; a 256-colour palette keeps the PNG small
    Image.open(p).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(p, optimize=True)
    return p


def early_table():
    """Seed 1, loading steps 1-5: demcal, YADE, and YADE with the compaction stopped at the
    first equilibrium (bench/validate/yade_exact_stop.sh), if run."""
    d = os.path.join(DEM, "exact_stop")
    if not os.path.isdir(d):
        return []
    out = ["| law | run | compaction DEM steps | e after compaction | stress ratio, steps 1 .. 5 | "
           "e_v [%], steps 1 .. 5 |", "|---|---|---|---|---|---|"]
    for law in LAWS:
        ex = yade_run(law, 1, os.path.join(d, "yade_%s_seed1" % law))
        for name, r in (("demcal", demcal_run(law, 1)), ("YADE (triax.py)", yade_run(law, 1)),
                        ("YADE, compaction stopped at first equilibrium", ex)):
            if r is None:
                continue
            out.append("| %s | %s | %d | %.5f | %s | %s |" % (
                law.upper(), name, r["steps_comp"], r["e_comp"],
                " ".join("%.4f" % x for x in r["q"][:5]),
                " ".join("%.4f" % (100 * x) for x in r["ev"][:5])))
    return out


def speed_table():
    """YADE and demcal back to back on seed 1 (bench/validate_yade.sh speed), if run."""
    d = os.path.join(DEM, "speed")
    if not os.path.isdir(d):
        return []
    out = ["| law | run | code | DEM steps (compaction + shear) | wall [s] | user CPU [s] | %CPU | "
           "CPU per DEM step [us] | grain-steps per CPU s | YADE / demcal: CPU | wall |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for law in LAWS:
        r = 1
        while os.path.exists(os.path.join(d, "yade_%s_seed1_r%d.json" % (law, r))):
            y = yade_run(law, 1, os.path.join(d, "yade_%s_seed1_r%d" % (law, r)))
            m = demcal_run_at(os.path.join(d, "demcal_%s_seed1_r%d" % (law, r)))
            if m is None:
                break
            for name, x in (("YADE -j1", y), ("demcal", m)):
                n = x["steps_comp"] + x["steps_shear"]
                ratio = ("%.1f | %.1f" % (y["cpu"] / m["cpu"], y["elapsed"] / m["elapsed"])
                         if name == "demcal" else " | ")
                out.append("| %s | %d | %s | %d | %.1f | %.1f | %.0f | %.0f | %.2fM | %s |" % (
                    law.upper(), r, name, n, x["elapsed"], x["cpu"], x["pcpu"],
                    1e6 * x["cpu"] / n, 1000 * n / x["cpu"] / 1e6, ratio))
            r += 1
    return out


def main():
    md = []
    for law in LAWS:
        dem = [(k, demcal_run(law, k)) for k in SEEDS]
        yade = [(k, yade_run(law, k)) for k in SEEDS]
        env = envelope(law)
        md.append("### %s: response and cost (strains in %%, compression positive)\n" % law.upper())
        md += table(law, dem, yade)
        md.append("")
        md.append("### %s: demcal's curve against YADE's seed band\n" % law.upper())
        md += band_stats(law, dem, yade, env)
        md.append("")
        fails = ["seed %d: %s" % (k, r["failure"]) for k, r in dem if r and r["failure"]]
        if fails:
            md.append("Failures: " + "; ".join(fails) + "\n")
        figure(law, dem, yade, env)
    ea = early_table()
    if ea:
        md.append("### First loading steps, seed 1: where the stop of the compaction matters\n")
        md += ea
        md.append("")
    sp = speed_table()
    if sp:
        md.append("### Speed: YADE and demcal back to back, seed 1 (wall and CPU of the whole process)\n")
        md += sp
        md.append("")
    text = "\n".join(md)
    open(os.path.join(DEM, "tables.md"), "w").write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
