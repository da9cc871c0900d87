#!/usr/bin/env python3
"""Regression tests of the reliability/security audit (issue 9, findings 1-7) against the real
`matbench serve`: each test reproduces a finding as the auditors described it and fails on the
code before the fix.

Usage: test_safety.py --matbench PATH [unittest args, e.g. Safety.test_x]"""
import argparse
import base64
import http.client
import json
import os
import resource
import shutil
import socket
import sqlite3
import ssl
import subprocess
import sys
import tempfile
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import test_server  # noqa: E402
from test_server import FINAL, Server  # noqa: E402
from wsclient import HandshakeError, WsClient  # noqa: E402


class ServerWith(Server):
    """`matbench serve` with extra options (and optional resource limits)."""

    def __init__(self, db, *extra, nofile=None):
        self.db = db
        preexec = None
        if nofile is not None:
            def preexec():
                resource.setrlimit(resource.RLIMIT_NOFILE, (nofile, nofile))
        self.proc = subprocess.Popen([test_server.MATBENCH, "serve", "--port", "0", "--db", db, *extra],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     preexec_fn=preexec)
        line = self.proc.stdout.readline()
        if not line.startswith(("listening on http://", "listening on https://")):
            err = self.proc.stderr.read() if self.proc.poll() is not None else ""
            raise RuntimeError(f"server did not start: {line!r} {err}")
        self.base = line.strip()[len("listening on "):]
        self.port = int(self.base.rsplit(":", 1)[1])
        # stderr must be drained, or a chatty server blocks on a full pipe
        self.stderr_lines = []
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self):
        for line in self.proc.stderr:
            self.stderr_lines.append(line)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(15)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc.stdout.close()

    def cpu_s(self):
        with open(f"/proc/{self.proc.pid}/stat") as f:
            parts = f.read().rsplit(")", 1)[1].split()
        return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")

    def status_field(self, name):
        with open(f"/proc/{self.proc.pid}/status") as f:
            for line in f:
                if line.startswith(name + ":"):
                    return int(line.split()[1])
        return 0


def send(port, method, path, body=None, headers=None, timeout=30, tls=None):
    """(status, parsed JSON or bytes); `tls`: an ssl.SSLContext for HTTPS."""
    if tls is not None:
        c = http.client.HTTPSConnection("127.0.0.1", port, timeout=timeout, context=tls)
    else:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    hdrs = {"Content-Type": "application/json"} if body is not None else {}
    hdrs.update(headers or {})
    c.request(method, path, body=body, headers=hdrs)
    r = c.getresponse()
    data = r.read()
    c.close()
    try:
        return r.status, json.loads(data) if data else None
    except ValueError:
        return r.status, data


def nested(depth):
    return "[" * depth + "]" * depth


