#!/usr/bin/env python3
"""REST of issues 11 and 12 that the browser uses: GET /runs/{id}/report (the HTML test report),
GET /sweeps and /sweeps/{id} (the sweeps `matbench sweep collect --db` stored), and the
hardened body parser the identify/notes endpoints now share with the rest of the API.

Usage: test_rest_analysis.py --matbench PATH [unittest args, e.g. Report.test_x]"""
import argparse
import html
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import test_server  # noqa: E402

MATBENCH = None

def criteria_sequence():
    """paper-dry-wet with a passing and a failing criterion (FLC, seed 1: dry utilisation 0.999,
    wet ripple_pp 0.074, so ripple_pp <= 0.05 fails), as tests/analysis uses it."""
    seq = json.loads(subprocess.run([MATBENCH, "sequences", "paper-dry-wet"], check=True, capture_output=True,
                                    text=True).stdout)
    seq["name"] = "criteria"
    for step in seq["steps"]:
        if step.get("phase") == "dry":
            step["criteria"] = [{"metric": "utilisation", "min": 0.97}]
        elif step.get("phase") == "wet":
            step["criteria"] = [{"metric": "ripple_pp", "max": 0.05}]
    return seq


class Report(test_server.ServerCase):

    def test_report_is_self_contained_html_whose_metrics_equal_get_run_and_matbench_report(self):
        st, r, _ = self.srv.post("/api/v1/runs", {"strategy": "flc", "sequence": criteria_sequence(), "pace": "fast",
                                                  "seed": 1, "specimen": "W1 <R1>", "notes": "a & b"})
        self.assertEqual(st, 201, r)
        run = self.srv.wait_final(r["id"], timeout=120)
        self.assertEqual(run["verdict"], "fail")
        st, body, hdrs = self.srv.get(f"/api/v1/runs/{run['id']}/report")
        self.assertEqual(st, 200, body)
        self.assertTrue(hdrs["Content-Type"].startswith("text/html"), hdrs["Content-Type"])
        self.assertIn("default-src 'none'", hdrs["Content-Security-Policy"])
        self.assertIn(f'filename="report-{run["id"]}.html"', hdrs["Content-Disposition"])
        text = body.decode()
        self.assertIn("<svg", text)
        self.assertIn("W1 &lt;R1&gt;", text)
        self.assertNotIn("<script", text)
        # Every metric cell carries the full-precision value: equal to GET /runs/{id}.
        cells = {(html.unescape(p), m): v for p, m, v in
                 re.findall(r'data-phase="([^"]*)" data-metric="([^"]*)" data-value="([^"]*)"', text)}
        compared = 0
        for ph in run["phases"]:
            for k, v in ph.items():
                if k in ("name", "verdict", "criteria"):
                    continue
                got = cells[(ph["name"], k)]
                self.assertEqual(None if got == "null" else float(got), v, f"{ph['name']}.{k}")
                compared += 1
        self.assertGreaterEqual(compared, 3 * 15)
        # The same document as the CLI writes from the same store.
        out = os.path.join(self.tmp.name, "cli.html")
        subprocess.run([MATBENCH, "report", str(run["id"]), "--db", self.srv.db, "--html", out], check=True,
                       capture_output=True)
        with open(out, encoding="utf-8") as f:
            self.assertEqual(f.read(), text)

    def test_report_errors_name_the_field(self):
        st, r, _ = self.srv.get("/api/v1/runs/999/report")
        self.assertEqual((st, r["field"]), (404, "id"))
        st, r, _ = self.srv.get("/api/v1/runs/x/report")
        self.assertEqual((st, r["field"]), (400, "id"))
        st, r, _ = self.srv.post("/api/v1/runs/1/report", {})
        self.assertEqual((st, r["field"]), (405, "method"))
        # An active run has no report yet.
        st, r, _ = self.srv.post("/api/v1/runs", {"strategy": "constant", "sequence": "paper-dry-wet",
                                                  "pace": "realtime"})
        self.assertEqual(st, 201, r)
        self.srv.wait_running(r["id"], min_t=0.1)
        st, e, _ = self.srv.get(f"/api/v1/runs/{r['id']}/report")
        self.assertEqual((st, e["field"]), (409, "id"), e)
        self.srv.post(f"/api/v1/runs/{r['id']}/abort", {})
        self.srv.wait_final(r["id"])
        st, _, _ = self.srv.get(f"/api/v1/runs/{r['id']}/report")
        self.assertEqual(st, 200)
        st, doc, _ = self.srv.get("/api/v1/openapi.json")
        for p in ("/runs/{id}/report", "/sweeps", "/sweeps/{id}"):
            self.assertIn(p, doc["paths"])

    def test_identify_and_notes_bodies_go_through_the_shared_parser(self):
        # Nested deeper than 32 levels: refused while parsing, as on every other endpoint.
        deep = b'{"phase":' + b"[" * 40 + b"]" * 40 + b"}"
        for method, path in (("POST", "/api/v1/runs/1/identify"), ("PATCH", "/api/v1/runs/1")):
            st, r, _ = self.srv.request(method, path, raw=deep)
            self.assertEqual((st, r["field"]), (400, "body"), r)
            self.assertIn("nested deeper than 32 levels", r["error"])
            st, r, _ = self.srv.request(method, path, raw=b"[1]")
            self.assertEqual((st, r["error"]), (400, "the body must be a JSON object"))


