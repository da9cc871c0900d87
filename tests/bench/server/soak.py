#!/usr/bin/env python3
"""Soak of `matbench serve` (issue 9 item 9; a benchmark, not a test): WebSocket clients, some
of which never read, and REST pollers against back-to-back realtime runs for SECONDS.

It shows
  - the control loop's wake-up latency p99 during the soak against an idle run (no client,
    no poller) of the same length: target within 20 % of idle;
  - the server's RSS at the start and the end of the soak (and its maximum): target flat;
  - that every reading client got every event of every run (the same event sequence as every
    other reader, run_end included);
  - when the non-reading clients were disconnected (the server's --ws-stall-s).

Usage: soak.py --matbench build/server/matbench [--seconds 600] [--readers 40] [--stalled 10]
               [--pollers 4] [--run-s 60] [--ws-stall-s 10] [--json FILE]
Loopback only; every loop is bounded by --seconds."""
import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "server"))
from wsclient import WsClient  # noqa: E402


class Srv:
    def __init__(self, exe, db, *extra):
        self.p = subprocess.Popen([exe, "serve", "--port", "0", "--db", db, *extra], stdout=subprocess.PIPE,
                                  stderr=subprocess.DEVNULL, text=True)
        self.base = self.p.stdout.readline().strip().split()[-1]
        self.port = int(self.base.rsplit(":", 1)[1])

    def call(self, method, path, body=None):
        data = json.dumps(body).encode() if body is not None else (b"" if method == "POST" else None)
        req = urllib.request.Request(self.base + path, data=data, method=method,
                                     headers={"Content-Type": "application/json"} if body is not None else {})
        with urllib.request.urlopen(req, timeout=60) as r:
            return json.loads(r.read())

    def rss_kb(self):
        with open(f"/proc/{self.p.pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        return 0

    def stop(self):
        self.p.terminate()
        self.p.wait(timeout=30)


def live_status(srv):
    """The live hub's counters from /status, wherever the status document nests them."""
    def find(o):
        if isinstance(o, dict):
            if "disconnected_slow" in o:
                return o
            for v in o.values():
                r = find(v)
                if r is not None:
                    return r
        return None
    return find(srv.call("GET", "/api/v1/status")) or {}


def realtime_run(srv, seconds):
    """One realtime run of paper-sim, aborted after `seconds` of run time: (id, timing, events)."""
    rid = srv.call("POST", "/api/v1/runs", {"pace": "realtime", "seed": 1, "sequence": "paper-sim"})["id"]
    deadline = time.time() + seconds + 60
    while time.time() < deadline:
        s = srv.call("GET", "/api/v1/status")
        r = s.get("run")
        if r and r["id"] == rid and r["state"] == "running" and r["t"] >= seconds:
            srv.call("POST", f"/api/v1/runs/{rid}/abort")
            break
        if srv.call("GET", f"/api/v1/runs/{rid}")["status"] not in ("queued", "running"):
            break
        time.sleep(0.2)
    while True:
        run = srv.call("GET", f"/api/v1/runs/{rid}")
        if run["status"] not in ("queued", "running") and any(e["type"] == "timing" for e in run["events"]):
            break
        if time.time() > deadline:
            raise RuntimeError(f"run {rid} did not end")
        time.sleep(0.1)
    timing = [e for e in run["events"] if e["type"] == "timing"][-1]["data"]
    return rid, timing, run


def reader(port, stop, events, idx):
    """Reads everything; keeps the event messages per run."""
    mine = {}
    events[idx] = mine
    try:
        ws = WsClient("127.0.0.1", port, timeout=30)
        ws.recv_json()  # hello
        while not stop.is_set():
            m = ws.recv_json()
            if m is None:
                mine.setdefault("_closed", True)
                break
            if m.get("type") == "event" and m.get("run") is not None:
                mine.setdefault(m["run"], []).append(m.get("event"))
        ws.close()
    except OSError as e:
        mine["_error"] = str(e)


def stalled(port, conns):
    """Upgrades, then never reads: a tiny receive buffer so that the server's writes stall."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect(("127.0.0.1", port))
    s.sendall((f"GET /api/v1/live HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
               "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
               "Sec-WebSocket-Version: 13\r\n\r\n").encode())
    conns.append((s, time.time()))


def poller(srv, stop, counts, idx):
    n = err = 0
    paths = ["/api/v1/status", "/api/v1/runs?limit=20", "/api/v1/health"]
    while not stop.is_set():
        try:
            srv.call("GET", paths[n % len(paths)])
        except Exception:  # noqa: BLE001 - counted, reported
            err += 1
        n += 1
        time.sleep(0.25)
    counts[idx] = (n, err)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    ap.add_argument("--seconds", type=float, default=600, help="soak duration [s]")
    ap.add_argument("--readers", type=int, default=40)
    ap.add_argument("--stalled", type=int, default=10)
    ap.add_argument("--pollers", type=int, default=4)
    ap.add_argument("--run-s", type=float, default=60, help="run time of each realtime run [s]")
    ap.add_argument("--ws-stall-s", type=int, default=10)
    ap.add_argument("--json", help="write the summary here too")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="matbench-soak-")
    srv = Srv(os.path.abspath(a.matbench), os.path.join(tmp, "soak.db"), "--ws-stall-s", str(a.ws_stall_s))
    out = {"config": vars(a)}
    try:
        _, idle, _ = realtime_run(srv, a.run_s)
        out["idle"] = {"p99_us": idle["wake_latency_us"]["p99"], "p50_us": idle["wake_latency_us"]["p50"],
                       "max_us": idle["wake_latency_us"]["max"], "overruns": idle["overruns"]}
        print(f"idle run (paper-sim, at most {a.run_s:.0f} s, no client): wake latency p50 "
              f"{idle['wake_latency_us']['p50']:.0f} us, "
              f"p99 {idle['wake_latency_us']['p99']:.0f} us, max {idle['wake_latency_us']['max']:.0f} us", flush=True)

        stop = threading.Event()
        events = [None] * a.readers
        threads = [threading.Thread(target=reader, args=(srv.port, stop, events, i), daemon=True)
                   for i in range(a.readers)]
        counts = [None] * a.pollers
        threads += [threading.Thread(target=poller, args=(srv, stop, counts, i), daemon=True)
                    for i in range(a.pollers)]
        for t in threads:
            t.start()
        conns = []
        for _ in range(a.stalled):
            stalled(srv.port, conns)
        slow0 = live_status(srv).get("disconnected_slow", 0)
        t_start = time.time()
        rss = [(0.0, srv.rss_kb())]
        runs, slow_at = [], None
        sampler_stop = threading.Event()

        def sample():
            nonlocal slow_at
            while not sampler_stop.wait(5):
                rss.append((time.time() - t_start, srv.rss_kb()))
                if slow_at is None and live_status(srv).get("disconnected_slow", 0) - slow0 >= a.stalled:
                    slow_at = time.time() - t_start
        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        while time.time() - t_start < a.seconds:
            left = a.seconds - (time.time() - t_start)
            rid, timing, run = realtime_run(srv, max(5.0, min(a.run_s, left)))
            runs.append({"id": rid, "p99_us": timing["wake_latency_us"]["p99"],
                         "max_us": timing["wake_latency_us"]["max"], "overruns": timing["overruns"],
                         "live_dropped": timing.get("live_dropped"), "status": run["status"]})
            print(f"  run {rid}: p99 {timing['wake_latency_us']['p99']:.0f} us, max "
                  f"{timing['wake_latency_us']['max']:.0f} us, overruns {timing['overruns']}, "
                  f"RSS {srv.rss_kb() / 1024:.1f} MB at {time.time() - t_start:.0f} s", flush=True)
        time.sleep(2)  # the last run's events reach the readers
        sampler_stop.set()
        sampler.join(10)
        rss.append((time.time() - t_start, srv.rss_kb()))
        stop.set()
        live = live_status(srv)
        for s, _ in conns:
            s.close()
        for t in threads:
            t.join(timeout=35)

        # Every reader got the same events of every run, run_end included.
        ids = [r["id"] for r in runs]
        ref = {rid: events[0].get(rid) if events[0] else None for rid in ids}
        missing = []
        for i, ev in enumerate(events):
            for rid in ids:
                got = (ev or {}).get(rid)
                if got != ref[rid] or not got or "run_end" not in got:
                    missing.append((i, rid, len(got or [])))
        soak_p99 = max(r["p99_us"] for r in runs)
        out.update({
            "runs": runs,
            "soak_p99_us_worst_run": soak_p99,
            "p99_ratio_to_idle": soak_p99 / max(idle["wake_latency_us"]["p99"], 1e-9),
            "rss_kb": {"start": rss[0][1], "end": rss[-1][1], "max": max(k for _, k in rss)},
            "events_per_run": {rid: len(ref[rid] or []) for rid in ids},
            "readers_missing_events": missing,
            "stalled_disconnected_after_s": slow_at,
            "live": live,
            "pollers": {"requests": sum(c[0] for c in counts if c), "errors": sum(c[1] for c in counts if c)},
        })
        print(f"soak {a.seconds:.0f} s: {a.readers} readers, {a.stalled} not reading, {a.pollers} pollers, "
              f"{len(runs)} realtime runs")
        print(f"  loop p99: worst run {soak_p99:.0f} us vs idle {idle['wake_latency_us']['p99']:.0f} us "
              f"(ratio {out['p99_ratio_to_idle']:.2f}; target <= 1.20)")
        print(f"  RSS: start {rss[0][1] / 1024:.1f} MB, end {rss[-1][1] / 1024:.1f} MB, "
              f"max {out['rss_kb']['max'] / 1024:.1f} MB")
        print(f"  events: {sum(out['events_per_run'].values())} per reader over {len(ids)} runs; "
              f"readers missing any: {len(missing)}")
        print(f"  non-reading clients all disconnected after: "
              f"{'%.0f s' % slow_at if slow_at is not None else 'not within the soak'} "
              f"(--ws-stall-s {a.ws_stall_s}; sampled every 5 s); hub: {live}")
        print(f"  pollers: {out['pollers']['requests']} requests, {out['pollers']['errors']} errors")
        if a.json:
            with open(a.json, "w") as f:
                json.dump(out, f, indent=1)
    finally:
        srv.stop()
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
