#!/usr/bin/env python3
"""The 1,000-run sweep benchmark (issue 11): tests/bench/sweep_1000.json (5 strategies x 40 LHS
points x 5 seeds on paper-sim) through `matbench sweep run` with each executor.

Per executor: wall time of the run step (plan and collect excluded: printed by matbench as
"executor X: N jobs in S s wall"), the sum of the jobs' own run times (wall_s in
results.jsonl), and the engine's overhead per job = (wall x workers - sum of job times) / jobs,
i.e. worker time not spent running a job (process start-up, scheduling, file appends).

Usage: python3 tests/bench/bench_sweep.py [--matbench build/server/matbench]
       [--executors local,parallel,slurm] [--workers N]
slurm starts a single-node Slurm the same way tests/sweep/test_sweep_executors.py does.
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "sweep"))
import test_sweep_executors as t  # noqa: E402  (the Slurm starter)


def run(mb, spec, d, executor, workers, env=None, extra=()):
    cmd = [mb, "sweep", "run", spec, "--out", d, "--executor", executor, "--quiet"] + list(extra)
    if executor != "slurm":
        cmd += ["--jobs", str(workers)]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise SystemExit("%s failed: %s %s" % (executor, r.stdout, r.stderr))
    m = re.search(r"executor \S+: (\d+) jobs in ([0-9.e+-]+) s wall", r.stdout)
    jobs, wall = int(m.group(1)), float(m.group(2))
    with open(os.path.join(d, "results.jsonl")) as f:
        lines = [json.loads(l) for l in f if l.strip()]
    done = sum(l["status"] == "completed" for l in lines)
    busy = sum(l["wall_s"] for l in lines)
    over = (wall * workers - busy) / jobs
    print("| %s%s | %d | %d | %.2f s | %.2f s | %.1f ms |" % (executor, " " + " ".join(extra) if extra else "",
                                                           jobs, done, wall, busy, 1e3 * over))
    sys.stdout.flush()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", default="build/server/matbench")
    ap.add_argument("--executors", default="local,parallel,slurm")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    a = ap.parse_args()
    mb = os.path.abspath(a.matbench)
    spec = os.path.join(HERE, "sweep_1000.json")
    tmp = tempfile.mkdtemp(prefix="matbench_bench_sweep_")
    print("| executor | jobs | completed | wall | sum of job times | overhead per job |")
    print("|---|---|---|---|---|---|")
    try:
        for ex in a.executors.split(","):
            d = os.path.join(tmp, ex)
            if ex == "slurm":
                try:
                    s = t.Slurm(os.path.join(tmp, "slurmd"))
                except (RuntimeError, OSError) as e:
                    print("| slurm | skipped: %s |" % e)
                    continue
                try:
                    run(mb, spec, d, "slurm", a.workers, env=s.env, extra=["--chunk-size", "50"])
                finally:
                    s.stop()
            elif ex == "parallel":
                # One matbench process per 50 jobs: a process per job costs its start-up
                # (~35 ms CPU here: 42 shared libraries to relocate) on top of a ~10 ms job.
                run(mb, spec, d, "parallel", a.workers, extra=["--chunk-size", "50"])
            else:
                run(mb, spec, d, ex, a.workers)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
