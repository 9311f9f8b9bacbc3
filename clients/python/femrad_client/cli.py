"""femrad-client: the job service from the command line (clients/python/README.md).

Exit codes (for scripts):
  0  success (a waited-for job succeeded)
  1  the job finished but did not succeed (failed or cancelled); a sweep with a
     failed point
  2  bad usage, or the server refused the request (4xx: an invalid job, queue full ...)
  3  the server could not be reached, or failed (5xx)
  4  timed out waiting
  130 interrupted (Ctrl-C)
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import math
import pathlib
import sys
import time
from typing import Any, Dict, List, Optional

from . import (Client, ProblemError, ServiceUnavailable, TERMINAL_STATES, job,
               monte_carlo_error)

EXIT_OK, EXIT_JOB, EXIT_REFUSED, EXIT_SERVER, EXIT_TIMEOUT = 0, 1, 2, 3, 4


class Progress:
    """A redrawn bar on a terminal; one line per change of phase otherwise."""

    def __init__(self, stream=sys.stderr):
        self.stream = stream
        self.tty = stream.isatty()
        self.last_phase = None

    def __call__(self, st: Dict[str, Any]) -> None:
        p = st.get("progress", {})
        phase, frac = p.get("phase", "?"), p.get("fraction", 0.0) or 0.0
        eta = p.get("eta_seconds")
        eta_text = f"ETA {eta:5.1f} s" if isinstance(eta, (int, float)) else "ETA   -  "
        done, total = p.get("hemicubes_done", 0), p.get("hemicubes_total", 0)
        # An adaptive job's round, of at most `rounds`.
        if isinstance(p.get("round"), int) and p.get("rounds"):
            phase = f"{phase} {p['round'] + 1}/{p['rounds']}"
        if self.tty:
            width = 30
            filled = int(round(width * frac))
            bar = "#" * filled + "-" * (width - filled)
            self.stream.write(f"\r{st['status']:<9} {phase:<12} [{bar}] {100 * frac:5.1f}% "
                              f"{eta_text}  {done}/{total} hemicubes ")
            if st["status"] in TERMINAL_STATES:
                self.stream.write("\n")
            self.stream.flush()
        elif phase != self.last_phase or st["status"] in TERMINAL_STATES:
            self.stream.write(f"{st['id']} {st['status']} {phase} {100 * frac:.0f}%\n")
            self.stream.flush()
        self.last_phase = phase


def _print_json(doc: Any) -> None:
    json.dump(doc, sys.stdout, indent=2)
    sys.stdout.write("\n")


def _write(path: str, data: bytes) -> None:
    if path == "-":
        sys.stdout.buffer.write(data)
        sys.stdout.flush()
        return
    with open(path, "wb") as f:
        f.write(data)


def _adaptive_from_args(a):
    """The adaptive mesh's fields given on the command line (None: none given)."""
    fields = {}
    if getattr(a, "max_nodes", None) is not None:
        fields["max_nodes"] = a.max_nodes
    if getattr(a, "target_error", None) is not None:
        fields["target_error"] = a.target_error
    if not fields and getattr(a, "mesh_type", None) != "adaptive":
        return None
    return fields


def _monte_carlo_from_args(a: argparse.Namespace) -> Optional[Dict[str, Any]]:
    """The error block's monte_carlo from --monte-carlo POINTS and --monte-carlo-samples."""
    if a.monte_carlo is None:
        if a.monte_carlo_samples is not None:
            raise ValueError("--monte-carlo-samples needs --monte-carlo POINTS")
        return None
    block: Dict[str, Any] = {"points": a.monte_carlo}
    if a.monte_carlo_samples is not None:
        block["samples"] = a.monte_carlo_samples
    return block


def _job_from_args(a: argparse.Namespace) -> Dict[str, Any]:
    if a.job:
        with open(a.job, encoding="utf-8") as f:
            doc = json.load(f)
        if a.scene:
            doc["scene"] = job(a.scene)["scene"]
        base = doc
    else:
        if not a.scene:
            raise ValueError("submit needs --scene or --job")
        base = {}
    mc = _monte_carlo_from_args(a)
    error = a.error
    if error is None and mc is not None and isinstance(base.get("error"), dict):
        error = base["error"]  # the file's error block, with the Monte Carlo added
    built = job(a.scene or base.get("scene"), degree=a.degree, method=a.method,
                hemicube=a.hemicube, precision=a.precision, max_edge=a.max_edge,
                target_elements=a.target_elements, mesh_type=a.mesh_type, seed=a.seed,
                error=error, monte_carlo=mc, adaptive=_adaptive_from_args(a))
    # Command-line options override the file's fields, block by block.
    for key, value in built.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict) and key != "scene":
            base[key] = {**base[key], **value}
        else:
            base[key] = value
    return base


