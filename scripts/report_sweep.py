"""Pareto-front report of a `matbench sweep` directory (called by `scripts/report --sweep DIR`).

Reads DIR/results.jsonl (the last line of a job wins), averages every (strategy, parameter
point, sequence, phase) over its seeds, and per strategy and curve family (sequence/phase,
coasting phases left out) keeps the non-dominated points of
    utilisation (higher is better), search time (lower), torque ripple pp (lower);
a search that never settled counts as an infinite search time. Writes
    OUT/sweep.md                    the fronts as tables (each point's parameters included)
    OUT/img/sweep-<family>.png      search time vs utilisation, every point grey, the fronts
                                    coloured per strategy, marker size ~ ripple
OUT defaults to DIR/report.
"""
import json
import math
import os
from collections import defaultdict

COLORS = {"constant": "#7f7f7f", "po": "#1f77b4", "sg": "#d62728", "flc": "#2ca02c", "pso": "#9467bd"}


def load_results(d):
    path = os.path.join(d, "results.jsonl")
    if not os.path.exists(path):
        raise SystemExit("scripts/report --sweep: %s has no results.jsonl (run `matbench sweep run` first)" % d)
    by_job = {}
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                j = json.loads(line)
            except ValueError:
                print("scripts/report --sweep: results.jsonl line %d is not JSON, skipped" % n)
                continue
            by_job[j.get("job", -n)] = j
    return list(by_job.values())


def num(x):
    return x if isinstance(x, (int, float)) and math.isfinite(x) else None


def aggregate(results):
    """{(family, strategy): [point]} with point = {params, util, search, ripple, seeds}."""
    acc = defaultdict(lambda: {"util": [], "search": [], "ripple": [], "seeds": 0, "params": None})
    for r in results:
        if r.get("status") != "completed":
            continue
        key_params = json.dumps(r.get("params", {}), sort_keys=True)
        for ph in r.get("phases", []):
            util = num(ph.get("utilisation"))
            if util is None:  # coasting phase: no utilisation, no ripple
                continue
            fam = "%s/%s" % (r["sequence"], ph["name"])
            a = acc[(fam, r["strategy"], key_params)]
            a["params"] = r.get("params", {})
            a["util"].append(util)
            st = num(ph.get("search_time_s"))
            a["search"].append(st if st is not None else math.inf)
            a["ripple"].append(num(ph.get("ripple_pp")) or 0.0)
            a["seeds"] += 1
    out = defaultdict(list)
    for (fam, sid, _), a in acc.items():
        mean = lambda v: sum(v) / len(v)
        out[(fam, sid)].append({"params": a["params"], "util": mean(a["util"]), "search": mean(a["search"]),
                                "ripple": mean(a["ripple"]), "seeds": a["seeds"]})
    return out


def dominates(p, q):
    """p is at least as good as q everywhere and better somewhere."""
    ge = p["util"] >= q["util"] and p["search"] <= q["search"] and p["ripple"] <= q["ripple"]
    gt = p["util"] > q["util"] or p["search"] < q["search"] or p["ripple"] < q["ripple"]
    return ge and gt


def pareto(points):
    front = [p for p in points if not any(dominates(q, p) for q in points if q is not p)]
    return sorted(front, key=lambda p: -p["util"])


def fmt_params(p):
    return ", ".join("%s=%.4g" % (k, v) for k, v in sorted(p.items())) or "(defaults)"


def fmt(x, f="%.3f"):
    return "never" if x == math.inf else f % x


def write_report(sweep_dir, out=None):
    out = os.path.abspath(out or os.path.join(sweep_dir, "report"))
    img = os.path.join(out, "img")
    os.makedirs(img, exist_ok=True)
    results = load_results(sweep_dir)
    groups = aggregate(results)
    families = sorted({fam for fam, _ in groups})
    lines = ["# Sweep report: %s" % os.path.abspath(sweep_dir), "",
             "%d results (%d completed). Objectives per phase, mean over seeds: utilisation "
             "μ_true/μ_peak (higher is better), search time [s] (lower; *never* = did not settle), "
             "torque ripple peak-to-peak / mean (lower). Each table is the Pareto front of one strategy "
             "on one curve family (sequence/phase); `matbench run --strategy S --set name=value ...` "
             "repeats a point." % (len(results), sum(r.get("status") == "completed" for r in results)), ""]
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    for fam in families:
        lines += ["## %s" % fam, ""]
        fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=85)
        for (f, sid), pts in sorted(groups.items()):
            if f != fam:
                continue
            front = pareto(pts)
            lines += ["### %s: %d of %d points on the front" % (sid, len(front), len(pts)), "",
                      "| utilisation | search time [s] | ripple pp | seeds | parameters |",
                      "|---|---|---|---|---|"]
            for p in front:
                lines.append("| %.1f %% | %s | %.3f | %d | %s |" % (100 * p["util"], fmt(p["search"], "%.2f"),
                                                                   p["ripple"], p["seeds"], fmt_params(p["params"])))
            lines.append("")
            finite = [p for p in pts if p["search"] != math.inf]
            ax.scatter([p["search"] for p in finite], [100 * p["util"] for p in finite], s=10, c="#cccccc")
            ff = [p for p in front if p["search"] != math.inf]
            ax.scatter([p["search"] for p in ff], [100 * p["util"] for p in ff],
                       s=[20 + 400 * min(p["ripple"], 1.0) for p in ff], c=COLORS.get(sid, "k"),
                       label=sid, alpha=0.8, edgecolors="k", linewidths=0.5)
        ax.set_xlabel("search time [s]")
        ax.set_ylabel("utilisation [%]")
        ax.set_title("Pareto fronts, %s (marker size ~ ripple)" % fam)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        png = "sweep-%s.png" % fam.replace("/", "-")
        fig.tight_layout()
        fig.savefig(os.path.join(img, png))
        plt.close(fig)
        lines += ["![%s](img/%s)" % (fam, png), ""]
    if not families:
        lines.append("No completed result with a non-coasting phase.")
    with open(os.path.join(out, "sweep.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("scripts/report --sweep: wrote %s (%d families)" % (os.path.join(out, "sweep.md"), len(families)))
    return out
