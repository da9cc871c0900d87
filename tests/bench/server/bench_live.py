#!/usr/bin/env python3
"""Benchmark of `matbench serve` (not a test):
  1. a realtime run with no WebSocket client, then the same run with N clients (default 20):
     loop wake-up latency p50/p99/max and overruns (from the run's "timing" event), and the
     sample-to-client latency (client CLOCK_MONOTONIC at receipt minus the pub_ns at which the
     newest / oldest sample of the message left the control loop; same host, same clock);
  2. CSV export of a full 75 s paper-dry-wet run (fast pace), time to the last byte.
Each run also reports the machine's load while it ran (CPU busy share of all cores from
/proc/stat, and the 1-minute load average): the machine may be shared.
Usage: bench_live.py --matbench build/server/matbench [--clients 20] [--seconds 20] [--serve-arg=--spin-us=0]..."""
import argparse
import http.client
import json
import os
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "server"))
from wsclient import WsClient  # noqa: E402

# See tests/server/test_server.py: until the plant's speed estimate uses the window's real
# duration, realtime runs on the simulated rig use a one-period window with a finer encoder.
RT_RIG = {}  # default simulated rig


def pct(v, p):
    if not v:
        return float("nan")
    v = sorted(v)
    return v[min(len(v) - 1, int(round(p / 100 * (len(v) - 1))))]


def cpu_times():
    """(busy, total) jiffies of all CPUs from /proc/stat."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    idle = v[3] + v[4]
    return sum(v) - idle, sum(v)


class Load:
    """The machine's CPU busy share [%] and load average over a with-block."""
    def __enter__(self):
        self.t0 = cpu_times()
        self.w0 = time.monotonic()
        return self

    def __exit__(self, *exc):
        self.wall = time.monotonic() - self.w0
        b1, t1 = cpu_times()
        self.busy = 100.0 * (b1 - self.t0[0]) / max(1, t1 - self.t0[1])
        self.loadavg = float(open("/proc/loadavg").read().split()[0])

    def __str__(self):
        return f"machine: {self.busy:.0f} % CPU busy of {os.cpu_count()} cores, load average {self.loadavg:.2f}"


class Srv:
    def __init__(self, exe, db, extra=()):
        self.p = subprocess.Popen([exe, "serve", "--port", "0", "--db", db, *extra], stdout=subprocess.PIPE,
                                  stderr=subprocess.DEVNULL, text=True)
        self.base = self.p.stdout.readline().strip().split()[-1]
        self.port = int(self.base.rsplit(":", 1)[1])

    def call(self, method, path, body=None):
        data = json.dumps(body).encode() if body is not None else (b"" if method == "POST" else None)
        req = urllib.request.Request(self.base + path, data=data, method=method,
                                     headers={"Content-Type": "application/json"} if data else {})
        with urllib.request.urlopen(req, timeout=120) as r:
            return json.loads(r.read())

    def wait(self, rid, pred, timeout=200):
        t0 = time.time()
        while time.time() - t0 < timeout:
            r = self.call("GET", f"/api/v1/runs/{rid}")
            if pred(r):
                return r
            time.sleep(0.1)
        raise RuntimeError("timeout")

    def stop(self):
        self.p.terminate()
        self.p.wait(timeout=20)


def realtime_run(srv, seconds):
    rid = srv.call("POST", "/api/v1/runs", {"pace": "realtime", "seed": 1, "rig": RT_RIG})["id"]
    t0 = time.time()
    while time.time() - t0 < seconds + 30:
        s = srv.call("GET", "/api/v1/status")
        if s["run"] and s["run"]["id"] == rid and s["run"]["state"] == "running" and s["run"]["t"] >= seconds:
            break
        if srv.call("GET", f"/api/v1/runs/{rid}")["status"] not in ("queued", "running"):
            break
        time.sleep(0.2)
    srv.call("POST", f"/api/v1/runs/{rid}/abort")
    run = srv.wait(rid, lambda r: r["status"] not in ("queued", "running"))
    timing = [e for e in run["events"] if e["type"] == "timing"][-1]["data"]
    return run, timing


def server_cpu_s(pid):
    """utime + stime [s] of the server's threads other than the control loop and its recorder
    (both named matbench-loop): the publisher, which builds the live messages, and the HTTP /
    WebSocket threads that send them (/proc/PID/task/TID/stat)."""
    total = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/stat") as f:
                s = f.read()
        except OSError:
            continue
        comm = s[s.index("(") + 1:s.rindex(")")]
        if comm == "matbench-loop":
            continue
        v = s.rsplit(")", 1)[1].split()
        total += int(v[11]) + int(v[12])
    return total / os.sysconf("SC_CLK_TCK")


