#!/usr/bin/env python3
"""The live stream's binary samples frames (issue 11, part 3): a client that connects to
/api/v1/live?format=binary gets every samples message as one binary frame of Float32 (layout in
its hello, server/http/hub.h) and everything else as JSON text. One JSON and one binary client
watch the same realtime run; every samples message is decoded and compared with the JSON
message of the same batch (same pub_ns): the values must be the JSON numbers (printed with 7
significant digits) rounded to float32, i.e. equal within a relative 1e-6, NaN where JSON has
null, and the bucket times t0 + dt_k within a relative 1e-6 (at least 1e-6 s).

Usage: test_live_binary.py --matbench PATH [unittest args, e.g. LiveBinary.test_x]"""
import argparse
import math
import os
import struct
import sys
import threading
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import test_server  # noqa: E402
from wsclient import HandshakeError, WsClient  # noqa: E402

MAGIC = 0x314C424D  # "MBL1"
HEADER = 56


def decode(frame):
    """A binary samples frame as the JSON message's fields (hub.h layout)."""
    magic, dropped, run, n, bucket_samples, nc = struct.unpack_from("<6I", frame, 0)
    t0, = struct.unpack_from("<d", frame, 24)
    pub = list(struct.unpack_from("<2q", frame, 32))
    samples, = struct.unpack_from("<I", frame, 48)
    assert magic == MAGIC, hex(magic)
    assert len(frame) == HEADER + 4 * n * (1 + 2 * nc), (len(frame), n, nc)
    f = struct.unpack_from(f"<{n * (1 + 2 * nc)}f", frame, HEADER)
    dt = f[:n]
    mins = [list(f[n * (1 + c):n * (2 + c)]) for c in range(nc)]
    maxs = [list(f[n * (1 + nc + c):n * (2 + nc + c)]) for c in range(nc)]
    return {"dropped": dropped, "run": run, "n": n, "bucket_samples": bucket_samples, "samples_in_batch": samples, "t0": t0, "pub_ns": pub,
            "t": [t0 + d for d in dt], "columns": {"min": mins, "max": maxs}}


def reader(ws, out, stop):
    """Collects every message until run_end of a run or stop."""
    try:
        while not stop.is_set():
            m = ws.recv()
            if m is None:
                break
            out.append(m)
            if isinstance(m, str) and '"run_end"' in m:
                break
    except OSError:
        pass


class LiveBinary(test_server.ServerCase):

    def test_binary_frames_carry_the_json_frames_values_as_float32_and_events_stay_json(self):
        import json
        wj = WsClient("127.0.0.1", self.srv.port)
        wb = WsClient("127.0.0.1", self.srv.port, path="/api/v1/live?format=binary")
        hj, hb = json.loads(wj.recv()), json.loads(wb.recv())
        self.assertEqual(hj["format"], "json")
        self.assertEqual(hb["format"], "binary")
        lay = hb["binary"]
        nch = len(hb["channels"])
        self.assertEqual(lay["header_bytes"], HEADER)
        self.assertEqual(lay["channels"], nch)
        self.assertEqual(lay["endian"], "little")
        self.assertEqual([h["offset"] for h in lay["header"]], [0, 4, 8, 12, 16, 20, 24, 32, 40, 48, 52])
        stop = threading.Event()
        got_j, got_b = [], []
        th = [threading.Thread(target=reader, args=(w, out, stop), daemon=True) for w, out in ((wj, got_j), (wb, got_b))]
        for t in th:
            t.start()
        st, r, _ = self.srv.post("/api/v1/runs", {"pace": "realtime", "seed": 3})
        self.assertEqual(st, 201, r)
        rid = r["id"]
        deadline = time.time() + 30
        while time.time() < deadline and sum(isinstance(m, bytes) for m in got_b) < 40:
            time.sleep(0.1)
        self.srv.post(f"/api/v1/runs/{rid}/abort")
        self.srv.wait_final(rid)
        for t in th:
            t.join(timeout=10)
        stop.set()
        wj.close()
        wb.close()

        js = {tuple(m["pub_ns"]): m for m in (json.loads(x) for x in got_j) if m.get("type") == "samples"}
        bins = [decode(x) for x in got_b if isinstance(x, bytes)]
        texts_b = [json.loads(x) for x in got_b if isinstance(x, str)]
        self.assertGreaterEqual(len(bins), 40)
        self.assertFalse(any(m.get("type") == "samples" for m in texts_b), "no JSON samples to the binary client")
        self.assertTrue(any(m.get("event") == "run_end" and m["run"] == rid for m in texts_b), "events stay JSON")
        matched = 0
        for b in bins:
            j = js.get(tuple(b["pub_ns"]))
            if j is None:
                continue  # a batch one client dropped (counted in "dropped")
            matched += 1
            for k in ("run", "n", "bucket_samples", "samples_in_batch"):
                self.assertEqual(b[k], j[k], k)
            # Every bucket but the last is full: the count says how much of the last one is.
            d = b["bucket_samples"]
            self.assertGreaterEqual(b["samples_in_batch"], (b["n"] - 1) * d + 1)
            self.assertLessEqual(b["samples_in_batch"], b["n"] * d)
            # JSON prints 7 significant digits (relative 5e-7); the binary t0 is the float64 itself.
            self.assertAlmostEqual(b["t0"], j["t0"], delta=1e-6 * max(1.0, abs(j["t0"])))
            for tb, tj in zip(b["t"], j["t"]):
                self.assertAlmostEqual(tb, tj, delta=1e-6 * max(1.0, abs(tj)))
            for w in ("min", "max"):
                self.assertEqual(len(b["columns"][w]), nch)
                for c in range(nch):
                    for vb, vj in zip(b["columns"][w][c], j["columns"][w][c]):
                        if vj is None:
                            self.assertTrue(math.isnan(vb), (w, c, vb))
                        else:
                            self.assertLessEqual(abs(vb - vj), 1e-6 * abs(vj) + 1e-30,
                                                 (w, hb["channels"][c]["name"], vb, vj))
        self.assertGreaterEqual(matched, 0.9 * len(bins), f"{matched} of {len(bins)} binary batches matched")

    def test_an_unknown_format_is_refused_naming_the_field(self):
        with self.assertRaises(HandshakeError) as cm:
            WsClient("127.0.0.1", self.srv.port, path="/api/v1/live?format=xml")
        self.assertEqual(cm.exception.status, 400)
        body = self._body_of_refusal("xml")
        self.assertIn('"field":"format"', body)
        self.assertIn("formatxmlisnotoneofjson,binary", body)

    def _body_of_refusal(self, fmt):
        st, body = self.srv.raw_request(
            f"/api/v1/live?format={fmt}",
            "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
            "Sec-WebSocket-Version: 13\r\n")
        self.assertEqual(st, 400)
        return body.decode(errors="replace").replace(" ", "")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    a, rest = ap.parse_known_args()
    test_server.MATBENCH = os.path.abspath(a.matbench)
    unittest.main(argv=[sys.argv[0]] + rest)