def cmd_submit(c: Client, a: argparse.Namespace) -> int:
    st = c.submit(_job_from_args(a), idempotency_key=a.idempotency_key)
    if not a.wait:
        print(st["id"])
        return EXIT_OK
    print(st["id"], file=sys.stderr)
    final = c.wait(st["id"], poll=a.poll, timeout=a.timeout,
                   progress=None if a.quiet else Progress())
    print(st["id"])
    return _final(final)


def _final(st: Dict[str, Any]) -> int:
    if st["status"] == "succeeded":
        return EXIT_OK
    err = st.get("error") or {}
    print(f"femrad-client: job {st['id']} {st['status']}"
          + (f": {err.get('detail', '')}" if err else ""), file=sys.stderr)
    return EXIT_JOB


def cmd_status(c: Client, a: argparse.Namespace) -> int:
    if a.wait:
        st = c.wait(a.id, poll=a.poll, timeout=a.timeout,
                    progress=None if a.quiet else Progress())
        _print_json(st)
        return _final(st)
    _print_json(c.status(a.id))
    return EXIT_OK


def cmd_result(c: Client, a: argparse.Namespace) -> int:
    _write(a.output, c.result_bytes(a.id, mesh=not a.no_mesh))
    return EXIT_OK


RENDER_FILES = {"png": "render.png", "exr": "render.exr", "floor": "floor.exr",
                "glb": "model.glb", "ply": "model.ply"}
# What an output file's extension asks for when --format is not given.
BY_EXTENSION = {".png": "png", ".exr": "exr", ".glb": "glb", ".ply": "ply"}


def cmd_render(c: Client, a: argparse.Namespace) -> int:
    ext = pathlib.Path(a.output).suffix.lower()
    fmt = a.format or BY_EXTENSION.get(ext)
    if fmt is None:
        raise ValueError(f"{a.output}: give --format, or an output ending in "
                         + ", ".join(BY_EXTENSION))
    want = ".exr" if fmt == "floor" else "." + fmt
    if ext and ext != want and ext in BY_EXTENSION:
        raise ValueError(f"{a.output}: --format {fmt} writes a {want} file")
    _write(a.output, c.image(a.id, RENDER_FILES[fmt]))
    return EXIT_OK


def cmd_list(c: Client, a: argparse.Namespace) -> int:
    jobs = list(c.jobs()) if a.all else c.list(a.page_size)["jobs"]
    if a.json:
        _print_json(jobs)
        return EXIT_OK
    print(f"{'id':<32}  {'status':<9}  {'phase':<12}  {'done':>5}  created")
    for st in jobs:
        p = st["progress"]
        print(f"{st['id']:<32}  {st['status']:<9}  {p['phase']:<12}  "
              f"{100 * p['fraction']:4.0f}%  {st['created']}")
    return EXIT_OK


def cmd_cancel(c: Client, a: argparse.Namespace) -> int:
    st = c.cancel(a.id)
    print(f"{st['id']} {st['status']}" + (" (cancel requested)"
                                           if st.get("cancel_requested") and
                                           st["status"] == "running" else ""))
    return EXIT_OK