def client_thread(port, stop, lat_new, lat_old, counts, idx, fmt="json"):
    ws = WsClient("127.0.0.1", port, timeout=30, path=f"/api/v1/live?format={fmt}")
    ws.recv_json()
    n = 0
    dropped = 0
    try:
        while not stop.is_set():
            raw = ws.recv()
            if raw is None:
                break
            now = time.monotonic_ns()
            if isinstance(raw, bytes):  # binary samples frame (server/http/hub.h)
                _, dropped, *_ = struct.unpack_from("<6I", raw, 0)
                pub = struct.unpack_from("<2q", raw, 32)
                n += 1
                lat_new.append((now - pub[1]) / 1e6)
                lat_old.append((now - pub[0]) / 1e6)
                continue
            m = json.loads(raw)
            if m.get("type") == "samples":
                n += 1
                lat_new.append((now - m["pub_ns"][1]) / 1e6)
                lat_old.append((now - m["pub_ns"][0]) / 1e6)
                dropped = m["dropped"]
    except OSError:
        pass
    counts[idx] = (n, dropped)
    ws.close()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    ap.add_argument("--clients", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=20.0, help="run time of each realtime run [s]")
    ap.add_argument("--serve-arg", action="append", default=[], help="extra option of matbench serve (repeatable)")
    ap.add_argument("--no-export", action="store_true", help="skip the CSV export part")
    ap.add_argument("--client-format", choices=("json", "binary"), default="json",
                    help="how the WebSocket clients take their samples (?format=)")
    ap.add_argument("--skip-idle", action="store_true", help="only the run with clients")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="matbench-bench-")
    srv = Srv(os.path.abspath(a.matbench), os.path.join(tmp, "b.db"), a.serve_arg)
    try:
        if not a.skip_idle:
            c0 = server_cpu_s(srv.p.pid)
            with Load() as load0:
                _, t0 = realtime_run(srv, a.seconds)
            c0 = server_cpu_s(srv.p.pid) - c0
            print("realtime setup:", {k: t0.get(k) for k in ("sched_fifo", "memory_locked", "timer_slack_1ns", "cpu", "spin_us")})
            print(" ", load0)
            print(f"no clients : wake latency p50 {t0['wake_latency_us']['p50']:.0f} us, p99 "
                  f"{t0['wake_latency_us']['p99']:.0f} us, max {t0['wake_latency_us']['max']:.0f} us; "
                  f"overruns {t0['overruns']} (missed periods {t0['missed_periods']}) over {t0['cycles']} cycles; "
                  f"server CPU outside the loop {100 * c0 / load0.wall:.1f} % of a core")

        stop = threading.Event()
        lat_new, lat_old = [], []
        counts = [None] * a.clients
        th = [threading.Thread(target=client_thread, args=(srv.port, stop, lat_new, lat_old, counts, i,
                                                           a.client_format), daemon=True)
              for i in range(a.clients)]
        for t in th:
            t.start()
        time.sleep(0.5)
        c1 = server_cpu_s(srv.p.pid)
        with Load() as load1:
            _, t1 = realtime_run(srv, a.seconds)
        c1 = server_cpu_s(srv.p.pid) - c1
        stop.set()
        for t in th:
            t.join(timeout=5)
        msgs = sum(c[0] for c in counts if c)
        drops = sum(c[1] for c in counts if c)
        print(f"{a.clients} clients: wake latency p50 {t1['wake_latency_us']['p50']:.0f} us, p99 "
              f"{t1['wake_latency_us']['p99']:.0f} us, max {t1['wake_latency_us']['max']:.0f} us; "
              f"overruns {t1['overruns']} (missed periods {t1['missed_periods']}) over {t1['cycles']} cycles")
        print(" ", load1)
        print(f"  server CPU outside the loop with {a.clients} {a.client_format} clients: {100 * c1 / load1.wall:.1f} % of a core"
              + ("" if a.skip_idle else f" ({100 * (c1 / load1.wall - c0 / load0.wall) / a.clients:.2f} % per client "
                                        "over the run without clients)"))
        print(f"  sample-to-client latency, newest sample of each message: p50 {pct(lat_new, 50):.1f} ms, "
              f"p99 {pct(lat_new, 99):.1f} ms, max {max(lat_new):.1f} ms")
        print(f"  oldest sample of each message (includes the 20 ms batching): p50 {pct(lat_old, 50):.1f} ms, "
              f"p99 {pct(lat_old, 99):.1f} ms")
        print(f"  {msgs} samples messages received ({msgs / a.clients / a.seconds:.1f} /s per client), "
              f"samples dropped for slow clients: {drops}")

        if a.no_export:
            return
        rid = srv.call("POST", "/api/v1/runs", {"pace": "fast", "seed": 1})["id"]
        run = srv.wait(rid, lambda r: r["status"] == "completed", timeout=60)
        times = []
        for _ in range(5):
            c = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=60)
            t = time.perf_counter()
            c.request("GET", f"/api/v1/runs/{rid}/samples?format=csv")
            r = c.getresponse()
            size = 0
            while True:
                b = r.read(1 << 16)
                if not b:
                    break
                size += len(b)
            times.append(time.perf_counter() - t)
            c.close()
        print(f"CSV export of a 75 s run ({run['sample_count']} samples, {size / 1e6:.1f} MB): median "
              f"{statistics.median(times) * 1000:.0f} ms, min {min(times) * 1000:.0f} ms over 5")
    finally:
        srv.stop()
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
