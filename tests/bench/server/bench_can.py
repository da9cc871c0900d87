#!/usr/bin/env python3
"""Control-period timing of the CAN rig against the simulated rig, both at realtime pace in
`matbench serve`: the loop's wake-up latency (p50/p99/max) and its longest cycle, from
GET /api/v1/status after a run of SECONDS of paper-dry-wet's dry phase; and the SYNC->TPDO
round trip seen by the emulator's traffic log.

Usage: bench_can.py --matbench build/server/matbench [--seconds 10]"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "server"))
sys.path.insert(0, os.path.join(HERE, "..", "..", "can"))
import test_server  # noqa: E402
import test_can_link  # noqa: E402


def sequence(matbench, seconds):
    seq = json.loads(subprocess.run([matbench, "sequences", "paper-dry-wet"], check=True, capture_output=True,
                                    text=True).stdout)
    seq["duration_s"] = seconds
    seq["steps"] = [{"at_s": 0.2, "action": "torque_ramp", "target_Nm": 10, "rate_Nm_per_s": 20, "phase": "dry"}]
    return seq


def measure(srv, seq):
    st, r, _ = srv.post("/api/v1/runs", {"strategy": "flc", "sequence": seq, "pace": "realtime", "seed": 1})
    assert st == 201, r
    srv.wait_running(r["id"], min_t=seq["duration_s"] - 1.5, timeout=seq["duration_s"] + 30)
    loop = srv.get("/api/v1/status")[1]["loop"]
    run = srv.wait_final(r["id"], timeout=60)
    return loop, run["status"] + ("" if not run.get("reason") else " (" + run["reason"] + ")")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    ap.add_argument("--seconds", type=float, default=10)
    a = ap.parse_args()
    mb = os.path.abspath(a.matbench)
    test_server.MATBENCH = test_can_link.MATBENCH = mb
    seq = sequence(mb, a.seconds)
    tmp = tempfile.mkdtemp(prefix="matbench-bench-can-")
    try:
        srv = test_server.Server(os.path.join(tmp, "sim.db"))
        try:
            sim, sim_status = measure(srv, seq)
        finally:
            srv.stop()
        with open(os.path.join(tmp, "rig.json"), "w") as f:
            json.dump(test_can_link.RIG_CONFIG, f)
        emu = test_can_link.Emulator(tmp)
        try:
            srv = test_can_link.CanServer(os.path.join(tmp, "can.db"), emu.bus, os.path.join(tmp, "rig.json"))
            try:
                can, can_status = measure(srv, seq)
            finally:
                srv.stop()
        finally:
            emu.stop()
        # SYNC -> wheel TPDO1 at the emulator (its own answer time) from the traffic log
        lat, last = [], None
        with open(emu.log) as f:
            for line in f:
                t, _, fr = line.split()
                if fr == "080#":
                    last = float(t[1:-1])
                elif fr.startswith("181#") and last is not None:
                    lat.append(float(t[1:-1]) - last)
                    last = None
        lat.sort()
        for name, loop, status in (("sim", sim, sim_status), ("can", can, can_status)):
            w = loop["wake_latency_us"]
            print(f"{name}: run {status}; wake latency p50 {w['p50']:.0f} us, p99 {w['p99']:.0f} us, max {w['max']:.0f} us;"
                  f" max cycle {loop['max_cycle_us']:.0f} us; overruns {loop['overruns']} in {loop['cycles']} periods;"
                  f" sched_fifo {loop['realtime']['sched_fifo']}")
        if lat:
            print(f"emulator SYNC->TPDO1: p50 {lat[len(lat)//2]*1e6:.0f} us, p99 {lat[int(len(lat)*0.99)]*1e6:.0f} us,"
                  f" max {lat[-1]*1e6:.0f} us over {len(lat)} periods")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
