#!/usr/bin/env python3
"""End-to-end tests of issue 12 through the real binary: `matbench identify` (CLI) and
POST /api/v1/runs/{id}/identify (the server, reusing tests/server's Server helper).

Usage: test_analysis.py --matbench PATH [unittest args, e.g. Identify.test_x]"""
import argparse
import json
import math
import os
import sqlite3
import subprocess
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "server"))
import test_server  # noqa: E402

MATBENCH = None

# domain.md section 2: the built-in dry/wet double-exponential curves, peaks by hand:
# v* = ln(b/a) / (b - a), mu* = c (e^{-a v*} - e^{-b v*}).
CURVES = {"dry": (0.2640, 16.901, 0.6511), "wet": (1.0830, 5.951, 0.4465)}


def peak(a, b, c):
    v = math.log(b / a) / (b - a)
    return c * (math.exp(-a * v) - math.exp(-b * v)), v


def mb(*args, check=True):
    return subprocess.run([MATBENCH, *args], capture_output=True, text=True, timeout=300, check=check)


class Identify(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.db = os.path.join(cls.tmp.name, "h.db")
        cls.csv = os.path.join(cls.tmp.name, "flc.csv")
        out = mb("run", "--strategy", "flc", "--db", cls.db, "--csv", cls.csv, "--json")
        cls.run_id = json.loads(out.stdout)["run_id"]

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_flc_dry_wet_run_identified_within_0_01_mu_and_0_03_m_per_s_and_stored(self):
        out = mb("identify", str(self.run_id), "--db", self.db, "--json")
        res = {r["phase"]: r for r in json.loads(out.stdout)}
        self.assertEqual(list(res), ["dry", "wet", "coast"])
        for ph in ("dry", "wet"):
            r = res[ph]
            self.assertEqual(set(r) - {"t_from", "note"},
                             {"phase", "model", "mu_peak", "v_peak", "rms", "slip_range", "points", "confidence",
                              "warnings"})
            mu, v = peak(*CURVES[ph])
            self.assertAlmostEqual(r["mu_peak"], mu, delta=0.01, msg=ph)
            self.assertAlmostEqual(r["v_peak"], v, delta=0.03, msg=ph)
            self.assertEqual(r["model"]["model"], "double_exponential")
            # FLC visits both sides of the peak (asserted below). With the slip block's
            # accel_fb 0.8 its wet dither spans 0.332-0.387 m/s (0.332-0.395 without), and the
            # identifier says so: the double exponential's far-side parameters rest on the prior.
            # That note is the only warning allowed; the peak itself stays within tolerance.
            self.assertEqual([w for w in r["warnings"] if "undetermined" not in w], [], ph)
            lo, hi = r["slip_range"]
            self.assertLess(lo, v)
            self.assertGreater(hi, v)
            self.assertLess(r["confidence"]["mu_peak"]["lo"], r["mu_peak"])
        self.assertGreater(res["wet"]["t_from"], 40)  # the wetting transient is left out
        self.assertIsNone(res["dry"]["t_from"])
        # The model object is what a sequence takes: a sequence with the identified curves validates.
        seq = json.loads(mb("sequences", "paper-dry-wet").stdout)
        seq["adhesion"] = {"dry": res["dry"]["model"], "wet": res["wet"]["model"]}
        path = os.path.join(self.tmp.name, "identified.json")
        with open(path, "w") as f:
            json.dump(seq, f)
        self.assertEqual(mb("sequences", path, check=False).returncode, 0)
        # Stored with the run.
        con = sqlite3.connect(self.db)
        rows = dict(con.execute("SELECT phase, result FROM identifications WHERE run_id = ?", (self.run_id,)))
        con.close()
        self.assertAlmostEqual(json.loads(rows["dry"])["mu_peak"], res["dry"]["mu_peak"], places=12)

    def test_one_phase_as_one_object_and_the_text_form(self):
        r = json.loads(mb("identify", str(self.run_id), "--db", self.db, "--phase", "dry", "--json").stdout)
        self.assertEqual(r["phase"], "dry")
        txt = mb("identify", str(self.run_id), "--db", self.db, "--phase", "wet", "--model", "table").stdout
        self.assertIn("phase wet: table", txt)
        self.assertIn("peak mu 0.25", txt)

    def test_a_csv_is_identified_by_phase_index(self):
        r = json.loads(mb("identify", self.csv, "--phase", "0", "--model", "polach", "--json").stdout)
        self.assertEqual((r["phase"], r["model"]["model"]), ("0", "polach"))
        self.assertAlmostEqual(r["mu_peak"], 0.600, delta=0.01)  # polach family fitted to the dry curve

    def test_replay_on_the_identified_curves_reproduces_steady_mu_within_0_01(self):
        mb("identify", str(self.run_id), "--db", self.db)
        out = json.loads(mb("replay", str(self.run_id), "--db", self.db, "--strategy", "flc", "--strategy", "pso",
                            "--json").stdout)
        self.assertEqual(out["replaced"][:2], ["phase dry: dry curve", "phase wet: wet curve"])
        ident = {r["phase"]: r for r in json.loads(mb("identify", str(self.run_id), "--db", self.db, "--json").stdout)}
        self.assertEqual(out["sequence"]["adhesion"]["dry"], ident["dry"]["model"])
        self.assertEqual(out["sequence"]["adhesion"]["wet"], ident["wet"]["model"])
        flc, pso = out["results"]
        self.assertEqual((flc["strategy"], flc["status"], pso["strategy"]), ("flc", "completed", "pso"))
        for p in flc["phases"][:2]:
            self.assertAlmostEqual(p["simulated"]["mu_hat"], p["recorded"]["mu_hat"], delta=0.01, msg=p["name"])
            self.assertIsNotNone(p["simulated"]["search_time_s"])
        # compare --from-run: the same twin, every strategy at its defaults; flc equals the replay.
        cmp = json.loads(mb("compare", "--from-run", str(self.run_id), "--db", self.db, "--strategies", "flc,constant",
                            "--json").stdout)
        self.assertEqual(cmp["sequence"], "paper-dry-wet (identified)")
        got = {r["strategy"]: r for r in cmp["results"]}
        self.assertAlmostEqual(got["flc"]["phases"][0]["mu_hat"], flc["phases"][0]["simulated"]["mu_hat"], places=12)
        p = mb("compare", "--from-run", "999", "--db", self.db, check=False)
        self.assertEqual(p.returncode, 1)
        p = mb("replay", str(self.run_id), "--db", self.db, "--strategy", "nope", check=False)
        self.assertEqual(p.returncode, 2)
        self.assertIn("unknown strategy 'nope'", p.stderr)

    def test_bad_input_gives_a_message_and_a_non_zero_exit(self):
        p = mb("identify", str(self.run_id), "--db", self.db, "--phase", "nope", check=False)
        self.assertEqual(p.returncode, 2)
        self.assertIn("phase = 'nope' is not a phase of this run (dry, wet, coast)", p.stderr)
        p = mb("identify", str(self.run_id), "--db", self.db, "--model", "spline", check=False)
        self.assertEqual(p.returncode, 2)
        self.assertIn("--model = 'spline' is not one of double_exponential, polach, table", p.stderr)
        p = mb("identify", "999", "--db", self.db, check=False)
        self.assertEqual(p.returncode, 1)
        self.assertIn("no run 999", p.stderr)
        p = mb("identify", "1", "--db", os.path.join(self.tmp.name, "none.db"), check=False)
        self.assertEqual(p.returncode, 2)
        self.assertIn("no run store", p.stderr)


def no_slip_sequence():
    """2 N*m on the dry curve: the wheel never slips, so nothing to identify."""
    return {"name": "no-slip", "duration_s": 6, "normal_force_N": 450, "roller_speed_rpm": 60,
            "adhesion": {"dry": {"model": "double_exponential", "a": 0.264, "b": 16.901, "c": 0.6511},
                         "wet": {"model": "double_exponential", "a": 1.083, "b": 5.951, "c": 0.4465}},
            "steps": [{"at_s": 0.5, "action": "torque_ramp", "target_Nm": 2, "rate_Nm_per_s": 5, "phase": "hold"}]}


def criteria_sequence():
    """paper-dry-wet with one passing and one failing criterion (FLC, seed 1: dry utilisation
    0.999, wet ripple_pp 0.074, so ripple_pp <= 0.05 fails)."""
    seq = json.loads(mb("sequences", "paper-dry-wet").stdout)
    seq["name"] = "criteria"
    for st in seq["steps"]:
        if st.get("phase") == "dry":
            st["criteria"] = [{"metric": "utilisation", "min": 0.97}]
        if st.get("phase") == "wet":
            st["criteria"] = [{"metric": "ripple_pp", "max": 0.05}]
    return seq


class Verdict(unittest.TestCase):
    def test_passing_and_failing_criteria_in_run_json_the_store_and_the_exit_code(self):
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "c.json")
            with open(path, "w") as f:
                json.dump(criteria_sequence(), f)
            db = os.path.join(tmp, "h.db")
            p = mb("run", "--strategy", "flc", "--sequence", path, "--db", db, "--json", "--specimen", "W7/R2",
                   "--operator", "Ana", "--notes", "first wet test", "--tag", "wet", "--tag", "issue12", check=False)
            self.assertEqual(p.returncode, 4, p.stderr)  # completed, verdict fail
            out = json.loads(p.stdout)
            self.assertEqual(out["verdict"], "fail")
            ph = {x["name"]: x for x in out["phases"]}
            self.assertEqual(ph["dry"]["verdict"], "pass")
            self.assertEqual(ph["dry"]["criteria"],
                             [{"metric": "utilisation", "min": 0.97, "value": ph["dry"]["utilisation"], "verdict": "pass"}])
            self.assertEqual(ph["wet"]["verdict"], "fail")
            self.assertEqual(ph["wet"]["criteria"][0]["value"], ph["wet"]["ripple_pp"])
            self.assertIsNone(ph["coast"]["verdict"])
            self.assertEqual((out["specimen"], out["operator"], out["tags"]), ("W7/R2", "Ana", ["wet", "issue12"]))
            con = sqlite3.connect(db)
            row = con.execute("SELECT verdict, specimen, operator, notes, tags, metrics FROM runs").fetchone()
            con.close()
            self.assertEqual(row[:5], ("fail", "W7/R2", "Ana", "first wet test", '["wet","issue12"]'))
            self.assertEqual(json.loads(row[5]), out["phases"])
            # Without criteria: no verdict, exit 0; a bad criterion: exit 2 naming the field.
            p = mb("run", "--strategy", "constant", "--json", check=False)
            self.assertEqual((p.returncode, json.loads(p.stdout)["verdict"]), (0, None))
            bad = criteria_sequence()
            bad["steps"][0]["criteria"] = [{"metric": "utilisation", "min": "high"}]
            with open(path, "w") as f:
                json.dump(bad, f)
            p = mb("run", "--sequence", path, check=False)
            self.assertEqual(p.returncode, 2)
            self.assertIn("steps[0].criteria[0].min: must be a finite number", p.stderr)