SPEC = {"strategies": ["po", "flc"], "params": {"kp": [6, 9]}, "sampling": "grid", "sequences": ["paper-sim"],
        "seeds": [1, 2]}


class Sweeps(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.db = os.path.join(cls.tmp.name, "s.db")
        spec = os.path.join(cls.tmp.name, "spec.json")
        with open(spec, "w") as f:
            json.dump(SPEC, f)
        cls.dir = os.path.join(cls.tmp.name, "sw")
        subprocess.run([MATBENCH, "sweep", "run", spec, "--out", cls.dir, "--db", cls.db, "--jobs", "2", "--quiet"],
                       check=True, capture_output=True, timeout=300)
        with open(os.path.join(cls.dir, "results.jsonl")) as f:
            cls.results = {j["job"]: j for j in map(json.loads, f)}
        cls.srv = test_server.Server(cls.db)

    @classmethod
    def tearDownClass(cls):
        cls.srv.stop()
        cls.tmp.cleanup()

    def test_the_stored_sweep_is_listed_and_each_job_links_its_run_and_metrics(self):
        st, lst, _ = self.srv.get("/api/v1/sweeps")
        self.assertEqual(st, 200, lst)
        self.assertEqual((lst["total"], lst["limit"], lst["offset"]), (1, 50, 0))
        s = lst["sweeps"][0]
        self.assertEqual((s["jobs"], s["results"], s["missing"]), (8, 8, 0))  # 2 strategies x 2 kp x 2 seeds
        self.assertEqual(s["spec"]["strategies"], ["po", "flc"])
        self.assertEqual(s["dir"], os.path.abspath(self.dir))
        st, sw, _ = self.srv.get(f"/api/v1/sweeps/{s['id']}")
        self.assertEqual(st, 200, sw)
        self.assertEqual({k: sw[k] for k in s}, s)
        self.assertEqual([p["job"] for p in sw["points"]], list(range(8)))
        for p in sw["points"]:
            res = self.results[p["job"]]
            self.assertEqual((p["strategy"], p["seed"], p["sequence_name"], p["status"]),
                             (res["strategy"], res["seed"], "paper-sim", res["status"]))
            self.assertEqual(p["params"], res["params"])
            self.assertEqual(p["phases"], res["phases"])
            st, run, _ = self.srv.get(f"/api/v1/runs/{p['run_id']}")
            self.assertEqual((st, run["source"], run["phases"]), (200, "sweep", p["phases"]))
        self.assertEqual(sorted({p["params"]["kp"] for p in sw["points"]}), [6, 9])

    def test_sweep_errors_name_the_field_and_paging_is_bounded(self):
        for q, field in (("limit=0", "limit"), ("limit=1001", "limit"), ("offset=-1", "offset"), ("bogus=1", "bogus")):
            st, r, _ = self.srv.get("/api/v1/sweeps?" + q)
            self.assertEqual((st, r["field"]), (400, field), q)
        st, r, _ = self.srv.get("/api/v1/sweeps?offset=1")
        self.assertEqual((st, r["sweeps"], r["total"]), (200, [], 1))
        st, r, _ = self.srv.get("/api/v1/sweeps/99")
        self.assertEqual((st, r["field"]), (404, "id"))
        st, r, _ = self.srv.get("/api/v1/sweeps/abc")
        self.assertEqual((st, r["field"]), (400, "id"))
        st, r, _ = self.srv.get("/api/v1/sweeps/1/points")
        self.assertEqual((st, r["field"]), (404, "path"))
        st, r, _ = self.srv.request("DELETE", "/api/v1/sweeps/1")
        self.assertEqual((st, r["field"]), (405, "method"))


# 5 strategies x 4 points x 6 seeds of the 75 s run: several seconds on one job slot here.
RUNNING_SPEC = {"strategies": ["po", "sg", "es", "constant", "flc"], "params": {"kp": [6, 7, 8, 9]}, "sampling": "grid",
                "sequences": ["paper-dry-wet"], "seeds": [1, 2, 3, 4, 5, 6]}


class RunningSweep(unittest.TestCase):
    """`sweep run --db` on the database a server serves (schema v6): the sweep is listed from its
    start, status running, its jobs done growing and an ETA once a job is done; done when collected."""

    def test_a_running_sweep_is_listed_with_a_growing_done_count_and_an_eta_then_done(self):
        with tempfile.TemporaryDirectory() as tmp:
            db = os.path.join(tmp, "r.db")
            spec = os.path.join(tmp, "spec.json")
            with open(spec, "w") as f:
                json.dump(RUNNING_SPEC, f)
            srv = test_server.Server(db)
            try:
                sweep = subprocess.Popen([MATBENCH, "sweep", "run", spec, "--out", os.path.join(tmp, "sw"), "--db", db,
                                          "--jobs", "1", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                seen = []  # (status, done, eta_s) of each poll while the CLI runs
                while sweep.poll() is None:
                    st, lst, _ = srv.get("/api/v1/sweeps")
                    self.assertEqual(st, 200, lst)
                    if lst["sweeps"]:
                        s = lst["sweeps"][0]
                        seen.append((s["status"], s["done"], s["eta_s"]))
                    time.sleep(0.05)
                out, err = sweep.communicate()
                self.assertEqual(sweep.returncode, 0, err)
                running = [x for x in seen if x[0] == "running"]
                self.assertTrue(running, f"never listed as running: {seen[:5]}")
                dones = [d for _, d, _ in running]
                self.assertEqual(dones, sorted(dones), "jobs done went back")
                self.assertGreaterEqual(len(set(dones)), 2, f"done count did not grow while running: {sorted(set(dones))}")
                # The row stays "running" until collect has stored the results, so the last polls
                # may see all 120 done while it still runs.
                self.assertTrue(all(0 <= d <= 120 for d in dones), dones)
                self.assertLess(dones[0], 120, "the first poll already saw every job done")
                # ETA: null before the first job is done, a number of seconds after
                self.assertTrue(all((eta is None) == (d == 0) for _, d, eta in running), running)
                self.assertTrue(all(eta is None or eta >= 0 for _, _, eta in running), running)
                st, lst, _ = srv.get("/api/v1/sweeps")
                self.assertEqual(lst["total"], 1, "collect added a second row instead of completing the first")
                s = lst["sweeps"][0]
                self.assertEqual((s["status"], s["jobs"], s["done"], s["results"], s["missing"], s["eta_s"]),
                                 ("done", 120, 120, 120, 0, None))
                self.assertLessEqual(s["started_at"], s["updated_at"])
                st, sw, _ = srv.get(f"/api/v1/sweeps/{s['id']}")
                self.assertEqual((st, len(sw["points"])), (200, 120))
            finally:
                srv.stop()


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    args, rest = ap.parse_known_args()
    MATBENCH = os.path.abspath(args.matbench)
    test_server.MATBENCH = MATBENCH
    unittest.main(argv=[sys.argv[0], *rest])
