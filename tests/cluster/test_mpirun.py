#!/usr/bin/python3
"""`femrad solve` under mpirun (docs/cluster.md), as a user runs it.

    test_mpirun.py FEMRAD MPIRUN

- The same job on 1 and on 2 processes (--oversubscribe): collocation p = 1 and
  Galerkin p = 2 on cornell, Galerkin p = 3 on fig1. The rows are the same, so the
  radiosity agrees to the solver's tolerance; the counts of K are the same; the
  result says how the rows were split.
- Only process 0 writes: one result, one summary line.
- A bad job: exit code 2, one message, from process 0.
- Mass iteration is refused at its field on more than one process.
- A process killed in the middle of the form factors ends the group: mpirun returns
  non-zero within seconds, no process is left, no result is written.
"""

import json
import os
import signal
import subprocess
import sys
import tempfile
import time


def mpirun_command(mpirun, n):
    cmd = [mpirun, "-np", str(n), "--oversubscribe"]
    if os.geteuid() == 0:
        cmd.append("--allow-run-as-root")
    return cmd


def run(cmd, timeout=300):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def radiosity(path):
    with open(path) as f:
        doc = json.load(f)
    return doc, [c for node in doc["nodes"]["radiosity"] for c in node]


def children_of(pid):
    out = run(["ps", "-o", "pid=", "--ppid", str(pid)]).stdout
    return [int(p) for p in out.split()]


def main():
    femrad, mpirun = sys.argv[1], sys.argv[2]
    failures = []

    def check(ok, what):
        print(("ok   " if ok else "FAIL ") + what)
        if not ok:
            failures.append(what)

    tmp = tempfile.mkdtemp(prefix="femrad-mpi-")
    tolerance = 1e-9
    cases = [
        ("cornell", "collocation", 1, 300),
        ("cornell", "galerkin", 2, 200),
        ("fig1", "galerkin", 3, 120),
    ]
    for scene, method, degree, elements in cases:
        job = {
            "scene": scene,
            "mesh": {"type": "uniform", "target_elements": elements},
            "basis": {"degree": degree},
            "method": method,
            "hemicube": {"resolution": 32},
            "solver": {"tolerance": tolerance},
        }
        name = f"{scene} {method} p={degree}"
        job_path = os.path.join(tmp, "job.json")
        with open(job_path, "w") as f:
            json.dump(job, f)
        one_path = os.path.join(tmp, "one.json")
        two_path = os.path.join(tmp, "two.json")
        r1 = run([femrad, "solve", job_path, "-o", one_path])
        check(r1.returncode == 0, f"{name}: one process exits 0 ({r1.stderr[-300:]})")
        r2 = run(mpirun_command(mpirun, 2) + [femrad, "solve", job_path, "-o", two_path])
        check(r2.returncode == 0, f"{name}: two processes exit 0 ({r2.stderr[-300:]})")
        if r1.returncode or r2.returncode:
            continue
        one, b1 = radiosity(one_path)
        two, b2 = radiosity(two_path)
        largest = max(abs(v) for v in b1)
        worst = max(abs(a - b) for a, b in zip(b1, b2)) / largest
        check(len(b1) == len(b2) and worst < 100 * tolerance,
              f"{name}: radiosity agrees, largest difference {worst:.2e} of max B "
              f"(tolerance {tolerance:g})")
        check(one["counts"]["k_nonzeros"] == two["counts"]["k_nonzeros"],
              f"{name}: K has the same non-zeros")
        cluster = two.get("cluster", {})
        check(cluster.get("processes") == 2 and len(cluster["rows"]) == 2
              and sum(cluster["rows"]) == one["counts"]["nodes"],
              f"{name}: the result says how the rows were split: {cluster.get('rows')}")
        check("cluster" not in one, f"{name}: a single process reports no cluster")
        check(r2.stderr.count(" nodes, ") == 1 and r2.stderr.count("femrad: done") == 1,
              f"{name}: only process 0 prints its progress and summary")
        imbalance = max(abs(a - b) for a, b in zip(one["energy"]["absorbed"],
                                                   two["energy"]["absorbed"]))
        check(imbalance <= 1e-6 * max(one["energy"]["emitted"]),
              f"{name}: the group's power balance is the single process's")

    # A bad job: refused at its field, once, with exit code 2.
    bad = os.path.join(tmp, "bad.json")
    with open(bad, "w") as f:
        json.dump({"scene": "cornell", "basis": {"degree": 7}}, f)
    r = run(mpirun_command(mpirun, 2) + [femrad, "solve", bad, "-o",
                                          os.path.join(tmp, "bad-out.json")])
    check(r.returncode == 2, f"a bad job exits 2 (got {r.returncode})")
    check(r.stderr.count("/basis/degree") == 1,
          "a bad job's field is named once: " + r.stderr.strip().splitlines()[0]
          if r.stderr.strip() else "a bad job says nothing")
    check(not os.path.exists(os.path.join(tmp, "bad-out.json")),
          "a bad job writes no result")

    mass = os.path.join(tmp, "mass.json")
    with open(mass, "w") as f:
        json.dump({"scene": "fig1", "method": "galerkin",
                   "mesh": {"type": "uniform", "target_elements": 50},
                   "solver": {"kind": "mass-iteration"}}, f)
    r = run(mpirun_command(mpirun, 2) + [femrad, "solve", mass])
    check(r.returncode == 2 and "/solver/kind" in r.stderr,
          f"mass iteration is refused at /solver/kind on two processes ({r.returncode})")
    r = run([femrad, "solve", mass, "-o", os.path.join(tmp, "mass-out.json")])
    check(r.returncode == 0, "mass iteration still runs on one process")

    # A process killed in the middle of the form factors.
    big = os.path.join(tmp, "big.json")
    with open(big, "w") as f:
        json.dump({"scene": "cornell", "mesh": {"type": "uniform",
                                                "target_elements": 6000},
                   "basis": {"degree": 2}, "hemicube": {"resolution": 100}}, f)
    out = os.path.join(tmp, "big-out.json")
    p = subprocess.Popen(mpirun_command(mpirun, 2) + [femrad, "solve", big, "-o", out],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    ranks = []
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and len(ranks) < 2:
        time.sleep(0.2)
        ranks = children_of(p.pid)
    time.sleep(2.0)  # into the form factors (the whole job takes over a minute)
    check(len(ranks) == 2 and p.poll() is None,
          f"two processes are running ({len(ranks)})")
    if ranks:
        os.kill(ranks[-1], signal.SIGKILL)
        t0 = time.monotonic()
        try:
            _, err = p.communicate(timeout=60)
            ended = time.monotonic() - t0
            check(p.returncode != 0,
                  f"the group ends non-zero ({p.returncode}) {ended:.1f} s after a "
                  f"process was killed")
            check("signal 9" in err or "killed" in err.lower(),
                  "mpirun says a process was killed")
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
            check(False, "the group ends after a process was killed (it hung)")
        time.sleep(0.5)
        left = [r for r in ranks if os.path.exists(f"/proc/{r}")
                and "zombie" not in open(f"/proc/{r}/status").read()]
        check(not left, f"no process is left ({left})")
        check(not os.path.exists(out), "no result is written")

    if failures:
        print(f"{len(failures)} failed")
        return 1
    print("all passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