def _floats(text: str) -> List[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def _ints(text: str) -> List[int]:
    return [int(x) for x in text.split(",") if x.strip()]


SWEEP_COLUMNS = ["scene", "degree", "method", "precision", "hemicube", "max_edge", "id",
                 "status", "elements", "nodes", "hemicubes", "form_factors_s",
                 "solve_s", "total_s", "log10_rel_error", "log10_rel_uncertainty",
                 "log10_rel_residual", "log10_rel_monte_carlo", "rel_monte_carlo",
                 "rel_monte_carlo_uncertainty"]


def cmd_sweep(c: Client, a: argparse.Namespace) -> int:
    grid = []
    for scene in a.scene.split(","):
        for degree in _ints(a.degrees):
            for method in a.methods.split(","):
                for n in _ints(a.hemicube):
                    for h in _floats(a.max_edge) if a.max_edge else [None]:
                        grid.append(dict(scene=scene, degree=degree, method=method,
                                         hemicube=n, max_edge=h,
                                         precision=a.precision if method == "galerkin"
                                         else None))
    submitted = []
    mc = _monte_carlo_from_args(a)
    for point in grid:
        doc = job(point["scene"], degree=point["degree"], method=point["method"],
                  hemicube=point["hemicube"], max_edge=point["max_edge"],
                  precision=point["precision"], seed=a.seed,
                  error=None if a.error == "off" else a.error, monte_carlo=mc)
        # A full queue is not a failure: wait as the server asks and post again.
        while True:
            try:
                st = c.submit(doc)
                break
            except ProblemError as e:
                if e.status != 429:
                    raise
                time.sleep(e.retry_after or 1.0)
        submitted.append((point, st["id"]))
        print(f"submitted {st['id']} {point}", file=sys.stderr)
    rows = []
    failed = 0
    for point, job_id in submitted:
        st = c.wait(job_id, poll=a.poll, timeout=a.timeout)
        row: Dict[str, Any] = dict(point, id=job_id, status=st["status"])
        if st["status"] == "succeeded":
            r = c.result(job_id, mesh=False)
            k, t = r["counts"], r["timings"]
            row.update(elements=k["elements"], nodes=k["nodes"], hemicubes=k["hemicubes"],
                       form_factors_s=t["form_factors_s"], solve_s=t["solve_s"],
                       total_s=t["total_s"])
            m = r.get("metrics") or {}
            row["log10_rel_error"] = m.get("log10_rel_luminance")
            unc = (m.get("reference") or {}).get("uncertainty") or {}
            row["log10_rel_uncertainty"] = unc.get("log10_rel_luminance")
            row["log10_rel_residual"] = (m.get("residual") or {}).get("log10_rel_luminance")
            mce = monte_carlo_error(r) or {}
            row["log10_rel_monte_carlo"] = mce.get("log10_rel_luminance")
            row["rel_monte_carlo"] = mce.get("rms_rel_luminance")
            row["rel_monte_carlo_uncertainty"] = mce.get("uncertainty_rel_luminance")
        else:
            failed += 1
        rows.append(row)
    out = io.StringIO()
    w = csv.DictWriter(out, fieldnames=SWEEP_COLUMNS, extrasaction="ignore")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in SWEEP_COLUMNS})
    if a.output:
        with open(a.output, "w", encoding="utf-8", newline="") as f:
            f.write(out.getvalue())
    # The table on standard output.
    def fmt(v: Any) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.3f}" if math.isfinite(v) else str(v)
        return str(v)
    cols = ["scene", "degree", "method", "hemicube", "max_edge", "nodes", "total_s",
            "log10_rel_error", "status"]
    table = [[fmt(r.get(c_)) for c_ in cols] for r in rows]
    widths = [max(len(c_), *(len(t[i]) for t in table)) if table else len(c_)
              for i, c_ in enumerate(cols)]
    print("  ".join(c_.ljust(w_) for c_, w_ in zip(cols, widths)))
    for t in table:
        print("  ".join(v.ljust(w_) for v, w_ in zip(t, widths)))
    return EXIT_JOB if failed else EXIT_OK


