#!/usr/bin/env python3
"""Unit tests of scripts/report's helpers: the search-time rule on raw and smoothed μ̂, the
per-seed aggregation and the per-seed verdicts. Hand-made signals, hand-derived answers."""
import importlib.machinery
import importlib.util
import os
import sys
import unittest

try:
    import numpy as np
except ImportError:  # as scripts/report: Debian's python3 has numpy and matplotlib
    if os.path.realpath(sys.executable) != "/usr/bin/python3" and os.path.exists("/usr/bin/python3"):
        os.execv("/usr/bin/python3", ["/usr/bin/python3"] + sys.argv)
    raise

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
_loader = importlib.machinery.SourceFileLoader("report", os.path.join(ROOT, "scripts", "report"))
_spec = importlib.util.spec_from_loader("report", _loader)
report = importlib.util.module_from_spec(_spec)
_loader.exec_module(report)


class SearchTime(unittest.TestCase):
    t = np.arange(0, 10, 1e-3)

    def test_a_step_settles_when_it_enters_the_band_and_holds_for_one_second(self):
        # mu_hat jumps from 0 to 0.5 at t = 2 s: inside the 2 % band from the first sample at
        # 2 s, held 1 s -> search time 2 - 1 = 1 s after t_from = 1 s (raw); the 100-ms mean
        # reaches 0.49 (within 2 %) 98 ms after the step -> 1.098 s.
        mu = np.where(self.t >= 2.0, 0.5, 0.0)
        self.assertAlmostEqual(report.search_time(self.t, mu, 1.0, 10.0, 0.5, 0.5e-3), 1.0, places=6)
        self.assertAlmostEqual(report.search_time(self.t, mu, 1.0, 10.0, 0.5, 0.1), 1.098, places=3)

    def test_noise_larger_than_the_band_never_settles_raw_but_does_smoothed(self):
        # +-3 % alternating noise around 0.5: every raw sample is outside the 2 % band; the
        # 100-ms mean of 100 alternating samples is exactly 0.5.
        mu = 0.5 * (1 + 0.03 * np.where(np.arange(len(self.t)) % 2 == 0, 1, -1))
        self.assertIsNone(report.search_time(self.t, mu, 1.0, 10.0, 0.5, 0.5e-3))
        st = report.search_time(self.t, mu, 1.0, 10.0, 0.5, 0.1)
        self.assertIsNotNone(st)
        self.assertLess(st, 0.11)

    def test_a_stay_shorter_than_the_hold_does_not_count(self):
        # Inside the band only from 3 to 3.5 s and again from 6 s on: the first holding stay.
        mu = np.where(((self.t >= 3) & (self.t < 3.5)) | (self.t >= 6), 0.5, 0.0)
        self.assertAlmostEqual(report.search_time(self.t, mu, 1.0, 10.0, 0.5, 0.5e-3), 5.0, places=6)
        self.assertIsNone(report.search_time(self.t, mu, 1.0, 6.9, 0.5, 0.5e-3), "window ends first")


def compare_json(values):
    """One single-seed compare --json with strategy pso, phase P3 carrying these metrics."""
    p = {"name": "P3", "t_start": 11.0, "t_end": 20.0}
    p.update(values)
    return {"sequence": "paper-sim", "results": [{"strategy": "pso", "status": "completed",
                                                   "statuses": ["completed"], "phases": [p]}]}


class PerSeed(unittest.TestCase):
    def test_aggregate_gives_mean_sample_std_and_the_missing_count(self):
        per = [compare_json({"search_time_s": x, "slip_mean": y})
               for x, y in ((1.0, 0.40), (None, 0.42), (3.0, 0.44))]
        p = report.aggregate(per)["results"][0]["phases"][0]
        self.assertAlmostEqual(p["search_time_s"], 2.0)
        self.assertAlmostEqual(p["search_time_s_std"], np.std([1.0, 3.0], ddof=1))
        self.assertEqual(p["search_time_s_missing"], 1)
        self.assertAlmostEqual(p["slip_mean"], 0.42)
        self.assertAlmostEqual(p["slip_mean_std"], 0.02)

    def claim(self, value, verdict):
        c = report.Claims()
        c.add("sim", "v* = 0.41", "0.41 m/s", "x", verdict, value=value, unit=" m/s")
        return c

    def test_a_mean_near_the_claim_is_not_reproduced_when_seeds_did_not_settle(self):
        # The PSO case of issue 14: mean over seeds 0.41, but three swarms never settled.
        agg = self.claim(0.41, "reproduced")
        seeds = [self.claim(0.365, "not reproduced (never settled)"), self.claim(0.43, "reproduced"),
                 self.claim(0.44, "not reproduced (never settled)"), self.claim(0.42, "reproduced"),
                 self.claim(0.40, "not reproduced (never settled)")]
        m = report.merge_claims(agg, seeds).rows[0]
        self.assertEqual(m["verdict"], "not reproduced (only 2 of 5 seeds)")
        self.assertIn("0.365 n/s ✗", m["measured"])
        self.assertIn("0.430 ✓", m["measured"])

    def test_every_seed_reproducing_is_reproduced_and_a_missing_seed_is_not(self):
        agg = self.claim(0.41, "reproduced")
        self.assertEqual(report.merge_claims(agg, [self.claim(0.41, "reproduced")] * 3).rows[0]["verdict"],
                         "reproduced")
        m = report.merge_claims(agg, [self.claim(0.41, "reproduced"), report.Claims()]).rows[0]
        self.assertEqual(m["verdict"], "not reproduced (only 1 of 2 seeds)")


if __name__ == "__main__":
    unittest.main()
