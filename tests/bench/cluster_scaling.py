#!/usr/bin/python3
"""Strong scaling of one job over MPI processes (docs/cluster.md, docs/performance.md).

    cluster_scaling.py --femrad build/server/femrad [--mpirun mpirun] [--quick]

Each job runs on 1 process with 1 thread, 1 process with every core, and on 1, 2, …
processes of 1 thread each under mpirun (up to the machine's cores; --oversubscribe is
not used for the timings). Prints, per run, the wall time of the whole command, the
slowest process's form-factor seconds, the solve's seconds and iterations, each
process's hemicubes and K, and the largest nodal difference from the single-process
run. Run it on an idle machine: its timings are the result.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

JOBS = {
    # Issue 16's Cornell box: degree 2, discontinuity mesh at max edge 40, N = 100.
    "cornell p2 collocation disc 40 N100": {
        "scene": "cornell", "basis": {"degree": 2},
        "mesh": {"type": "discontinuity", "max_edge": 40},
        "hemicube": {"resolution": 100}},
    "cornell p1 galerkin uniform 3000 N64": {
        "scene": "cornell", "basis": {"degree": 1}, "method": "galerkin",
        "mesh": {"type": "uniform", "target_elements": 3000},
        "hemicube": {"resolution": 64}},
}
QUICK = {
    "cornell p1 collocation uniform 1500 N50": {
        "scene": "cornell", "basis": {"degree": 1},
        "mesh": {"type": "uniform", "target_elements": 1500},
        "hemicube": {"resolution": 50}},
}


def run(cmd, out):
    t0 = time.monotonic()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.monotonic() - t0
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-2000:]}")
    with open(out) as f:
        return wall, json.load(f)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--femrad", required=True)
    ap.add_argument("--mpirun", default=shutil.which("mpirun"))
    ap.add_argument("--quick", action="store_true", help="one small job")
    a = ap.parse_args()
    if not a.mpirun:
        print("cluster_scaling: mpirun not found (Debian: openmpi-bin); skipped")
        return 0
    cores = os.cpu_count() or 1
    tmp = tempfile.mkdtemp(prefix="femrad-scaling-")
    root = ["--allow-run-as-root"] if os.geteuid() == 0 else []
    print(f"machine: {cores} cores; {a.femrad}")
    for name, job in (QUICK if a.quick else JOBS).items():
        print(f"\n{name}")
        print(f"{'run':>22} {'wall s':>8} {'ff s':>7} {'solve s':>8} {'iters':>6} "
              f"{'speed-up':>8}  per process: hemicubes, K MB   max |dB|/max B")
        base = None
        runs = [("1 process, 1 thread", None, 1), (f"1 process, {cores} threads", None, 0)]
        runs += [(f"{k} processes, 1 thread", k, 1) for k in range(1, cores + 1)]
        for label, processes, threads in runs:
            spec = dict(job, threads=threads) if threads else dict(job)
            path = os.path.join(tmp, "job.json")
            with open(path, "w") as f:
                json.dump(spec, f)
            out = os.path.join(tmp, "out.json")
            cmd = [a.femrad, "solve", path, "-o", out, "--no-mesh"]
            if processes:
                cmd = [a.mpirun, "-np", str(processes), "--bind-to", "none"] + root + cmd
            wall, r = run(cmd, out)
            b = [c for n in r["nodes"]["radiosity"] for c in n]
            if base is None:
                base = (wall, b)
            diff = max(abs(x - y) for x, y in zip(base[1], b)) / max(abs(x) for x in base[1])
            c = r.get("cluster")
            ff = max(c["form_factors_s"]) if c else r["timings"]["form_factors_s"]
            parts = (", ".join(f"{int(h)} {k / 1e6:.0f}" for h, k in
                               zip(c["hemicubes"], c["k_bytes"])) if c else
                     f"{r['counts']['hemicubes']} {r['counts']['k_bytes'] / 1e6:.0f}")
            print(f"{label:>22} {wall:8.2f} {ff:7.2f} {r['timings']['solve_s']:8.2f} "
                  f"{r['solver']['iterations']:6d} {base[0] / wall:8.2f}  {parts}   "
                  f"{diff:.1e}", flush=True)
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
