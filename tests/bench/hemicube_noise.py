#!/usr/bin/python3
"""The hemicube's sampling noise per node, by resolution N and kernel.

On scenes where nothing is hidden the analytic kernel (`"form_factors": "analytic"`) is
exact, so the nodal radiosity of a hemicube solve minus that of the analytic solve on
the same mesh is the hemicube's own error: aliasing of the cells against the elements,
with the random rotation turning it into noise from node to node. Prints, per scene, N
and kernel, the RMS and the largest of (B_hemicube − B_analytic) / B_analytic over the
receiver's nodes (B_analytic > 1 % of the largest), and writes the
table as Markdown to --out (docs/performance.md quotes it).

Usage: /usr/bin/python3 tests/bench/hemicube_noise.py --femrad build/server/femrad
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

# Unoccluded scenes: two plates facing each other, two meeting at a right angle; the
# emitter is surface 0, the receiver surface 1 (docs/scenes.md).
SCENES = {"plates": 0.05, "perpendicular": 0.05}


def solve(femrad, job, tmp):
    path = os.path.join(tmp, "job.json")
    with open(path, "w") as f:
        json.dump(job, f)
    out = os.path.join(tmp, "result.json")
    r = subprocess.run([femrad, "solve", path, "-o", out],
                       capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(r.stderr)
    with open(out) as f:
        return json.load(f)


def luminance(rgb):
    a = np.asarray(rgb, float)
    return 0.2126 * a[:, 0] + 0.7152 * a[:, 1] + 0.0722 * a[:, 2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--femrad", default="build/server/femrad")
    ap.add_argument("--resolutions", default="16,32,50,100,200")
    ap.add_argument("--degree", type=int, default=1)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    rows = ["| scene | nodes | N | kernel | RMS rel. error | largest rel. error |",
            "|---|---:|---:|---|---:|---:|"]
    with tempfile.TemporaryDirectory() as tmp:
        for scene, h in SCENES.items():
            base = {"scene": scene, "mesh": {"max_edge": h},
                    "basis": {"degree": args.degree}, "threads": 0}
            nodes = solve(args.femrad, dict(base, form_factors="analytic"), tmp)["nodes"]
            exact = luminance(nodes["radiosity"])
            # The receiver's nodes (surface 1; the emitter's B is its E exactly).
            lit = (np.asarray(nodes["surface"]) == 1) & (exact > 0.01 * exact.max())
            for n in (int(x) for x in args.resolutions.split(",")):
                for kernel in ("raster", "raycast"):
                    job = dict(base, hemicube={"resolution": n, "kernel": kernel})
                    b = luminance(solve(args.femrad, job, tmp)["nodes"]["radiosity"])
                    rel = (b[lit] - exact[lit]) / exact[lit]
                    rows.append(f"| {scene} | {int(lit.sum())} | {n} | {kernel} | "
                                f"{np.sqrt(np.mean(rel ** 2)):.2%} | "
                                f"{np.max(np.abs(rel)):.2%} |")
                    print(rows[-1], flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.write("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