class Api(test_server.ServerCase):

    def fast_run(self, **body):
        req = {"strategy": "flc", "sequence": "paper-dry-wet", "pace": "fast", "seed": 1}
        req.update(body)
        st, r, _ = self.srv.post("/api/v1/runs", req)
        self.assertEqual(st, 201, r)
        return self.srv.wait_final(r["id"], timeout=120)

    def test_identify_endpoint_fits_stores_and_get_run_returns_it(self):
        run = self.fast_run()
        st, r, _ = self.srv.post(f"/api/v1/runs/{run['id']}/identify", {"phase": "dry"})
        self.assertEqual(st, 200, r)
        mu, v = peak(*CURVES["dry"])
        self.assertAlmostEqual(r["mu_peak"], mu, delta=0.01)
        self.assertAlmostEqual(r["v_peak"], v, delta=0.03)
        st, got, _ = self.srv.get(f"/api/v1/runs/{run['id']}")
        self.assertEqual(got["identifications"]["dry"], r)
        # Without a body: every phase, as an array; the CLI on the same store agrees.
        st, all_, _ = self.srv.post(f"/api/v1/runs/{run['id']}/identify", raw=b"")
        self.assertEqual(st, 200, all_)
        self.assertEqual([x["phase"] for x in all_], ["dry", "wet", "coast"])
        self.assertAlmostEqual(all_[0]["mu_peak"], r["mu_peak"], places=12)

    def test_verdicts_record_history_filters_and_notes_edit_over_rest(self):
        run = self.fast_run(sequence=criteria_sequence(), specimen="W7/R2", operator="Ana", notes="n1",
                            tags=["wet", "issue12"])
        self.assertEqual(run["verdict"], "fail")
        ph = {x["name"]: x for x in run["phases"]}
        self.assertEqual((ph["dry"]["verdict"], ph["wet"]["verdict"]), ("pass", "fail"))
        self.assertEqual(ph["wet"]["criteria"][0]["verdict"], "fail")
        self.assertEqual((run["specimen"], run["operator"], run["notes"], run["tags"]),
                         ("W7/R2", "Ana", "n1", ["wet", "issue12"]))
        other = self.fast_run(strategy="constant")  # no criteria: no verdict
        self.assertIsNone(other["verdict"])
        st, h, _ = self.srv.get("/api/v1/runs?verdict=fail")
        self.assertEqual(([r["id"] for r in h["runs"]], h["total"]), ([run["id"]], 1))
        self.assertEqual(h["runs"][0]["verdict"], "fail")
        st, h, _ = self.srv.get("/api/v1/runs?verdict=pass")
        self.assertEqual(h["total"], 0)
        for q in ("w7/r2", "ana", "issue12", "N1"):
            st, h, _ = self.srv.get("/api/v1/runs?q=" + q.replace("/", "%2F"))
            self.assertEqual([r["id"] for r in h["runs"]], [run["id"]], q)
        st, r, _ = self.srv.get("/api/v1/runs?verdict=maybe")
        self.assertEqual((st, r["field"]), (400, "verdict"))
        # Notes are editable after the run, and the edit is kept in its events.
        st, r, _ = self.srv.request("PATCH", f"/api/v1/runs/{run['id']}", {"notes": "wheel re-profiled"})
        self.assertEqual((st, r["notes"]), (200, "wheel re-profiled"))
        st, got, _ = self.srv.get(f"/api/v1/runs/{run['id']}")
        ev = [e for e in got["events"] if e["type"] == "notes_edited"]
        self.assertEqual(ev[-1]["data"], {"old": "n1", "new": "wheel re-profiled"})
        for body, field in [({"specimen": "x"}, "specimen"), ({"notes": 3}, "notes"), ({}, "notes")]:
            st, r, _ = self.srv.request("PATCH", f"/api/v1/runs/{run['id']}", body)
            self.assertEqual((st, r["field"]), (400, field), body)
        st, r, _ = self.srv.request("PATCH", "/api/v1/runs/999", {"notes": "x"})
        self.assertEqual(st, 404)
        for body, field in [({"tags": "wet"}, "tags"), ({"tags": [""]}, "tags[0]"), ({"operator": 5}, "operator"),
                            ({"specimen": "x" * 101}, "specimen")]:
            req = {"strategy": "constant", "sequence": "paper-dry-wet", "pace": "fast"}
            req.update(body)
            st, r, _ = self.srv.post("/api/v1/runs", req)
            self.assertEqual((st, r["field"]), (400, field), body)

    def test_html_report_opens_offline_in_chromium_without_errors_and_its_metrics_equal_get_run(self):
        run = self.fast_run(sequence=criteria_sequence(), specimen="W7 <R2>", operator="Ana", notes="a & b",
                            tags=["wet"])
        st, _, _ = self.srv.post(f"/api/v1/runs/{run['id']}/identify", {})
        self.assertEqual(st, 200)
        st, got, _ = self.srv.get(f"/api/v1/runs/{run['id']}")
        html = os.path.join(self.tmp.name, "report.html")
        p = mb("report", str(run["id"]), "--db", self.srv.db, "--html", html, check=False)
        self.assertEqual(p.returncode, 0, p.stderr)
        with open(html, encoding="utf-8") as f:
            text = f.read()
        for needle in ("<svg", "W7 &lt;R2&gt;", "a &amp; b", 'class="fail"', "identified (double_exponential)"):
            self.assertIn(needle, text)
        for bad in ("<script", "http://", "https://"):  # self-contained, nothing to fetch
            self.assertNotIn(bad, text.replace('xmlns="http://www.w3.org/2000/svg"', ""))
        runj = os.path.join(self.tmp.name, "run.json")
        with open(runj, "w") as f:
            json.dump(got, f)
        web = os.path.join(HERE, "..", "..", "web")
        if not os.path.exists(os.path.join(web, "node_modules", "playwright-core", "package.json")):
            subprocess.run(["npm", "ci", "--no-audit", "--no-fund", "--loglevel=error"], cwd=web, check=True,
                           env={**os.environ, "PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD": "1"}, timeout=300)
        out = subprocess.run(["node", os.path.join(HERE, "report_check.mjs"), html, runj], capture_output=True,
                             text=True, timeout=120)
        self.assertEqual(out.returncode, 0, out.stdout + out.stderr)
        self.assertIn("compared 48 metric values", out.stdout)  # 16 metrics x 3 phases (tracking, recovery_s, probe_share added)
        # Bad input: no such run, not a run id.
        self.assertEqual(mb("report", "999", "--db", self.srv.db, check=False).returncode, 1)
        self.assertEqual(mb("report", "x1", "--db", self.srv.db, check=False).returncode, 2)

    def test_identify_errors_name_the_field(self):
        run = self.fast_run(sequence=no_slip_sequence())
        rid = run["id"]
        for body, status, field in [({"model": "spline"}, 400, "model"), ({"phase": "nope"}, 400, "phase"),
                                    ({"bogus": 1}, 400, "bogus"), ({"phase": "hold"}, 422, "phase")]:
            st, r, _ = self.srv.post(f"/api/v1/runs/{rid}/identify", body)
            self.assertEqual((st, r["field"]), (status, field), r)
        st, r, _ = self.srv.post(f"/api/v1/runs/{rid}/identify", {"phase": "hold"})
        self.assertIn("at least 50 are needed", r["error"])
        st, r, _ = self.srv.post("/api/v1/runs/999/identify", {})
        self.assertEqual((st, r["field"]), (404, "id"))
        st, r, _ = self.srv.get(f"/api/v1/runs/{rid}/identify")
        self.assertEqual(st, 405)
        st, doc, _ = self.srv.get("/api/v1/openapi.json")
        self.assertIn("/runs/{id}/identify", doc["paths"])
        self.assertIn("identifications", doc["components"]["schemas"]["Run"]["allOf"][1]["properties"])


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    args, rest = ap.parse_known_args()
    MATBENCH = os.path.abspath(args.matbench)
    test_server.MATBENCH = MATBENCH
    unittest.main(argv=[sys.argv[0], *rest])
