#!/usr/bin/env python3
"""Across processes: `matbench emulate --can unix:PATH` and `matbench serve --rig can:unix:PATH`
(or `matbench run --rig can:...`), started by the test, over the local unix bus.

Usage: test_can_link.py --matbench PATH [unittest args, e.g. Link.test_x]"""
import argparse
import csv
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "server"))
from test_server import FINAL  # noqa: E402
from wsclient import WsClient  # noqa: E402
import test_server  # noqa: E402

MATBENCH = None
# This shared 2-core VM stalls a process for up to ~5 ms now and then (non-preemptive kernel
# under builds), and under full load (ctest -j2 beside the CAN loops) the emulator process was
# seen stalled 20-100 ms while the server went on sending SYNCs, failing ~1 run in 17 at 20
# periods: the link's limits are set for it, not for the bench (defaults 3 periods, 100 ms).
FEEDBACK_TIMEOUT_PERIODS = 150
RIG_CONFIG = {"feedback_timeout_periods": FEEDBACK_TIMEOUT_PERIODS, "heartbeat_timeout_ms": 300,
              "heartbeat_producer_ms": 20}
# A short dry/wet sequence: 0.3 s dry at 10 N*m, spray at 1.5 s, end at 3 s.
SEQUENCE = None


def short_sequence():
    seq = json.loads(subprocess.run([MATBENCH, "sequences", "paper-dry-wet"], check=True, capture_output=True,
                                    text=True).stdout)
    seq["name"] = "can-short"
    seq["duration_s"] = 3.0
    seq["steps"] = [{"at_s": 0.2, "action": "torque_ramp", "target_Nm": 10, "rate_Nm_per_s": 20, "phase": "dry"},
                    {"at_s": 1.5, "action": "spray", "on": True, "phase": "wet"}]
    return seq


