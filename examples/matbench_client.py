#!/usr/bin/env python3
"""A matbench REST + live-stream client on the Python 3 standard library only.

    python3 examples/matbench_client.py [--url http://127.0.0.1:8080] [--strategy sg]
        [--sequence paper-sim] [--seed 1] [--csv run.csv] [--live]

Starts a run (POST /api/v1/runs, pace fast), polls it until it ends (GET /api/v1/runs/ID),
prints its metrics per phase, and exports its samples as CSV (GET /api/v1/runs/ID/samples).
With --live it also listens on the WebSocket /api/v1/live while the run goes and counts the
sample batches and events of this run (a minimal RFC 6455 client: text frames, ping, close).
Run by CTest docs.Examples against a real `matbench serve`.
"""
import argparse
import base64
import json
import os
import socket
import struct
import sys
import threading
import time
import urllib.parse
import urllib.request


def call(base, method, path, body=None):
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(base + "/api/v1" + path, data=data, method=method,
                                 headers={"Content-Type": "application/json"} if data else {})
    with urllib.request.urlopen(req, timeout=60) as r:
        raw = r.read()
        return json.loads(raw) if r.headers.get("Content-Type", "").startswith("application/json") else raw


class Live:
    """Just enough WebSocket to read the server's text messages."""

    def __init__(self, base):
        u = urllib.parse.urlparse(base)
        self.sock = socket.create_connection((u.hostname, u.port or 80), timeout=30)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET /api/v1/live HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")
                          .encode())
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            self.buf += self.sock.recv(4096)
        head, _, self.buf = self.buf.partition(b"\r\n\r\n")
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise RuntimeError("live stream refused: " + head.decode(errors="replace"))

    def _read(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def _send(self, opcode, payload):
        mask = os.urandom(4)
        self.sock.sendall(bytes([0x80 | opcode, 0x80 | len(payload)]) + mask +
                          bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def message(self):
        """The next JSON message, or None when the server closes."""
        msg = b""
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack("!H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack("!Q", self._read(8))[0]
            payload, op = self._read(n), b0 & 0x0F
            if op == 0x9:
                self._send(0xA, payload)
            elif op == 0x8:
                return None
            elif op in (0x0, 0x1):
                msg += payload
                if b0 & 0x80:
                    return json.loads(msg)

    def close(self):
        try:
            self._send(0x8, struct.pack("!H", 1000))
        finally:
            self.sock.close()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default=os.environ.get("MATBENCH_URL", "http://127.0.0.1:8080"))
    ap.add_argument("--strategy", default="sg")
    ap.add_argument("--sequence", default="paper-sim")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--csv", default="run.csv")
    ap.add_argument("--live", action="store_true")
    a = ap.parse_args()

    live, counts = None, {"samples": 0, "events": []}
    run_box = {}
    if a.live:
        live = Live(a.url)
        hello = live.message()
        print("live: hello, channels", ",".join(c["name"] for c in hello["channels"]))

        def listen():
            while True:
                m = live.message()
                if m is None:
                    return
                if "id" not in run_box or m.get("run") != run_box["id"]:
                    continue
                if m["type"] == "samples":
                    counts["samples"] += m["n"]
                elif m["type"] == "event":
                    counts["events"].append(m["event"])
                    if m["event"] == "run_end":
                        return
        t = threading.Thread(target=listen, daemon=True)
        t.start()

    run = call(a.url, "POST", "/runs", {"strategy": a.strategy, "sequence": a.sequence, "pace": "fast",
                                        "seed": a.seed})
    run_box["id"] = run["id"]
    while True:
        r = call(a.url, "GET", "/runs/%d" % run["id"])
        if r["status"] in ("completed", "aborted", "faulted", "interrupted"):
            break
        time.sleep(0.2)
    print("run %d: %s, %d samples" % (run["id"], r["status"], r["sample_count"]))
    for p in r["metrics"]:
        u = p["utilisation"]
        print("  %-6s mu_true %6.3f  utilisation %s" % (p["name"], p["mu_true"], "-" if u is None else "%.3f" % u))
    with open(a.csv, "wb") as f:
        f.write(call(a.url, "GET", "/runs/%d/samples?format=csv" % run["id"]))
    print("samples written to", a.csv)
    if live:
        t.join(timeout=30)
        live.close()
        print("live: %d samples, events %s" % (counts["samples"], ",".join(counts["events"])))
    return 0 if r["status"] == "completed" else 1


if __name__ == "__main__":
    sys.exit(main())
