"""Jobs run through MPI (`femrad serve --mpi "mpirun -np 2 ..."`, docs/cluster.md): the
same result, files, progress, cancellation and durability as a job solved in the server,
and a failed process fails the job with a clear error instead of hanging it.

Usage: test_mpi.py BINARY SCHEMA_DIR (see service.py). Skipped (77) without mpirun or
without MPI in the binary.
"""
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import service  # noqa: E402
from service import LONG_JOB, SMALL_JOB, Server, ServiceTest, free_store  # noqa: E402

MPIRUN = shutil.which("mpirun")


def launch_command():
    cmd = f"{MPIRUN} -np 2 --oversubscribe"
    if os.geteuid() == 0:
        cmd += " --allow-run-as-root"
    return cmd


def solver_processes():
    """Pids of `femrad solve` processes started for this store's jobs."""
    out = subprocess.run(["pgrep", "-f", "femrad solve .*\\.tmp\\.launch"],
                         capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def wait_gone(timeout=30):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not solver_processes():
            return True
        time.sleep(0.1)
    return False


class Mpi(ServiceTest):
    def setUp(self):
        self.store = free_store()

    def tearDown(self):
        shutil.rmtree(self.store, ignore_errors=True)

    def server(self):
        return Server(extra_args=["--workers", "1", "--mpi", launch_command()],
                      data_dir=self.store)

    def test_result_files_and_progress_as_local(self):
        job = dict(SMALL_JOB, solver={"tolerance": 1e-10})
        with Server(extra_args=["--workers", "1"]) as local:
            jid = local.submit(job).body["id"]
            local.wait(jid, "succeeded")
            here = local.result(jid).body
        with self.server() as s:
            seen = set()
            jid = s.submit(job).body["id"]
            st = s.wait(jid, "succeeded", timeout=120,
                        on_status=lambda st: seen.add(st["progress"]["phase"]))
            self.assertTrue({"form_factors", "solve", "done"} & seen, seen)
            there = s.result(jid).body
            self.assertEqual(there["cluster"]["processes"], 2)
            self.assertNotIn("cluster", here)
            a = [c for n in here["nodes"]["radiosity"] for c in n]
            b = [c for n in there["nodes"]["radiosity"] for c in n]
            self.assertEqual(len(a), len(b))
            worst = max(abs(x - y) for x, y in zip(a, b)) / max(abs(x) for x in a)
            self.assertLess(worst, 1e-7)
            self.assertEqual(here["counts"]["k_nonzeros"], there["counts"]["k_nonzeros"])
            for name in ("render.png", "render.exr", "floor.exr", "model.glb", "model.ply"):
                r = s.request("GET", f"/v1/jobs/{jid}/{name}")
                self.assertEqual(r.status, 200, f"{name}: {r!r}")
            light = s.result(jid, mesh=False).body
            self.assertNotIn("elements", light)
            self.assertEqual(st["status"], "succeeded")
            # Nothing of the launch is left in the job's directory.
            left = [p.name for p in (pathlib.Path(self.store) / "jobs" / jid).iterdir()
                    if p.name.startswith(".tmp")]
            self.assertEqual(left, [])

    def test_adaptive_rounds_in_the_progress(self):
        """An adaptive job launched through MPI reports its rounds ({"round": [k, R]}
        lines) as a local one does, and its result has every round."""
        job = {"scene": "cornell",
               "mesh": {"type": "adaptive", "start": "uniform", "max_edge": 90,
                        "max_rounds": 3, "target_error": 1e-6, "fraction": 0.5},
               "hemicube": {"resolution": 32}}
        with self.server() as s:
            seen = []
            jid = s.submit(job).body["id"]
            final = s.wait(jid, "succeeded", timeout=120, interval=0.01,
                           on_status=lambda st: seen.append(st["progress"]))
            result = s.result(jid, mesh=False).body
        self.assertEqual(len(result["adaptive"]["rounds"]), 3)
        self.assertEqual(result["cluster"]["processes"], 2)
        rounds = [p["round"] for p in seen if p["round"] is not None]
        self.assertTrue(rounds, seen)
        self.assertEqual(rounds, sorted(rounds))
        self.assertTrue(all(p["rounds"] == 3 for p in seen if p["round"] is not None))
        self.assertEqual(final["progress"]["round"], 2)
        fractions = [p["fraction"] for p in seen]
        self.assertEqual(fractions, sorted(fractions))

    def test_refused_at_its_field(self):
        with self.server() as s:
            # Valid for admission, refused by the engine on more than one process.
            jid = s.submit({"scene": "fig1", "method": "galerkin",
                            "mesh": {"target_elements": 40},
                            "solver": {"kind": "mass-iteration"}}).body["id"]
            st = s.wait(jid, "failed", timeout=60)
            self.assertEqual(st["error"]["type"], service.PROBLEM_PREFIX + "engine-error")
            self.assertEqual(st["error"].get("pointer"), "/solver/kind", st["error"])

    def test_real_mesh_held_to_the_limits(self):
        # Admitted on its estimated 1,976 elements, the discontinuity mesh has 2,877:
        # the launched job's "meshed" line is held to --max-elements as a local job is.
        job = {"scene": "cornell", "mesh": {"type": "discontinuity", "max_edge": 100},
               "hemicube": {"resolution": 16}}
        errors = []
        for args in (["--workers", "1"], ["--workers", "1", "--mpi", launch_command()]):
            with Server(extra_args=args + ["--max-elements", "2500"]) as s:
                jid = s.submit(job).body["id"]
                st = s.wait(jid, "failed", timeout=120)
                errors.append(st["error"])
        local, launched = errors
        self.assertIn("max-elements", local["detail"])
        self.assertEqual(launched, local)
        self.assertTrue(wait_gone())

    def test_cancel_ends_every_process(self):
        with self.server() as s:
            jid = s.submit(LONG_JOB).body["id"]
            s.wait_running(jid, hemicubes=1, timeout=60)
            self.assertTrue(solver_processes(), "the launched processes run")
            r = s.request("POST", f"/v1/jobs/{jid}:cancel")
            self.assertIn(r.status, (200, 202), r)
            st = s.wait(jid, "cancelled", timeout=30)
            self.assertEqual(st["status"], "cancelled")
            self.assertTrue(wait_gone(), f"processes left: {solver_processes()}")
            # The server goes on: the next job succeeds.
            jid2 = s.submit(SMALL_JOB).body["id"]
            s.wait(jid2, "succeeded", timeout=120)

    def test_a_killed_process_fails_the_job(self):
        with self.server() as s:
            jid = s.submit(LONG_JOB).body["id"]
            s.wait_running(jid, hemicubes=1, timeout=60)
            pids = solver_processes()
            self.assertTrue(pids)
            os.kill(pids[-1], signal.SIGKILL)
            st = s.wait(jid, "failed", timeout=60)
            self.assertEqual(st["error"]["type"], service.PROBLEM_PREFIX + "engine-error")
            self.assertIn("femrad solve` ended", st["error"]["detail"])
            print("\n  the failed job's error:", st["error"]["detail"][:400])
            self.assertTrue(wait_gone(), f"processes left: {solver_processes()}")
            r = s.request("GET", f"/v1/jobs/{jid}/result")
            self.assertProblem(r, 409, "not-ready")
            jid2 = s.submit(SMALL_JOB).body["id"]
            s.wait(jid2, "succeeded", timeout=120)

    def test_stopped_server_solves_it_on_the_next_start(self):
        s = self.server()
        with s:
            jid = s.submit(LONG_JOB).body["id"]
            s.wait_running(jid, hemicubes=1, timeout=60)
            s.terminate()
            self.assertTrue(wait_gone(), f"processes left: {solver_processes()}")
            st = json.loads((pathlib.Path(self.store) / "jobs" / jid /
                             "status.json").read_text())
            self.assertEqual(st["status"], "queued")
            s.restart()
            s.wait_running(jid, hemicubes=1, timeout=60)
            r = s.request("POST", f"/v1/jobs/{jid}:cancel")
            self.assertIn(r.status, (200, 202), r)
            s.wait(jid, "cancelled", timeout=30)
            self.assertTrue(wait_gone())


if __name__ == "__main__":
    if not MPIRUN:
        print("skipped: mpirun is not installed (Debian: openmpi-bin)")
        sys.exit(service.SKIP)
    service.main()