class Emulator:
    def __init__(self, tmp, *extra):
        self.bus = os.path.join(tmp, "bus.sock")
        self.control = os.path.join(tmp, "ctl.sock")
        self.log = os.path.join(tmp, "emu.log")
        self.proc = subprocess.Popen([MATBENCH, "emulate", "--can", "unix:" + self.bus, "--rig-config",
                                      os.path.join(tmp, "rig.json"), "--control", self.control, "--log", self.log,
                                      *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        if not line.startswith("emulating on"):
            raise RuntimeError(f"emulator did not start: {line!r} {self.proc.stderr.read()}")

    def inject(self, spec):
        s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        me = self.control + ".client"
        if os.path.exists(me):
            os.unlink(me)
        s.bind(me)
        s.settimeout(5)
        s.sendto(spec.encode(), self.control)
        reply = s.recv(256).decode()
        s.close()
        os.unlink(me)
        return reply

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdout, self.proc.stderr):
            f.close()


class CanServer(test_server.Server):
    def __init__(self, db, bus, rig_config):
        self.db = db
        self.proc = subprocess.Popen([MATBENCH, "serve", "--port", "0", "--db", db, "--rig", "can:unix:" + bus,
                                      "--rig-config", rig_config],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        if not line.startswith("listening on http://"):
            err = self.proc.stderr.read() if self.proc.poll() is not None else ""
            raise RuntimeError(f"server did not start: {line!r} {err}")
        self.base = line.strip()[len("listening on "):]
        self.port = int(self.base.rsplit(":", 1)[1])


class Link(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="matbench-can-")
        with open(os.path.join(self.tmp, "rig.json"), "w") as f:
            json.dump(RIG_CONFIG, f)
        self.emu = Emulator(self.tmp)
        self.srv = None

    def tearDown(self):
        if self.srv:
            self.srv.stop()
        self.emu.stop()
        shutil.rmtree(self.tmp, ignore_errors=True)

    def serve(self):
        self.srv = CanServer(os.path.join(self.tmp, "runs.db"), self.emu.bus, os.path.join(self.tmp, "rig.json"))
        test_server.MATBENCH = MATBENCH
        return self.srv

    def start_run(self, strategy="flc"):
        # A faulted run before this one latched the interlock: clear it (the rig is safe now).
        self.srv.post("/api/v1/reset", {})
        st, r, _ = self.srv.post("/api/v1/runs", {"strategy": strategy, "sequence": SEQUENCE, "pace": "realtime",
                                                  "seed": 1})
        self.assertEqual(st, 201, r)
        return r["id"]

    def samples(self, rid):
        st, body, _ = self.srv.get(f"/api/v1/runs/{rid}/samples?format=csv")
        self.assertEqual(st, 200)
        # Skip the export's '#' metadata block (docs/data.md).
        text = "\n".join(l for l in body.decode().splitlines() if not l.startswith("#"))
        rows = list(csv.DictReader(io.StringIO(text)))
        return rows

    def test_emulate_and_serve_complete_a_run_started_over_rest_and_status_shows_the_link(self):
        srv = self.serve()
        st, s, _ = srv.get("/api/v1/status")
        self.assertEqual(s["rig"]["kind"], "can")
        st, r, _ = srv.post("/api/v1/runs", {"strategy": "flc", "sequence": SEQUENCE, "pace": "fast"})
        self.assertNotIn(st, (200, 201), "a CAN rig runs at realtime pace only")
        rid = self.start_run()
        srv.wait_running(rid, min_t=0.5)
        link = srv.get("/api/v1/status")[1]["rig"]["link"]
        self.assertEqual(link["state"], "running")
        self.assertEqual(link["bus_state"], "error-active")
        self.assertEqual([n["nmt"] for n in link["nodes"]], ["operational"] * 3)
        self.assertEqual([n["cia402"] for n in link["nodes"][:2]], ["operation_enabled"] * 2)
        self.assertLess(link["nodes"][0]["tpdo_age_ms"], 1000)
        self.assertIsNone(link["fault"])
        run = srv.wait_final(rid, timeout=40)
        self.assertEqual(run["status"], "completed", run)
        rows = self.samples(rid)
        self.assertGreater(len(rows), 2900)  # 3 s at 1 kHz (a descheduled period is skipped)
        dry = [m for m in run["metrics"] if m["name"] == "dry"][0]
        self.assertGreater(dry["mu_hat"], 0.45)  # FLC climbs toward the dry peak (0.6) over CAN
        self.assertIsNone(dry["mu_true"])  # no ground truth over CAN
        # The run's traffic, beside the run, in candump -L format; log2asc reads it.
        st, log, hdrs = srv.get(f"/api/v1/runs/{rid}/can.log")
        self.assertEqual(st, 200)
        self.assertTrue(hdrs["Content-Type"].startswith("text/plain"))
        self.assertEqual(hdrs["Transfer-Encoding"], "chunked", "streamed from the file, not built in memory")
        lines = log.decode().splitlines()
        self.assertGreater(len(lines), 3000 * 5)  # >= SYNC, 3 RPDOs, 2 TPDOs per period
        for line in lines[:50] + lines[-50:]:
            self.assertRegex(line, r"^\(\d+\.\d{6}\) unix [0-9A-F]{3}#([0-9A-F]{2})*$")
        if shutil.which("log2asc"):
            path = os.path.join(self.tmp, "run.log")
            with open(path, "wb") as f:
                f.write(log)
            asc = subprocess.run(["log2asc", "-I", path, "unix"], capture_output=True, text=True, timeout=30)
            self.assertEqual(asc.returncode, 0, asc.stderr)
        st, err, _ = srv.get("/api/v1/runs/999/can.log")
        self.assertEqual((st, err["field"]), (404, "id"))

    def test_killing_the_emulator_mid_run_faults_the_run_within_the_configured_periods_with_samples_kept(self):
        srv = self.serve()
        rid = self.start_run()
        s = srv.wait_running(rid, min_t=1.0)
        t_seen = s["run"]["t"]
        self.emu.proc.kill()
        self.emu.proc.wait()
        run = srv.wait_final(rid, timeout=20)
        self.assertEqual(run["status"], "faulted", run)
        self.assertIn("drive_fault: bus: link lost", run["reason"])
        rows = self.samples(rid)
        self.assertGreater(len(rows), 900)  # the second before the kill is kept
        t_end = next(float(r["t"]) for r in rows if r["state"] in ("6", "6.0"))  # first faulted sample
        periods = round((t_end - t_seen) / 0.001)
        print(f"\nkill -9 of the emulator: run faulted {periods} periods after the last status read before the kill",
              file=sys.stderr)
        # The link goes down at the next read; the status read precedes the kill by HTTP latency.
        self.assertLessEqual(periods, FEEDBACK_TIMEOUT_PERIODS + 200)
        self.assertEqual(float(rows[-1]["torque_cmd"]), 0.0)

    def test_each_injected_fault_faults_the_run_naming_node_and_reason(self):
        srv = self.serve()
        cases = [("fault:1", "wheel (node 1): EMCY 0x2310", 10),
                 ("drop-tpdo:2", f"roller (node 2): no TPDO for {FEEDBACK_TIMEOUT_PERIODS} periods",
                  FEEDBACK_TIMEOUT_PERIODS + 10),
                 ("freeze:1", "wheel (node 1): feedback frozen", 50 + 10),
                 ("heartbeat-stop:3", "spray (node 3): heartbeat timeout (300 ms)", 300 + 40),
                 ("bus-off", "bus: bus-off", 10)]
        for spec, text, bound in cases:
            with self.subTest(spec=spec):
                self.assertEqual(self.emu.inject("clear"), "ok")
                rid = self.start_run()
                s = srv.wait_running(rid, min_t=0.4)
                t_seen = s["run"]["t"]
                self.assertEqual(self.emu.inject(spec), "ok")
                run = srv.wait_final(rid, timeout=20)
                self.assertEqual(run["status"], "faulted", run)
                self.assertIn(text, run["reason"])
                rows = self.samples(rid)
                t_end = next(float(r["t"]) for r in rows if r["state"] in ("6", "6.0"))  # first faulted sample
                periods = round((t_end - t_seen) / 0.001)
                print(f"\n{spec:18s} faulted {periods} periods after the last status read before the injection: "
                      f"{run['reason']}", file=sys.stderr)
                # Upper bound: the detection limit plus the HTTP round trips between status read and injection.
                self.assertLessEqual(periods, bound + 150)
                self.assertEqual(float(rows[-1]["torque_cmd"]), 0.0)
        self.assertIn("must be an integer", self.emu.inject("drop-tpdo:999"))

    def test_the_live_stream_carries_a_link_event_when_a_node_or_the_bus_changes(self):
        srv = self.serve()
        ws = WsClient("127.0.0.1", srv.port, timeout=15)
        try:
            self.assertEqual(ws.recv_json()["type"], "hello")

            def next_link(pred, timeout=15):
                deadline = time.time() + timeout
                while time.time() < deadline:
                    m = ws.recv_json()
                    self.assertIsNotNone(m, "the live stream closed")
                    if m.get("type") == "event" and m.get("event") == "link" and pred(m["link"]):
                        return m["link"]
                self.fail("no matching link event")

            rid = self.start_run()
            # The run's start-up configures the nodes: a link event with them operational.
            link = next_link(lambda l: l.get("state") == "running" and
                             [n["nmt"] for n in l["nodes"]] == ["operational"] * 3 and
                             l["nodes"][0].get("cia402") == "operation_enabled")
            self.assertEqual(link["bus_state"], "error-active")
            self.assertEqual(link["error_counters"], {"tx": 0, "rx": 0})
            for n in link["nodes"]:
                self.assertIsInstance(n["heartbeat_age_ms"], (int, float))
            srv.wait_running(rid, min_t=0.4)
            self.assertEqual(self.emu.inject("bus-off"), "ok")
            link = next_link(lambda l: l.get("fault") is not None)
            self.assertEqual(link["fault"]["reason"], "bus_off")
            self.assertEqual(link["bus_state"], "bus-off")
            self.assertGreaterEqual(link["error_frames"], 1)
            run = srv.wait_final(rid, timeout=20)
            self.assertEqual(run["status"], "faulted", run)
            # The same state GET /status shows (the discrete part of it).
            st = srv.get("/api/v1/status")[1]["rig"]["link"]
            self.assertEqual((st["bus_state"], st["fault"]["reason"]), ("bus-off", "bus_off"))
        finally:
            ws.close()
            self.emu.inject("clear")

    def test_headless_run_on_the_can_rig_completes_and_the_traffic_log_parses_with_log2asc(self):
        seq = os.path.join(self.tmp, "seq.json")
        with open(seq, "w") as f:
            json.dump(SEQUENCE, f)
        out = subprocess.run([MATBENCH, "run", "--strategy", "pso", "--sequence", seq, "--rig",
                              "can:unix:" + self.emu.bus, "--rig-config", os.path.join(self.tmp, "rig.json"),
                              "--json"], capture_output=True, text=True, timeout=60)
        self.assertEqual(out.returncode, 0, out.stderr)
        j = json.loads(out.stdout)
        self.assertEqual(j["status"], "completed")
        self.emu.stop()  # the log is complete once the emulator has stopped
        with open(self.emu.log) as f:
            lines = f.read().splitlines()
        self.assertGreater(len(lines), 3000 * 5)
        for line in lines[:50]:
            self.assertRegex(line, r"^\(\d+\.\d{6}\) unix [0-9A-F]{3}#([0-9A-F]{2})*$")
        self.assertIn(" unix 080#", "\n".join(lines))
        if shutil.which("log2asc"):
            asc = subprocess.run(["log2asc", "-I", self.emu.log, "unix"], capture_output=True, text=True, timeout=30)
            self.assertEqual(asc.returncode, 0, asc.stderr)
            self.assertIn("181", asc.stdout)
            self.assertGreater(len(asc.stdout.splitlines()), len(lines) // 2)
        else:
            print("log2asc not installed: candump -L syntax checked by regex only", file=sys.stderr)

    def test_a_saved_mapping_given_to_emulate_is_refused_by_check_naming_the_entry_and_repaired_by_write(self):
        # The emulated wheel boots with RPDO1's controlword and target torque swapped, the roller
        # with TPDO2 invalid (COB-ID bit 31): a drive whose saved mapping differs from the master's.
        self.emu.stop()
        self.emu = Emulator(self.tmp, "--saved-mapping", "wheel:0x1600=0x60710010,0x60400010",
                            "--saved-cob-id", "roller:0x1801=0xC0000282")
        seq = os.path.join(self.tmp, "seq.json")
        with open(seq, "w") as f:
            json.dump(SEQUENCE, f)

        def run(wheel, roller):
            cfg = dict(RIG_CONFIG, wheel={"pdo_mapping": wheel}, roller={"pdo_mapping": roller})
            path = os.path.join(self.tmp, f"rig-{wheel}-{roller}.json")
            with open(path, "w") as f:
                json.dump(cfg, f)
            return subprocess.run([MATBENCH, "run", "--strategy", "flc", "--sequence", seq, "--rig",
                                   "can:unix:" + self.emu.bus, "--rig-config", path, "--json"],
                                  capture_output=True, text=True, timeout=60)

        out = run("check", "check")
        self.assertEqual(out.returncode, 1, out.stdout)
        self.assertIn('CAN start-up: wheel (node 1): 0x1600:01 RPDO1 entry 1 maps 0x60710010 (0x6071:00, 16 bits), '
                      'the master needs 0x60400010 (0x6040:00 controlword, 16 bits); wheel.pdo_mapping "write" makes '
                      'the master write it', out.stderr)
        out = run("write", "check")
        self.assertEqual(out.returncode, 1, out.stdout)
        self.assertIn('CAN start-up: roller (node 2): 0x1801:01 TPDO2 COB-ID is 0xC0000282 (PDO invalid: bit 31 set; '
                      '11-bit CAN-ID 0x282), the master listens on 0x282: it needs 0x00000282 or 0x40000282 (PDO '
                      'valid, 11-bit CAN-ID 0x282, bit 30 either); roller.pdo_mapping "write" makes the master write it',
                      out.stderr)
        out = run("write", "write")
        self.assertEqual(out.returncode, 0, out.stderr)
        self.assertEqual(json.loads(out.stdout)["status"], "completed")

    def test_bad_can_options_exit_non_zero_naming_the_problem(self):
        r = subprocess.run([MATBENCH, "serve", "--port", "0", "--rig", "can:unix:" + self.tmp + "/nobus"],
                           capture_output=True, text=True, timeout=20)
        self.assertEqual(r.returncode, 1)
        self.assertIn("connect", r.stderr)
        r = subprocess.run([MATBENCH, "emulate", "--can", "unix:" + self.tmp + "/b2", "--inject", "explode:1"],
                           capture_output=True, text=True, timeout=20)
        self.assertEqual(r.returncode, 2)
        self.assertIn("fault injection 'explode:1'", r.stderr)
        for bus, flag, value, message in (
                ("b4", "--saved-mapping", "wheel:0x1700=1", "saved mapping: node 1 has no PDO mapping parameter 0x1700"),
                ("b5", "--saved-cob-id", "wheel:0x1400", "saved COB-ID 'wheel:0x1400': expected NODE:INDEX=COBID")):
            r = subprocess.run([MATBENCH, "emulate", "--can", "unix:" + self.tmp + "/" + bus, flag, value],
                               capture_output=True, text=True, timeout=20)
            self.assertEqual(r.returncode, 2, flag)
            self.assertIn(message, r.stderr)
        with open(os.path.join(self.tmp, "bad.json"), "w") as f:
            f.write('{"wheel": {"node": 0}}')
        r = subprocess.run([MATBENCH, "emulate", "--can", "unix:" + self.tmp + "/b3", "--rig-config",
                            os.path.join(self.tmp, "bad.json")], capture_output=True, text=True, timeout=20)
        self.assertEqual(r.returncode, 2)
        self.assertIn("wheel.node = 0 is below the minimum 1", r.stderr)
        r = subprocess.run([MATBENCH, "can-status", "nocan9"], capture_output=True, text=True, timeout=20)
        self.assertEqual(r.returncode, 1)
        self.assertIn("nocan9", r.stderr)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    args, rest = ap.parse_known_args()
    MATBENCH = os.path.abspath(args.matbench)
    SEQUENCE = short_sequence()
    unittest.main(argv=[sys.argv[0], "-v", *rest])
