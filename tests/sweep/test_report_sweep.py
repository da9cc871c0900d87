#!/usr/bin/env python3
"""scripts/report --sweep: the Pareto filter on hand-made points, then end to end on a small
sweep run by the real CLI (tables and plots written, dominated points left out)."""
import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
import report_sweep  # noqa: E402


def p(util, search, ripple):
    return {"util": util, "search": search, "ripple": ripple, "params": {}, "seeds": 1}


def test_pareto():
    a, b, c, d = p(0.9, 1.0, 0.05), p(0.8, 2.0, 0.06), p(0.95, 3.0, 0.05), p(0.9, math.inf, 0.01)
    # b is worse than a in all three: dominated. c (best utilisation) and d (least ripple,
    # never settles) are each best somewhere: kept.
    front = report_sweep.pareto([a, b, c, d])
    assert front == [c, a, d], front
    # A duplicate does not dominate its twin.
    assert len(report_sweep.pareto([a, dict(a)])) == 2


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    args = ap.parse_args()
    test_pareto()
    tmp = tempfile.mkdtemp(prefix="matbench_report_sweep_")
    try:
        spec = os.path.join(tmp, "spec.json")
        with open(spec, "w") as f:
            json.dump({"strategies": ["constant"], "params": {"v_slip_ref": [0.3, 0.6, 2.5]},
                       "sequences": ["paper-sim"], "seeds": [1]}, f)
        d = os.path.join(tmp, "s")
        subprocess.run([args.matbench, "sweep", "run", spec, "--out", d, "--quiet"], check=True,
                       stdout=subprocess.DEVNULL)
        subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "report"), "--sweep", d], check=True)
        md = open(os.path.join(d, "report", "sweep.md")).read()
        for fam in ("P1", "P2", "P3"):
            assert "## paper-sim/%s" % fam in md, md
            assert os.path.exists(os.path.join(d, "report", "img", "sweep-paper-sim-%s.png" % fam))
        assert "paper-sim/coast" not in md  # coasting: no utilisation
        # 2.5 m/s is far past every peak: lower utilisation than 0.3/0.6 and no faster, so it
        # is dominated on P1 (peak 0.2 m/s).
        p1 = md.split("\n## paper-sim/P1")[1].split("\n## ")[0]
        assert "v_slip_ref=2.5" not in p1, p1
        assert "v_slip_ref=0.3" in p1, p1
        print("OK")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
