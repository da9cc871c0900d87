#!/usr/bin/env python3
"""Integration tests of `matbench serve`: the real binary on a free port with a temporary
database, driven over real HTTP (urllib / http.client) and WebSocket (wsclient.py).

Usage: test_server.py --matbench PATH --mat-check PATH [unittest args, e.g. Api.test_x]"""
import argparse
import csv
import http.client
import io
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.error
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from wsclient import HandshakeError, WsClient  # noqa: E402

MATBENCH = None
MAT_CHECK = None
# Latency bounds of the tests multiply by this: scripts/sanitize sets it, since an instrumented
# server answers several times slower (the bounds catch a request held behind others, which
# costs seconds, not a slow build).
TIME_SCALE = float(os.environ.get("MATBENCH_TEST_TIME_SCALE", "1"))
FINAL = {"completed", "aborted", "faulted", "interrupted"}
# Realtime runs use the default simulated rig (its encoder window spans the measured periods).
RT_RIG = {}


class Server:
    """One `matbench serve --port 0 --db DB` process; reads the port from its first line."""

    def __init__(self, db):
        self.db = db
        self.proc = subprocess.Popen([MATBENCH, "serve", "--port", "0", "--db", db],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        if not line.startswith("listening on http://"):
            err = self.proc.stderr.read() if self.proc.poll() is not None else ""
            raise RuntimeError(f"server did not start: {line!r} {err}")
        self.base = line.strip()[len("listening on "):]
        self.port = int(self.base.rsplit(":", 1)[1])

    def request(self, method, path, body=None, raw=None, headers=None):
        """(status, parsed JSON or bytes, headers)."""
        data = raw if raw is not None else (json.dumps(body).encode() if body is not None else None)
        req = urllib.request.Request(self.base + path, data=data, method=method, headers=headers or {})
        if data is not None:
            req.add_header("Content-Type", "application/json")
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                content, status, hdrs = r.read(), r.status, r.headers
        except urllib.error.HTTPError as e:
            content, status, hdrs = e.read(), e.code, e.headers
        if (hdrs.get("Content-Type") or "").startswith("application/json"):
            return status, json.loads(content), hdrs
        return status, content, hdrs

    def get(self, path):
        return self.request("GET", path)

    def post(self, path, body=None, raw=None):
        return self.request("POST", path, body=body, raw=raw)

    def wait_final(self, run_id, timeout=40):
        deadline = time.time() + timeout
        while time.time() < deadline:
            st, run, _ = self.get(f"/api/v1/runs/{run_id}")
            if st == 200 and run["status"] in FINAL:
                return run
            time.sleep(0.05)
        raise AssertionError(f"run {run_id} did not finish in {timeout} s")

    def wait_running(self, run_id, min_t=0.0, timeout=30):
        deadline = time.time() + timeout
        while time.time() < deadline:
            st, s, _ = self.get("/api/v1/status")
            r = s.get("run")
            if r and r["id"] == run_id and r["state"] == "running" and r["t"] >= min_t:
                return s
            time.sleep(0.02)
        st, run, _ = self.get(f"/api/v1/runs/{run_id}")
        raise AssertionError(f"run {run_id} did not reach t >= {min_t} s: last status {json.dumps(s)[:600]}; "
                             f"the run {json.dumps(run)[:600]}")

    def raw_request(self, target, headers="Connection: close\r\n"):
        """GET with the target and header lines sent exactly as given (no client-side
        normalisation), read to the server's close: (status, body bytes)."""
        s = socket.create_connection(("127.0.0.1", self.port), timeout=10)
        s.sendall(f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1:{self.port}\r\n{headers}\r\n".encode())
        data = b""
        while True:
            c = s.recv(65536)
            if not c:
                break
            data += c
        s.close()
        head, _, body = data.partition(b"\r\n\r\n")
        return int(head.split()[1]), body

    def raw_get(self, target):
        return self.raw_request(target)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdout, self.proc.stderr):
            f.close()


class ServerCase(unittest.TestCase):
    """A test case with its own `matbench serve` on a fresh database: self.srv, self.tmp."""

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.srv = Server(os.path.join(self.tmp.name, "s.db"))

    def tearDown(self):
        self.srv.stop()
        self.tmp.cleanup()


def cli_json(*args):
    out = subprocess.run([MATBENCH, *args, "--json"], check=True, capture_output=True, text=True, timeout=120)
    return json.loads(out.stdout)


def assert_numbers_close(tc, a, b, path="", tol=1e-9):
    if isinstance(a, dict):
        tc.assertEqual(set(a), set(b), path)
        for k in a:
            assert_numbers_close(tc, a[k], b[k], f"{path}.{k}", tol)
    elif isinstance(a, list):
        tc.assertEqual(len(a), len(b), path)
        for i, (x, y) in enumerate(zip(a, b)):
            assert_numbers_close(tc, x, y, f"{path}[{i}]", tol)
    elif isinstance(a, float) or isinstance(b, float):
        tc.assertIsNotNone(a, path)
        tc.assertIsNotNone(b, path)
        tc.assertLessEqual(abs(a - b), tol * max(1.0, abs(a), abs(b)), path)
    else:
        tc.assertEqual(a, b, path)


class ServeArgs(unittest.TestCase):
    def test_unknown_option_and_bad_values_exit_non_zero_with_a_message(self):
        for args, needle in [(["--nope"], "unknown option"), (["--port", "70000"], "--port"),
                             (["--port", "abc"], "--port"), (["--bind", "not-an-ip"], "--bind"),
                             (["--rig", "can0"], "--rig"), (["--port"], "needs a value"),
                             (["--web", "/nonexistent/dir"], "--web")]:
            r = subprocess.run([MATBENCH, "serve", *args], capture_output=True, text=True, timeout=10)
            self.assertNotEqual(r.returncode, 0, args)
            self.assertIn(needle, r.stderr, args)
        r = subprocess.run([MATBENCH, "serve", "--help"], capture_output=True, text=True, timeout=10)
        self.assertEqual(r.returncode, 0)
        self.assertIn("--port", r.stdout)


class Api(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="matbench-srv-")
        cls.srv = Server(os.path.join(cls.tmp, "sub", "runs.db"))  # the db directory is created

    @classmethod
    def tearDownClass(cls):
        cls.srv.stop()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def fast_run(self, **body):
        req = {"strategy": "constant", "sequence": "paper-dry-wet", "pace": "fast", "seed": 1}
        req.update(body)
        st, r, _ = self.srv.post("/api/v1/runs", req)
        self.assertEqual(st, 201, r)
        return self.srv.wait_final(r["id"])

    def test_health_status_strategies_sequences_and_openapi_describe_every_path(self):
        st, h, _ = self.srv.get("/api/v1/health")
        self.assertEqual((st, h["ok"]), (200, True))
        st, s, _ = self.srv.get("/api/v1/status")
        self.assertEqual(st, 200)
        self.assertEqual(s["rig"]["kind"], "sim")
        for k in ("p50", "p99", "max"):
            self.assertIn(k, s["loop"]["wake_latency_us"])
        self.assertIn("overruns", s["loop"])
        self.assertIn("recorder_dropped", s["queues"])
        st, strat, _ = self.srv.get("/api/v1/strategies")
        ids = [x["id"] for x in strat["strategies"]]
        self.assertIn("constant", ids)
        for x in strat["strategies"]:
            names = [p["name"] for p in x["params"]]
            self.assertIn("kp", names)  # slip-block parameters are listed with each strategy
            self.assertIn("dob_tau_s", names)  # and the observer's: every name --set accepts
            for p in x["params"]:
                self.assertEqual(set(p) - {"group"}, {"name", "unit", "default", "min", "max", "description"})
        st, seqs, _ = self.srv.get("/api/v1/sequences")
        names = [q["name"] for q in seqs["sequences"]]
        self.assertIn("paper-dry-wet", names)
        self.assertTrue(all("steps" in q for q in seqs["sequences"]))
        st, ok, _ = self.srv.post("/api/v1/sequences/validate", seqs["sequences"][0])
        self.assertEqual((st, ok["ok"]), (200, True))
        st, doc, _ = self.srv.get("/api/v1/openapi.json")
        self.assertEqual(st, 200)
        for p in ["/health", "/status", "/strategies", "/sequences", "/sequences/validate", "/runs",
                  "/runs/{id}", "/runs/{id}/abort", "/runs/{id}/samples", "/estop", "/comparisons",
                  "/comparisons/{id}", "/live", "/openapi.json"]:
            self.assertIn(p, doc["paths"], p)

    def test_fast_paper_dry_wet_run_completes_with_the_metrics_of_matbench_run(self):
        run = self.fast_run()
        self.assertEqual(run["status"], "completed")
        cli = cli_json("run", "--strategy", "constant", "--seed", "1")
        assert_numbers_close(self, run["metrics"], cli["phases"])
        self.assertGreater(run["sample_count"], 70000)

    def test_history_is_newest_first_with_filters_pagination_and_total(self):
        a = self.fast_run(seed=2)
        b = self.fast_run(seed=3, strategy="sg") if self._has("sg") else self.fast_run(seed=3)
        c = self.fast_run(seed=4)
        st, page, _ = self.srv.get("/api/v1/runs?limit=2")
        self.assertEqual(st, 200)
        self.assertEqual(len(page["runs"]), 2)
        self.assertGreaterEqual(page["total"], 3)
        ids = [r["id"] for r in page["runs"]]
        self.assertEqual(ids, sorted(ids, reverse=True))
        self.assertEqual(ids[0], c["id"])
        st, page2, _ = self.srv.get("/api/v1/runs?limit=2&offset=1")
        self.assertEqual(page2["runs"][0]["id"], ids[1])
        st, done, _ = self.srv.get("/api/v1/runs?status=completed&limit=1000")
        self.assertTrue(all(r["status"] == "completed" for r in done["runs"]))
        self.assertEqual(done["total"], len(done["runs"]))
        st, cons, _ = self.srv.get("/api/v1/runs?strategy=constant&limit=1000")
        self.assertTrue(all(r["strategy"] == "constant" for r in cons["runs"]))
        self.assertIn(a["id"], [r["id"] for r in cons["runs"]])
        st, none, _ = self.srv.get("/api/v1/runs?status=interrupted")
        self.assertEqual((none["total"], none["runs"]), (0, []))
        st, one, _ = self.srv.get(f"/api/v1/runs/{b['id']}")
        for k in ("params", "sequence", "status", "metrics", "strategy", "seed", "created_at"):
            self.assertIn(k, one)

    def _has(self, sid):
        return sid in [x["id"] for x in self.srv.get("/api/v1/strategies")[1]["strategies"]]

    def test_exports_in_csv_json_and_mat_read_back(self):
        run = self.fast_run(seed=5)
        rid = run["id"]
        st, hello_channels = 200, None
        t0 = time.time()
        st, body, hdrs = self.srv.get(f"/api/v1/runs/{rid}/samples?format=csv")
        csv_s = time.time() - t0
        self.assertEqual(st, 200)
        self.assertEqual(hdrs.get("Transfer-Encoding"), "chunked")
        text = body.decode()
        meta = [l for l in text.splitlines() if l.startswith("#")]
        self.assertIn("# run_id: %d" % rid, meta)
        self.assertIn("# seed: 5", meta)
        self.assertTrue(any(l.startswith("# units: t=s; state=-") for l in meta), meta)
        rows = list(csv.reader(io.StringIO(text)))[len(meta):]
        header = rows[0]
        self.assertEqual(header[:3], ["t", "state", "phase"])
        data = rows[1:]
        self.assertEqual(len(data), run["sample_count"])
        self.assertTrue(all(len(r) == len(header) for r in data))
        for r in data[:100]:
            for v in r:
                if v != "":
                    float(v)
        ts = [float(r[0]) for r in data]
        self.assertEqual(ts, sorted(ts))
        print(f"\n  CSV export of {len(data)} samples: {csv_s * 1000:.0f} ms (incl. client)", file=sys.stderr)
        # range and decimation
        st, body, _ = self.srv.get(f"/api/v1/runs/{rid}/samples?format=csv&from=10&to=20&every=10")
        sub = list(csv.reader(l for l in io.StringIO(body.decode()) if not l.startswith("#")))[1:]
        self.assertTrue(all(10 <= float(r[0]) <= 20 for r in sub))
        self.assertAlmostEqual(len(sub), 10001 / 10, delta=2)  # 10 s at 1 kHz, every 10th
        # JSON
        st, j, hdrs = self.srv.get(f"/api/v1/runs/{rid}/samples?format=json&every=100")
        self.assertEqual(st, 200)
        self.assertEqual([c["name"] for c in j["channels"]], header)
        self.assertAlmostEqual(len(j["samples"]), len(data) / 100, delta=2)
        # MAT, re-read with matio
        st, mat, hdrs = self.srv.get(f"/api/v1/runs/{rid}/samples?format=mat")
        self.assertEqual(st, 200)
        self.assertTrue(mat[:6] == b"MATLAB" or mat[:8] == b"\x89HDF\r\n\x1a\n" or len(mat) > 512)
        path = os.path.join(self.tmp, "x.mat")
        with open(path, "wb") as f:
            f.write(mat)
        out = subprocess.run([MAT_CHECK, path], check=True, capture_output=True, text=True).stdout
        vars_ = {line.split()[0]: line.split() for line in out.splitlines()[1:]}
        for name in header:
            self.assertIn(name, vars_, out)
            self.assertEqual(int(vars_[name][2]) * int(vars_[name][3]), len(data), name)
        self.assertIn("meta", vars_)
        self.assertAlmostEqual(float(vars_["t"][-1]), ts[-1], places=9)

    def test_every_4xx_names_the_field(self):
        S = self.srv
        cases = [
            ("POST", "/api/v1/runs", None, b"{not json", "body"),
            ("POST", "/api/v1/runs", None, b"[1,2]", "body"),
            ("POST", "/api/v1/runs", {"strategy": "nope", "pace": "fast"}, None, "strategy"),
            ("POST", "/api/v1/runs", {"sequence": "nope", "pace": "fast"}, None, "sequence"),
            ("POST", "/api/v1/runs", {"pace": "sometimes"}, None, "pace"),
            ("POST", "/api/v1/runs", {"pace": "fast", "colour": "red"}, None, "colour"),
            ("POST", "/api/v1/runs", {"pace": "fast", "params": {"no_such_param": 1}}, None, "params.no_such_param"),
            ("POST", "/api/v1/runs", {"pace": "fast", "params": {"kp": -5}}, None, "params.kp"),
            ("POST", "/api/v1/runs", {"pace": "fast", "rig": {"J_W": -1}}, None, "rig.J_W"),
            ("POST", "/api/v1/runs", {"pace": "fast", "seed": -1}, None, "seed"),
            ("POST", "/api/v1/sequences/validate", {"name": "x", "duration_s": -5, "steps": []}, None, None),
            ("POST", "/api/v1/sequences/validate", None, b"nope", "body"),
            ("GET", "/api/v1/runs?limit=0", None, None, "limit"),
            ("GET", "/api/v1/runs?status=done", None, None, "status"),
            ("GET", "/api/v1/runs?bogus=1", None, None, "bogus"),
            ("GET", "/api/v1/runs/999999", None, None, "id"),
            ("GET", "/api/v1/runs/abc", None, None, "id"),
            ("DELETE", "/api/v1/runs/999999", None, None, "id"),
            ("POST", "/api/v1/runs/999999/abort", None, b"", "id"),
            ("GET", "/api/v1/runs/1/samples?format=xls", None, None, "format"),
            ("GET", "/api/v1/runs/1/samples?every=0", None, None, "every"),
            ("GET", "/api/v1/runs/1/samples?from=x", None, None, "from"),
            ("GET", "/api/v1/comparisons/999999", None, None, "id"),
            ("POST", "/api/v1/comparisons", {"strategies": ["nope"]}, None, "strategies[0]"),
            ("POST", "/api/v1/comparisons", {"seeds": 0}, None, "seeds"),
            ("GET", "/api/v1/nothing-here", None, None, "path"),
            ("PUT", "/api/v1/health", None, b"", "method"),
        ]
        for method, path, body, raw, field in cases:
            st, r, _ = S.request(method, path, body=body, raw=raw)
            self.assertTrue(400 <= st < 500, (method, path, st, r))
            self.assertIsInstance(r, dict, (method, path))
            self.assertIn("error", r, (method, path))
            self.assertIn("field", r, (method, path))
            if field is not None:
                self.assertEqual(r["field"], field, (method, path, r))
            else:
                self.assertTrue(r["field"], (method, path, r))
        # body over the 1 MiB limit: refused from the Content-Length, before the body is read
        sk = socket.create_connection(("127.0.0.1", S.port), timeout=10)
        sk.sendall(f"POST /api/v1/runs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                   f"Content-Length: {2 << 20}\r\n\r\n{{".encode())
        data = b""
        while b"}" not in data:
            c = sk.recv(65536)
            if not c:
                break
            data += c
        sk.close()
        head, _, body = data.partition(b"\r\n\r\n")
        self.assertEqual(int(head.split()[1]), 413)
        self.assertEqual(json.loads(body)["field"], "body")

    def test_second_run_while_one_holds_the_rig_is_409_and_delete_rules(self):
        st, r, _ = self.srv.post("/api/v1/runs", {"pace": "realtime", "sequence": "paper-dry-wet", "rig": RT_RIG})
        self.assertEqual(st, 201, r)
        rid = r["id"]
        try:
            st, r2, _ = self.srv.post("/api/v1/runs", {"pace": "fast"})
            self.assertEqual((st, r2["field"]), (409, "rig"))
            st, d, _ = self.srv.request("DELETE", f"/api/v1/runs/{rid}")
            self.assertEqual((st, d["field"]), (409, "id"))
        finally:
            self.srv.post(f"/api/v1/runs/{rid}/abort", raw=b"")
        self.srv.wait_final(rid)
        st, d, _ = self.srv.request("DELETE", f"/api/v1/runs/{rid}")
        self.assertEqual(st, 200)
        st, d, _ = self.srv.get(f"/api/v1/runs/{rid}")
        self.assertEqual(st, 404)

    def test_a_slow_websocket_client_loses_samples_and_is_told_but_gets_every_event(self):
        # A client that stops reading: its socket buffers fill, its bounded samples queue
        # overflows, and the server drops samples for it (counted in "dropped"), but never an
        # event: after it reads again it still gets the state/phase events and run_end.
        ws = WsClient("127.0.0.1", self.srv.port)
        ws.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
        try:
            self.assertEqual(ws.recv_json()["type"], "hello")
            seq = self.srv.get("/api/v1/sequences")[1]["sequences"][0]
            seq = dict(seq, name="slow-client", duration_s=6.0,
                       steps=[x for x in seq["steps"] if x["at_s"] <= 6.0])
            st, r, _ = self.srv.post("/api/v1/runs", {"pace": "realtime", "sequence": seq, "rig": RT_RIG})
            self.assertEqual(st, 201, r)
            rid = r["id"]
            time.sleep(9.0)  # arming (~1.2 s) + 6 s of run, not reading
            dropped, events, end = 0, [], None
            deadline = time.time() + 30
            while time.time() < deadline and end is None:
                m = ws.recv_json()
                self.assertIsNotNone(m)
                if m["type"] == "samples":
                    dropped = max(dropped, m["dropped"])
                elif m["type"] == "event" and m["run"] == rid:
                    events.append(m)
                    if m["event"] == "run_end":
                        end = m
            self.assertIsNotNone(end, "no run_end event")
            self.assertEqual(end["status"], "completed")
            self.assertGreater(dropped, 0, "the stalled client should have lost samples")
            states = [e.get("state") or e.get("name") for e in events if e["event"] == "state"]
            phases = [e for e in events if e["event"] == "phase"]
            self.assertGreaterEqual(len(states), 3, events)  # running, stopping, completed
            self.assertEqual(len(phases), 1, events)  # dry at 5 s
            st, status, _ = self.srv.get("/api/v1/status")
            self.assertGreater(status["live"]["samples_dropped"], 0, status)
        finally:
            ws.close()

    def test_websocket_client_gets_hello_samples_and_run_end_completed(self):
        ws = WsClient("127.0.0.1", self.srv.port)
        try:
            hello = ws.recv_json()
            self.assertEqual(hello["type"], "hello")
            self.assertIn("session", hello)
            self.assertIn("version", hello)
            self.assertEqual(hello["channels"][0], {"name": "t", "unit": "s"})
            self.assertIn("decimation", hello)
            nch = len(hello["channels"])
            st, r, _ = self.srv.post("/api/v1/runs", {"pace": "fast", "seed": 6})
            self.assertEqual(st, 201)
            rid = r["id"]
            samples, events, end = 0, [], None
            deadline = time.time() + 40
            while time.time() < deadline:
                m = ws.recv_json()
                self.assertIsNotNone(m)
                if m["type"] == "samples" and m["run"] == rid:
                    samples += 1
                    self.assertEqual(len(m["columns"]["min"]), nch)
                    self.assertEqual(len(m["columns"]["max"]), nch)
                    self.assertEqual(len(m["t"]), m["n"])
                    self.assertIn("dropped", m)
                    for c in range(nch):
                        for lo, hi in zip(m["columns"]["min"][c], m["columns"]["max"][c]):
                            if lo is not None and hi is not None:
                                self.assertLessEqual(lo, hi)
                elif m["type"] == "event" and m["run"] == rid:
                    events.append(m)
                    if m["event"] == "run_end":
                        end = m
                        break
            self.assertIsNotNone(end, "no run_end event")
            self.assertEqual(end["status"], "completed")
            self.assertGreater(samples, 0)
            # run_end follows the run's last samples: nothing of this run may come after it.
            ws.sock.settimeout(0.5)
            try:
                while True:
                    m = ws.recv_json()
                    if m is None:
                        break
                    self.assertFalse(m["type"] == "samples" and m["run"] == rid, "samples after run_end")
            except (socket.timeout, TimeoutError):
                pass
            kinds = {e["event"] for e in events}
            self.assertIn("state", kinds)
            self.assertIn("phase", kinds)
        finally:
            ws.close()

    def _realtime_then(self, action):
        st, r, _ = self.srv.post("/api/v1/runs", {"pace": "realtime", "seed": 7, "rig": RT_RIG})
        self.assertEqual(st, 201, r)
        rid = r["id"]
        self.srv.wait_running(rid, min_t=7.0)  # torque is on from t = 5 s
        st, ack, _ = action(rid)
        self.assertIn(st, (200, 202), ack)
        run = self.srv.wait_final(rid, timeout=30)
        self.assertEqual(run["status"], "aborted")
        st, j, _ = self.srv.get(f"/api/v1/runs/{rid}/samples?format=json")
        cols = [c["name"] for c in j["channels"]]
        rows = [dict(zip(cols, x)) for x in j["samples"]]
        self.assertEqual(rows[-1]["torque_cmd"], 0.0)
        return run, rows

    def test_abort_ramps_the_torque_down_then_ends_aborted(self):
        run, rows = self._realtime_then(lambda rid: self.srv.post(f"/api/v1/runs/{rid}/abort", raw=b""))
        stopping = [r for r in rows if r["state"] == 3]  # 3 = stopping
        self.assertGreater(len(stopping), 10, "abort goes through the stopping ramp")
        tq = [r["torque_ref"] for r in stopping]
        self.assertTrue(all(b <= a + 1e-9 for a, b in zip(tq, tq[1:])), "the reference only falls")
        # 20 N*m/s stop ramp: from T0 to zero in T0/20 s (+- a few periods)
        duration = stopping[-1]["t"] - stopping[0]["t"]
        self.assertAlmostEqual(duration, tq[0] / 20.0, delta=0.02)
        st, again, _ = self.srv.post(f"/api/v1/runs/{run['id']}/abort", raw=b"")
        self.assertEqual((st, again["field"]), (409, "id"))

    def test_estop_cuts_torque_within_one_period_and_is_idempotent_without_a_run(self):
        run, rows = self._realtime_then(lambda rid: self.srv.post("/api/v1/estop", raw=b""))
        self.assertIn("estop", run["reason"])
        self.assertFalse(any(r["state"] == 3 for r in rows), "e-stop does not ramp")
        last_live = max(i for i, r in enumerate(rows) if r["state"] == 2)
        self.assertGreater(rows[last_live]["torque_cmd"], 1.0, "torque was on")
        self.assertEqual(rows[last_live + 1]["state"], 5)  # aborted in the next period
        self.assertEqual(rows[last_live + 1]["torque_cmd"], 0.0)
        # The e-stop latched the interlock: nothing starts until a reset.
        st, r, _ = self.srv.post("/api/v1/runs", {"pace": "fast", "sequence": "paper-sim"})
        self.assertEqual((st, r["field"]), (409, "interlock"))
        self.assertEqual(self.srv.post("/api/v1/reset", {})[0], 200)
        # After a completed run the rig is idle; an e-stop then still takes it to its safe state.
        st, r, _ = self.srv.post("/api/v1/runs", {"pace": "fast", "sequence": "paper-sim"})
        self.srv.wait_final(r["id"])
        time.sleep(0.05)
        self.assertEqual(self.srv.get("/api/v1/status")[1]["rig"]["state"], "idle")
        for _ in range(2):
            st, r, _ = self.srv.post("/api/v1/estop", raw=b"")
            self.assertEqual((st, r["ok"], r["run"]), (200, True, None))
        time.sleep(0.05)
        st, s, _ = self.srv.get("/api/v1/status")
        self.assertEqual(s["rig"]["state"], "safe_stopped")

    def test_comparison_is_stored_and_equals_matbench_compare(self):
        body = {"strategies": ["constant"], "sequence": "paper-dry-wet", "seeds": 1}
        st, r, _ = self.srv.post("/api/v1/comparisons", body)
        self.assertEqual(st, 201, r)
        st, c, _ = self.srv.get(f"/api/v1/comparisons/{r['id']}")
        self.assertEqual(st, 200)
        cli = cli_json("compare", "--strategies", "constant", "--seeds", "1")
        # The stored comparison has its record, and the run ids it made (the CLI without --db none).
        self.assertEqual((c["id"], c["request"]), (r["id"], body))
        self.assertRegex(c["created_at"], r"^\d{4}-\d\d-\d\dT")
        run_ids = [x.pop("run_ids") for x in c["results"]]
        self.assertEqual(len(run_ids[0]), 1)
        assert_numbers_close(self, c["results"], cli["results"])
        # Its run is in the history with every sample (not a 0-sample record).
        st, run, _ = self.srv.get(f"/api/v1/runs/{run_ids[0][0]}")
        self.assertEqual((st, run["source"]), (200, "comparison"))
        self.assertGreater(run["sample_count"], 75000)
        st, csv_text, _ = self.srv.get(f"/api/v1/runs/{run_ids[0][0]}/samples?format=csv&every=1000")
        self.assertGreater(len([l for l in csv_text.decode().splitlines() if not l.startswith("#")]), 70)

    def test_comparisons_of_labelled_parameter_sets_and_of_stored_runs_list_and_delete(self):
        body = {"strategies": [{"strategy": "sg", "label": "sg-a02", "params": {"alpha": 0.02}},
                               {"strategy": "sg", "label": "sg-a05", "params": {"alpha": 0.05}}],
                "sequence": "paper-sim"}
        st, a, _ = self.srv.post("/api/v1/comparisons", body)
        self.assertEqual(st, 201, a)
        res = a["result"]["results"]
        self.assertEqual([(x["label"], x["params"]["alpha"]) for x in res], [("sg-a02", 0.02), ("sg-a05", 0.05)])
        cli = cli_json("compare", "--strategies", "sg-a02=sg,sg-a05=sg", "--set", "sg-a02.alpha=0.02",
                       "--set", "sg-a05.alpha=0.05", "--sequence", "paper-sim")
        assert_numbers_close(self, [x["phases"] for x in res], [x["phases"] for x in cli["results"]])
        # Per strategy id: {"sg": {...}} applies to sg only.
        st, b, _ = self.srv.post("/api/v1/comparisons", {"strategies": ["constant", "sg"], "sequence": "paper-sim",
                                                         "params": {"sg": {"alpha": 0.05}}})
        self.assertEqual(st, 201, b)
        self.assertEqual(b["result"]["results"][1]["params"]["alpha"], 0.05)
        self.assertNotIn("alpha", b["result"]["results"][0]["params"])
        st, e, _ = self.srv.post("/api/v1/comparisons", {"strategies": ["sg"], "params": {"po": {"alpha": 1}}})
        self.assertEqual((st, e["field"]), (400, "params.po"))
        # Three stored runs by id, side by side.
        ids = [x["run_ids"][0] for x in res] + [b["result"]["results"][0]["run_ids"][0]]
        st, c, _ = self.srv.post("/api/v1/comparisons", {"runs": ids})
        self.assertEqual(st, 201, c)
        self.assertEqual(c["result"]["kind"], "runs")
        self.assertEqual([x["run_id"] for x in c["result"]["results"]], ids)
        self.assertEqual([x["strategy"] for x in c["result"]["results"]], ["sg", "sg", "constant"])
        self.assertEqual(c["result"]["results"][1]["phases"][0]["mu_hat"], res[1]["phases"][0]["mu_hat"])
        for bad, field in (({"runs": [ids[0]]}, "runs"), ({"runs": [ids[0], ids[0]]}, "runs[1]"),
                           ({"runs": [ids[0], 999999]}, "runs[1]"), ({"runs": ids, "seeds": 2}, "seeds")):
            st, e, _ = self.srv.post("/api/v1/comparisons", bad)
            self.assertEqual((st, e["field"]), (400, field), bad)
        # A summary-only comparison says so and makes no runs.
        st, total_before, _ = self.srv.get("/api/v1/runs?limit=1")
        st, so, _ = self.srv.post("/api/v1/comparisons", {"strategies": ["constant"], "sequence": "paper-sim",
                                                          "store_runs": False})
        self.assertEqual((st, so["result"]["summary_only"]), (201, True))
        self.assertNotIn("run_ids", so["result"]["results"][0])
        st, total_after, _ = self.srv.get("/api/v1/runs?limit=1")
        self.assertEqual(total_after["total"], total_before["total"])
        # List (newest first) and delete.
        st, lst, _ = self.srv.get("/api/v1/comparisons?limit=1000")
        self.assertEqual(st, 200)
        got = [x["id"] for x in lst["comparisons"]]
        self.assertEqual(got[:4], [so["id"], c["id"], b["id"], a["id"]])
        item = next(x for x in lst["comparisons"] if x["id"] == a["id"])
        self.assertEqual((item["labels"], item["request"]), (["sg-a02", "sg-a05"], body))
        st, d, _ = self.srv.request("DELETE", f"/api/v1/comparisons/{c['id']}")
        self.assertEqual((st, d), (200, {"deleted": c["id"]}))
        st, _, _ = self.srv.get(f"/api/v1/comparisons/{c['id']}")
        self.assertEqual(st, 404)
        st, _, _ = self.srv.request("DELETE", f"/api/v1/comparisons/{c['id']}")
        self.assertEqual(st, 404)
        st, run, _ = self.srv.get(f"/api/v1/runs/{ids[0]}")  # its runs stay
        self.assertEqual(st, 200)

    def test_presets_are_listed_taken_by_runs_and_comparisons_and_bad_ones_name_the_field(self):
        st, r, _ = self.srv.get("/api/v1/strategies")
        self.assertEqual(st, 200)
        by_id = {s["id"]: s for s in r["strategies"]}
        for sid, s in by_id.items():
            self.assertEqual(s["presets"][0], {"name": "default", "description": s["presets"][0]["description"],
                                               "values": {}}, sid)
        self.assertEqual([p["name"] for p in by_id["es"]["presets"]], ["default"])
        paper = by_id["flc"]["presets"][1]
        self.assertEqual(paper["name"], "paper")
        self.assertEqual(paper["values"]["probe_mps"], 0.0)
        self.assertEqual(paper["values"]["rule_table"], 0.0)
        # A run with the preset, one value overridden on top.
        st, run, _ = self.srv.post("/api/v1/runs", {"strategy": "flc", "preset": "paper", "sequence": "paper-sim",
                                                    "pace": "fast", "params": {"k_slip": 26}})
        self.assertEqual(st, 201, run)
        done = self.srv.wait_final(run["id"])
        self.assertEqual(done["status"], "completed")
        self.assertEqual(done["params"]["rule_table"], 0.0)
        self.assertEqual(done["params"]["k_slip"], 26.0)
        # A comparison: without strategies, paper compares the paper's five.
        st, c, _ = self.srv.post("/api/v1/comparisons", {"preset": "paper", "sequence": "paper-sim"})
        self.assertEqual(st, 201, c)
        self.assertEqual([x["strategy"] for x in c["result"]["results"]], ["constant", "po", "sg", "flc", "pso"])
        self.assertEqual({x["preset"] for x in c["result"]["results"]}, {"paper"})
        for body, field in [({"strategy": "flc", "preset": "fastest", "pace": "fast"}, "preset"),
                            ({"strategy": "es", "preset": "paper", "pace": "fast"}, "preset")]:
            st, e, _ = self.srv.post("/api/v1/runs", body)
            self.assertEqual((st, e["field"]), (400, field), e)
        for body in ({"preset": "fastest"}, {"preset": "paper", "strategies": ["flc", "es"]}, {"preset": 3}):
            st, e, _ = self.srv.post("/api/v1/comparisons", body)
            self.assertEqual((st, e["field"]), (400, "preset"), (body, e))
        st, e, _ = self.srv.post("/api/v1/runs", {"strategy": "constant", "pace": "fast", "v_slip_ref_table":
                                                  {"train_speed_mps": [0, 1, 1], "v_slip_ref_mps": [1, 1, 1]}})
        self.assertEqual((st, e["field"]), (400, "v_slip_ref_table.train_speed_mps[2]"), e)

    def test_origin_rejected_with_403_unless_it_is_the_consoles_own(self):
        for origin in ("http://evil.example", "null", "http://127.0.0.2.evil.example:1"):
            with self.assertRaises(HandshakeError) as e:
                WsClient("127.0.0.1", self.srv.port, origin=origin)
            self.assertEqual(e.exception.status, 403, origin)
        # Exactly the console's own origin (the Host the client used): another localhost port
        # or name is another site.
        for origin in (f"http://localhost:{self.srv.port}", f"http://127.0.0.1:{self.srv.port + 1}"):
            with self.assertRaises(HandshakeError) as e:
                WsClient("127.0.0.1", self.srv.port, origin=origin)
            self.assertEqual(e.exception.status, 403, origin)
        for origin in (f"http://127.0.0.1:{self.srv.port}", None):
            ws = WsClient("127.0.0.1", self.srv.port, origin=origin)
            self.assertEqual(ws.recv_json()["type"], "hello")
            ws.close()

    def test_cross_site_requests_cannot_start_abort_or_delete_runs(self):
        def send(method, path, body, headers):
            c = http.client.HTTPConnection("127.0.0.1", self.srv.port, timeout=30)
            c.request(method, path, body=body, headers=headers)
            r = c.getresponse()
            data = r.read()
            c.close()
            return r.status, (json.loads(data) if data else None)
        body = json.dumps({"strategy": "constant", "sequence": "paper-sim", "pace": "fast"})
        # A page on another site: refused whatever the content type.
        for ct in ("application/json", "text/plain"):
            st, r = send("POST", "/api/v1/runs", body, {"Origin": "http://evil.example", "Content-Type": ct})
            self.assertEqual(st, 403, ct)
            self.assertEqual(r["field"], "Origin")
        for method, path in (("POST", "/api/v1/estop"), ("DELETE", "/api/v1/runs/1"), ("POST", "/api/v1/runs/1/abort")):
            st, r = send(method, path, None, {"Origin": "http://evil.example"})
            self.assertEqual(st, 403, path)
        # A "simple" cross-origin-capable body type without Origin (e.g. a proxy stripped it): 415.
        st, r = send("POST", "/api/v1/runs", body, {"Content-Type": "text/plain"})
        self.assertEqual(st, 415)
        self.assertEqual(r["field"], "Content-Type")
        # Reading stays open to any origin.
        st, _ = send("GET", "/api/v1/health", None, {"Origin": "http://evil.example"})
        self.assertEqual(st, 200)
        # The console's own origin with JSON works.
        st, r = send("POST", "/api/v1/runs", body,
                     {"Origin": f"http://127.0.0.1:{self.srv.port}", "Content-Type": "application/json"})
        self.assertEqual(st, 201, r)
        self.srv.wait_final(r["id"])

    def test_path_escape_is_rejected_raw_and_encoded(self):
        for target in ["/../../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "/..%2f..%2fetc%2fpasswd",
                       "/%2E%2E%2F%2E%2E%2Fetc%2Fpasswd", "/.%2e/.%2e/etc/passwd", "/%252e%252e/etc/passwd",
                       "/..\\..\\etc\\passwd", "/static/../../../etc/passwd", "/api/v1/../../etc/passwd",
                       "//etc/passwd", "/%00/etc/passwd"]:
            st, body = self.srv.raw_get(target)
            self.assertIn(st, (400, 404), target)
            self.assertNotIn(b"root:", body, target)


class Crash(unittest.TestCase):
    def test_kill9_during_realtime_run_then_restart_marks_it_interrupted_with_samples(self):
        tmp = tempfile.mkdtemp(prefix="matbench-crash-")
        db = os.path.join(tmp, "runs.db")
        srv = Server(db)
        try:
            st, r, _ = srv.post("/api/v1/runs", {"pace": "realtime", "seed": 8, "rig": RT_RIG})
            self.assertEqual(st, 201)
            rid = r["id"]
            srv.wait_running(rid, min_t=1.5)
            time.sleep(0.3)  # > one recorder batch
            srv.proc.kill()
            srv.proc.wait()
        finally:
            srv.stop()
        srv2 = Server(db)
        try:
            st, run, _ = srv2.get(f"/api/v1/runs/{rid}")
            self.assertEqual((st, run["status"]), (200, "interrupted"))
            st, body, _ = srv2.get(f"/api/v1/runs/{rid}/samples?format=csv")
            rows = list(csv.reader(l for l in io.StringIO(body.decode()) if not l.startswith("#")))[1:]
            self.assertGreater(len(rows), 1000)  # 1.5 s at 1 kHz were committed before the kill
            st, lst, _ = srv2.get("/api/v1/runs?status=interrupted")
            self.assertIn(rid, [x["id"] for x in lst["runs"]])
        finally:
            srv2.stop()
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    ap.add_argument("--mat-check", required=True)
    args, rest = ap.parse_known_args()
    MATBENCH, MAT_CHECK = os.path.abspath(args.matbench), os.path.abspath(args.mat_check)
    unittest.main(argv=[sys.argv[0], "-v", *rest])
