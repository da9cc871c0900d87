#!/usr/bin/env python3
"""Instructions per control period, measured deterministically with valgrind's callgrind.

For each strategy, `matbench run --strategy S --sequence paper-sim` runs under callgrind twice:
collection toggled on inside the strategy's step() only, then inside SlipController::step()
(slip-control block + disturbance observer + the strategy it calls). The collected instruction
total divided by the number of calls is the cost per period. The paper's controller ran on a
TMS320F28335 with 15,000 cycles per 10 kHz period; the goal is < 2,000 per strategy step.

Usage: python3 tests/bench/insn_budget.py [--matbench build/server/matbench] [--sequence paper-sim]
"""
import argparse
import os
import re
import subprocess
import sys
import tempfile

CLASSES = {"constant": "ConstantSlip", "po": "PerturbObserve", "sg": "SteepestGradient",
           "flc": "FuzzyMat", "pso": "ParticleSwarm"}


def collect(matbench, strategy, sequence, func):
    """(instructions collected inside func, calls of func)."""
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "cg.out")
        subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=" + out,
                        "--toggle-collect=" + func + "*", matbench, "run", "--strategy", strategy,
                        "--sequence", sequence, "--json"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        text = open(out).read()
    total = int(re.search(r"^(?:summary|totals): (\d+)", text, re.M).group(1))
    # Calls: "cfn=(id) name" names a callee (later only "(id)"); the next "calls=N" line counts.
    names, calls, callee = {}, 0, None
    for line in text.splitlines():
        m = re.match(r"c?fn=\((\d+)\)(?: (.*))?", line)
        if m:
            if m.group(2):
                names[m.group(1)] = m.group(2)
            if line.startswith("cfn="):
                callee = names.get(m.group(1), "")
            continue
        if line.startswith("calls=") and callee is not None:
            if callee.startswith(func):
                calls += int(line.split("=")[1].split()[0])
            callee = None
    return total, calls


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--matbench", default="build/server/matbench")
    ap.add_argument("--sequence", default="paper-sim")
    a = ap.parse_args()
    print("| strategy | strategy step [instr/period] | slip controller + observer + strategy [instr/period] |")
    print("|---|---|---|")
    worst = 0
    for sid, cls in CLASSES.items():
        s_ir, s_calls = collect(a.matbench, sid, a.sequence, "matbench::control::%s::step" % cls)
        b_ir, b_calls = collect(a.matbench, sid, a.sequence, "matbench::control::SlipController::step")
        if not s_calls or not b_calls:
            sys.exit("no calls of %s found (stripped binary?)" % cls)
        per_s, per_b = s_ir / s_calls, b_ir / b_calls
        worst = max(worst, per_s)
        print("| %s | %.0f | %.0f |" % (sid, per_s, per_b))
    print("\nTMS320F28335 budget: 15,000 cycles per 10 kHz period; goal < 2,000 per strategy step: %s"
          % ("met" if worst < 2000 else "NOT met (worst %.0f)" % worst))


if __name__ == "__main__":
    main()