class Safety(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="matbench-safety-")
        self.servers = []

    def tearDown(self):
        for s in self.servers:
            s.stop()
        shutil.rmtree(self.tmp, ignore_errors=True)

    def start(self, *extra, db=None, nofile=None):
        s = ServerWith(db or os.path.join(self.tmp, "runs.db"), *extra, nofile=nofile)
        self.servers.append(s)
        return s

    def realtime_run(self, srv, sequence="paper-sim"):
        st, r, _ = srv.post("/api/v1/runs", {"strategy": "constant", "sequence": sequence, "seed": 1})
        self.assertEqual(st, 201, r)
        return r["id"]

    # Finding 1: 100,000 nested brackets in a field that fails validation crashed the server.
    def test_deeply_nested_bodies_are_refused_and_a_running_run_keeps_its_controller(self):
        srv = self.start()
        rid = self.realtime_run(srv)
        srv.wait_running(rid, min_t=0.2)
        deep = nested(100000)
        bodies = [("/api/v1/runs", '{"strategy":"constant","params":{"v_slip_ref":%s}}' % deep),
                  ("/api/v1/runs", '{"seed":%s}' % deep),
                  ("/api/v1/sequences/validate", '{"duration_s":%s}' % deep),
                  ("/api/v1/comparisons", '{"strategies":[%s]}' % deep)]
        for path, body in bodies:
            st, r = send(srv.port, "POST", path, body)
            self.assertEqual(st, 400, (path, r))
            self.assertEqual(r["field"], "body", r)
            self.assertIn("nested deeper than 32", r["error"])
        # Within the limit but invalid: the echo of the value is a short description.
        st, r = send(srv.port, "POST", "/api/v1/sequences/validate", '{"duration_s":%s}' % nested(20))
        self.assertEqual(st, 400, r)
        self.assertLess(len(r["error"]), 400, r)
        self.assertNotIn("[[[[", r["error"])
        st, r = send(srv.port, "POST", "/api/v1/runs", json.dumps({"strategy": "x" * 100000}))
        self.assertEqual(st, 400)
        self.assertLess(len(r["error"]), 450)
        self.assertIsNone(srv.proc.poll(), "the server is alive")
        st, s, _ = srv.get("/api/v1/status")
        self.assertEqual((s["run"]["id"], s["run"]["state"]), (rid, "running"), "the run kept its controller")
        srv.post(f"/api/v1/runs/{rid}/abort", raw=b"")
        self.assertEqual(srv.wait_final(rid)["status"], "aborted")

    # Finding 2a: after an E-STOP a new run was accepted at once.
    def test_estop_latches_an_interlock_that_only_reset_clears(self):
        srv = self.start()
        rid = self.realtime_run(srv)
        srv.wait_running(rid, min_t=0.1)
        st, r, _ = srv.post("/api/v1/estop", raw=b"")
        self.assertEqual((st, r["run"]), (200, rid))
        run = srv.wait_final(rid)
        self.assertEqual(run["status"], "aborted")
        st, s, _ = srv.get("/api/v1/status")
        self.assertEqual(s["interlock"]["latched"], True)
        self.assertEqual((s["interlock"]["reason"], s["interlock"]["run"]), ("estop", rid))
        st, r, _ = srv.post("/api/v1/runs", {"pace": "fast", "sequence": "paper-sim"})
        self.assertEqual((st, r["field"]), (409, "interlock"), r)
        self.assertIn("reset", r["error"])
        st, r, _ = srv.post("/api/v1/reset", {})
        self.assertEqual((st, r["ok"], r["interlock"]["latched"]), (200, True, False), r)
        st, r, _ = srv.post("/api/v1/runs", {"pace": "fast", "sequence": "paper-sim"})
        self.assertEqual(st, 201, r)
        self.assertEqual(srv.wait_final(r["id"])["status"], "completed")
        # A faulted run latches it too; reset during a run is refused.
        st, r, _ = srv.post("/api/v1/runs", {"pace": "fast", "sequence": "paper-sim",
                                              "params": {"v_slip_ref": 3.0}})
        self.assertEqual(st, 201, r)
        faulted = srv.wait_final(r["id"])
        # 3 m/s of slip at 60 rpm: held at 2 m/s by the drive's band, the slip watchdog trips
        self.assertEqual(faulted["status"], "faulted")
        st, s, _ = srv.get("/api/v1/status")
        self.assertEqual((s["interlock"]["latched"], s["interlock"]["reason"], s["interlock"]["run"]),
                         (True, faulted["reason"], faulted["id"]))
        st, r, _ = srv.post("/api/v1/runs", {"pace": "fast"})
        self.assertEqual((st, r["field"]), (409, "interlock"))
        self.assertEqual(srv.post("/api/v1/reset", {})[0], 200)

    # Finding 2b: an E-STOP racing a start was consumed by the idle branch; the run drove.
    def test_estop_racing_a_start_never_lets_the_run_drive(self):
        srv = self.start()
        pairs, created = 40, 0
        for i in range(pairs):
            out = {}
            go = threading.Barrier(2)

            def start():
                go.wait()
                out["start"] = srv.post("/api/v1/runs", {"strategy": "constant", "sequence": "paper-sim"})[:2]

            def stop():
                go.wait()
                if i % 2:
                    time.sleep(0.0005 * (i % 7))
                out["estop"] = srv.post("/api/v1/estop", raw=b"")[:2]

            ts = [threading.Thread(target=start), threading.Thread(target=stop)]
            for t in ts:
                t.start()
            for t in ts:
                t.join()
            st, r = out["start"]
            est, er = out["estop"]
            self.assertEqual(est, 200)
            if st == 201:
                created += 1
                run = srv.wait_final(r["id"])
                # Stopped while arming at the latest (arming takes >= 0.5 s): it never drove.
                self.assertEqual(run["status"], "aborted", (i, run))
                self.assertEqual(run["sample_count"], 0, (i, run))
                self.assertIn(er["run"], (None, r["id"]))
            else:
                self.assertEqual((st, r["field"]), (409, "interlock"), (i, r))
            deadline = time.time() + 5
            while srv.post("/api/v1/reset", {})[0] != 200:
                self.assertLess(time.time(), deadline, "reset refused for 5 s")
                time.sleep(0.02)
        print(f"{created} of {pairs} starts were accepted before their e-stop; none drove")

    # Finding 3: a full disk was silent; the run row stayed `running`; the next start gave a 500 with SQL.
    def test_full_disk_faults_the_run_and_its_end_is_stored_when_space_returns(self):
        mnt = os.path.join(self.tmp, "disk")
        os.makedirs(mnt)
        rc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=24m", "tmpfs", mnt], capture_output=True, text=True)
        if rc.returncode != 0:
            self.skipTest(f"cannot mount a small tmpfs here ({rc.stderr.strip()}): needs root")
        try:
            self._full_disk(mnt)
        finally:
            for s in self.servers:
                s.stop()
            self.servers.clear()
            subprocess.run(["umount", "-l", mnt])

    def _full_disk(self, mnt):
        srv = self.start("--min-free-mb", "1", db=os.path.join(mnt, "runs.db"))
        ws = WsClient("127.0.0.1", srv.port)
        rid = self.realtime_run(srv, "paper-dry-wet")
        srv.wait_running(rid, min_t=0.5)
        filler = os.path.join(mnt, "filler")
        # Fill the disk to the last block. Unbuffered: a buffered file kept the tail of a partial
        # write and raised ENOSPC again when the `with` closed it (an intermittent test error).
        with open(filler, "wb", buffering=0) as f:
            try:
                while True:
                    f.write(b"\0" * 65536)
            except OSError:
                pass
        # The alarm goes live at once and the run ends faulted (ramped down), not `running` forever.
        alarm = None
        deadline = time.time() + 15
        while time.time() < deadline and alarm is None:
            m = ws.recv_json()
            if m.get("type") == "event" and m.get("event") == "alarm":
                alarm = m
        self.assertIsNotNone(alarm, "no live alarm")
        self.assertEqual(alarm["alarm"], "recording_failed")
        st, s, _ = srv.get("/api/v1/status")
        deadline = time.time() + 15
        while s["run"] is not None and time.time() < deadline:
            time.sleep(0.05)
            st, s, _ = srv.get("/api/v1/status")
        self.assertIsNone(s["run"], "the run ended")
        self.assertGreater(s["queues"]["recorder_dropped"], 0)
        self.assertEqual(s["interlock"]["reason"], "recording_failed")
        # The next start: a clean 507 naming the store, no SQL text.
        srv.post("/api/v1/reset", {})
        st, r, _ = srv.post("/api/v1/runs", {"pace": "fast", "sequence": "paper-sim"})
        self.assertEqual((st, r["field"]), (507, "store"), r)
        for word in ("INSERT", "UPDATE", "SELECT", "sqlite"):
            self.assertNotIn(word, r["error"])
        # Space returns: the end of the run is stored by the retry, in order.
        os.remove(filler)
        deadline = time.time() + 10
        run = None
        while time.time() < deadline:
            st, run, _ = srv.get(f"/api/v1/runs/{rid}")
            if st == 200 and run["status"] in FINAL:
                break
            time.sleep(0.1)
        self.assertEqual(run["status"], "faulted", run)
        self.assertIn("recording_failed", run["reason"])
        self.assertIn("recording incomplete", run["reason"])
        kinds = [e["type"] for e in run["events"]]
        self.assertIn("alarm", kinds)
        self.assertLess(kinds.index("alarm"), kinds.index("timing"))
        self.assertLess(kinds.index("timing"), kinds.index("run_end"))
        ws.close()

    # Finding 3b: a fast run whose ring was briefly full reported samples "not stored".
    def test_a_complete_fast_run_reports_no_lost_samples(self):
        srv = self.start()
        st, r, _ = srv.post("/api/v1/runs", {"pace": "fast", "sequence": "paper-dry-wet", "strategy": "flc"})
        run = srv.wait_final(r["id"], timeout=60)
        self.assertEqual(run["status"], "completed")
        self.assertEqual(run["reason"], "")
        self.assertEqual(run["sample_count"], 75001)
        timing = [e for e in run["events"] if e["type"] == "timing"][0]
        self.assertEqual(timing["data"]["recorder_dropped"], 0)

    # Finding 4: two stalled export clients blocked every export and comparison.
    def test_stalled_export_clients_block_nobody_and_are_dropped(self):
        srv = self.start()
        st, r, _ = srv.post("/api/v1/runs", {"pace": "fast", "sequence": "paper-dry-wet"})
        rid = srv.wait_final(r["id"], timeout=60)["id"]
        stalled = []
        for _ in range(6):  # more than the export pool
            s = socket.socket()
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            s.connect(("127.0.0.1", srv.port))
            s.sendall(f"GET /api/v1/runs/{rid}/samples?format=csv HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n\r\n"
                      .encode())
            stalled.append(s)  # never read
        time.sleep(0.5)
        t0 = time.time()
        st, c, _ = srv.post("/api/v1/comparisons", {"strategies": ["constant"], "sequence": "paper-sim"})
        self.assertEqual(st, 201, c)
        self.assertLess(time.time() - t0, 8, "a comparison is not held up by stalled exports")
        st, r = send(srv.port, "POST", "/api/v1/estop", None)
        self.assertEqual(st, 200)
        # Each stalled export ends after its stall timeout (10 s); then exports flow again.
        t0 = time.time()
        st, data, _ = srv.get(f"/api/v1/runs/{rid}/samples?format=csv&every=100")
        self.assertEqual(st, 200)
        self.assertEqual(len([l for l in data.decode().strip().splitlines() if not l.startswith("#")]), 1 + 751)
        self.assertLess(time.time() - t0, 25)
        for s in stalled:
            s.close()

    # Finding 4b: at the descriptor limit the accept loop spun and /estop timed out.
    def test_at_the_connection_cap_estop_and_health_answer_and_the_accept_loop_does_not_spin(self):
        srv = self.start(nofile=96)
        idle = []
        for _ in range(120):  # more than the descriptors the process has
            try:
                idle.append(socket.create_connection(("127.0.0.1", srv.port), timeout=5))
            except OSError:
                break
        time.sleep(0.5)
        cpu0 = srv.cpu_s()
        time.sleep(3)
        self.assertLess(srv.cpu_s() - cpu0, 0.6, "the server idles at the cap")
        # Past the cap the stop and the health check are still served; the rest is 503.
        for path, method in (("/api/v1/estop", "POST"), ("/api/v1/health", "GET")):
            t0 = time.time()
            st, r = send(srv.port, method, path, None, timeout=10)
            self.assertEqual(st, 200, (path, r))
            self.assertLess(time.time() - t0, 3)
        st, r = send(srv.port, "GET", "/api/v1/status", None, timeout=10)
        self.assertEqual((st, r["field"]), (503, "connections"))
        for s in idle:
            s.close()
        time.sleep(0.5)
        self.assertEqual(send(srv.port, "GET", "/api/v1/status", None)[0], 200)

    # Finding 5 (transport): DNS rebinding, other localhost ports, look-alike content types.
    def test_rebinding_foreign_ports_and_look_alike_content_types_are_refused(self):
        srv = self.start()
        body = json.dumps({"pace": "fast", "sequence": "paper-sim"})
        st, r = send(srv.port, "POST", "/api/v1/runs", body,
                     {"Host": f"attacker.example:{srv.port}", "Origin": f"http://attacker.example:{srv.port}"})
        self.assertEqual((st, r["field"]), (421, "Host"))
        st, r = send(srv.port, "GET", "/api/v1/status", None, {"Host": "attacker.example"})
        self.assertEqual(st, 421)
        st, r = send(srv.port, "POST", "/api/v1/runs", body, {"Origin": f"http://127.0.0.1:{srv.port + 1}"})
        self.assertEqual((st, r["field"]), (403, "Origin"))
        st, r = send(srv.port, "POST", "/api/v1/runs", body, {"Origin": f"http://localhost:{srv.port}"})
        self.assertEqual((st, r["field"]), (403, "Origin"), "localhost is another origin than 127.0.0.1")
        st, r = send(srv.port, "POST", "/api/v1/runs", body, {"Content-Type": "application/jsonx"})
        self.assertEqual((st, r["field"]), (415, "Content-Type"))
        st, r = send(srv.port, "POST", "/api/v1/runs", body, {"Content-Type": "application/json; charset=utf-8",
                                                              "Origin": f"http://127.0.0.1:{srv.port}"})
        self.assertEqual(st, 201, r)
        srv.wait_final(r["id"])
        with self.assertRaises(HandshakeError) as e:
            WsClient("127.0.0.1", srv.port, origin=f"http://127.0.0.1:{srv.port + 1}")
        self.assertEqual(e.exception.status, 403)

    # Finding 6: no quotas; refused requests built probe runs (488 MB RSS); mlockall never undone.
    def test_quotas_refuse_oversized_requests_and_nothing_stays_locked(self):
        srv = self.start("--max-run-s", "100", "--max-compare-s", "5000")
        seqs = srv.get("/api/v1/sequences")[1]["sequences"]
        long_seq = dict(next(q for q in seqs if q["name"] == "paper-sim"), duration_s=200)
        st, r, _ = srv.post("/api/v1/runs", {"sequence": long_seq})
        self.assertEqual((st, r["field"]), (400, "sequence.duration_s"), r)
        self.assertIn("100", r["error"])
        st, r, _ = srv.post("/api/v1/comparisons", {"seeds": 20, "sequence": {**long_seq, "duration_s": 90}})
        self.assertEqual((st, r["field"]), (400, "seeds"), r)
        # Refused while another run holds the rig: nothing is built for it.
        rid = self.realtime_run(srv)
        srv.wait_running(rid, min_t=0.2)
        rss0 = srv.status_field("VmRSS")
        for _ in range(20):
            st, r, _ = srv.post("/api/v1/runs", {"sequence": {**long_seq, "duration_s": 99}})
            self.assertEqual(st, 409)
        self.assertLess(srv.status_field("VmRSS") - rss0, 20000, "kB grown by 20 refused starts")
        srv.post(f"/api/v1/runs/{rid}/abort", raw=b"")
        srv.wait_final(rid)
        time.sleep(0.2)
        self.assertEqual(srv.status_field("VmLck"), 0, "memory unlocked after the realtime run")

    def test_a_comparison_that_stores_its_runs_is_refused_when_the_store_cannot_hold_them(self):
        # paper-dry-wet x 5 strategies = 375 s of 1 ms samples, about 50 MB at 140 B each.
        srv = self.start("--max-db-mb", "10")
        st, r, _ = srv.post("/api/v1/comparisons", {"sequence": "paper-dry-wet"})
        self.assertEqual((st, r["field"]), (507, "store"), r)
        self.assertIn("--max-db-mb", r["error"])
        self.assertEqual(srv.get("/api/v1/runs")[1]["runs"], [], "nothing was started or stored")
        # A summary-only comparison stores no samples: accepted.
        st, r, _ = srv.post("/api/v1/comparisons", {"sequence": "paper-sim", "strategies": ["constant"],
                                                    "store_runs": False})
        self.assertEqual(st, 201, r)

    # Finding 7: non-reading WebSocket clients were never dropped; bad keys were accepted.
    def test_websocket_bad_keys_are_refused_and_non_reading_clients_are_disconnected(self):
        srv = self.start("--ws-stall-s", "2")
        s = socket.create_connection(("127.0.0.1", srv.port))
        s.sendall((f"GET /api/v1/live HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\nUpgrade: websocket\r\n"
                   "Connection: Upgrade\r\nSec-WebSocket-Key: x\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
        self.assertIn(b" 400 ", s.recv(4096).split(b"\r\n")[0] + b" ")
        s.close()
        sleepers = []
        for _ in range(3):
            w = WsClient("127.0.0.1", srv.port)
            w.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
            sleepers.append(w)
        reader = WsClient("127.0.0.1", srv.port)
        rid = self.realtime_run(srv, "paper-dry-wet")
        deadline = time.time() + 20
        disconnected = 0
        while time.time() < deadline:
            reader.recv_json()
            st, s, _ = srv.get("/api/v1/status")
            disconnected = s["live"].get("disconnected_slow", 0)
            if disconnected >= 3:
                break
        self.assertEqual(disconnected, 3, s["live"])
        self.assertEqual(srv.get("/api/v1/status")[1]["live"]["clients"], 1, "the reading client stays")
        srv.post(f"/api/v1/runs/{rid}/abort", raw=b"")
        srv.wait_final(rid)
        for w in sleepers:
            w.sock.close()

    # Finding 7: timing stored before the final events; nothing recorded after the E-STOP sample.
    def test_record_of_an_estopped_run_is_in_order_with_the_torque_decay_after_it(self):
        srv = self.start()
        rid = self.realtime_run(srv)
        srv.wait_running(rid, min_t=3.0)
        srv.post("/api/v1/estop", raw=b"")
        run = srv.wait_final(rid)
        kinds = [e["type"] for e in run["events"]]
        self.assertEqual(kinds[-2:], ["timing", "run_end"], kinds)
        self.assertLess(kinds.index("alarm"), kinds.index("timing"))
        st, data, _ = srv.get(f"/api/v1/runs/{rid}/samples?format=json")
        cols = [c["name"] for c in data["channels"]]
        rows = [dict(zip(cols, x)) for x in data["samples"]]
        first_stop = next(i for i, r in enumerate(rows) if r["state"] == 5)
        tail = rows[first_stop:]
        # 0.5 s of tail (tail_record_s) at 1 ms, the drive disabled throughout
        self.assertGreaterEqual(len(tail), 450)
        self.assertTrue(all(r["torque_cmd"] == 0.0 for r in tail))
        self.assertAlmostEqual(tail[-1]["t"] - tail[0]["t"], 0.5, delta=0.05)
        self.assertLess(abs(tail[-1]["torque_est"]), abs(tail[0]["torque_est"]) + 0.5)


class Auth(unittest.TestCase):
    """Users, roles, tokens, command authority and the audit log (`serve --auth on`)."""

    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="matbench-auth-")
        self.db = os.path.join(self.tmp, "runs.db")
        self.srv = None

    def tearDown(self):
        if self.srv:
            self.srv.stop()
        shutil.rmtree(self.tmp, ignore_errors=True)

    def cli(self, *args, stdin=""):
        return subprocess.run([test_server.MATBENCH, *args, "--db", self.db], input=stdin, capture_output=True,
                              text=True, timeout=60)

    def login(self, user, password):
        c = http.client.HTTPConnection("127.0.0.1", self.srv.port, timeout=30)
        c.request("POST", "/api/v1/login", body=json.dumps({"user": user, "password": password}),
                  headers={"Content-Type": "application/json"})
        r = c.getresponse()
        body = json.loads(r.read())
        cookie = r.getheader("Set-Cookie")
        c.close()
        return r.status, body, cookie

    def as_(self, cookie, method, path, body=None):
        return send(self.srv.port, method, path, json.dumps(body) if body is not None else None,
                    {"Cookie": cookie.split(";")[0]} if cookie else {})

    def test_a_login_flood_never_delays_an_estop_and_names_are_not_told_by_timing(self):
        r = self.cli("user", "add", "ada", "--role", "operator", stdin="pw-of-ada\n")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.srv = ServerWith(self.db, "--auth", "on")
        # Timing: a wrong password for a known and for an unknown name cost the same (one
        # argon2id verify each; the unknown name used to pay a hash and a verify). The two are
        # measured interleaved, so a change of the machine's load (ctest runs other tests beside
        # this one) falls on both medians alike; measured one block after the other, a load step
        # between the blocks once read as a 1.7x leak.
        times = {"ada": [], "nobody": []}
        for _ in range(9):
            for user in ("ada", "nobody"):
                t0 = time.monotonic()
                st, _, _ = self.login(user, "wrong")
                times[user].append(time.monotonic() - t0)
                self.assertEqual(st, 401)
        known, unknown = sorted(times["ada"])[4], sorted(times["nobody"])[4]
        self.assertLess(unknown / known, 1.5, f"unknown {unknown:.4f} s vs known {known:.4f} s")
        # A flood: 24 clients sending wrong passwords for 3 s. One check runs at a time, the
        # others are told to retry, and an E-STOP from loopback answers at once throughout.
        stop = threading.Event()
        codes = []
        def flood():
            while not stop.is_set():
                codes.append(self.login("ada", "wrong")[0])
        threads = [threading.Thread(target=flood, daemon=True) for _ in range(24)]
        for t in threads:
            t.start()
        worst = 0.0
        t_end = time.monotonic() + 3
        while time.monotonic() < t_end:
            t0 = time.monotonic()
            st, r = send(self.srv.port, "POST", "/api/v1/estop", "{}")
            worst = max(worst, time.monotonic() - t0)
            self.assertEqual(st, 200, r)
            time.sleep(0.05)
        stop.set()
        for t in threads:
            t.join(30)
        self.assertIn(503, codes, "concurrent checks were refused")
        self.assertIn(401, codes)
        self.assertLess(worst, 0.25 * test_server.TIME_SCALE, f"slowest E-STOP answer during the flood: {worst:.3f} s")

    def test_serve_refuses_auth_off_off_loopback_and_auth_on_without_users(self):
        for args, needle in ((["--bind", "0.0.0.0", "--auth", "off"], "only when bound to loopback"),
                             (["--auth", "on"], "no user"), (["--bind", "0.0.0.0"], "no user")):
            r = subprocess.run([test_server.MATBENCH, "serve", "--port", "0", "--db", self.db, *args],
                               capture_output=True, text=True, timeout=30)
            self.assertEqual(r.returncode, 2, (args, r.stderr))
            self.assertIn(needle, r.stderr)

    def test_roles_sessions_tokens_command_authority_and_the_audit_log(self):
        for name, role in (("ada", "admin"), ("otto", "operator"), ("olga", "operator"), ("vic", "viewer")):
            r = self.cli("user", "add", name, "--role", role, stdin=f"pw-of-{name}\n")
            self.assertEqual(r.returncode, 0, r.stderr)
        r = self.cli("user", "add", "x", "--role", "boss", stdin="longenough\n")
        self.assertEqual(r.returncode, 2)
        self.assertIn("boss", r.stderr)
        self.assertIn("ada\tadmin", self.cli("user", "list").stdout)
        tok = self.cli("token", "add", "ci", "--role", "operator").stdout.strip()
        self.assertTrue(tok.startswith("mbt_ci_"), tok)
        with open(self.db, "rb") as f:
            self.assertNotIn(tok.encode(), f.read(), "only a hash of the token is stored")
        self.srv = ServerWith(self.db, "--auth", "on")
        port = self.srv.port

        # Nobody: health, and E-STOP from loopback; nothing else.
        self.assertEqual(send(port, "GET", "/api/v1/health")[0], 200)
        st, r = send(port, "GET", "/api/v1/status")
        self.assertEqual((st, r["field"]), (401, "Authorization"))
        self.assertEqual(send(port, "POST", "/api/v1/estop")[0], 200, "E-STOP from loopback needs no login")
        with self.assertRaises(HandshakeError) as e:
            WsClient("127.0.0.1", port)
        self.assertEqual(e.exception.status, 401)
        self.assertEqual(self.login("otto", "wrong-password")[0], 401)

        st, who, vic = self.login("vic", "pw-of-vic")
        self.assertEqual((st, who["role"]), (200, "viewer"))
        self.assertIn("HttpOnly", vic)
        self.assertIn("SameSite=Strict", vic)
        self.assertNotIn("Secure", vic, "plain HTTP: a Secure cookie would never be sent back")
        self.assertEqual(self.as_(vic, "GET", "/api/v1/status")[0], 200)
        st, r = self.as_(vic, "POST", "/api/v1/runs", {"pace": "fast"})
        self.assertEqual((st, r["field"]), (403, "role"))
        _, _, otto = self.login("otto", "pw-of-otto")
        _, _, olga = self.login("olga", "pw-of-olga")
        _, _, ada = self.login("ada", "pw-of-ada")
        self.assertEqual(self.as_(otto, "POST", "/api/v1/reset", {})[0], 200)  # the e-stop above latched it

        # otto holds control now (his reset took it); olga must take it over explicitly.
        st, c = self.as_(vic, "GET", "/api/v1/control")
        self.assertEqual((st, c["holder"], c["enforced"]), (200, "otto", True))
        st, r = self.as_(olga, "POST", "/api/v1/runs", {"pace": "fast", "sequence": "paper-sim"})
        self.assertEqual((st, r["field"]), (409, "control"))
        self.assertIn("otto", r["error"])
        ws = WsClient("127.0.0.1", port, headers={"Cookie": otto.split(";")[0]})
        self.assertEqual(ws.recv_json()["type"], "hello")
        st, r = self.as_(otto, "POST", "/api/v1/runs", {"sequence": "paper-sim"})
        self.assertEqual(st, 201, r)
        rid = r["id"]
        st, c = self.as_(olga, "POST", "/api/v1/control", {"action": "take"})
        self.assertEqual((st, c["holder"]), (200, "olga"))
        deadline = time.time() + 10
        told = None
        while time.time() < deadline and told is None:  # the holder taken over from is told live
            m = ws.recv_json()
            if m.get("event") == "control":
                told = m
        self.assertEqual((told["holder"], told["previous"]), ("olga", "otto"))
        ws.close()
        st, r = self.as_(otto, "POST", f"/api/v1/runs/{rid}/abort", {})
        self.assertEqual((st, r["field"]), (409, "control"))
        st, r = self.as_(olga, "POST", f"/api/v1/runs/{rid}/abort", {})
        self.assertEqual(st, 202, r)
        # The token acts for scripts; runs record who did what.
        hdr = {"Authorization": "Bearer " + tok}
        deadline = time.time() + 10
        while send(port, "GET", f"/api/v1/runs/{rid}", headers=hdr)[1]["status"] not in FINAL:
            self.assertLess(time.time(), deadline)
            time.sleep(0.05)
        st, run = send(port, "GET", f"/api/v1/runs/{rid}", headers=hdr)
        cmds = [(e["data"]["action"], e["data"]["by"]) for e in run["events"] if e["type"] == "command"]
        self.assertEqual(cmds, [("start", "otto"), ("abort", "olga")])
        st, r = send(port, "POST", "/api/v1/runs", json.dumps({"pace": "fast"}), hdr)
        self.assertEqual((st, r["field"]), (409, "control"), "the token is another operator")
        wrong = tok[:-1] + ("1" if tok[-1] == "0" else "0")  # a token that ends in "0" stayed itself
        st, r = send(port, "GET", "/api/v1/status", headers={"Authorization": "Bearer " + wrong})
        self.assertEqual(st, 401)
        # Deleting runs and reading the audit log are the admin's.
        self.assertEqual(self.as_(olga, "DELETE", f"/api/v1/runs/{rid}")[0], 403)
        self.assertEqual(self.as_(ada, "DELETE", f"/api/v1/runs/{rid}")[0], 200)
        self.assertEqual(self.as_(olga, "GET", "/api/v1/audit")[0], 403)
        st, a = self.as_(ada, "GET", "/api/v1/audit?limit=100")
        self.assertEqual(st, 200)
        rows = [(x["user"], x["method"], x["path"], x["status"]) for x in reversed(a["audit"])]
        self.assertIn(("-", "POST", "/api/v1/estop", 200), rows)
        self.assertIn(("vic", "POST", "/api/v1/runs", 403), rows)
        self.assertIn(("otto", "POST", "/api/v1/runs", 201), rows)
        self.assertIn(("olga", "POST", f"/api/v1/runs/{rid}/abort", 202), rows)
        self.assertIn(("ada", "DELETE", f"/api/v1/runs/{rid}", 200), rows)
        self.assertTrue(all(x["source"] == "127.0.0.1" for x in a["audit"]))
        logins = [x for x in a["audit"] if x["path"] == "/api/v1/login"]
        self.assertTrue(logins and all(x["summary"] == "(credentials)" for x in logins), "no password in the log")
        st, r = self.as_(otto, "POST", "/api/v1/logout", {})
        self.assertEqual(self.as_(otto, "GET", "/api/v1/status")[0], 401)


def make_cert(directory, name="console"):
    """A self-signed certificate for localhost / 127.0.0.1 and its key (openssl CLI)."""
    cert, key = os.path.join(directory, name + ".pem"), os.path.join(directory, name + ".key")
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                    "-nodes", "-keyout", key, "-out", cert, "-days", "2", "-subj", "/CN=localhost",
                    "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1"],
                   check=True, capture_output=True, timeout=60)
    return cert, key


