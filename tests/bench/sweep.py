#!/usr/bin/python3
"""The speed/accuracy sweep of femrad: error against time, as in [TM93, Figure 2].

Runs `femrad solve` once per configuration (scene x mesh type x mesh density x basis
degree x weighting x hemicube resolution), each in its own process, with an `error`
block in the job, and reads the EQ 10 error, the residual estimate, the counts, the
phase timings and the process's own peak RSS from each run. Writes into --out:

  sweep.csv, sweep.json           every point, and the machine and command (JSON)
  error_vs_time_<scene>.png/.svg  log10 relative luminance error against solve time,
                                  against each reference (a row of panels each)
  error_vs_nodes_<scene>.png/.svg the same errors against the node count
  summary.md                      time to reach log10 error -1.3, -1.6 and -2.0 per
                                  configuration against each reference, the fastest to
                                  each level, where the two references disagree, how
                                  well the residual estimate ranks the true error, and
                                  the README's table (against the Monte Carlo reference)

Two references. Every point's error is measured twice, by the same run:
  - against the finite-element reference (`error.reference`, "auto" by default: p = 2
    on a discontinuity mesh, several solves averaged; docs/metrics.md), the columns
    log10_rel_lum, rms_rel_lum, ...;
  - against the Monte Carlo ground truth (`error.monte_carlo`: a path tracer's estimates
    at --mc-points area-uniform points of --mc-samples paths each, seed --mc-seed;
    --no-monte-carlo leaves it out), the columns *_mc: rms_rel_lum_mc, log10_rel_lum_mc,
    uncertainty_rel_lum_mc (half-width of the 95 % interval of the relative error; the
    error cannot be told from 0 below it), noise_lum_mc, ... The estimator's variance is
    taken out of the squared error, so the error is unbiased; sweep.json has each
    point's per-surface Monte Carlo errors too (`mc_surfaces`).
The Monte Carlo reference is independent of the finite-element machinery (meshes, form
factors, solver), so where the two errors differ by more than their uncertainty the
finite-element reference is off the truth by at least the difference (less the
uncertainties: the triangle inequality); summary.md lists those points ("Where the
references disagree") with the surfaces that carry the difference.

Usage (Debian's python3 with python3-numpy and python3-matplotlib):

  /usr/bin/python3 tests/bench/sweep.py                 # the full sweep, into docs/sweep/
  /usr/bin/python3 tests/bench/sweep.py --quick         # 2 densities, p 1-2, N 50
  /usr/bin/python3 tests/bench/sweep.py --dry-run       # the plan and its estimated time
  /usr/bin/python3 tests/bench/sweep.py --check --femrad build/server/femrad   # CTest smoke
  /usr/bin/python3 tests/bench/sweep.py --rerender --out docs/sweep   # summary and plots
                                                                      # from sweep.json

Timing. A point's time is the result's `timings.total_s`: mesh, form factors, assembly
and solve. It excludes the error metrics (`metrics.seconds`, recorded apart) and both
references: the finite-element reference and the Monte Carlo estimates are computed once
per scene before the points (one warm-up run computes both), cached in --reference-cache
(every point after reads them: `ref_cache` and `mc_cache` say "hit") and reported on
their own. By default one point runs at a time (--jobs 1) and each femrad uses every
hardware thread: points run side by side compete for the cores and memory bandwidth, so
their times would not be comparable with each other or with a run on an idle machine.
--jobs J > 1 is for getting numbers quickly; it then gives each femrad nproc / J threads
unless --threads says otherwise.
"""

import argparse
import concurrent.futures
import csv
import datetime
import hashlib
import json
import math
import os
import platform
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# --------------------------------------------------------------------------------------
# The configurations

SCENES = ("fig1", "cornell")
MESH_TYPES = ("uniform", "discontinuity", "adaptive")
# Adaptive jobs (--mesh-types adaptive; docs/jobs.md "Adaptive meshes"): one job per
# scene, degree 1-3, weighting (collocation, Galerkin at the default precision), N in
# --adaptive-resolutions and start mesh: the coarsest uniform mesh of the degree's
# densities ("adaptive-uniform") and the discontinuity mesh of its third-coarsest edge
# length ("adaptive-discontinuity"). Every round is a point, its time the job's up to
# and including that round.
ADAPTIVE_DEGREES = (1, 2, 3)
ADAPTIVE_VARIANTS = ("collocation", "galerkin")
ADAPTIVE_STARTS = {"uniform": 0, "discontinuity": 2}  # start: index into DENSITIES
ADAPTIVE_MAX_NODES = {"fig1": 8000, "cornell": 12000}
ADAPTIVE_OPTIONS = {"max_rounds": 12, "fraction": 0.7, "target_error": 1e-4}


def adaptive_start(mesh_type):
    """The start mesh of an adaptive point's mesh type ("adaptive-uniform"), or None."""
    return mesh_type[len("adaptive-"):] if mesh_type.startswith("adaptive-") else None
DEGREES = (0, 1, 2, 3)
RESOLUTIONS = (100, 50)

# Galerkin degree of precision per basis degree: the paper's optimum for uniform meshes
# [TM93, §5.3], and one other precision per degree.
PRECISION_DEFAULT = {0: 1, 1: 1, 2: 4, 3: 4}
PRECISION_OTHER = {0: 2, 1: 2, 2: 5, 3: 6}
# Points of femrad's triangle rule per degree of precision (docs/quadrature.md): one
# hemicube per point per element.
RULE_POINTS = {1: 1, 2: 3, 3: 6, 4: 6, 5: 7, 6: 12, 7: 12, 8: 16, 9: 19, 10: 25}

VARIANTS = ("collocation", "galerkin", "galerkin-other")
VARIANT_TITLES = {
    "collocation": "collocation",
    "galerkin": "Galerkin, precision 1, 1, 4, 4 (p = 0..3)",
    "galerkin-other": "Galerkin, precision 2, 2, 5, 6 (p = 0..3)",
}

# Uniform mesh densities: mesh.max_edge h per scene and basis degree, in the scene's
# units (fig1 in metres, a 1 m room; cornell in millimetres, about 550 mm). Chosen so
# each degree's node count runs from the coarsest mesh the scene allows to about
# 2,000-3,000 nodes. Node counts of femrad's uniform mesher at these h:
#   fig1    p0  72 122 224 378 524 878 1428 2006 3044
#           p1  95 130 199 302 389 596  913 1236 1801 2582
#           p2 247 367 607 967 1287 2055 2647
#           p3 471 726 1239 2010 2709
#   cornell p0  74 158 290 532 936 1418 2038 2664
#           p1 109 172 267 420 668  945 1301 1646 2202
#           p2 272 482 804 1352 2252 2814
#           p3 509 950 1229 1631 2186 2816
DENSITIES = {
    "fig1": {
        0: [1.0, 0.7, 0.45, 0.35, 0.25, 0.2, 0.15, 0.12, 0.1],
        1: [1.0, 0.7, 0.45, 0.35, 0.25, 0.2, 0.15, 0.12, 0.1, 0.08],
        2: [1.0, 0.7, 0.45, 0.35, 0.25, 0.2, 0.16],
        3: [1.0, 0.7, 0.45, 0.35, 0.25],
    },
    "cornell": {
        0: [600, 300, 200, 150, 110, 80, 70, 60],
        1: [600, 300, 200, 150, 110, 80, 70, 60, 50],
        2: [600, 300, 200, 150, 110, 90],
        3: [600, 300, 250, 200, 175, 150],
    },
}
QUICK_DENSITIES = {
    "fig1": {1: [0.45, 0.2], 2: [0.7, 0.35]},
    "cornell": {1: [300, 150], 2: [300, 150]},
}
QUICK_DEGREES = (1, 2)
QUICK_RESOLUTIONS = (50,)

# The reference --check asks for unless told otherwise: small enough to compute in
# seconds on a fresh cache; the smoke test checks the machinery, not the accuracy.
CHECK_REFERENCE = {"degree": 2, "target_elements": 800, "resolution": 100, "solves": 2}

# The Monte Carlo ground truth every point's job asks for (error.monte_carlo): points
# area-uniform over the surfaces, paths per point, seed. Computed once per scene (about
# 10 s for fig1 on 2 cores) and cached beside the reference. --check uses a tiny one.
MONTE_CARLO_DEFAULT = {"points": 8192, "samples": 4096, "seed": 1}
CHECK_MONTE_CARLO = {"points": 256, "samples": 256, "seed": 1}

# Two errors of a point "disagree" when they differ by more than their combined
# uncertainty (the Monte Carlo 95 % half-width plus the FE reference's own) and by more
# than this in log10; by more than the uncertainty only, they "differ".
DISAGREE_LOG10 = 0.3

# EQ 10 samples every surface on a grid of the same spacing in world units: about a
# hundredth of the scene's size.
SAMPLE_SPACING = {"fig1": 0.01, "cornell": 5.0}

LEVELS = (-1.3, -1.6, -2.0)  # [TM93, §5.2]: hard to tell, indistinguishable, aliasing
EXTRA_LEVELS = (-2.3, -2.6)  # beyond the paper's levels: femrad's errors go lower
TABLE_LEVELS = LEVELS + EXTRA_LEVELS

# Time model for the plan's estimate, per hemicube on this kind of 2-core machine with
# both threads: A * N^2 + B * elements microseconds, plus a fixed cost per point
# (process start, reading the reference, sampling, the residual estimate).
MODEL_A_US = 0.035
MODEL_B_US = 0.09
MODEL_POINT_S = 1.0

# --------------------------------------------------------------------------------------
# Small helpers


def log(msg):
    print(msg, flush=True)