def parser() -> argparse.ArgumentParser:
    # Options every command takes, before or after the command's name. Each parser
    # gets its own copy (argparse shares the actions of a parent), and only the main
    # parser's have defaults, so that an option after the command is not overwritten.
    def common_options(defaults: bool) -> argparse.ArgumentParser:
        c_ = argparse.ArgumentParser(add_help=False)
        d = (lambda v: v) if defaults else (lambda v: argparse.SUPPRESS)
        c_.add_argument("--url", default=d(None),
                        help="the service (default $FEMRAD_URL or http://127.0.0.1:8080)")
        c_.add_argument("--timeout", type=float, default=d(None),
                        help="give up waiting after this many seconds")
        c_.add_argument("--poll", type=float, default=d(0.5),
                        help="seconds between polls (default 0.5)")
        c_.add_argument("-q", "--quiet", action="store_true", default=d(False),
                        help="no progress display")
        return c_

    def monte_carlo_options(s_: argparse.ArgumentParser) -> None:
        s_.add_argument("--monte-carlo", type=int, metavar="POINTS",
                        help="measure EQ 10 against the Monte Carlo ground truth at "
                             "POINTS random points, beside what --error measures (alone "
                             "when it measures nothing)")
        s_.add_argument("--monte-carlo-samples", type=int, metavar="N",
                        help="paths per Monte Carlo point (the server's default: 1024)")

    common = common_options(False)
    p = argparse.ArgumentParser(
        prog="femrad-client", parents=[common_options(True)],
        description="Submit radiosity jobs to a femrad service and fetch their results.",
        epilog="The server is --url, else $FEMRAD_URL, else http://127.0.0.1:8080. "
               "Exit codes: 0 ok, 1 job not succeeded, 2 refused or bad usage, "
               "3 server unreachable or failed, 4 timeout.")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("submit", parents=[common], help="submit a job")
    s.add_argument("--scene", help="a built-in scene name or a scene JSON file")
    s.add_argument("--job", help="a job JSON file (options below override it)")
    s.add_argument("--degree", type=int)
    s.add_argument("--method", choices=["collocation", "galerkin"])
    s.add_argument("--hemicube", type=int, help="hemicube resolution N")
    s.add_argument("--precision", type=int, help="Galerkin degree of precision")
    s.add_argument("--max-edge", type=float)
    s.add_argument("--target-elements", type=int)
    s.add_argument("--mesh-type", choices=["uniform", "discontinuity", "adaptive"])
    s.add_argument("--max-nodes", type=int, help="an adaptive mesh's node budget")
    s.add_argument("--target-error", type=float,
                   help="an adaptive mesh's target indicator (relative)")
    s.add_argument("--seed", type=int)
    s.add_argument("--error", choices=["auto", "none"],
                   help="measure the solution: auto, the EQ 10 error against the default "
                        "reference and the residual estimate; none, the residual only")
    monte_carlo_options(s)
    s.add_argument("--idempotency-key")
    s.add_argument("--wait", action="store_true", help="wait, with progress, until done")
    s.set_defaults(func=cmd_submit)

    s = sub.add_parser("status", parents=[common], help="a job's status")
    s.add_argument("id")
    s.add_argument("--wait", action="store_true")
    s.set_defaults(func=cmd_status)

    s = sub.add_parser("result", parents=[common], help="fetch a job's result document")
    s.add_argument("id")
    s.add_argument("-o", "--output", default="-", help="file (default: standard output)")
    s.add_argument("--no-mesh", action="store_true", help="leave out the geometry")
    s.set_defaults(func=cmd_result)

    s = sub.add_parser("render", parents=[common],
                       help="fetch a job's image or its solved model")
    s.add_argument("id")
    s.add_argument("-o", "--output", required=True,
                   help="the file; its extension (.png, .exr, .glb, .ply) picks the "
                        "format unless --format is given")
    s.add_argument("--format", choices=list(RENDER_FILES), default=None,
                   help="png: tone-mapped camera view; exr: the same in float; "
                        "floor: the floor's radiosity (EXR); glb, ply: the solved model")
    s.set_defaults(func=cmd_render)

    s = sub.add_parser("list", parents=[common], help="list jobs, newest first")
    s.add_argument("--page-size", type=int, default=20)
    s.add_argument("--all", action="store_true", help="every page")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_list)

    s = sub.add_parser("cancel", parents=[common], help="cancel a queued or running job")
    s.add_argument("id")
    s.set_defaults(func=cmd_cancel)

    s = sub.add_parser("sweep", parents=[common], help="submit a grid of configurations and tabulate "
                                     "their times and errors")
    s.add_argument("--scene", default="fig1", help="comma-separated scene names")
    s.add_argument("--degrees", default="0,1,2,3")
    s.add_argument("--methods", default="collocation,galerkin")
    s.add_argument("--hemicube", default="50,100", help="comma-separated N")
    s.add_argument("--max-edge", default="", help="comma-separated edge lengths")
    s.add_argument("--precision", type=int, help="Galerkin precision (default: the "
                                                 "degree's)")
    s.add_argument("--seed", type=int)
    s.add_argument("--error", choices=["auto", "none", "off"], default="auto",
                   help="auto: EQ 10 against the default reference and the residual; "
                        "none: the residual only; off: measure nothing")
    monte_carlo_options(s)
    s.add_argument("-o", "--output", help="CSV file")
    s.set_defaults(func=cmd_sweep)
    return p


def main(argv: Optional[List[str]] = None) -> int:
    args = parser().parse_args(argv)
    client = Client(args.url)
    try:
        return args.func(client, args)
    except ProblemError as e:
        where = f" (at {e.pointer})" if e.pointer else ""
        print(f"femrad-client: {e.message}{where}", file=sys.stderr)
        return EXIT_SERVER if e.status >= 500 else EXIT_REFUSED
    except ServiceUnavailable as e:
        print(f"femrad-client: {e}", file=sys.stderr)
        return EXIT_SERVER
    except TimeoutError as e:
        print(f"femrad-client: {e}", file=sys.stderr)
        return EXIT_TIMEOUT
    except (ValueError, OSError) as e:
        print(f"femrad-client: {e}", file=sys.stderr)
        return EXIT_REFUSED
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `femrad-client list | head`
        return EXIT_OK
