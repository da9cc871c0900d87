#!/usr/bin/env python3
"""Instructions per control period, measured deterministically with valgrind's callgrind.

For each strategy, `matbench run --strategy S --sequence paper-sim` runs once under callgrind
with collection toggled on inside SlipController::step() only (slip-control block +
disturbance observer + the strategy it calls). From the call graph in the output:
  - slip controller: collected total / calls of SlipController::step
  - strategy step:   inclusive cost of the calls to the strategy's step() / their number
Both are per control period (step() is called once per period while the slip controller runs).
Instruction counts do not depend on the machine's load, so the figures are repeatable to the
instruction for one binary. The paper's controller ran on a TMS320F28335 with 15,000 cycles per
10 kHz period; the goal is < 2,000 per strategy step.

With --presets (when `matbench run --help` offers --preset) each strategy is measured with every
preset listed, e.g. --presets default,paper.

Usage: python3 tests/bench/insn_budget.py [--matbench build/server/matbench] [--sequence paper-sim]
                                          [--strategies a,b] [--presets default,paper] [--json]
The report (scripts/report) imports measure() from here.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile

CLASSES = {"constant": "ConstantSlip", "po": "PerturbObserve", "sg": "SteepestGradient",
           "flc": "FuzzyMat", "pso": "ParticleSwarm", "es": "ExtremumSeeking"}
SLIP = "matbench::control::SlipController::step"
GOAL = 2000  # [instructions per strategy step]


def parse_callgrind(text, callee_prefix):
    """(collected total, {callee name prefix: (inclusive cost, calls)}) from a callgrind file.

    Format: "fn=(id) name" sets the caller, "cfn=(id) name" the callee (later occurrences carry
    only "(id)"); a "calls=N ..." line is followed by "position inclusive-cost" of those calls.
    """
    total = int(re.search(r"^(?:summary|totals): (\d+)", text, re.M).group(1))
    names, caller, callee = {}, None, None
    incl, calls, pending = 0, 0, False
    for line in text.splitlines():
        m = re.match(r"(c?fn)=\((\d+)\)(?: (.*))?$", line)
        if m:
            if m.group(3):
                names[m.group(2)] = m.group(3)
            nm = names.get(m.group(2), "")
            if m.group(1) == "fn":
                caller = nm
            else:
                callee = nm
            continue
        if line.startswith("calls="):
            pending = callee is not None and callee.startswith(callee_prefix) \
                and not (caller or "").startswith(callee_prefix)  # not a recursive arc
            if pending:
                calls += int(line.split("=")[1].split()[0])
            continue
        if pending:
            parts = line.split()
            if len(parts) >= 2:
                incl += int(parts[1])
            pending = False
            callee = None
    return total, incl, calls


def has_preset(matbench):
    try:
        h = subprocess.run([matbench, "run", "--help"], capture_output=True, text=True, timeout=30)
        return "--preset" in h.stdout + h.stderr
    except (OSError, subprocess.SubprocessError):
        return False


def measure(matbench, strategy, sequence="paper-sim", preset=None):
    """{"strategy_insn", "slip_insn", "strategy_calls", "slip_calls"} per period for one run."""
    cls = CLASSES.get(strategy)
    if cls is None:
        raise ValueError("insn_budget: no class name known for strategy '%s'" % strategy)
    cmd = [matbench, "run", "--strategy", strategy, "--sequence", sequence, "--json"]
    if preset:
        cmd += ["--preset", preset]
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "cg.out")
        r = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=" + out,
                            "--toggle-collect=" + SLIP + "*"] + cmd,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if not os.path.exists(out):
            raise RuntimeError("callgrind failed for %s: %s" % (strategy, r.stderr[-400:]))
        text = open(out).read()
    total, s_incl, s_calls = parse_callgrind(text, "matbench::control::%s::step" % cls)
    _, _, b_calls = parse_callgrind(text, SLIP)
    if not s_calls or not b_calls:
        raise RuntimeError("no calls of %s::step found (stripped binary, or inlined?)" % cls)
    return {"strategy_insn": s_incl / s_calls, "slip_insn": total / b_calls,
            "strategy_calls": s_calls, "slip_calls": b_calls}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--matbench", default="build/server/matbench")
    ap.add_argument("--sequence", default="paper-sim")
    ap.add_argument("--strategies", default=",".join(CLASSES))
    ap.add_argument("--presets", default="", help="a,b: presets to measure (needs run --preset)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args()
    presets = [p for p in a.presets.split(",") if p] or [None]
    if presets != [None] and not has_preset(a.matbench):
        sys.exit("insn_budget: this matbench has no --preset on run")
    rows = []
    for sid in [s for s in a.strategies.split(",") if s]:
        for pr in presets:
            m = measure(a.matbench, sid, a.sequence, pr)
            m.update(strategy=sid, preset=pr or "default")
            rows.append(m)
    worst = max(r["strategy_insn"] for r in rows)
    if a.json:
        print(json.dumps({"sequence": a.sequence, "goal": GOAL, "rows": rows}, indent=1))
        return
    print("| strategy | preset | strategy step [instr/period] | slip controller + observer + strategy [instr/period] |")
    print("|---|---|---|---|")
    for r in rows:
        print("| %s | %s | %.0f | %.0f |" % (r["strategy"], r["preset"], r["strategy_insn"], r["slip_insn"]))
    print("\nTMS320F28335 budget: 15,000 cycles per 10 kHz period; goal < %d per strategy step: %s"
          % (GOAL, "met" if worst < GOAL else "NOT met (worst %.0f)" % worst))


if __name__ == "__main__":
    main()