def finite(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def num(x):
    """A JSON number, or None for null, absent, non-numbers and non-finite values."""
    return float(x) if finite(x) else None


def dig(obj, *keys):
    """obj[k0][k1]... or None when any step is missing."""
    for k in keys:
        if isinstance(obj, dict):
            obj = obj.get(k)
        elif isinstance(obj, list) and isinstance(k, int) and -len(obj) <= k < len(obj):
            obj = obj[k]
        else:
            return None
    return obj


def channel(obj, i):
    return num(obj[i]) if isinstance(obj, list) and len(obj) == 3 else None


def log10_or_none(x):
    return math.log10(x) if finite(x) and x > 0 else None


def fmt_s(t):
    if t is None:
        return "—"
    if t >= 100:
        return f"{t:.0f} s"
    if t >= 10:
        return f"{t:.1f} s"
    if t >= 1:
        return f"{t:.2f} s"
    return f"{t:.3f} s"


def fmt_g(x, digits=3):
    return "—" if x is None else f"{x:.{digits}g}"


def lvl(x):
    return f"{x:.1f}".replace("-", "−")


def fmt_log(x):
    return "—" if x is None else f"{x:+.2f}"


def fmt_mc(r):
    """The point's Monte Carlo error as log10 with its 95 % interval, e.g. "-2.02
    [-2.05, -1.99]", or "< -2.40" when it cannot be told from zero."""
    e, u = r.get("rms_rel_lum_mc"), r.get("uncertainty_rel_lum_mc")
    if e is None:
        return "—"
    if u is None:
        return fmt_log(log10_or_none(e))
    if e <= u:
        return f"< {fmt_log(log10_or_none(e + u))}"
    return (f"{fmt_log(log10_or_none(e))} [{fmt_log(log10_or_none(e - u))}, "
            f"{fmt_log(log10_or_none(e + u))}]")


def repo_path(p):
    return p if os.path.isabs(p) else os.path.join(REPO, p)


# --------------------------------------------------------------------------------------
# The plan


def variant_method(variant, degree):
    if variant == "collocation":
        return "collocation", 0
    if variant == "galerkin":
        return "galerkin", PRECISION_DEFAULT[degree]
    return "galerkin", PRECISION_OTHER[degree]


def make_plan(args):
    points = []
    for scene in args.scenes:
        table = QUICK_DENSITIES[scene] if args.quick else DENSITIES[scene]
        for mesh_type in args.mesh_types:
            if mesh_type == "adaptive":
                for start, at in ADAPTIVE_STARTS.items():
                    for degree in args.degrees:
                        if degree not in ADAPTIVE_DEGREES or degree not in table:
                            continue
                        h = table[degree][min(at, len(table[degree]) - 1)]
                        for variant in ADAPTIVE_VARIANTS:
                            method, precision = variant_method(variant, degree)
                            for n in args.adaptive_resolutions:
                                points.append({
                                    "scene": scene, "mesh_type": "adaptive-" + start,
                                    "max_edge": h, "degree": degree, "method": method,
                                    "precision": precision, "variant": variant,
                                    "hemicube_n": n, "seed": args.seed,
                                    "threads": args.threads,
                                })
                continue
            for degree in args.degrees:
                if degree not in table:
                    continue
                for variant in VARIANTS:
                    method, precision = variant_method(variant, degree)
                    for n in args.resolutions:
                        for h in table[degree]:
                            points.append({
                                "scene": scene, "mesh_type": mesh_type, "max_edge": h,
                                "degree": degree, "method": method,
                                "precision": precision, "variant": variant,
                                "hemicube_n": n, "seed": args.seed,
                                "threads": args.threads,
                            })
    for i, p in enumerate(points):
        p["index"] = i + 1
    return points


def make_job(p, args):
    mesh = {"type": p["mesh_type"], "max_edge": p["max_edge"]}
    if adaptive_start(p["mesh_type"]):
        mesh.update({"type": "adaptive", "start": adaptive_start(p["mesh_type"]),
                     "max_nodes": ADAPTIVE_MAX_NODES.get(p["scene"], 10000)})
        mesh.update(ADAPTIVE_OPTIONS)
    job = {
        "scene": p["scene"],
        "mesh": mesh,
        "basis": {"degree": p["degree"]},
        "method": p["method"],
        "hemicube": {"resolution": p["hemicube_n"]},
        "seed": p["seed"],
        "error": {
            "reference": args.reference,
            "sample_spacing": SAMPLE_SPACING[p["scene"]],
            "sampling": "centred",
            "residual": {"points": args.residual_points,
                         "resolution": args.residual_resolution},
        },
    }
    if args.monte_carlo:
        job["error"]["monte_carlo"] = dict(args.monte_carlo)
    if p["method"] == "galerkin":
        job["precision"] = p["precision"]
    if p["threads"]:
        job["threads"] = p["threads"]
    return job


def femrad_command(femrad):
    return [sys.executable, femrad] if femrad.endswith(".py") else [femrad]


class MeshCounts:
    """Element and node counts of the uniform mesher, from `femrad mesh --json`."""

    def __init__(self, femrad):
        self.femrad = femrad
        self.cache = {}
        self.available = True

    def get(self, scene, h):
        key = (scene, h)
        if key not in self.cache:
            self.cache[key] = None
            if self.available:
                cmd = femrad_command(self.femrad) + [
                    "mesh", "--scene", scene, "--degree", "1", "--max-edge", repr(h),
                    "--json"]
                try:
                    out = subprocess.run(cmd, capture_output=True, text=True, timeout=60,
                                         stdin=subprocess.DEVNULL)
                    d = json.loads(out.stdout) if out.returncode == 0 else None
                    self.cache[key] = {"elements": int(d["stats"]["elements"]),
                                       "nodes": [int(x) for x in d["nodes_per_degree"]]}
                except (OSError, ValueError, KeyError, TypeError,
                        subprocess.TimeoutExpired):
                    self.available = False
        return self.cache[key]


def predict(p, counts):
    """Estimated hemicubes and seconds of one point, or (None, None)."""
    c = counts.get(p["scene"], p["max_edge"])
    if c is None:
        return None, None
    elements = c["elements"]
    nodes = c["nodes"][p["degree"]]
    if p["method"] == "collocation":
        hemicubes = nodes
    else:
        hemicubes = elements * RULE_POINTS.get(p["precision"], 12)
    per = MODEL_A_US * p["hemicube_n"] ** 2 + MODEL_B_US * elements
    if adaptive_start(p["mesh_type"]):
        # The rounds: about 4 times the start mesh's solve (its mesh grows a third a
        # round, the residual a hemicube an element), as femrad's admission counts them.
        hemicubes *= 4
    return hemicubes, hemicubes * per * 1e-6 + MODEL_POINT_S


# --------------------------------------------------------------------------------------
# Running one job


RUNNING = set()  # femrad processes started and not yet reaped
RUNNING_LOCK = threading.Lock()


def stop_running():
    """Kill and reap the femrad processes this sweep started (after an interrupt)."""
    with RUNNING_LOCK:
        procs = list(RUNNING)
        RUNNING.clear()
    for proc in procs:
        try:
            proc.kill()
            proc.wait(timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            pass


def run_femrad(cmd, timeout, cwd):
    """Run cmd; return (exit code or None on timeout, wall seconds, its rusage).

    The child is reaped with wait4, so ru_maxrss is this child's own peak, not the
    maximum over every child this script has had (RUSAGE_CHILDREN)."""
    out_path = os.path.join(cwd, "stdout.txt")
    err_path = os.path.join(cwd, "stderr.txt")
    with open(out_path, "wb") as fo, open(err_path, "wb") as fe:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=fo, stderr=fe, stdin=subprocess.DEVNULL,
                                cwd=cwd)
    with RUNNING_LOCK:
        RUNNING.add(proc)
    lock = threading.Lock()
    state = {"exited": False, "timed_out": False}

    def on_timeout():
        with lock:
            if not state["exited"]:
                state["timed_out"] = True
                os.kill(proc.pid, signal.SIGKILL)

    timer = threading.Timer(timeout, on_timeout) if timeout else None
    if timer:
        timer.daemon = True
        timer.start()
    try:
        # Wait for the exit without reaping, so the timer can never signal a reused pid.
        while True:
            try:
                os.waitid(os.P_PID, proc.pid, os.WEXITED | os.WNOWAIT)
                break
            except InterruptedError:
                continue
        wall = time.perf_counter() - t0
        with lock:
            state["exited"] = True
        _, status, usage = os.wait4(proc.pid, 0)
        with RUNNING_LOCK:
            RUNNING.discard(proc)
    finally:
        if timer:
            timer.cancel()
    code = os.waitstatus_to_exitcode(status)
    proc.returncode = code  # reaped here; keep Popen from waiting again
    return (None if state["timed_out"] else code), wall, usage


def tail(path, lines=3):
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            text = [ln.strip() for ln in f.read().splitlines() if ln.strip()]
    except OSError:
        return ""
    # femrad prints a line per phase ("femrad: mesh") and its messages ("femrad: job:
    # /mesh/type: ...") on stderr; after a usage error comes the usage text. The last
    # message is what matters.
    msgs = [ln for ln in text if ln.startswith("femrad: ") and " " in ln[8:].strip()]
    return msgs[-1] if msgs else " | ".join(text[-lines:])


def is_mesh_type_refusal(message):
    m = message.lower()
    return "/mesh/type" in m or "mesh type" in m or "mesh.type" in m


def is_error_block_refusal(message):
    return "/error" in message and "unknown field" in message


def run_point(p, args, workdir):
    """Run one configuration and return its record (never raises for femrad's sake)."""
    rec = dict(p)
    rec.update({"status": "failed", "exit_code": None, "message": ""})
    pdir = os.path.join(workdir, f"{p['index']:04d}")
    os.makedirs(pdir, exist_ok=True)
    job_path = os.path.join(pdir, "job.json")
    res_path = os.path.join(pdir, "result.json")
    with open(job_path, "w") as f:
        json.dump(make_job(p, args), f, indent=1)
    cmd = femrad_command(args.femrad) + [
        "solve", job_path, "-o", res_path, "--no-mesh", "--reference-cache",
        args.reference_cache]
    try:
        rec["load_1m"] = os.getloadavg()[0]
        code, wall, usage = run_femrad(cmd, args.timeout, pdir)
    except OSError as e:
        rec["message"] = f"cannot run {args.femrad}: {e}"
        return rec, None
    rec["exit_code"] = code
    rec["wall_s"] = wall
    rec["peak_rss_kib"] = usage.ru_maxrss  # KiB on Linux
    rec["cpu_user_s"] = usage.ru_utime
    rec["cpu_sys_s"] = usage.ru_stime
    msg = tail(os.path.join(pdir, "stderr.txt"))
    if code is None:
        rec["status"] = "timeout"
        rec["message"] = f"killed after {args.timeout:g} s"
        return rec, None
    if code not in (0, 1):
        rec["message"] = msg or f"exit code {code}"
        if code == 2 and p["mesh_type"] != "uniform" and is_mesh_type_refusal(msg):
            rec["status"] = "skipped"
        elif code < 0:
            rec["message"] = f"killed by signal {-code}" + (f": {msg}" if msg else "")
        return rec, None
    try:
        with open(res_path, encoding="utf-8") as f:
            result = json.load(f)
    except (OSError, ValueError) as e:
        rec["message"] = f"exit code {code} but no readable result ({e})" + (
            f": {msg}" if msg else "")
        return rec, None
    fill_record(rec, result)
    rec["status"] = "ok" if code == 0 else "not converged"
    if rec.get("log10_rel_lum") is None:
        rec["message"] = "result has no metrics.log10_rel_luminance"
    return rec, result


def fill_record(rec, r):
    for k in ("elements", "nodes", "hemicubes", "k_nonzeros", "k_bytes"):
        v = dig(r, "counts", k)
        rec[k] = int(v) if finite(v) else None
    for k in ("mesh_s", "form_factors_s", "assembly_s", "solve_s", "total_s"):
        rec[k] = num(dig(r, "timings", k))
    s = r.get("solver") or {}
    rec["converged"] = s.get("converged")
    rec["iterations"] = s.get("iterations")
    rec["solver"] = s.get("name")
    rec["solver_residual"] = num(s.get("residual"))
    rec["energy_imbalance_max"] = None
    imb = [num(x) for x in (dig(r, "energy", "imbalance") or [])]
    if imb and all(x is not None for x in imb):
        rec["energy_imbalance_max"] = max(imb)

    m = r.get("metrics") or {}
    rec["metrics_s"] = num(m.get("seconds"))
    for name, key in (("rel", "rms_rel"), ("abs", "rms_abs")):
        rec[f"rms_{name}_lum"] = num(m.get(f"{key}_luminance"))
        for i, c in enumerate("rgb"):
            rec[f"rms_{name}_{c}"] = channel(m.get(key), i)
    for name, key in (("rel", "log10_rel"), ("abs", "log10_abs")):
        v = num(m.get(f"{key}_luminance"))
        rec[f"log10_{name}_lum"] = v if v is not None else log10_or_none(
            rec[f"rms_{name}_lum"])
        for i, c in enumerate("rgb"):
            v = channel(m.get(key), i)
            rec[f"log10_{name}_{c}"] = v if v is not None else log10_or_none(
                rec[f"rms_{name}_{c}"])
    rec["rms_ref_lum"] = num(m.get("rms_ref_luminance"))
    rec["max_abs"] = num(dig(m, "max_abs", "value"))
    rec["max_abs_channel"] = dig(m, "max_abs", "channel")
    name = dig(m, "max_abs", "surface_name")
    if name is None:  # name it from the per-surface table
        i = dig(m, "max_abs", "surface")
        name = next((x.get("name") for x in (m.get("surfaces") or [])
                     if isinstance(x, dict) and x.get("surface") == i), i)
    rec["max_abs_surface"] = name
    rec["samples"] = dig(m, "sampling", "samples")
    rec["samples_skipped"] = dig(m, "sampling", "skipped")
    res = m.get("residual") or {}
    rec["residual_points"] = res.get("points")
    rec["residual_resolution"] = res.get("resolution")
    rec["residual_rms_rel_lum"] = num(res.get("rms_rel_luminance"))
    rec["residual_rms_abs_lum"] = num(res.get("rms_abs_luminance"))
    v = num(res.get("log10_rel_luminance"))
    rec["residual_log10_rel_lum"] = v if v is not None else log10_or_none(
        rec["residual_rms_rel_lum"])
    ref = m.get("reference") or {}
    rec["ref_cache"] = ref.get("cache")
    rec["ref_key"] = ref.get("key")
    u = ref.get("uncertainty") or {}
    rec["ref_unc_rms_rel_lum"] = num(u.get("rms_rel_luminance"))
    rec["ref_unc_rms_abs_lum"] = num(u.get("rms_abs_luminance"))
    v = num(u.get("log10_rel_luminance"))
    rec["ref_unc_log10_rel_lum"] = v if v is not None else log10_or_none(
        rec["ref_unc_rms_rel_lum"])
    rec["ref_unc_rms_abs_b"] = channel(u.get("rms_abs"), 2)
    fill_monte_carlo(rec, m.get("monte_carlo"))


def fill_monte_carlo(rec, mc):
    """The point's error against the Monte Carlo ground truth (metrics.monte_carlo)."""
    mc = mc if isinstance(mc, dict) else {}
    for k, key in (("mc_points", "points"), ("mc_skipped", "skipped"),
                   ("mc_paths", "paths")):
        v = mc.get(key)
        rec[k] = int(v) if finite(v) else None
    rec["mc_mean_samples"] = num(mc.get("mean_samples"))
    rec["mc_seconds"] = num(mc.get("seconds"))
    rec["mc_cache"] = mc.get("cache")
    rec["rms_rel_lum_mc"] = num(mc.get("rms_rel_luminance"))
    # null when the variance-corrected squared error came out <= 0 (an error the
    # estimates cannot tell from zero); the uncertainty is then its upper bound
    v = num(mc.get("log10_rel_luminance"))
    rec["log10_rel_lum_mc"] = v if v is not None else log10_or_none(
        rec["rms_rel_lum_mc"])
    rec["uncertainty_rel_lum_mc"] = num(mc.get("uncertainty_rel_luminance"))
    rec["rms_abs_lum_mc"] = num(mc.get("rms_abs_luminance"))
    rec["log10_abs_lum_mc"] = log10_or_none(rec["rms_abs_lum_mc"])
    for i, c in enumerate("rgb"):
        rec[f"rms_abs_{c}_mc"] = channel(mc.get("rms_abs"), i)
    rec["rms_ref_lum_mc"] = num(mc.get("rms_ref_luminance"))
    rec["squared_abs_lum_mc"] = num(mc.get("squared_abs_luminance"))
    rec["squared_abs_lum_stderr_mc"] = num(mc.get("squared_abs_luminance_stderr"))
    rec["noise_lum_mc"] = num(mc.get("noise_luminance"))
    rec["noise_rel_lum_mc"] = (rec["noise_lum_mc"] / rec["rms_ref_lum_mc"]
                               if rec["noise_lum_mc"] is not None
                               and rec["rms_ref_lum_mc"] else None)
    rec["max_abs_mc"] = num(dig(mc, "max_abs", "value"))
    surfaces = [x for x in (mc.get("surfaces") or []) if isinstance(x, dict)]
    i = dig(mc, "max_abs", "surface")
    rec["max_abs_surface_mc"] = next((x.get("name") for x in surfaces
                                      if x.get("surface") == i), i) if mc else None
    if surfaces:
        rec["mc_surfaces"] = [{
            "surface": x.get("surface"), "name": x.get("name"), "points": x.get("points"),
            "rms_abs_lum": num(x.get("rms_abs_luminance")),
            "rms_ref_lum": num(x.get("rms_ref_luminance")),
            "rms_rel_lum": num(x.get("rms_rel_luminance")),
            "unc_rel_lum": num(x.get("uncertainty_rel_luminance"))} for x in surfaces]
    pos = dig(mc, "max_abs", "position")
    if pos is not None:
        rec["max_abs_position_mc"] = pos
    d = compare_references(rec)
    rec["log10_mc_minus_fe"] = d["dlog"] if d else None
    rec["mc_fe_verdict"] = d["verdict"] if d else None


def mc_error(r):
    """log10 of the point's error against Monte Carlo, or None. An error that cannot be
    told from zero (at most its 95 % half-width, or a corrected squared error <= 0)
    counts as the upper end of its interval, so it never reaches a level by chance."""
    e, u = r.get("rms_rel_lum_mc"), r.get("uncertainty_rel_lum_mc")
    if e is not None and u is not None and e <= u:
        return log10_or_none(e + u)
    v = r.get("log10_rel_lum_mc")
    return v if v is not None else log10_or_none(e)


def fe_error(r):
    return r.get("log10_rel_lum")


def compare_references(r):
    """How the point's two errors compare: {dlog, gap, combined, verdict} or None.

    dlog is log10(MC error) - log10(FE error). The errors differ when
    |e_MC - e_FE| (relative) exceeds the Monte Carlo 95 % half-width plus the FE
    reference's own uncertainty, and disagree when they also differ by more than
    DISAGREE_LOG10 in log10."""
    e_fe, e_mc = r.get("rms_rel_lum"), r.get("rms_rel_lum_mc")
    l_fe, l_mc = fe_error(r), mc_error(r)
    if e_fe is None or e_mc is None or l_fe is None or l_mc is None:
        return None
    combined = (r.get("uncertainty_rel_lum_mc") or 0.0) + (
        r.get("ref_unc_rms_rel_lum") or 0.0)
    gap = abs(e_mc - e_fe)
    dlog = l_mc - l_fe
    if gap <= combined:
        verdict = "agree"
    elif abs(dlog) > DISAGREE_LOG10:
        verdict = "disagree"
    else:
        verdict = "differ"
    return {"dlog": dlog, "gap": gap, "combined": combined, "verdict": verdict}


CSV_COLUMNS = [
    "index", "scene", "mesh_type", "max_edge", "degree", "method", "precision", "variant",
    "hemicube_n", "seed", "threads", "status", "exit_code", "message",
    "elements", "nodes", "hemicubes", "k_nonzeros", "k_bytes",
    "mesh_s", "form_factors_s", "assembly_s", "solve_s", "total_s", "metrics_s", "wall_s",
    "cpu_user_s", "cpu_sys_s", "load_1m", "peak_rss_kib",
    "converged", "iterations", "solver", "solver_residual",
    "energy_imbalance_max",
    "log10_rel_lum", "log10_rel_r", "log10_rel_g", "log10_rel_b",
    "log10_abs_lum", "log10_abs_r", "log10_abs_g", "log10_abs_b",
    "rms_rel_lum", "rms_rel_r", "rms_rel_g", "rms_rel_b",
    "rms_abs_lum", "rms_abs_r", "rms_abs_g", "rms_abs_b", "rms_ref_lum",
    "max_abs", "max_abs_channel", "max_abs_surface", "samples", "samples_skipped",
    "residual_points", "residual_resolution", "residual_rms_rel_lum",
    "residual_rms_abs_lum", "residual_log10_rel_lum",
    "ref_cache", "ref_key", "ref_unc_rms_rel_lum", "ref_unc_rms_abs_lum",
    "ref_unc_log10_rel_lum", "ref_unc_rms_abs_b",
    "log10_rel_lum_mc", "rms_rel_lum_mc", "uncertainty_rel_lum_mc", "log10_abs_lum_mc",
    "rms_abs_lum_mc", "rms_abs_r_mc", "rms_abs_g_mc", "rms_abs_b_mc", "rms_ref_lum_mc",
    "squared_abs_lum_mc", "squared_abs_lum_stderr_mc", "noise_lum_mc", "noise_rel_lum_mc",
    "max_abs_mc", "max_abs_surface_mc", "mc_points", "mc_skipped", "mc_paths",
    "mc_mean_samples", "mc_seconds", "mc_cache", "log10_mc_minus_fe", "mc_fe_verdict",
    "round", "rounds", "adaptive_stop", "replayed", "indicator_rel",
]


def reference_info(rec, result, scene):
    ref = dig(result, "metrics", "reference") or {}
    return {
        "scene": scene,
        "cache": ref.get("cache"),
        "key": ref.get("key"),
        "recipe": ref.get("recipe"),
        "mesh": ref.get("mesh"),
        "nodes": ref.get("nodes"),
        "solves": ref.get("solves"),
        "seconds": num(ref.get("seconds")),
        "uncertainty": ref.get("uncertainty"),
        "log10_rel_luminance": rec.get("ref_unc_log10_rel_lum"),
        "warm_up": {k: rec.get(k) for k in (
            "max_edge", "degree", "method", "hemicube_n", "status", "exit_code",
            "message", "wall_s", "cpu_user_s", "cpu_sys_s", "peak_rss_kib", "total_s",
            "metrics_s")},
        "monte_carlo": monte_carlo_info(rec, result),
    }


def monte_carlo_info(rec, result):
    """What the scene's Monte Carlo reference is and cost, from the warm-up's result."""
    mc = dig(result, "metrics", "monte_carlo")
    if not isinstance(mc, dict):
        return None
    return {k: rec.get(k) for k in (
        "mc_points", "mc_skipped", "mc_paths", "mc_mean_samples", "mc_seconds",
        "mc_cache", "noise_lum_mc", "noise_rel_lum_mc", "rms_ref_lum_mc")}


# --------------------------------------------------------------------------------------
# The sweep


def machine_info(args):
    info = {"hostname": platform.node(), "platform": platform.platform(),
            "python": platform.python_version()}
    try:
        info["nproc"] = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        info["nproc"] = os.cpu_count()
    info["cpu_count"] = os.cpu_count()
    info["cpu_model"] = None
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    info["cpu_model"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    info["memory_bytes"] = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    info["memory_bytes"] = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError):
        pass
    try:
        info["load_average_at_start"] = list(os.getloadavg())
    except OSError:
        pass
    return info


def femrad_info(args):
    info = {"path": os.path.abspath(args.femrad), "version": None, "git_commit": None,
            "git_dirty": None, "project_version": None, "binary_mtime": None,
            "binary_sha256": None}
    try:
        st = os.stat(args.femrad)
        info["binary_mtime"] = datetime.datetime.fromtimestamp(
            st.st_mtime, datetime.timezone.utc).isoformat(timespec="seconds")
        digest = hashlib.sha256()
        with open(args.femrad, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
        info["binary_sha256"] = digest.hexdigest()
    except OSError:
        pass
    try:
        out = subprocess.run(femrad_command(args.femrad) + ["--version"],
                             capture_output=True, text=True, timeout=10,
                             stdin=subprocess.DEVNULL)
        if out.returncode == 0 and out.stdout.strip():
            info["version"] = out.stdout.strip().splitlines()[0]
    except (OSError, subprocess.TimeoutExpired):
        pass
    try:
        out = subprocess.run(["git", "-C", REPO, "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10)
        if out.returncode == 0:
            info["git_commit"] = out.stdout.strip()
            st = subprocess.run(["git", "-C", REPO, "status", "--porcelain",
                                 "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10)
            if st.returncode == 0:
                info["git_dirty"] = bool(st.stdout.strip())
    except (OSError, subprocess.TimeoutExpired):
        pass
    try:
        with open(os.path.join(REPO, "CMakeLists.txt")) as f:
            m = re.search(r"project\(\s*femrad\s+VERSION\s+([0-9.]+)", f.read())
            if m:
                info["project_version"] = m.group(1)
    except OSError:
        pass
    return info


def describe_config(p):
    prec = f"/{p['precision']}" if p["method"] == "galerkin" else ""
    return (f"{p['scene']} {p['mesh_type']} h={p['max_edge']:g} p{p['degree']} "
            f"{p['method']}{prec} N={p['hemicube_n']}")


def progress_line(i, n, rec, eta):
    head = f"[{i:>{len(str(n))}}/{n}] {describe_config(rec)}"
    if rec["status"] in ("ok", "not converged"):
        nodes = rec.get("nodes")
        t = rec.get("total_s")
        wall = rec.get("wall_s")
        e = rec.get("log10_rel_lum")
        r = rec.get("residual_log10_rel_lum")
        tail_ = (f": {nodes} nodes, {fmt_s(t)} (wall {fmt_s(wall)}), "
                 f"log10 rel err {fmt_log(e)}")
        if rec.get("rms_rel_lum_mc") is not None:
            tail_ += f" (Monte Carlo {fmt_mc(rec)})"
        tail_ += f", residual {fmt_log(r)}"
        if rec["status"] != "ok":
            tail_ += " [not converged]"
    else:
        tail_ = f": {rec['status'].upper()}: {rec.get('message', '')}"
    if eta is not None:
        tail_ += f"  (eta {eta / 60:.1f} min)"
    return head + tail_


def warm_reference(scene, plan, args, workdir):
    """Compute (or load) the scene's reference, and its Monte Carlo estimates, once,
    before the points are timed."""
    cands = [p for p in plan if p["scene"] == scene]
    first = min(cands, key=lambda p: (p["mesh_type"] != "uniform", p["hemicube_n"],
                                      p["degree"] != 1, p["method"] != "collocation",
                                      -p["max_edge"]))
    p = dict(first)
    p["index"] = 9000 + SCENES.index(scene) if scene in SCENES else 9999
    p["mesh_type"] = "uniform"
    log(f"reference for {scene}"
        + (" and Monte Carlo " + json.dumps(args.monte_carlo, sort_keys=True)
           if args.monte_carlo else "")
        + f": {describe_config(p)} with --reference-cache {args.reference_cache} ...")
    rec, result = run_point(p, args, workdir)
    info = reference_info(rec, result, scene)
    if rec["status"] in ("ok", "not converged"):
        log(f"reference for {scene}: {info['cache']}, {info['nodes']} nodes, "
            f"{info['solves']} solves, {fmt_s(info['seconds'])}; run wall "
            f"{fmt_s(rec.get('wall_s'))}, peak RSS {rec.get('peak_rss_kib', 0) / 1024:.0f} "
            f"MiB; uncertainty log10 {fmt_log(info['log10_rel_luminance'])}")
        mc = info.get("monte_carlo")
        if mc:
            log(f"Monte Carlo for {scene}: {mc['mc_cache']}, {mc['mc_points']} points, "
                f"{mc['mc_paths']} paths, {fmt_s(mc['mc_seconds'])}; noise (relative) "
                f"log10 {fmt_log(log10_or_none(mc['noise_rel_lum_mc']))}")
    else:
        log(f"reference for {scene}: {rec['status'].upper()}: {rec['message']}")
    return info, rec


def run_sweep(args):
    t_start = time.perf_counter()
    started = datetime.datetime.now(datetime.timezone.utc)
    plan = make_plan(args)
    counts = MeshCounts(args.femrad)
    predicted = {}
    for p in plan:
        predicted[p["index"]] = predict(p, counts)
    est_total = (sum(s for _, s in predicted.values())
                 if all(s is not None for _, s in predicted.values()) else None)
    est_uniform = sum(predicted[p["index"]][1] or 0.0 for p in plan
                      if p["mesh_type"] == "uniform")
    log(f"sweep: {len(plan)} points ({', '.join(args.scenes)}; mesh types "
        f"{', '.join(args.mesh_types)}; degrees {', '.join(map(str, args.degrees))}; "
        f"N {', '.join(map(str, args.resolutions))}), --jobs {args.jobs}"
        + (f"; estimated {est_uniform / 60:.1f} min for the uniform meshes"
           + (f", {(est_total - est_uniform) / 60:.1f} min for the others (at the "
              "uniform mesh's cost)" if est_total > est_uniform else "")
           + ", without the references" if est_total is not None else ""))
    if args.dry_run:
        print_plan(plan, predicted, counts)
        return 0

    os.makedirs(args.out, exist_ok=True)
    os.makedirs(args.reference_cache, exist_ok=True)
    scratch = tempfile.mkdtemp(prefix="femrad-sweep-")
    if args.keep_results:
        workdir = os.path.join(args.out, "results")
        os.makedirs(workdir, exist_ok=True)
    else:
        workdir = scratch
    try:
        return sweep_in(args, plan, predicted, est_total, scratch, workdir, t_start,
                        started)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def sweep_in(args, plan, predicted, est_total, scratch, workdir, t_start, started):
    fem = femrad_info(args)
    # Run a private copy, so that a rebuild of the program during the sweep can neither
    # break points nor mix two builds in one sweep.
    if not args.femrad.endswith(".py"):
        copy = os.path.join(scratch, "femrad")
        shutil.copy2(args.femrad, copy)
        args.femrad = copy

    meta = {
        "command": shlex.join([sys.executable] + sys.argv),
        "cwd": os.getcwd(),
        "date": started.isoformat(timespec="seconds"),
        "machine": machine_info(args),
        "femrad": fem,
        "options": {
            "scenes": args.scenes, "mesh_types": args.mesh_types, "degrees": args.degrees,
            "hemicube_resolutions": args.resolutions, "quick": args.quick,
            "jobs": args.jobs, "threads": args.threads, "timeout_s": args.timeout,
            "seed": args.seed, "reference_cache": os.path.abspath(args.reference_cache),
            "residual_points": args.residual_points,
            "residual_resolution": args.residual_resolution,
            "monte_carlo": args.monte_carlo,
        },
        "configurations": {
            "densities": {s: {str(d): (QUICK_DENSITIES if args.quick else DENSITIES)[s]
                              .get(d) for d in args.degrees} for s in args.scenes},
            "galerkin_precision_default": PRECISION_DEFAULT,
            "galerkin_precision_other": PRECISION_OTHER,
            "sample_spacing": {s: SAMPLE_SPACING[s] for s in args.scenes},
            "sampling": "centred",
            "reference": args.reference,
            "monte_carlo": args.monte_carlo,
            "disagree_log10": DISAGREE_LOG10,
        },
        "planned_points": len(plan),
        "estimated_seconds": est_total,
    }
    references = {}
    records = []
    status = 0
    interrupted = False
    try:
        for scene in args.scenes:
            info, rec = warm_reference(scene, plan, args, workdir)
            references[scene] = info
            if rec["status"] == "failed" and rec["exit_code"] == 2:
                # The simplest job of the scene is bad input: so is every other one.
                why = ("does not support the job's error block"
                       if is_error_block_refusal(rec["message"]) else "refuses the job")
                log(f"sweep: {fem['path']} {why}: {rec['message']}")
                return 2
        records = run_points(plan, args, workdir, predicted)
    except KeyboardInterrupt:
        interrupted = True
        stop_running()
        log("sweep: interrupted; writing what has been measured")
        records = sorted(PARTIAL, key=lambda r: r["index"])
        status = 130
    wall = time.perf_counter() - t_start
    meta["sweep_wall_s"] = wall
    meta["interrupted"] = interrupted
    meta["finished"] = datetime.datetime.now(datetime.timezone.utc).isoformat(
        timespec="seconds")
    meta["machine"]["load_average_at_end"] = list(os.getloadavg())
    write_outputs(args.out, meta, references, records)
    n_bad = sum(r["status"] in ("failed", "timeout") for r in records)
    log(f"sweep: {len(records)} points in {wall / 60:.1f} min, {n_bad} failed; "
        f"outputs in {args.out}")
    return status


PARTIAL = []  # records so far, for an interrupted sweep


def run_points(plan, args, workdir, predicted):
    n = len(plan)
    lock = threading.Lock()
    refused_mesh_types = set()
    done = {"i": 0, "actual": 0.0, "pred": 0.0}
    PARTIAL.clear()
    have_pred = all(s is not None for _, s in predicted.values())
    # Predicted seconds still to run, per (scene, mesh type): a group femrad refuses
    # drops out of the estimate at once.
    left = {}
    for p in plan:
        g = (p["scene"], p["mesh_type"])
        left[g] = left.get(g, 0.0) + (predicted[p["index"]][1] or 0.0)

    def one(p):
        with lock:
            refused = (p["scene"], p["mesh_type"]) in refused_mesh_types
        if refused:
            rec = dict(p)
            rec.update({"status": "skipped", "exit_code": 2,
                        "message": f"mesh type {p['mesh_type']!r} refused by this "
                                   f"femrad for {p['scene']}"})
            result = None
        else:
            rec, result = run_point(p, args, workdir)
        if result is not None and not args.keep_results:
            shutil.rmtree(os.path.join(workdir, f"{p['index']:04d}"), ignore_errors=True)
        if adaptive_start(p["mesh_type"]) and result is not None:
            rounds = adaptive_rounds(rec, result)
            with lock:
                done["i"] += 1
                PARTIAL.extend(rounds)
                log(progress_line(done["i"], n, rounds[-1], None))
            return rounds
        surfaces = dig(result, "metrics", "surfaces")
        if isinstance(surfaces, list):
            rec["surfaces"] = surfaces
        pos = dig(result, "metrics", "max_abs", "position")
        if pos is not None:
            rec["max_abs_position"] = pos
        with lock:
            g = (p["scene"], p["mesh_type"])
            done["i"] += 1
            eta = None
            _, s = predicted[p["index"]]
            if g not in refused_mesh_types:
                left[g] -= s or 0.0
            if rec["status"] == "skipped":
                refused_mesh_types.add(g)
                left[g] = 0.0
            elif s is not None:
                done["pred"] += s
                done["actual"] += rec.get("wall_s") or 0.0
            if have_pred:
                ratio = done["actual"] / done["pred"] if done["pred"] > 0 else 1.0
                eta = max(sum(left.values()), 0.0) * ratio / args.jobs
            PARTIAL.append(rec)
            log(progress_line(done["i"], n, rec, eta))
        return rec

    if args.jobs <= 1:
        records = [one(p) for p in plan]
    else:
        with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
            records = list(pool.map(one, plan))
    # An adaptive job is a list of its rounds.
    flat = []
    for r in records:
        flat.extend(r if isinstance(r, list) else [r])
    return sorted(flat, key=lambda r: (r["index"], r.get("round") or 0))


def adaptive_rounds(rec, result):
    """The records of an adaptive job's rounds: the job's record (its last round's
    metrics) for the last, and for every round its mesh's counts, the time up to and
    including it (the rounds' solve_s and indicator_s, and the job's mesh_s, which is
    mostly its start mesh's, in the first) and its errors against both references."""
    rounds = dig(result, "adaptive", "rounds") or []
    out = []
    elapsed = num(dig(result, "timings", "mesh_s")) or 0.0
    for k, a in enumerate(rounds):
        elapsed += (num(a.get("solve_s")) or 0.0) + (num(a.get("indicator_s")) or 0.0)
        last = k == len(rounds) - 1
        r = dict(rec) if last else {key: rec.get(key) for key in (
            "index", "scene", "mesh_type", "max_edge", "degree", "method", "precision",
            "variant", "hemicube_n", "seed", "threads", "status", "exit_code", "message",
            "load_1m", "ref_cache", "ref_key", "ref_unc_rms_rel_lum",
            "ref_unc_log10_rel_lum", "mc_points", "mc_cache")}
        r["round"] = k
        r["rounds"] = len(rounds)
        r["adaptive_stop"] = dig(result, "adaptive", "stop")
        for key in ("elements", "nodes", "hemicubes"):
            r[key] = a.get(key)
        r["replayed"] = a.get("replayed")
        r["indicator_rel"] = num(a.get("indicator_rel"))
        r["total_s"] = elapsed
        e = num(a.get("error_rel_luminance"))
        r["rms_rel_lum"] = e
        r["log10_rel_lum"] = log10_or_none(e)
        m, u = num(a.get("monte_carlo_rel_luminance")), num(
            a.get("monte_carlo_uncertainty_rel_luminance"))
        r["rms_rel_lum_mc"] = m
        r["uncertainty_rel_lum_mc"] = u
        r["log10_rel_lum_mc"] = log10_or_none(m) if m is not None and m > 0 else None
        out.append(r)
    return out or [rec]


def print_plan(plan, predicted, counts):
    by = {}
    for p in plan:
        key = (p["scene"], p["degree"], p["variant"], p["hemicube_n"])
        h, s = predicted[p["index"]]
        e = by.setdefault(key, [0, 0, 0.0, []])
        e[0] += 1
        e[1] += h or 0
        e[2] += s or 0.0
        e[3].append(p["max_edge"])
    log(f"{'scene':8} {'p':>2} {'variant':15} {'N':>4} {'points':>6} {'hemicubes':>10} "
        f"{'est.':>8}  max_edge")
    for (scene, d, v, n), (k, h, s, hs) in by.items():
        log(f"{scene:8} {d:>2} {v:15} {n:>4} {k:>6} {h:>10} {fmt_s(s):>8}  "
            + " ".join(f"{x:g}" for x in hs))
    if not counts.available:
        log("(no estimate: `femrad mesh --json` is not available)")


# --------------------------------------------------------------------------------------
# Outputs


def write_outputs(out, meta, references, records):
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "sweep.csv"), "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in records:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in CSV_COLUMNS})
    doc = {"metadata": meta, "references": references, "points": records}
    with open(os.path.join(out, "sweep.json"), "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=1, allow_nan=False, default=str)
        f.write("\n")
    plots = make_plots(out, references, records)
    with open(os.path.join(out, "summary.md"), "w", encoding="utf-8") as f:
        f.write(summary_markdown(meta, references, records, plots))


def good(records):
    return [r for r in records if r["status"] in ("ok", "not converged")
            and r.get("log10_rel_lum") is not None and r.get("total_s") is not None]


def config_key(r):
    return (r["degree"], r["variant"], r["mesh_type"], r["hemicube_n"])


def group_configs(records):
    groups = {}
    for r in records:
        groups.setdefault(config_key(r), []).append(r)
    for g in groups.values():
        g.sort(key=lambda r: -r["max_edge"])  # coarse to fine
    return dict(sorted(groups.items(), key=lambda kv: (
        VARIANTS.index(kv[0][1]), kv[0][0], kv[0][2], -kv[0][3])))


DEGREE_COLOURS = {0: "#7f7f7f", 1: "#1f77b4", 2: "#d62728", 3: "#2ca02c"}
MESH_STYLES = {"uniform": "-", "discontinuity": "--", "adaptive-uniform": ":",
               "adaptive-discontinuity": "-."}


def mc_plot_point(r):
    """(y, lower bar, upper bar, resolved) of a point's Monte Carlo error in log10, or
    None. An error not told from zero is drawn at the top of its interval, unresolved."""
    e, u = r.get("rms_rel_lum_mc"), r.get("uncertainty_rel_lum_mc") or 0.0
    if e is None:
        return None
    if e <= u:
        top = log10_or_none(e + u)
        return (top, None, 0.0, False) if top is not None else None
    y = math.log10(e)
    lo = log10_or_none(e - u)
    return y, (y - lo if lo is not None else None), math.log10(e + u) - y, True


def make_plots(out, references, records):
    """Write the plots; return the file stems written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    written = []
    pts = good(records)
    for scene in dict.fromkeys(r["scene"] for r in records):
        sp = [r for r in pts if r["scene"] == scene]
        if not sp:
            continue
        unc = (references.get(scene) or {}).get("log10_rel_luminance")
        if unc is None:
            vals = [r["ref_unc_log10_rel_lum"] for r in sp
                    if r.get("ref_unc_log10_rel_lum") is not None]
            unc = vals[0] if vals else None
        have_mc = any(mc_plot_point(r) for r in sp)
        refs = ("fe", "mc") if have_mc else ("fe",)
        for xkey, xlabel, stem in (
                ("total_s", "solve time timings.total_s [s] (excludes references and "
                 "metrics)", f"error_vs_time_{scene}"),
                ("nodes", "nodes", f"error_vs_nodes_{scene}")):
            ns = sorted({r["hemicube_n"] for r in sp}, reverse=True)
            vs = [v for v in VARIANTS if any(r["variant"] == v for r in sp)]
            rows = [(n, ref) for n in ns for ref in refs]
            height = 3.4 * len(rows) + 1.3
            fig, axes = plt.subplots(len(rows), len(vs), sharex=True, sharey=True,
                                     figsize=(4.6 * len(vs) + 0.4, height),
                                     squeeze=False)
            ys = [r["log10_rel_lum"] for r in sp]
            for r in sp:
                m = mc_plot_point(r)
                if m:
                    ys.append(m[0])
            xs = [r[xkey] for r in sp if r.get(xkey)]
            ylo, yhi = min(ys + list(LEVELS)) - 0.15, max(ys + list(LEVELS)) + 0.15
            # The band shows where the reference cannot resolve the error; far below
            # every point it would only squash the plot, and the legend says where it is.
            band = unc is not None and unc > ylo - 0.5
            if band:
                ylo = min(ylo, unc - 0.1)
            for i, (n, ref) in enumerate(rows):
                for j, v in enumerate(vs):
                    ax = axes[i][j]
                    ax.set_xscale("log")
                    if band and ref == "fe":
                        ax.axhspan(ylo, unc, color="0.85", zorder=0)
                        ax.axhline(unc, color="0.55", lw=0.8, zorder=1)
                    for lv in LEVELS:
                        ax.axhline(lv, color="0.4", lw=0.6, ls=":", zorder=1)
                        ax.annotate(f"{lv:g}", xy=(1.0, lv), xycoords=("axes fraction",
                                                                       "data"),
                                    xytext=(2, 0), textcoords="offset points",
                                    fontsize=7, color="0.4", va="center")
                    for (d, var, mt, nn), g in group_configs(sp).items():
                        if var != v or nn != n:
                            continue
                        g = [r for r in g if r.get(xkey)]
                        if not g:
                            continue
                        col = DEGREE_COLOURS.get(d, "k")
                        ls = MESH_STYLES.get(mt, "-.")
                        x = [r[xkey] for r in g]
                        y = [r["log10_rel_lum"] for r in g]
                        if ref == "fe":
                            ax.plot(x, y, ls, marker="o", ms=3, lw=1.4, color=col,
                                    zorder=3)
                            ax.annotate(str(d), xy=(x[-1], y[-1]), xytext=(4, -2),
                                        textcoords="offset points", fontsize=9,
                                        fontweight="bold", color=col)
                            continue
                        # Against Monte Carlo: the FE reference's curve faintly beneath
                        ax.plot(x, y, ls, lw=1.0, color=col, alpha=0.25, zorder=2)
                        mp = [(r[xkey], mc_plot_point(r)) for r in g]
                        mp = [(xx, m) for xx, m in mp if m]
                        if not mp:
                            continue
                        # the line through the resolved points only: an upper bound
                        # is no value to draw a curve through
                        res = [(xx, m) for xx, m in mp if m[3]]
                        if res:
                            ax.plot([xx for xx, _ in res], [m[0] for _, m in res], ls,
                                    lw=1.2, color=col, zorder=3)
                            lo = [m[1] if m[1] is not None else m[0] - ylo + 1.0
                                  for _, m in res]
                            ax.errorbar([xx for xx, _ in res], [m[0] for _, m in res],
                                        yerr=[lo, [m[2] for _, m in res]], ls="none",
                                        marker="o", ms=3.6, mfc="white", mec=col,
                                        mew=1.1, ecolor=col, elinewidth=0.8, capsize=1.5,
                                        zorder=4)
                        unres = [(xx, m) for xx, m in mp if not m[3]]
                        if unres:
                            ax.plot([xx for xx, _ in unres], [m[0] for _, m in unres],
                                    ls="none", marker="v", ms=4.5, mfc="white", mec=col,
                                    mew=1.1, zorder=4)
                        xe, ye = mp[-1][0], mp[-1][1][0]
                        ax.annotate(str(d), xy=(xe, ye), xytext=(4, -2),
                                    textcoords="offset points", fontsize=9,
                                    fontweight="bold", color=col)
                    ax.set_ylim(ylo, yhi)
                    if xs:
                        ax.set_xlim(min(xs) / 1.5, max(xs) * 1.8)
                    ax.grid(True, which="major", color="0.92", lw=0.6)
                    ax.set_title(f"{VARIANT_TITLES[v]}, N = {n}", fontsize=9)
                    if j == 0:
                        ax.set_ylabel("log10 relative RMS error (EQ 10, luminance)\n"
                                      + ("against the FE reference" if ref == "fe" else
                                         "against Monte Carlo"), fontsize=8)
                    if i == len(rows) - 1:
                        ax.set_xlabel(xlabel, fontsize=8)
            handles = [Line2D([], [], color=DEGREE_COLOURS[d], marker="o", ms=3,
                              label=f"degree {d}") for d in sorted(
                {r["degree"] for r in sp})]
            handles += [Line2D([], [], color="k", ls=MESH_STYLES.get(mt, "-."),
                               label=f"{mt} mesh") for mt in dict.fromkeys(
                r["mesh_type"] for r in sp)]
            if band:
                handles.append(Patch(color="0.85", label=f"below the FE reference's own "
                                     f"uncertainty (log10 {unc:+.2f})"))
            elif unc is not None:
                handles.append(Patch(color="none", label=f"FE reference uncertainty "
                                     f"log10 {unc:+.2f}: below this plot"))
            handles.append(Line2D([], [], color="0.4", ls=":", lw=0.6,
                                  label="levels -1.3, -1.6, -2.0 [TM93 §5.2]"))
            if have_mc:
                handles.append(Line2D([], [], color="k", marker="o", ms=3.6,
                                      mfc="white", ls="none",
                                      label="against Monte Carlo, 95 % interval"))
                if any(m and not m[3] for m in map(mc_plot_point, sp)):
                    handles.append(Line2D([], [], color="k", marker="v", ms=4.5,
                                          mfc="white", ls="none",
                                          label="Monte Carlo: not told from 0 (upper "
                                                "end of its interval)"))
                handles.append(Line2D([], [], color="k", alpha=0.25, lw=1.0,
                                      label="the FE reference's curve, for comparison"))
            ncol = min(len(handles), 4)
            fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=8,
                       frameon=False)
            what = "time" if xkey == "total_s" else "nodes"
            fig.suptitle(f"{scene}: error against {what} (relative to the RMS of the "
                         "reference radiosity)"
                         + ("; for each N, against the finite-element reference, then "
                            "against the Monte Carlo ground truth" if have_mc else ""),
                         fontsize=10)
            legend_rows = -(-len(handles) // ncol)
            bottom = min(0.25, (0.2 * legend_rows + 0.35) / height)
            fig.tight_layout(rect=(0, bottom, 1, 1.0 - 0.45 / height))
            for ext in ("png", "svg"):
                fig.savefig(os.path.join(out, f"{stem}.{ext}"), dpi=130)
            plt.close(fig)
            written.append(stem)
    return written


# --------------------------------------------------------------------------------------
# Analysis


def envelope(points, err=fe_error):
    """The lower envelope in time: points faster than, and better than, all before."""
    env = []
    for r in sorted((r for r in points if err(r) is not None),
                    key=lambda r: (r["total_s"], err(r))):
        if not env or err(r) < err(env[-1]):
            env.append(r)
    return env


def time_to_level(points, level, err=fe_error):
    """(seconds, reached-on-the-coarsest) to reach log10 error `level`, or None."""
    env = envelope([r for r in points if r["total_s"] > 0], err)
    for k, r in enumerate(env):
        if err(r) <= level:
            if k == 0:
                return r["total_s"], True
            a = env[k - 1]
            e0, e1 = err(a), err(r)
            l0, l1 = math.log(a["total_s"]), math.log(r["total_s"])
            f = (level - e0) / (e1 - e0)
            return math.exp(l0 + f * (l1 - l0)), False
    return None


def ranks(values):
    """Ranks 1..n, ties given their average rank."""
    order = sorted(range(len(values)), key=lambda i: values[i])
    r = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        avg = (i + j) / 2.0 + 1.0
        for k in range(i, j + 1):
            r[order[k]] = avg
        i = j + 1
    return r


def spearman(x, y):
    """Spearman's rank correlation: Pearson's correlation of the (tie-averaged) ranks."""
    import numpy as np
    if len(x) != len(y) or len(x) < 3:
        return None
    rx, ry = np.array(ranks(list(x))), np.array(ranks(list(y)))
    rx -= rx.mean()
    ry -= ry.mean()
    den = math.sqrt(float((rx * rx).sum()) * float((ry * ry).sum()))
    return float((rx * ry).sum()) / den if den > 0 else None


def config_name(key):
    d, v, mt, n = key
    if v == "collocation":
        m = "collocation"
    else:
        table = PRECISION_DEFAULT if v == "galerkin" else PRECISION_OTHER
        m = f"Galerkin, precision {table[d]}"
    return d, m, mt, n


def equal_node_gains(uniform, disc, err=fe_error):
    """log10 error of the uniform points minus that of the discontinuity mesh at the same
    node count, interpolated in (log nodes, log error) along the discontinuity points;
    only at uniform node counts inside the discontinuity points' range."""
    dp = sorted((r["nodes"], err(r)) for r in disc
                if r.get("nodes") and err(r) is not None)
    out = []
    for r in uniform:
        n = r.get("nodes")
        if not n or not dp or n < dp[0][0] or n > dp[-1][0] or err(r) is None:
            continue
        for (n0, e0), (n1, e1) in zip(dp, dp[1:]):
            if n0 <= n <= n1:
                f = 0.0 if n1 == n0 else (math.log(n) - math.log(n0)) / (
                    math.log(n1) - math.log(n0))
                out.append((n, err(r) - (e0 + f * (e1 - e0))))
                break
    return out


def median(vals):
    vals = sorted(vals)
    if not vals:
        return None
    k = len(vals) // 2
    return vals[k] if len(vals) % 2 else 0.5 * (vals[k - 1] + vals[k])


REF_NAMES = {"fe": "the finite-element reference", "mc": "the Monte Carlo reference"}


def fmt_err(r, err):
    """A point's error for a table: log10, "<" before an upper bound."""
    v = err(r)
    if err is mc_error and r.get("rms_rel_lum_mc") is not None and (
            r.get("rms_rel_lum_mc") <= (r.get("uncertainty_rel_lum_mc") or 0.0)):
        return f"< {fmt_log(v)}"
    return fmt_log(v)


def time_tables(L, sp, err, which, unc):
    """The scene's "time to reach an error level" and "fastest" tables, against the
    reference `which` ("fe" or "mc"), whose errors err(r) gives."""
    name = REF_NAMES[which]
    L.append(f"### Time to reach an error level: against {name}\n")
    if which == "fe":
        L.append("Time (`timings.total_s`) at which each configuration reaches log10 "
                 "relative error (`log10_rel_lum`, against the finite-element reference) "
                 "−1.3 (very hard to tell from the reference), −1.6 "
                 "(indistinguishable) and −2.0 (about the hemicube's aliasing) [TM93, "
                 "§5.2]: interpolated linearly in log time between the two mesh densities "
                 "that bracket the level on the configuration's lower envelope (the best "
                 "error reached so far against time). ≤ means the coarsest mesh already "
                 "reached it. The columns "
                 + ", ".join(f"{lvl(lv)}*" for lv in EXTRA_LEVELS)
                 + " are not among the paper's levels; they are there because femrad's "
                 "errors go below them.")
        if unc is not None:
            below = [lv for lv in TABLE_LEVELS if lv < unc]
            L.append(f"The reference's own uncertainty is log10 {unc:+.2f}"
                     + (f": levels {', '.join(lvl(lv) for lv in below)} lie below it and "
                        "are not resolved by this reference." if below else "."))
    else:
        widths = [math.log10((r["rms_rel_lum_mc"] + r["uncertainty_rel_lum_mc"])
                             / r["rms_rel_lum_mc"]) for r in sp
                  if r.get("rms_rel_lum_mc") and r.get("uncertainty_rel_lum_mc")
                  is not None and r["rms_rel_lum_mc"] > r["uncertainty_rel_lum_mc"]]
        unres = [r for r in sp if r.get("rms_rel_lum_mc") is not None
                 and r["rms_rel_lum_mc"] <= (r.get("uncertainty_rel_lum_mc") or 0.0)]
        L.append("The same, with the error against the Monte Carlo ground truth "
                 "(`log10_rel_lum_mc`): the path tracer's estimates at random points, "
                 "independent of every finite-element approximation, the estimator's "
                 "variance taken out of the squared error.")
        if widths:
            L.append(f"Its 95 % interval is ±{median(widths):.2f} in log10 at the median "
                     f"point (at most ±{max(widths):.2f})"
                     + (f"; {len(unres)} points' errors cannot be told from 0 and count "
                        "at the top of their interval (an upper bound)." if unres else
                        "; every point's error is resolved."))
    L.append("")
    L.append("| p | method | mesh | N | t(−1.3) | t(−1.6) | t(−2.0) | "
             + " | ".join(f"t({lvl(lv)})*" for lv in EXTRA_LEVELS)
             + " | best log10 err | at | nodes |")
    L.append("|---:|---|---|---:|" + "---:|" * len(TABLE_LEVELS) + "---:|---:|---:|")
    best = {lv: [] for lv in TABLE_LEVELS}
    for key, g in group_configs(sp).items():
        d, m, mt, n = config_name(key)
        cells = []
        for lv in TABLE_LEVELS:
            t = time_to_level(g, lv, err)
            if t is None:
                cells.append("not reached")
            else:
                cells.append(("≤ " if t[1] else "") + fmt_s(t[0]))
                best[lv].append((t[0], key))
        b = min(g, key=err)
        L.append(f"| {d} | {m} | {mt} | {n} | " + " | ".join(cells)
                 + f" | {fmt_err(b, err)} | {fmt_s(b['total_s'])} | {b.get('nodes')} |")
    L.append("")
    L.append(f"### Fastest to each level: against {name}\n")
    ns = sorted({r["hemicube_n"] for r in sp}, reverse=True)
    L.append("| level | fastest configuration | time | "
             + " | ".join(f"fastest at N = {n}" for n in ns) + " |")
    L.append("|---:|---|---:|" + "---|" * len(ns))
    for lv in TABLE_LEVELS:
        star = "*" if lv not in LEVELS else ""
        if not best[lv]:
            L.append(f"| {lvl(lv)}{star} | not reached | — |" + " — |" * len(ns))
            continue
        t, key = min(best[lv])
        per_n = []
        for n in ns:
            cand = [(tt, k) for tt, k in best[lv] if k[3] == n]
            if cand:
                tt, k = min(cand)
                per_n.append(f"{short_config(k)}, {fmt_s(tt)}")
            else:
                per_n.append("not reached")
        L.append(f"| {lvl(lv)}{star} | {short_config(key)} | {fmt_s(t)} | "
                 + " | ".join(per_n) + " |")
    L.append("")


def surface_differences(r):
    """Per surface of a point: (name, area share, FE rel, MC rel, MC unc, share of the
    difference of the squared errors), largest share first; [] without both tables.

    A surface's part of the squared error is its share of the samples (FE: the grid's,
    MC: the random points') times its mean squared error; the difference of the two
    parts, over the sum of the differences, says which surfaces carry the difference
    of the two errors."""
    fe = [x for x in (r.get("surfaces") or []) if isinstance(x, dict)]
    mc = [x for x in (r.get("mc_surfaces") or []) if isinstance(x, dict)]
    if not fe or not mc:
        return []
    n_fe = sum(x.get("samples") or 0 for x in fe)
    n_mc = sum(x.get("points") or 0 for x in mc)
    if n_fe <= 0 or n_mc <= 0:
        return []
    by_fe = {x.get("surface"): x for x in fe}
    rows = []
    for x in mc:
        f = by_fe.get(x.get("surface")) or {}
        a_mc = x.get("rms_abs_lum")
        a_fe = num(f.get("rms_abs_luminance"))
        if a_mc is None or a_fe is None:
            continue
        w_mc = (x.get("points") or 0) / n_mc
        w_fe = (f.get("samples") or 0) / n_fe
        rows.append([x.get("name") or f.get("name") or x.get("surface"), w_mc,
                     num(f.get("rms_rel_luminance")), x.get("rms_rel_lum"),
                     x.get("unc_rel_lum"), w_mc * a_mc * a_mc - w_fe * a_fe * a_fe])
    total = sum(row[5] for row in rows)
    for row in rows:
        row[5] = row[5] / total if total else None
    rows.sort(key=lambda row: -abs(row[5] or 0.0))
    return rows


def disagreement_section(L, sp, ref):
    """Where the errors against the two references disagree, as findings."""
    L.append("### Where the references disagree\n")
    cmp = [(r, compare_references(r)) for r in sp]
    cmp = [(r, c) for r, c in cmp if c]
    if not cmp:
        L.append("No point has both errors.\n")
        return
    L.append("Each point's error against the finite-element reference (FE) and against "
             "the Monte Carlo ground truth (MC). They *differ* when |e_MC − e_FE| "
             "(relative errors) exceeds their combined uncertainty: the MC error's 95 % "
             "half-width plus the FE reference's own uncertainty; they *disagree* when "
             f"they differ and also by more than {DISAGREE_LOG10:g} in log10 "
             "(Δ = log10 e_MC − log10 e_FE; positive: the FE reference makes the point "
             "look better than it is). The Monte Carlo estimates share no code with the "
             "finite-element solution (mesh, form factors, solver), so a disagreement is "
             "a finding about the engine, the mesher or the FE reference, not noise.\n")
    by = {"agree": [], "differ": [], "disagree": []}
    for r, c in cmp:
        by[c["verdict"]].append((r, c))
    dl = [c["dlog"] for _, c in cmp]
    L.append(f"- **{len(cmp)} points:** {len(by['agree'])} agree within the uncertainty, "
             f"{len(by['differ'])} differ by at most {DISAGREE_LOG10:g} in log10, "
             f"**{len(by['disagree'])} disagree**. Δ over all points: median "
             f"{median(dl):+.2f}, range {min(dl):+.2f} … {max(dl):+.2f}; the MC error is "
             f"the larger at {sum(x > 0 for x in dl)} of {len(dl)} points.")
    # Δ against the FE error: a growing Δ as the FE error falls is the FE reference's
    # own error showing through.
    for label, lo, hi in (("FE error above −2", -2.0, 99.0),
                          ("FE error −2 … −2.5", -2.5, -2.0),
                          ("FE error below −2.5", -99.0, -2.5)):
        sub = [c["dlog"] for r, c in cmp if lo <= r["log10_rel_lum"] < hi]
        if sub:
            L.append(f"- {label}: {len(sub)} points, median Δ {median(sub):+.2f}, "
                     f"{sum(abs(x) > DISAGREE_LOG10 for x in sub)} with |Δ| > "
                     f"{DISAGREE_LOG10:g}.")
    # |‖t − r‖ − ‖t − T‖| ≤ ‖r − T‖: each point bounds the FE reference's own error.
    bounds = []
    for r, c in cmp:
        a_fe, a_mc = r.get("rms_abs_lum"), r.get("rms_abs_lum_mc")
        ref_mc = r.get("rms_ref_lum_mc")
        if a_fe is None or a_mc is None or not ref_mc:
            continue
        u = (r.get("uncertainty_rel_lum_mc") or 0.0) * ref_mc + (
            r.get("ref_unc_rms_abs_lum") or 0.0)
        bounds.append(((abs(a_fe - a_mc) - u) / ref_mc, r))
    if bounds:
        lb, r = max(bounds, key=lambda x: x[0])
        unc = ref.get("log10_rel_luminance")
        if lb > 0:
            L.append(f"- **The FE reference itself is off the Monte Carlo truth by at "
                     f"least log10 {math.log10(lb):+.2f}** of the RMS radiosity (the "
                     "triangle inequality, |e(t, ref) − e(t, truth)| ≤ e(ref, truth), at "
                     f"{describe_config(r)}, less the uncertainties; up to the two "
                     "errors' sampling, a grid and random points)"
                     + (f", against its own stated uncertainty of log10 {unc:+.2f}: that "
                        "uncertainty covers the hemicube noise of its solves, not its "
                        "discretisation." if unc is not None else "."))
        else:
            L.append("- No point bounds the FE reference's own error away from zero: "
                     "the two errors agree to within their uncertainties everywhere.")
    L.append("")
    # The finest point of every configuration that does not agree.
    rows = []
    for key, g in group_configs([r for r, _ in cmp]).items():
        fin = g[-1]
        c = compare_references(fin)
        nd = sum(compare_references(r)["verdict"] == "disagree" for r in g)
        if c["verdict"] == "agree" and nd == 0:
            continue
        rows.append((key, fin, c, nd, len(g)))
    if rows:
        L.append("The finest point of each configuration whose errors differ (or with any "
                 "point that disagrees):\n")
        L.append("| p | method | mesh | N | nodes | log10 e_FE | log10 e_MC [95 %] | Δ | "
                 "finest point | points disagreeing |")
        L.append("|---:|---|---|---:|---:|---:|---:|---:|---|---:|")
        for key, fin, c, nd, ng in rows:
            d, m, mt, n = config_name(key)
            L.append(f"| {d} | {m} | {mt} | {n} | {fin.get('nodes')} | "
                     f"{fmt_log(fin['log10_rel_lum'])} | {fmt_mc(fin)} | "
                     f"{c['dlog']:+.2f} | "
                     + (f"**{c['verdict']}**" if c["verdict"] == "disagree"
                        else c["verdict"]) + f" | {nd} of {ng} |")
        L.append("")
    else:
        L.append("The finest point of every configuration agrees within the "
                 "uncertainties.\n")
    worst = sorted((x for x in cmp if x[1]["verdict"] != "agree"),
                   key=lambda x: (x[1]["verdict"] != "disagree", -abs(x[1]["dlog"])))
    shown = 0
    for r, c in worst:
        rows = surface_differences(r)
        if not rows:
            continue
        if shown == 0:
            L.append("Which surfaces carry the difference, at the points that differ "
                     "most: each surface's share of the points (its area), its error "
                     "relative to its own RMS radiosity against each reference, and its "
                     "share of e_MC² − e_FE² (the surfaces' parts of the squared errors; "
                     "negative: the FE error is the larger there).\n")
        shown += 1
        L.append(f"**{describe_config(r)}** ({r.get('nodes')} nodes): log10 e_FE "
                 f"{fmt_log(r['log10_rel_lum'])}, e_MC {fmt_mc(r)}, Δ {c['dlog']:+.2f} "
                 f"({c['verdict']})\n")
        L.append("| surface | area share | FE rel error | MC rel error ± 95 % | share of "
                 "the difference |")
        L.append("|---|---:|---:|---:|---:|")
        for name, w, e_fe, e_mc, u, share in rows[:6]:
            L.append(f"| {name} | {100 * w:.1f} % | {fmt_g(e_fe)} | {fmt_g(e_mc)} ± "
                     f"{fmt_g(u, 2)} | "
                     + ("—" if share is None else f"{100 * share:+.0f} %") + " |")
        if len(rows) > 6:
            rest = sum(row[5] or 0.0 for row in rows[6:])
            L.append(f"| {len(rows) - 6} others | "
                     f"{100 * sum(row[1] for row in rows[6:]):.1f} % | | | "
                     f"{100 * rest:+.0f} % |")
        L.append("")
        if shown == 3:
            break


def fmt_lvl2(x):
    return "—" if x is None else f"{x:.2f}".replace("-", "−")


def readme_table(L, pts, references, meta):
    """The README's "time to each error level" table: collocation at the smallest N,
    against the Monte Carlo reference when the sweep has it."""
    have_mc = any(mc_error(r) is not None for r in pts)
    err = mc_error if have_mc else fe_error
    sel = [r for r in pts if r["method"] == "collocation" and err(r) is not None]
    if not sel:
        return
    n = min({r["hemicube_n"] for r in sel}, key=lambda x: (x != 50, x))
    sel = [r for r in sel if r["hemicube_n"] == n]
    levels = (-2.0, -2.3, -2.6)
    L.append("## The README's table\n")
    mc_opt = (meta.get("configurations") or {}).get("monte_carlo") or {}
    if have_mc:
        L.append("For README.md's \"Speed against accuracy\", against the **Monte Carlo "
                 "ground truth** (`error.monte_carlo`"
                 + (f": {mc_opt.get('points')} points, {mc_opt.get('samples')} paths "
                    f"each, seed {mc_opt.get('seed')}" if mc_opt else "")
                 + "); the same against the finite-element reference is in each scene's "
                 "\"Time to reach an error level\" above.\n")
    else:
        L.append("For README.md's \"Speed against accuracy\", against the "
                 "**finite-element reference** (this sweep has no Monte Carlo errors).\n")
    L.append("> Solve time to reach a log10 relative luminance error against "
             + ("the Monte Carlo ground truth" if have_mc else "the finite-element "
                "reference")
             + f". The runs are collocation, N = {n}, from `docs/sweep/summary.md`. "
             "\"≤\" means the coarsest mesh already reaches the level; \"—\" means it "
             "is not reached within the sweep's densities.\n")
    L.append("| scene | p | mesh | " + " | ".join(lvl(lv) for lv in levels)
             + " | best (at nodes) |")
    L.append("|---|---:|---|" + "---:|" * len(levels) + "---:|")
    for scene in dict.fromkeys(r["scene"] for r in sel):
        groups = group_configs([r for r in sel if r["scene"] == scene])
        for (d, v, mt, nn), g in sorted(groups.items(), key=lambda kv: (
                kv[0][0], MESH_TYPES.index(kv[0][2]) if kv[0][2] in MESH_TYPES else 9)):
            cells = []
            for lv in levels:
                t = time_to_level(g, lv, err)
                cells.append("—" if t is None else ("≤ " if t[1] else "") + fmt_s(t[0]))
            b = min(g, key=err)
            up = "< " if fmt_err(b, err).startswith("<") else ""
            nodes = f"{b['nodes']:,}" if b.get("nodes") is not None else "—"
            L.append(f"| {scene} | {d} | {mt} | " + " | ".join(cells)
                     + f" | {up}{fmt_lvl2(err(b))} ({nodes}) |")
    L.append("")


def summary_markdown(meta, references, records, plots):
    mach = meta["machine"]
    fem = meta["femrad"]
    L = []
    L.append("# femrad speed/accuracy sweep\n")
    L.append("Error against time for uniform and discontinuity meshes of degree 0–3, "
             "collocation and "
             "Galerkin, after [TM93, §5 and Figure 2]. Written by `tests/bench/sweep.py`; "
             "every number below is in `sweep.csv` and `sweep.json` beside this file.\n")
    mem = mach.get("memory_bytes")
    L.append(f"- **Command:** `{meta['command']}` (in `{meta['cwd']}`)")
    L.append(f"- **Date:** {meta['date']} (UTC); sweep wall time "
             f"{meta.get('sweep_wall_s', 0) / 60:.1f} min, references included"
             + (" — **interrupted**, partial results" if meta.get("interrupted") else ""))
    L.append(f"- **Machine:** {mach.get('cpu_model') or 'unknown CPU'}, nproc "
             f"{mach.get('nproc')}, "
             + (f"{mem / 2**30:.1f} GiB memory" if mem else "memory unknown")
             + f", {mach.get('platform')}")
    commit = fem.get("git_commit") or "unknown"
    if fem.get("git_dirty"):
        commit += " (with uncommitted changes)"
    L.append(f"- **femrad:** `{fem.get('path')}`, commit {commit}"
             + (f", version {fem['version']}" if fem.get("version") else "")
             + (f", project version {fem['project_version']}"
                if fem.get("project_version") else "")
             + (f", binary built {fem['binary_mtime']}" if fem.get("binary_mtime") else ""))
    opt = meta["options"]
    L.append(f"- **Runs:** {opt['jobs']} at a time"
             + (" (timings comparable)" if opt["jobs"] == 1 else
                " (**timings interfere**: points ran side by side)")
             + f", femrad threads {opt['threads'] or 'all hardware threads'}, seed "
             f"{opt['seed']}" + (", `--quick` smoke configuration" if opt["quick"] else ""))
    load = mach.get("load_average_at_start")
    if load and load[0] > 0.5:
        L.append(f"- **Warning:** the machine was not idle when the sweep started (load "
                 f"average {load[0]:.2f} over the last minute): other work may have "
                 "slowed some points (`load_1m` has the load average before each "
                 "point, this sweep's own included).")
    counts = {}
    for r in records:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    L.append("- **Points:** " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
             + f" of {len(records)}"
             + (f" ({meta['planned_points']} planned)"
                if meta.get("planned_points", len(records)) != len(records) else "")
             + "\n")

    L.append("## What is measured\n")
    has_mc = bool(meta["configurations"].get("monte_carlo"))
    L.append("- **Error:** EQ 10, the RMS over sample points spaced evenly on every "
             "surface (the same spacing in world units: "
             + ", ".join(f"{s} {v:g}" for s, v in meta["configurations"]["sample_spacing"]
                         .items())
             + ") of B_ref − B_test, divided by the RMS of B_ref, of the luminance "
               "(`metrics.log10_rel_luminance`), B_ref the finite-element reference"
             + ("; and the same against the Monte Carlo reference over its points "
                "(`metrics.monte_carlo.log10_rel_luminance`, `log10_rel_lum_mc`)"
                if has_mc else "")
             + ". The paper plotted the blue channel; `sweep.csv` has it (`log10_rel_b`), "
               "and the absolute errors too.")
    L.append("- **Time:** `timings.total_s` of the result: mesh, form factors, assembly "
             "and solve, wall clock. The reference solution"
             + (", the Monte Carlo estimates" if has_mc else "")
             + " and the error metrics (`metrics_s`) are not included; `wall_s` is the "
               "whole process, `peak_rss_kib` its own peak resident memory (reference "
               "and metrics included).")
    L.append("- **Configurations:** degree p 0–3; collocation; Galerkin at the paper's "
             "optimal precision for uniform meshes, 1, 1, 4, 4 for p = 0..3 [TM93, §5.3]; "
             "Galerkin at one other precision per degree, **2, 2, 5, 6** for p = 0..3 "
             "(3, 3, 7, 12 quadrature points per element instead of 1, 1, 6, 6); "
             "hemicube N = " + ", ".join(str(n) for n in opt["hemicube_resolutions"])
             + "; mesh types " + ", ".join(opt["mesh_types"]) + ".")
    ref_opt = meta["configurations"]["reference"]
    ref_mesh = " and ".join(sorted({r.get("mesh") for r in references.values()
                                    if r.get("mesh")})) or "uniform"
    L.append(("- **Reference:** `\"reference\": \"auto\"` — femrad's default recipe, "
              if ref_opt == "auto" else
              f"- **Reference:** `{json.dumps(ref_opt, sort_keys=True)}` (not the default "
              "recipe), ")
             + "computed once per scene before the points and cached in "
             f"`{opt['reference_cache']}`. Its *uncertainty* (from the spread of its "
             "averaged solves: the hemicube noise left in it) is a floor below which a "
             "measured error means nothing; the plots shade it when it is in range. It "
             "does not include the reference's own discretisation error: the reference "
             f"is a {ref_mesh} mesh a few times finer than the finest points, so the "
             "errors of the finest points are partly the reference's.")
    mc_opt = meta["configurations"].get("monte_carlo")
    if mc_opt:
        L.append(f"- **Monte Carlo reference:** `\"monte_carlo\": "
                 f"{json.dumps(mc_opt, sort_keys=True)}` — the ground truth of a path "
                 "tracer (next-event estimation, Russian roulette) at "
                 f"{mc_opt.get('points')} "
                 "points spread uniformly over the surfaces' area, independent of the "
                 "meshes, form factors and solver that both the solutions and the "
                 "finite-element reference use. Every point's EQ 10 error is measured "
                 "against it too (`*_mc` in `sweep.csv`), by the same run: the "
                 "estimator's variance is taken out of the squared error, so the error is "
                 "unbiased, and `uncertainty_rel_lum_mc` is the half-width of its 95 % "
                 "interval (an error below it cannot be told from 0). Computed once per "
                 "scene with the reference and cached beside it; its cost is not in any "
                 "point's time. **The README's table uses this reference.**")
    else:
        L.append("- **Monte Carlo reference:** not in this sweep (`--no-monte-carlo`, or "
                 "a sweep.json without Monte Carlo errors); every error is against the "
                 "finite-element reference, and so is the README's table.")
    L.append("- **Residual estimate:** the RMS of the integral-equation residual at "
             f"{opt['residual_points']} random points with a hemicube of "
             f"{opt['residual_resolution']}, relative to the RMS radiosity, computed "
             "without the reference.\n")

    L.append("## References\n")
    L.append("| scene | cache | mesh | nodes | solves | seconds | uncertainty log10 rel | "
             "warm-up wall | warm-up peak RSS |")
    L.append("|---|---|---|---:|---:|---:|---:|---:|---:|")
    for scene, ref in references.items():
        w = ref.get("warm_up") or {}
        rss = w.get("peak_rss_kib")
        cache = ref.get("cache") or w.get("status")
        if ref.get("cache") == "hit":
            cache = "hit (computed by an earlier run)"
        L.append(f"| {scene} | {cache} | {ref.get('mesh') or '—'} | "
                 f"{ref.get('nodes') or '—'} | {ref.get('solves') or '—'} | "
                 f"{fmt_s(ref.get('seconds'))} | {fmt_log(ref.get('log10_rel_luminance'))} "
                 f"| {fmt_s(w.get('wall_s'))} | "
                 + (f"{rss / 1024:.0f} MiB" if rss else "—") + " |")
    L.append("")
    recipe = {s: r.get("recipe") for s, r in references.items() if r.get("recipe")}
    if recipe:
        L.append("Recipes: " + "; ".join(f"{s}: `{json.dumps(v, sort_keys=True)}`"
                                         for s, v in recipe.items()) + "\n")
    mcs = {s: r.get("monte_carlo") for s, r in references.items() if r.get("monte_carlo")}
    if mcs:
        L.append("The Monte Carlo reference: its cost (paths traced and seconds, when "
                 "this sweep computed it; a cache hit costs nothing and does not know what "
                 "it cost) and its noise (the RMS standard error of one point's estimate, "
                 "absolute and relative to the RMS radiosity; what the variance "
                 "correction takes out of the squared errors).\n")
        L.append("| scene | cache | points | skipped | paths per point | paths | "
                 "seconds | RMS radiosity | noise | noise log10 rel |")
        L.append("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for scene, mc in mcs.items():
            cache = mc.get("mc_cache")
            secs = fmt_s(mc.get("mc_seconds"))
            if cache == "hit":
                cache, secs = "hit (computed by an earlier run)", "—"
            L.append(f"| {scene} | {cache or '—'} | {mc.get('mc_points') or '—'} | "
                     f"{mc.get('mc_skipped') if mc.get('mc_skipped') is not None else '—'}"
                     f" | {fmt_g(mc.get('mc_mean_samples'), 4)} | "
                     + (f"{mc['mc_paths']:,}" if mc.get("mc_paths") else "—")
                     + f" | {secs} | {fmt_g(mc.get('rms_ref_lum_mc'))} | "
                     f"{fmt_g(mc.get('noise_lum_mc'))} | "
                     f"{fmt_log(log10_or_none(mc.get('noise_rel_lum_mc')))} |")
        L.append("")
        late = [r for r in records if r.get("mc_cache") == "computed"]
        if late:
            L.append(f"- **Note:** {len(late)} points computed the Monte Carlo estimates "
                     "themselves (the warm-up's were not in the cache): their `wall_s` "
                     "includes that cost, their `total_s` does not.\n")

    pts = good(records)
    for scene in dict.fromkeys(r["scene"] for r in records):
        sp = [r for r in pts if r["scene"] == scene]
        L.append(f"## {scene}\n")
        if not sp:
            L.append("No successful points.\n")
            continue
        for stem in plots:
            if stem.endswith("_" + scene):
                L.append(f"![{stem}]({stem}.svg)")
        L.append("")
        unc = (references.get(scene) or {}).get("log10_rel_luminance")
        spm = [r for r in sp if mc_error(r) is not None]
        time_tables(L, sp, fe_error, "fe", unc)
        if spm:
            time_tables(L, spm, mc_error, "mc", None)
            disagreement_section(L, spm, references.get(scene) or {})
        groups = group_configs(sp)
        pairs = [(k, g, groups.get((k[0], k[1], "discontinuity", k[3])))
                 for k, g in groups.items() if k[2] == "uniform"]
        pairs = [(k, g, d) for k, g, d in pairs if d]
        if pairs:
            L.append("### Discontinuity against uniform meshes\n")
            L.append("Gain = log10 error of the uniform mesh minus that of the "
                     "discontinuity mesh at the same number of nodes (interpolated in log "
                     "nodes along the discontinuity meshes; only where their node ranges "
                     "overlap): positive means the discontinuity mesh is more accurate. "
                     "Best = the lowest error of each mesh type over its densities. "
                     "Against the finite-element reference"
                     + (", and the median gain against the Monte Carlo reference in the "
                        "last column." if spm else ".") + "\n")
            L.append("| p | method | N | gain: median (min … max) | compared at nodes | "
                     "best uniform (nodes) | best discontinuity (nodes) |"
                     + (" gain against Monte Carlo: median |" if spm else ""))
            L.append("|---:|---|---:|---|---|---:|---:|" + ("---:|" if spm else ""))
            for k, g, d in pairs:
                dd, m, _, n = config_name(k)
                gains = equal_node_gains(g, d)
                bu = min(g, key=lambda r: r["log10_rel_lum"])
                bd = min(d, key=lambda r: r["log10_rel_lum"])
                if gains:
                    vals = sorted(x for _, x in gains)
                    med = median(vals)
                    gain = f"{med:+.2f} ({vals[0]:+.2f} … {vals[-1]:+.2f})"
                    at = f"{min(x for x, _ in gains)}–{max(x for x, _ in gains)}"
                else:
                    gain, at = "no overlap", "—"
                row = (f"| {dd} | {m} | {n} | {gain} | {at} | "
                       f"{fmt_log(bu['log10_rel_lum'])} ({bu.get('nodes')}) | "
                       f"{fmt_log(bd['log10_rel_lum'])} ({bd.get('nodes')}) |")
                if spm:
                    gm = [x for _, x in equal_node_gains(g, d, mc_error)]
                    row += (f" {median(gm):+.2f} |" if gm else " no overlap |")
                L.append(row)
            L.append("")
        ns = sorted({r["hemicube_n"] for r in sp}, reverse=True)
        L.append("### Does the residual estimate rank the error?\n")
        L.append("Spearman's rank correlation between the residual estimate "
                 "(`residual_rms_rel_lum`) and the EQ 10 error against the finite-element "
                 "reference (`rms_rel_lum`)"
                 + (" and against Monte Carlo (`rms_rel_lum_mc`)" if spm else "")
                 + ", over the points that have both:\n")
        L.append("| points | n | Spearman ρ |" + (" n (Monte Carlo) | ρ (Monte Carlo) |"
                                                   if spm else ""))
        L.append("|---|---:|---:|" + ("---:|---:|" if spm else ""))
        subsets = [("all", sp),
                   ("collocation", [r for r in sp if r["method"] == "collocation"]),
                   ("Galerkin", [r for r in sp if r["method"] == "galerkin"])]
        subsets += [(f"N = {n}", [r for r in sp if r["hemicube_n"] == n]) for n in ns]
        for name, sub in subsets:
            row = f"| {name} |"
            for key in ("rms_rel_lum", "rms_rel_lum_mc") if spm else ("rms_rel_lum",):
                pairs = [(r["residual_rms_rel_lum"], r[key]) for r in sub
                         if r.get("residual_rms_rel_lum") is not None
                         and r.get(key) is not None]
                rho = spearman([a for a, _ in pairs], [b for _, b in pairs])
                row += f" {len(pairs)} | " + ("—" if rho is None else f"{rho:+.3f}") + " |"
            L.append(row)
        L.append("")

    readme_table(L, pts, references, meta)

    L.append("## Mesh densities\n")
    L.append("`mesh.max_edge` per scene and degree (fig1 in metres, cornell in "
             "millimetres), and the node counts measured:\n")
    L.append("| scene | mesh | p | max_edge → nodes |")
    L.append("|---|---|---:|---|")
    seen = {}
    for r in records:
        if r.get("nodes") is not None:
            seen.setdefault((r["scene"], r["mesh_type"], r["degree"]), {})[
                r["max_edge"]] = r["nodes"]
    for (scene, mt, d), hs in sorted(seen.items()):
        L.append(f"| {scene} | {mt} | {d} | " + ", ".join(
            f"{h:g} → {n}" for h, n in sorted(hs.items(), reverse=True)) + " |")
    L.append("")

    bad = [r for r in records if r["status"] not in ("ok",)]
    if bad:
        L.append("## Points that did not run cleanly\n")
        skipped = [r for r in bad if r["status"] == "skipped"]
        if skipped:
            mts = sorted({r["mesh_type"] for r in skipped})
            L.append(f"- {len(skipped)} points skipped: mesh type "
                     f"{', '.join(mts)} refused by this femrad "
                     f"(`{skipped[0].get('message', '')}`)")
        for r in bad:
            if r["status"] == "skipped":
                continue
            L.append(f"- {describe_config(r)}: **{r['status']}** — "
                     f"{r.get('message') or 'no message'}")
        L.append("")
    return "\n".join(L) + "\n"


def short_config(key):
    d, m, mt, n = config_name(key)
    m = m.replace("Galerkin, precision ", "Galerkin/")
    return f"p{d} {m}" + ("" if mt == "uniform" else f" {mt}") + f" N={n}"


# --------------------------------------------------------------------------------------
# The smoke test


def check(args):
    """--quick on fig1 into a temporary directory, and check what it produced."""
    keep = args.out_given
    out = args.out if keep else tempfile.mkdtemp(prefix="femrad-sweep-check-")
    args.out = out
    if not args.cache_given:
        args.reference_cache = os.path.join(out, "references")
    args.quick = True
    args.scenes = ["fig1"]
    args.degrees = [d for d in args.degrees if d in QUICK_DEGREES] or list(QUICK_DEGREES)
    args.resolutions = list(QUICK_RESOLUTIONS)
    rc = run_sweep(args)
    failures = []
    passed = 0

    def expect(cond, what):
        nonlocal passed
        if cond:
            passed += 1
            log(f"check: ok: {what}")
        else:
            failures.append(what)
            log(f"check: FAILED: {what}")

    expect(rc == 0, f"the sweep exits 0 (got {rc})")
    plan = make_plan(args)
    rows = []
    try:
        with open(os.path.join(out, "sweep.csv"), newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except OSError:
        pass
    expect(len(rows) == len(plan), f"sweep.csv has one row per point ({len(rows)} of "
                                   f"{len(plan)})")
    doc = {}
    try:
        with open(os.path.join(out, "sweep.json"), encoding="utf-8") as f:
            doc = json.load(f)
    except (OSError, ValueError):
        pass
    md = doc.get("metadata", {})
    expect(len(doc.get("points", [])) == len(plan), "sweep.json has every point")
    expect(all(md.get(k) is not None for k in ("command", "date", "sweep_wall_s"))
           and md.get("machine", {}).get("nproc"), "sweep.json has the metadata")
    ok = [r for r in rows if r["status"] == "ok"]
    expect(len(ok) == len(rows), f"every point ran ({len(ok)} of {len(rows)} ok)")
    for stem in ("error_vs_time_fig1", "error_vs_nodes_fig1"):
        try:
            with open(os.path.join(out, stem + ".png"), "rb") as f:
                png = f.read(8) == b"\x89PNG\r\n\x1a\n"
            with open(os.path.join(out, stem + ".svg"), encoding="utf-8") as f:
                svg = "<svg" in f.read()
        except OSError:
            png = svg = False
        expect(png and svg, f"{stem}.png and .svg are written")
    try:
        with open(os.path.join(out, "summary.md"), encoding="utf-8") as f:
            text = f.read()
    except OSError:
        text = ""
    expect("Time to reach an error level" in text and "Spearman" in text
           and "**Machine:**" in text, "summary.md is written")
    lin = sorted((r for r in rows if r["degree"] == "1" and r["method"] == "collocation"
                  and r["log10_rel_lum"] != ""), key=lambda r: -float(r["max_edge"]))
    errs = [float(r["log10_rel_lum"]) for r in lin]
    expect(len(errs) >= 2 and all(b < a for a, b in zip(errs, errs[1:])),
           "degree 1 collocation: the error falls with refinement ("
           + ", ".join(f"h {float(r['max_edge']):g}: {e:+.2f}" for r, e in zip(lin, errs))
           + ")")
    if args.monte_carlo:
        mc_cols = ("rms_rel_lum_mc", "uncertainty_rel_lum_mc", "rms_abs_lum_mc",
                   "rms_ref_lum_mc", "noise_lum_mc", "mc_paths")

        def fin(row, k):
            try:
                return math.isfinite(float(row.get(k, "")))
            except ValueError:
                return False
        bad = [(r["index"], k) for r in rows for k in mc_cols if not fin(r, k)]
        expect(rows and not bad, "every point has finite Monte Carlo columns"
               + (f" (missing: {bad[:4]})" if bad else ""))
        bad = [r["index"] for r in rows if float(r.get("rms_rel_lum_mc") or 0) > 0
               and not fin(r, "log10_rel_lum_mc")]
        expect(rows and not bad, "log10_rel_lum_mc is finite wherever the error is > 0"
               + (f" (not at points {bad})" if bad else ""))
        want = args.monte_carlo["points"] * args.monte_carlo["samples"]
        paths = {r.get("mc_paths") for r in rows}
        expect(paths == {str(want)}, f"every point's Monte Carlo reference traced "
               f"{want} paths (got {sorted(paths)})")
        expect(rows and all(r.get("mc_cache") == "hit" for r in rows),
               "every point read the Monte Carlo estimates warmed before it (cache hit)")
        wr = (doc.get("references", {}).get("fig1") or {}).get("monte_carlo") or {}
        expect((wr.get("mc_cache") == "computed" and finite(wr.get("mc_seconds")))
               or (args.cache_given and wr.get("mc_cache") == "hit"),
               "the warm-up computed the Monte Carlo estimates and reports their time")
        pts = doc.get("points", [])
        expect(pts and all(isinstance(p.get("mc_surfaces"), list) and p["mc_surfaces"]
                           for p in pts), "sweep.json has the per-surface Monte Carlo "
                                          "errors")
        expect("Time to reach an error level: against the Monte Carlo reference" in text
               and "Time to reach an error level: against the finite-element reference"
               in text and "### Where the references disagree" in text
               and "## The README's table" in text and "Monte Carlo ground truth" in text,
               "summary.md has both references' tables, the disagreement and the "
               "README's table")
        coarse = [r for r in lin if fin(r, "rms_rel_lum_mc")][:1]
        expect(coarse and float(coarse[0]["rms_rel_lum_mc"]) > float(
            coarse[0]["uncertainty_rel_lum_mc"]),
               "the coarsest degree 1 collocation point's Monte Carlo error is resolved "
               + (f"({float(coarse[0]['rms_rel_lum_mc']):.4f} ± "
                  f"{float(coarse[0]['uncertainty_rel_lum_mc']):.4f})" if coarse else ""))
    log(f"check: {passed} passed, {len(failures)} failed")
    if failures:
        log(f"check: outputs kept in {out}")
    elif not keep:
        shutil.rmtree(out, ignore_errors=True)
    return 1 if failures else 0


# --------------------------------------------------------------------------------------


def parse_list(text, conv, allowed=None, what="value"):
    items = [conv(x.strip()) for x in text.split(",") if x.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"empty {what} list")
    if allowed is not None:
        for x in items:
            if x not in allowed:
                raise argparse.ArgumentTypeError(
                    f"{what} {x!r} is not one of {', '.join(map(str, allowed))}")
    return list(dict.fromkeys(items))


def main(argv=None):
    ap = argparse.ArgumentParser(
        description="femrad speed/accuracy sweep: error against time [TM93, Figure 2].",
        epilog="Timings are only comparable with --jobs 1 (the default) on an otherwise "
               "idle machine: points running side by side compete for the cores.")
    ap.add_argument("--femrad", default="build/server/femrad",
                    help="the femrad program (default build/server/femrad, relative to "
                         "the repository)")
    ap.add_argument("--out", default=None,
                    help="output directory (default docs/sweep in the repository)")
    ap.add_argument("--reference-cache", default=None,
                    help="directory of cached reference solutions, shared by every run "
                         "(default build/sweep/references in the repository; --check "
                         "uses a fresh one in its temporary directory)")
    ap.add_argument("--scenes", default=",".join(SCENES),
                    type=lambda s: parse_list(s, str, SCENES, "scene"))
    ap.add_argument("--mesh-types", default="uniform",
                    type=lambda s: parse_list(s, str, MESH_TYPES, "mesh type"),
                    help="uniform (default) or uniform,discontinuity; a mesh type femrad "
                         "refuses is skipped")
    ap.add_argument("--degrees", default=",".join(map(str, DEGREES)),
                    type=lambda s: parse_list(s, int, DEGREES, "degree"))
    ap.add_argument("--resolutions", default=",".join(map(str, RESOLUTIONS)),
                    type=lambda s: parse_list(s, int, None, "hemicube resolution"),
                    help="hemicube resolutions N (default 100,50)")
    ap.add_argument("--adaptive-resolutions", default="50",
                    type=lambda s: parse_list(s, int, None, "hemicube resolution"),
                    help="hemicube resolutions N of the adaptive jobs (mesh type "
                         "\"adaptive\"; default 50)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: 2 densities, degrees 1-2, N = 50 only")
    ap.add_argument("--jobs", type=int, default=1,
                    help="points run at once (default 1: timings of points run side by "
                         "side interfere with each other)")
    ap.add_argument("--threads", type=int, default=None,
                    help="femrad threads per point (default: every hardware thread with "
                         "--jobs 1, nproc / jobs otherwise)")
    ap.add_argument("--timeout", type=float, default=900.0,
                    help="seconds before a point is killed and recorded as a timeout "
                         "(default 900; 0 for none)")
    ap.add_argument("--seed", type=int, default=1, help="hemicube rotation seed (1)")
    ap.add_argument("--reference", default=None,
                    help="the job's error.reference: \"auto\" (default: femrad's "
                         "recipe) or a recipe as a JSON object; --check uses a small "
                         "recipe unless this is given")
    ap.add_argument("--residual-points", type=int, default=300,
                    help="points of the residual estimate (default 300; 0 switches it off)")
    ap.add_argument("--residual-resolution", type=int, default=200,
                    help="hemicube resolution of the residual estimate (default 200)")
    ap.add_argument("--mc-points", type=int, default=None,
                    help="points of the Monte Carlo reference, error.monte_carlo.points "
                         f"(default {MONTE_CARLO_DEFAULT['points']}; --check "
                         f"{CHECK_MONTE_CARLO['points']})")
    ap.add_argument("--mc-samples", type=int, default=None,
                    help="paths per point of the Monte Carlo reference (default "
                         f"{MONTE_CARLO_DEFAULT['samples']}; --check "
                         f"{CHECK_MONTE_CARLO['samples']})")
    ap.add_argument("--mc-seed", type=int, default=None,
                    help=f"seed of the Monte Carlo reference (default "
                         f"{MONTE_CARLO_DEFAULT['seed']})")
    ap.add_argument("--no-monte-carlo", action="store_true",
                    help="leave the Monte Carlo reference out: errors against the "
                         "finite-element reference only")
    ap.add_argument("--keep-results", action="store_true",
                    help="keep every job and result document under OUT/results")
    ap.add_argument("--dry-run", action="store_true",
                    help="print the plan and its estimated time, run nothing")
    ap.add_argument("--rerender", action="store_true",
                    help="run nothing: rewrite summary.md and the plots of OUT from its "
                         "sweep.json")
    ap.add_argument("--check", action="store_true",
                    help="smoke test: --quick on fig1 into a temporary directory, then "
                         "check the outputs and that the error falls with refinement")
    args = ap.parse_args(argv)

    args.out_given = args.out is not None
    if args.reference is None:
        args.reference = dict(CHECK_REFERENCE) if args.check else "auto"
    elif args.reference.lstrip().startswith("{"):
        try:
            args.reference = json.loads(args.reference)
        except ValueError as e:
            ap.error(f"--reference: not a JSON object: {e}")
    elif args.reference != "auto":
        ap.error('--reference: "auto" or a JSON object')
    base = CHECK_MONTE_CARLO if args.check else MONTE_CARLO_DEFAULT
    args.monte_carlo = None
    if not args.no_monte_carlo:
        args.monte_carlo = {
            "points": base["points"] if args.mc_points is None else args.mc_points,
            "samples": base["samples"] if args.mc_samples is None else args.mc_samples,
            "seed": base["seed"] if args.mc_seed is None else args.mc_seed}
        if args.monte_carlo["points"] < 1 or args.monte_carlo["samples"] < 1:
            ap.error("--mc-points and --mc-samples must be at least 1")
    elif any(x is not None for x in (args.mc_points, args.mc_samples, args.mc_seed)):
        ap.error("--mc-points, --mc-samples and --mc-seed need the Monte Carlo "
                 "reference (drop --no-monte-carlo)")
    args.femrad = repo_path(args.femrad) if not os.path.isabs(args.femrad) and \
        not os.path.exists(args.femrad) else os.path.abspath(args.femrad)
    args.out = os.path.abspath(args.out) if args.out else os.path.join(REPO, "docs",
                                                                       "sweep")
    args.cache_given = args.reference_cache is not None
    args.reference_cache = (os.path.abspath(args.reference_cache) if args.cache_given
                            else repo_path(os.path.join("build", "sweep", "references")))
    if args.jobs < 1:
        ap.error("--jobs must be at least 1")
    if args.threads is None:
        nproc = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
            os.cpu_count() or 1)
        args.threads = 0 if args.jobs == 1 else max(1, nproc // args.jobs)
    if args.timeout <= 0:
        args.timeout = None
    if args.quick:
        args.degrees = [d for d in args.degrees if d in QUICK_DEGREES] or list(
            QUICK_DEGREES)
        args.resolutions = list(QUICK_RESOLUTIONS)
    if not args.dry_run and not os.path.exists(args.femrad):
        ap.error(f"{args.femrad} does not exist (build it, or give --femrad)")
    def on_term(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, on_term)  # stop as on Ctrl-C: kill femrad, keep results
    if args.check:
        return check(args)
    if args.rerender:
        with open(os.path.join(args.out, "sweep.json"), encoding="utf-8") as f:
            doc = json.load(f)
        write_outputs(args.out, doc["metadata"], doc["references"], doc["points"])
        return 0
    return run_sweep(args)


if __name__ == "__main__":
    sys.exit(main())