class Tls(unittest.TestCase):
    """HTTPS and WSS (`serve --tls-cert/--tls-key`), Secure cookies, clear errors for bad files."""

    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="matbench-tls-")
        self.db = os.path.join(self.tmp, "runs.db")
        self.srv = None

    def tearDown(self):
        if self.srv:
            self.srv.stop()
        shutil.rmtree(self.tmp, ignore_errors=True)

    def test_bad_certificate_or_key_files_refuse_to_start_with_the_reason(self):
        cert, key = make_cert(self.tmp)
        _, other_key = make_cert(self.tmp, "other")
        garbage = os.path.join(self.tmp, "garbage.pem")
        with open(garbage, "w") as f:
            f.write("not a certificate\n")
        encrypted = os.path.join(self.tmp, "encrypted.key")
        subprocess.run(["openssl", "pkey", "-in", key, "-aes256", "-passout", "pass:secret", "-out", encrypted],
                       check=True, capture_output=True, timeout=30)
        missing = os.path.join(self.tmp, "missing.pem")
        cases = [(["--tls-cert", cert], "--tls-cert needs --tls-key"),
                 (["--tls-key", key], "--tls-key needs --tls-cert"),
                 (["--tls-cert", missing, "--tls-key", key], f"--tls-cert {missing}: no such file"),
                 (["--tls-cert", cert, "--tls-key", missing], f"--tls-key {missing}: no such file"),
                 (["--tls-cert", garbage, "--tls-key", key], f"--tls-cert {garbage} is not a PEM certificate"),
                 (["--tls-cert", cert, "--tls-key", garbage], f"--tls-key {garbage} is not an unencrypted PEM"),
                 (["--tls-cert", cert, "--tls-key", encrypted], f"--tls-key {encrypted} is not an unencrypted PEM"),
                 (["--tls-cert", cert, "--tls-key", other_key], f"--tls-key {other_key} does not match")]
        for args, needle in cases:
            # stdin closed: an encrypted key must not wait for a pass phrase
            r = subprocess.run([test_server.MATBENCH, "serve", "--port", "0", "--db", self.db, *args],
                               capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL)
            self.assertEqual(r.returncode, 2, (args, r.stdout, r.stderr))
            self.assertIn(needle, r.stderr, args)
            self.assertNotIn("listening", r.stdout)

    def test_https_and_wss_share_the_port_cookies_are_secure_and_exports_stream(self):
        cert, key = make_cert(self.tmp)
        r = subprocess.run([test_server.MATBENCH, "user", "add", "ada", "--role", "admin", "--db", self.db],
                           input="pw-of-ada\n", capture_output=True, text=True, timeout=60)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.srv = ServerWith(self.db, "--tls-cert", cert, "--tls-key", key, "--auth", "on")
        port = self.srv.port
        self.assertTrue(self.srv.base.startswith("https://127.0.0.1:"), self.srv.base)
        tls = ssl.create_default_context(cafile=cert)  # verifies the chain and the name 127.0.0.1
        st, h = send(port, "GET", "/api/v1/health", tls=tls)
        self.assertEqual(st, 200, h)
        # Plain HTTP on the TLS port gets no HTTP answer (and the server lives on).
        s = socket.create_connection(("127.0.0.1", port), timeout=10)
        s.sendall(f"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
        try:
            data = s.recv(4096)
        except (ConnectionResetError, socket.timeout):
            data = b""
        s.close()
        self.assertFalse(data.startswith(b"HTTP/"), data[:80])
        # A client that does not trust the certificate is refused by its own check.
        with self.assertRaises(ssl.SSLError):
            send(port, "GET", "/api/v1/health", tls=ssl.create_default_context())

        c = http.client.HTTPSConnection("127.0.0.1", port, timeout=30, context=tls)
        c.request("POST", "/api/v1/login", body=json.dumps({"user": "ada", "password": "pw-of-ada"}),
                  headers={"Content-Type": "application/json"})
        resp = c.getresponse()
        resp.read()
        cookie = resp.getheader("Set-Cookie")
        c.close()
        self.assertEqual(resp.status, 200)
        for attr in ("HttpOnly", "SameSite=Strict", "Secure"):
            self.assertIn(attr, cookie)
        auth = {"Cookie": cookie.split(";")[0]}

        ws = WsClient("127.0.0.1", port, headers=auth, ssl_context=tls)
        try:
            self.assertEqual(ws.recv_json()["type"], "hello")
            st, run = send(port, "POST", "/api/v1/runs", json.dumps({"pace": "fast", "sequence": "paper-sim"}),
                           auth, tls=tls)
            self.assertEqual(st, 201, run)
            rid, end = run["id"], None
            deadline = time.time() + 60
            while end is None and time.time() < deadline:  # the live stream over WSS
                m = ws.recv_json()
                self.assertIsNotNone(m)
                if m.get("type") == "event" and m.get("run") == rid and m.get("event") == "run_end":
                    end = m
            self.assertIsNotNone(end, "run_end over WSS")
        finally:
            ws.close()
        deadline = time.time() + 30
        while True:
            st, run = send(port, "GET", f"/api/v1/runs/{rid}", headers=auth, tls=tls)
            if run["status"] in FINAL:
                break
            self.assertLess(time.time(), deadline)
            time.sleep(0.05)
        self.assertEqual(run["status"], "completed")
        # The CSV export through the TLS stream: chunked, every sample.
        c = http.client.HTTPSConnection("127.0.0.1", port, timeout=60, context=tls)
        c.request("GET", f"/api/v1/runs/{rid}/samples?format=csv", headers=auth)
        resp = c.getresponse()
        body = resp.read().decode()
        c.close()
        self.assertEqual((resp.status, resp.getheader("Transfer-Encoding")), (200, "chunked"))
        rows = [ln for ln in body.splitlines() if ln and not ln.startswith("#")]
        self.assertEqual(len(rows) - 1, run["sample_count"], "header + one row per sample")


class Retention(unittest.TestCase):
    """`matbench prune`, the keep mark (CLI and REST), and the identification bound."""

    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="matbench-retention-")
        self.db = os.path.join(self.tmp, "runs.db")
        self.srv = None

    def tearDown(self):
        if self.srv:
            self.srv.stop()
        shutil.rmtree(self.tmp, ignore_errors=True)

    def cli(self, *args, stdin=""):
        return subprocess.run([test_server.MATBENCH, *args], input=stdin, capture_output=True, text=True,
                              timeout=120)

    def fast_run(self, port, headers=None, **extra):
        body = {"pace": "fast", "sequence": "paper-sim", **extra}
        st, r = send(port, "POST", "/api/v1/runs", json.dumps(body), headers)
        self.assertEqual(st, 201, r)
        deadline = time.time() + 60
        while send(port, "GET", f"/api/v1/runs/{r['id']}", headers=headers)[1]["status"] not in FINAL:
            self.assertLess(time.time(), deadline)
            time.sleep(0.05)
        return r["id"]

    def test_prune_deletes_old_runs_but_never_kept_tagged_or_running_ones(self):
        # Bad options first: nothing to prune without an explicit age, and no store is created.
        for args, code, needle in ((["prune"], 2, "--older-than DAYS is required"),
                                   (["prune", "--older-than", "-1"], 2, "--older-than -1 is not a number of days"),
                                   (["prune", "--older-than", "x"], 2, "--older-than x is not a number"),
                                   (["prune", "--older-than", "1", "--bogus"], 2, "unknown option '--bogus'"),
                                   (["prune", "--older-than", "1", "--db", self.db], 1, "no run store at"),
                                   (["keep", "--db", self.db], 2, "RUN_ID is required"),
                                   (["keep", "0", "--db", self.db], 2, "RUN_ID '0' is not a positive integer")):
            r = self.cli(*args)
            self.assertEqual(r.returncode, code, (args, r.stderr))
            self.assertIn(needle, r.stderr, args)
        self.assertFalse(os.path.exists(self.db))

        self.srv = ServerWith(self.db)
        port = self.srv.port
        old, kept, tagged, recent = (self.fast_run(port) for _ in range(4))
        st, r = send(port, "PATCH", f"/api/v1/runs/{tagged}", json.dumps({"notes": "x"}))
        self.assertEqual(st, 200, r)
        self.assertFalse(r["keep"])
        # REST sets keep; a bad value names the field; an unknown run is 404.
        st, r = send(port, "PATCH", f"/api/v1/runs/{kept}", json.dumps({"keep": True}))
        self.assertEqual((st, r["keep"]), (200, True), r)
        st, r = send(port, "PATCH", f"/api/v1/runs/{kept}", json.dumps({"keep": "yes"}))
        self.assertEqual((st, r["field"]), (400, "keep"))
        st, r = send(port, "PATCH", "/api/v1/runs/999", json.dumps({"keep": True}))
        self.assertEqual((st, r["field"]), (404, "id"))
        # A realtime run holds the rig while we prune: it must survive even at age 0.
        st, r = send(port, "POST", "/api/v1/runs", json.dumps({"sequence": "paper-dry-wet"}))  # 75 s
        self.assertEqual(st, 201, r)
        running = r["id"]
        self.srv.wait_running(running)
        with sqlite3.connect(self.db) as c:  # age the first four by 40 days; tag one
            c.execute("UPDATE runs SET created_at = '2000-01-01T00:00:00.000Z' WHERE id IN (?, ?, ?, ?)",
                      (old, kept, tagged, running))
            c.execute("UPDATE runs SET tags = '[\"reference\"]' WHERE id = ?", (tagged,))
        self.assertEqual(self.cli("keep", str(999), "--db", self.db).returncode, 1)

        r = self.cli("prune", "--older-than", "30", "--keep-tagged", "--dry-run", "--json", "--db", self.db)
        self.assertEqual(r.returncode, 0, r.stderr)
        dry = json.loads(r.stdout)
        self.assertEqual((dry["runs"], dry["dry_run"]), ([old], True))
        self.assertEqual(send(port, "GET", f"/api/v1/runs/{old}")[0], 200, "a dry run deletes nothing")
        r = self.cli("prune", "--older-than", "30", "--keep-tagged", "--json", "--db", self.db)
        self.assertEqual(r.returncode, 0, r.stderr)
        done = json.loads(r.stdout)
        self.assertEqual(done["runs"], [old])
        self.assertGreater(done["samples"], 1000)
        self.assertEqual(send(port, "GET", f"/api/v1/runs/{old}")[0], 404)
        with sqlite3.connect(self.db) as c:
            for table in ("samples", "events"):
                n = c.execute(f"SELECT count(*) FROM {table} WHERE run_id = ?", (old,)).fetchone()[0]
                self.assertEqual(n, 0, f"{table} of the pruned run")
        # Without --keep-tagged the tagged one goes too; kept, recent and running ones stay.
        r = self.cli("prune", "--older-than", "30", "--json", "--db", self.db)
        self.assertEqual(json.loads(r.stdout)["runs"], [tagged], r.stderr)
        r = self.cli("prune", "--older-than", "0", "--json", "--db", self.db)
        self.assertEqual(json.loads(r.stdout)["runs"], [recent], r.stderr)
        for rid in (kept, running):
            self.assertEqual(send(port, "GET", f"/api/v1/runs/{rid}")[0], 200, rid)
        send(port, "POST", f"/api/v1/runs/{running}/abort")
        self.srv.wait_final(running)
        # keep --off (CLI) exposes the kept run again.
        r = self.cli("keep", str(kept), "--off", "--db", self.db)
        self.assertEqual(r.returncode, 0, r.stderr)
        r = self.cli("prune", "--older-than", "0", "--json", "--db", self.db)
        self.assertEqual(json.loads(r.stdout)["runs"], sorted([kept, running]), r.stderr)

    def test_clearing_keep_needs_an_admin_and_identifications_and_reports_are_bounded(self):
        for name, role in (("ada", "admin"), ("otto", "operator")):
            r = self.cli("user", "add", name, "--role", role, "--db", self.db, stdin=f"pw-of-{name}\n")
            self.assertEqual(r.returncode, 0, r.stderr)
        tok = {}
        for name, role in (("ops", "operator"), ("root", "admin")):
            r = self.cli("token", "add", name, "--role", role, "--db", self.db)
            tok[name] = {"Authorization": "Bearer " + r.stdout.strip()}
        self.srv = ServerWith(self.db, "--auth", "on", "--max-identify", "1", "--max-reports", "1")
        port = self.srv.port
        rid = self.fast_run(port, tok["ops"], sequence="paper-dry-wet")
        st, r = send(port, "PATCH", f"/api/v1/runs/{rid}", json.dumps({"keep": True}), tok["ops"])
        self.assertEqual((st, r["keep"]), (200, True), r)
        st, r = send(port, "PATCH", f"/api/v1/runs/{rid}", json.dumps({"keep": False, "notes": "n"}), tok["ops"])
        self.assertEqual((st, r["field"]), (403, "role"), r)
        st, r = send(port, "GET", f"/api/v1/runs/{rid}", headers=tok["ops"])
        self.assertEqual((r["keep"], r["notes"]), (True, ""), "a refused PATCH changes nothing")
        st, r = send(port, "PATCH", f"/api/v1/runs/{rid}", json.dumps({"keep": False}), tok["root"])
        self.assertEqual((st, r["keep"]), (200, False), r)

        # Both workers busy with comparisons: the first identification waits in its slot, so a
        # second is refused at once, naming the limit; the first then completes. Each step waits
        # until GET /status shows the work queued (queues.comparisons / identify / reports), and
        # 10 seeds keep the workers busy for seconds (~0.4 s a seed here): with 2 seeds and fixed
        # sleeps an idle machine had finished them before the second report was asked for, and
        # it was built instead of refused.
        def wait_queue(name, n):
            deadline = time.time() + 30
            while time.time() < deadline:
                st, s = send(port, "GET", "/api/v1/status", headers=tok["ops"])
                if st == 200 and s["queues"].get(name) == n:
                    return s["queues"]
                time.sleep(0.02)
            self.fail(f"queues.{name} never reached {n}")
        for _ in range(2):
            threading.Thread(target=send, daemon=True,
                             args=(port, "POST", "/api/v1/comparisons",
                                   json.dumps({"sequence": "paper-dry-wet", "seeds": 10}), tok["ops"], 300)).start()
        wait_queue("comparisons", 2)
        first = {}
        t = threading.Thread(target=lambda: first.update(r=send(port, "POST", f"/api/v1/runs/{rid}/identify", "{}",
                                                                   tok["ops"], 300)))
        t.start()
        wait_queue("identify", 1)
        st, r = send(port, "POST", f"/api/v1/runs/{rid}/identify", "{}", tok["ops"])
        self.assertEqual((st, r["field"]), (503, "identify"), r)
        self.assertIn("--max-identify", r["error"])
        # Reports (every sample read and drawn) are bounded the same way, by their own limit.
        report = {}
        t2 = threading.Thread(target=lambda: report.update(r=send(port, "GET", f"/api/v1/runs/{rid}/report",
                                                                  headers=tok["ops"], timeout=300)))
        t2.start()
        q = wait_queue("reports", 1)
        self.assertEqual(q["comparisons"], 2, "the workers are still busy, so the first report waits")
        st, r = send(port, "GET", f"/api/v1/runs/{rid}/report", headers=tok["ops"])
        self.assertEqual((st, r["field"]), (503, "report"), r)
        self.assertIn("--max-reports", r["error"])
        t.join(300)
        t2.join(300)
        self.assertEqual(first["r"][0], 200, first)
        self.assertEqual(report["r"][0], 200, "the waiting report is built")
        self.assertIn(b"<html", report["r"][1][:400].lower())
        st, r = send(port, "POST", f"/api/v1/runs/{rid}/identify", "{}", tok["ops"], 300)
        self.assertEqual(st, 200, "the slot is free again")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    args, rest = ap.parse_known_args()
    test_server.MATBENCH = os.path.abspath(args.matbench)
    unittest.main(argv=[sys.argv[0], "-v", *rest])


if __name__ == "__main__":
    main()
