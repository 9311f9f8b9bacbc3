#!/usr/bin/python3
"""Adaptive refinement against the sweep: time to each error level, both references.

For each scene (fig1, cornell), degree p = 1, 2, 3 and weighting (collocation, Galerkin
at the degree's default precision), one adaptive job (docs/jobs.md, "Adaptive meshes")
from a discontinuity mesh of the sweep's third-coarsest edge length, N = 100, measured
every round against the finite-element reference and the Monte Carlo ground truth of
the sweep (the same recipes, the same cache). Every round is a point of the
time-against-error curve: its time is the job's seconds up to and including that round
(solves and residual indicators, the measuring left out, as the sweep's `total_s`).

Writes into --out: adaptive.csv (every round of every job) and adaptive.md (per scene,
the time each configuration first reaches each error level, against Monte Carlo and
against the FE reference, beside the sweep's fastest uniform or discontinuity point from
--sweep-csv).

Usage (Debian's python3; about 25 minutes on 2 cores; keep the machine idle):

  /usr/bin/python3 tests/bench/adaptive.py --femrad build/server/femrad \\
      --reference-cache build/sweep/references --out docs/sweep
"""

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sweep  # noqa: E402  (the sweep's densities, references and levels)

LEVELS = (-2.0, -2.3, -2.6, -2.9, -3.2)
MAX_NODES = {"fig1": 8000, "cornell": 12000}


def log10(x):
    return math.log10(x) if x and x > 0 else None


def run_job(args, scene, degree, method):
    h = sweep.DENSITIES[scene][degree][2]
    job = {
        "scene": scene,
        "mesh": {"type": "adaptive", "start": "discontinuity", "max_edge": h,
                 "max_nodes": MAX_NODES[scene], "max_rounds": args.max_rounds,
                 "fraction": args.fraction, "target_error": 1e-4},
        "basis": {"degree": degree},
        "method": method,
        "hemicube": {"resolution": args.resolution},
        "seed": 1,
        "error": {
            "reference": "auto",
            "sample_spacing": sweep.SAMPLE_SPACING[scene],
            "sampling": "centred",
            "residual": {"points": 0},
            "monte_carlo": dict(sweep.MONTE_CARLO_DEFAULT),
        },
    }
    if method == "galerkin":
        job["precision"] = sweep.PRECISION_DEFAULT[degree]
    with tempfile.TemporaryDirectory() as tmp:
        jp, rp = os.path.join(tmp, "job.json"), os.path.join(tmp, "result.json")
        with open(jp, "w") as f:
            json.dump(job, f)
        t = time.time()
        cmd = [args.femrad, "solve", jp, "-o", rp, "--no-mesh"]
        if args.reference_cache:
            cmd += ["--reference-cache", args.reference_cache]
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.time() - t
        if p.returncode != 0:
            print(p.stderr, file=sys.stderr)
            return h, None, wall
        with open(rp) as f:
            return h, json.load(f), wall


