"""The store survives the server (docs/service.md, 'The store' and 'Stopping'): kill -9
and SIGTERM, a second server on the same store, and damaged files left in it.

Usage: test_durability.py BINARY SCHEMA_DIR (see service.py).
"""
import json
import pathlib
import shutil
import subprocess
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import service  # noqa: E402
from service import MEDIUM_JOB, TINY_JOB, Server, ServiceTest, free_store  # noqa: E402

# The store's temporary names start with this (server/src/service/store.cpp).
TEMP_PREFIX = ".tmp"


class Durability(ServiceTest):
    def setUp(self):
        self.store = free_store()

    def tearDown(self):
        shutil.rmtree(self.store, ignore_errors=True)

    def server(self, *args):
        return Server(extra_args=["--workers", "1"] + list(args), data_dir=self.store)

    def job_dir(self, job_id):
        return pathlib.Path(self.store) / "jobs" / job_id

    def snapshot(self, s, job_id, images=True):
        """The status and the raw bytes of the result and images of a finished job (an
        image the scene does not allow is 404 before and after)."""
        out = {"status": s.status(job_id), "result": s.result(job_id).raw}
        if images:
            for image in ("render.exr", "render.png", "floor.exr"):
                r = s.request("GET", f"/v1/jobs/{job_id}/{image}")
                self.assertIn(r.status, (200, 404), f"{image}: {r!r}")
                out[image] = (r.status, r.raw if r.status == 200 else r.body["type"])
        return out

    def assertSameSnapshot(self, after, before, what):
        # Each part on its own, so that one difference does not hide the others.
        for key in before:
            with self.subTest(what=what, part=key):
                if key == "status":
                    for field in before["status"]:
                        self.assertEqual(after["status"].get(field), before["status"][field],
                                         f"{what}: status field {field!r} changed")
                else:
                    self.assertTrue(after[key] == before[key], f"{what}: {key} changed")

    def list_ids(self, s):
        r = s.request("GET", "/v1/jobs?page_size=100")
        self.assertEqual(r.status, 200, r)
        self.schemas.validate_job_list(r.body)
        return [j["id"] for j in r.body["jobs"]]

    # ---- kill -9 -----------------------------------------------------------------

    def test_kill9_keeps_finished_and_requeues_running(self):
        s = self.server()
        with s:
            done = s.submit(dict(TINY_JOB, seed=3)).body["id"]
            s.wait(done, "succeeded")
            before = self.snapshot(s, done)
            long_id = s.submit(MEDIUM_JOB).body["id"]
            queued = [s.submit(dict(TINY_JOB, seed=10 + i)).body["id"] for i in range(3)]
            s.wait_running(long_id)
            for q in queued:
                self.assertEqual(s.status(q)["status"], "queued")
            self.assertEqual(s.kill9(), -9)

            s.restart()
            s.healthy()
            self.assertSameSnapshot(self.snapshot(s, done), before, "the finished job")
            st = s.status(long_id)
            self.assertIn(st["status"], ("queued", "running"), st)
            self.assertIsNone(st["error"])
            self.assertIsNone(st["finished"])
            order = [long_id] + queued
            for job_id in order:
                s.wait(job_id, "succeeded", timeout=60)
                s.result(job_id)
            # Queued again in their original order: started in that order.
            started = [s.status(j)["started"] for j in order]
            self.assertEqual(started, sorted(started), started)
            self.assertEqual(set(self.list_ids(s)), {done, long_id, *queued})
            # The interrupted job's result is the job's result.
            lone = service.run_cli(["solve", str(self.job_file(MEDIUM_JOB)), "--no-mesh"],
                                   timeout=120)
            self.assertEqual(lone.returncode, 0, lone.stderr)
            mine = s.result(long_id, mesh=False).body
            self.assertEqual(json.loads(lone.stdout)["nodes"], mine["nodes"])

    def job_file(self, job):
        path = pathlib.Path(self.store).parent / (pathlib.Path(self.store).name + "-job.json")
        path.write_text(json.dumps(job))
        self.addCleanup(lambda: path.unlink(missing_ok=True))
        return path

    # ---- one server per store ----------------------------------------------------

    def test_second_server_refused(self):
        with self.server() as first:
            job_id = first.submit(TINY_JOB).body["id"]
            first.wait(job_id, "succeeded")
            second = subprocess.run(
                [service.BINARY, "serve", "--port", "0", "--data", self.store],
                stdin=subprocess.DEVNULL, capture_output=True, timeout=20)
            self.assertEqual(second.returncode, 4, second)
            self.assertTrue(second.stderr.strip(), "no message on stderr")
            self.assertNotIn(b"listening", second.stdout)
            # The first is untouched and keeps serving.
            first.healthy()
            self.assertEqual(first.status(job_id)["status"], "succeeded")
            other = first.submit(dict(TINY_JOB, seed=5)).body["id"]
            first.wait(other, "succeeded")
            first.result(job_id)

    def test_bad_options(self):
        for args in (["--port", "-1"], ["--workers", "0"], ["--max-queue", "x"],
                     ["--http-threads", "1"], ["--no-such-option"]):
            with self.subTest(args=args):
                r = subprocess.run([service.BINARY, "serve", "--data", self.store] + args,
                                   stdin=subprocess.DEVNULL, capture_output=True, timeout=20)
                self.assertEqual(r.returncode, 2, r)
                self.assertTrue(r.stderr.strip())

    # ---- SIGTERM -----------------------------------------------------------------

    def test_sigterm_during_solve(self):
        s = self.server()
        with s:
            job_id = s.submit(MEDIUM_JOB).body["id"]
            s.wait_running(job_id)
            t0 = time.monotonic()
            code = s.terminate(timeout=10)
            elapsed = time.monotonic() - t0
            self.assertEqual(code, 0, s.stderr())
            self.assertLess(elapsed, 5.0, f"exited after {elapsed:.1f} s")
            on_disk = json.loads((self.job_dir(job_id) / "status.json").read_text())
            self.schemas.validate_status(on_disk, "status.json")
            self.assertEqual(on_disk["status"], "queued", on_disk)

            s.restart()
            st = s.status(job_id)
            self.assertIn(st["status"], ("queued", "running"), st)
            s.wait(job_id, "succeeded", timeout=60)
            s.result(job_id)

    # ---- damaged stores ----------------------------------------------------------

    def test_damaged_store(self):
        s = self.server()
        with s:
            ids = [s.submit(dict(TINY_JOB, seed=20 + i)).body["id"] for i in range(4)]
            for job_id in ids:
                s.wait(job_id, "succeeded")
            keep, bad_status, bad_result, bad_job = ids
            before = self.snapshot(s, keep)
            original = s.result(bad_result, mesh=False).body
            self.assertEqual(s.terminate(), 0, s.stderr())

            # What a crash can leave behind, and worse.
            (self.job_dir(keep) / (TEMP_PREFIX + ".1.2.3.status.json")).write_text('{"id": ')
            (self.job_dir(keep) / (TEMP_PREFIX + ".1.2.4.result.json")).write_bytes(b"\0" * 10)
            stray_id = "f" * 32
            stray = pathlib.Path(self.store) / "jobs" / (TEMP_PREFIX + ".1.2.5." + stray_id)
            stray.mkdir()
            (stray / "job.json").write_text(json.dumps({"job": TINY_JOB}))
            for name, target in [("status.json", bad_status), ("result.json", bad_result),
                                 ("job.json", bad_job)]:
                path = self.job_dir(target) / name
                data = path.read_bytes()
                path.write_bytes(data[:len(data) // 2])

            s.restart()
            s.healthy()
            self.assertSameSnapshot(self.snapshot(s, keep), before, "an intact job")
            leftovers = [p.name for p in self.job_dir(keep).iterdir()
                         if p.name.startswith(TEMP_PREFIX)]
            self.assertEqual(leftovers, [], "temporary files were not removed")
            self.assertFalse(stray.exists(), "a temporary job directory was not removed")
            listed = self.list_ids(s)
            self.assertNotIn(stray_id, listed)
            self.assertProblem(s.request("GET", "/v1/jobs/" + stray_id), 404, "not-found")

            # A truncated status, and a succeeded job without a readable result, are
            # solved again; the result is the same.
            for job_id in (bad_status, bad_result):
                st = s.wait(job_id, "succeeded", timeout=60)
                self.assertIsNone(st["error"])
                again = s.result(job_id, mesh=False).body
                if job_id == bad_result:
                    self.assertEqual(again["nodes"], original["nodes"])
            # A job whose job.json is gone bad cannot be solved again; whatever the
            # server makes of it, it says so consistently.
            r = s.request("GET", f"/v1/jobs/{bad_job}")
            if r.status == 200:
                self.schemas.validate_status(r.body)
                st = r.body
                if st["status"] in ("queued", "running"):
                    st = s.wait(bad_job, timeout=60)
                self.assertIn(bad_job, listed)
                if st["status"] == "succeeded":
                    s.result(bad_job)
            else:
                self.assertProblem(r, 404, "not-found")
                self.assertNotIn(bad_job, listed)
            s.healthy()
            # And the store takes new work.
            new = s.submit(dict(TINY_JOB, seed=99)).body["id"]
            s.wait(new, "succeeded")


if __name__ == "__main__":
    service.main()