def sweep_fastest(path, scene):
    """The sweep's fastest non-adaptive point to each level, against each reference."""
    best = {("mc", lv): None for lv in LEVELS}
    best.update({("fe", lv): None for lv in LEVELS})
    if not os.path.exists(path):
        return best
    with open(path) as f:
        for r in csv.DictReader(f):
            if r["scene"] != scene or r["status"] != "ok" or not r["total_s"]:
                continue
            if r["mesh_type"].startswith("adaptive"):
                continue  # the sweep's own adaptive jobs (sweep.py --mesh-types adaptive)
            t = float(r["total_s"])
            name = (f"{r['mesh_type']} h={float(r['max_edge']):g} p{r['degree']} "
                    f"{r['variant']} N={r['hemicube_n']}")
            for key, col in (("mc", "log10_rel_lum_mc"), ("fe", "log10_rel_lum")):
                if not r.get(col):
                    continue
                e = float(r[col])
                for lv in LEVELS:
                    if e <= lv and (best[(key, lv)] is None or t < best[(key, lv)][0]):
                        best[(key, lv)] = (t, name)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--femrad", default="build/server/femrad")
    ap.add_argument("--reference-cache", default="build/sweep/references")
    ap.add_argument("--out", default="docs/sweep")
    ap.add_argument("--sweep-csv", default="docs/sweep/sweep.csv")
    ap.add_argument("--scenes", default="fig1,cornell")
    ap.add_argument("--degrees", default="1,2,3")
    ap.add_argument("--methods", default="collocation,galerkin")
    ap.add_argument("--resolution", type=int, default=100)
    ap.add_argument("--max-rounds", type=int, default=10)
    ap.add_argument("--fraction", type=float, default=0.7)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)

    rows = []
    for scene in args.scenes.split(","):
        for degree in map(int, args.degrees.split(",")):
            for method in args.methods.split(","):
                h, result, wall = run_job(args, scene, degree, method)
                label = f"{scene} p{degree} {method}"
                if result is None:
                    print(f"{label}: failed", file=sys.stderr)
                    continue
                a = result["adaptive"]
                elapsed = 0.0
                for k, r in enumerate(a["rounds"]):
                    elapsed += r["solve_s"] + r["indicator_s"]
                    rows.append({
                        "scene": scene, "degree": degree, "method": method,
                        "start_max_edge": h, "round": k, "elements": r["elements"],
                        "nodes": r["nodes"], "seconds": round(elapsed, 3),
                        "indicator_rel": r["indicator_rel"],
                        "log10_rel_lum_fe": log10(r["error_rel_luminance"]),
                        "log10_rel_lum_mc": log10(r["monte_carlo_rel_luminance"]),
                        "uncertainty_rel_lum_mc": r["monte_carlo_uncertainty_rel_luminance"],
                        "stop": a["stop"] if k + 1 == len(a["rounds"]) else "",
                    })
                last = rows[-1]
                print(f"{label}: {len(a['rounds'])} rounds, {last['nodes']} nodes, "
                      f"{elapsed:.1f} s (wall {wall:.1f} s), log10 e_MC "
                      f"{last['log10_rel_lum_mc']:.2f}, e_FE {last['log10_rel_lum_fe']:.2f}, "
                      f"stop {a['stop']}", flush=True)

    with open(os.path.join(args.out, "adaptive.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)

    L = ["# Adaptive refinement against the sweep", "",
         "Written by `tests/bench/adaptive.py` (" + time.strftime("%Y-%m-%d") + ", "
         f"N = {args.resolution}, θ = {args.fraction}, at most {args.max_rounds} rounds, "
         "start: the discontinuity mesh of the sweep's third-coarsest h). A round's "
         "time is the job's seconds up to and including it (solves and residual "
         "indicators); the sweep's is `total_s` of one solve. Errors are EQ 10's "
         "log10 relative luminance against the Monte Carlo ground truth (MC) and the "
         "finite-element reference (FE), the sweep's own.", ""]
    for scene in args.scenes.split(","):
        best = sweep_fastest(args.sweep_csv, scene)
        L += [f"## {scene}", "",
              "| configuration | reference | " + " | ".join(f"t({lv})" for lv in LEVELS)
              + " | last round |",
              "|---|---|" + "---:|" * len(LEVELS) + "---|"]
        for key, col in (("mc", "log10_rel_lum_mc"), ("fe", "log10_rel_lum_fe")):
            for degree in map(int, args.degrees.split(",")):
                for method in args.methods.split(","):
                    rs = [r for r in rows if r["scene"] == scene and r["degree"] == degree
                          and r["method"] == method]
                    if not rs:
                        continue
                    cells = []
                    for lv in LEVELS:
                        hit = next((r for r in rs if r[col] is not None and r[col] <= lv),
                                   None)
                        cells.append(f"{hit['seconds']:.1f} s ({hit['nodes']:,})"
                                     if hit else "—")
                    last = rs[-1]
                    L.append(f"| adaptive p{degree} {method} | {key.upper()} | "
                             + " | ".join(cells)
                             + f" | {last[col]:.2f} at {last['nodes']:,} nodes, "
                               f"{last['seconds']:.1f} s ({last['stop']}) |")
            cells = [f"{best[(key, lv)][0]:.1f} s ({best[(key, lv)][1]})"
                     if best[(key, lv)] else "—" for lv in LEVELS]
            L.append(f"| sweep's fastest | {key.upper()} | " + " | ".join(cells) + " | |")
        L.append("")
    with open(os.path.join(args.out, "adaptive.md"), "w") as f:
        f.write("\n".join(L) + "\n")
    print(f"wrote {args.out}/adaptive.csv and adaptive.md")


if __name__ == "__main__":
    main()
