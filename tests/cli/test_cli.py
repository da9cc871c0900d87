#!/usr/bin/env python3
"""`matbench run` / `matbench compare` as scripts use them: exit codes, messages, JSON, CSV, --db.

Usage: test_cli.py --matbench PATH [unittest args]
"""
import csv
import json
import os
import re
import sqlite3
import subprocess
import sys
import tempfile
import unittest

MATBENCH = None
RUN_FIELDS = ["name", "mu_hat", "mu_true", "mu_peak", "utilisation", "search_time_s",
              "ripple_pp", "ripple_std", "slip_mean", "slip_max", "slip_peak", "slip_error",
              "t_start", "t_end"]


def mb(*args, check=None):
    p = subprocess.run([MATBENCH, *args], capture_output=True, text=True, timeout=120)
    if check is not None and p.returncode != check:
        raise AssertionError(f"{args}: exit {p.returncode}\n{p.stdout}\n{p.stderr}")
    return p


class Run(unittest.TestCase):
    def test_json_has_the_promised_fields_and_constant_slip_numbers(self):
        out = json.loads(mb("run", "--strategy", "constant", "--json", check=0).stdout)
        self.assertEqual(out["strategy"], "constant")
        self.assertEqual(out["sequence"], "paper-dry-wet")
        names = [p["name"] for p in out["phases"]]
        self.assertEqual(names, ["dry", "wet", "coast"])
        for p in out["phases"]:
            for f in RUN_FIELDS:
                self.assertIn(f, p)
        dry = out["phases"][0]
        self.assertAlmostEqual(dry["mu_true"], 0.50, delta=0.02)
        self.assertAlmostEqual(dry["slip_mean"], 1.0, delta=0.05)

    def test_table_is_printed_without_json(self):
        p = mb("run", check=0)
        self.assertIn("phase", p.stdout)
        self.assertIn("dry", p.stdout)
        self.assertIn("wet", p.stdout)

    def test_csv_has_every_control_period_sample(self):
        with tempfile.TemporaryDirectory() as d:
            f = os.path.join(d, "s.csv")
            mb("run", "--sequence", "paper-sim", "--csv", f, check=0)
            with open(f, newline="") as fh:
                lines = fh.read().splitlines()
        meta = [l for l in lines if l.startswith("#")]
        self.assertEqual(lines[:len(meta)], meta)  # the metadata block comes first
        self.assertIn("# strategy: constant", meta)
        self.assertIn("# seed: 1", meta)
        self.assertIn("# phases: -1=none; 0=P1; 1=P2; 2=P3; 3=coast", meta)
        self.assertIn("# states: 0=idle; 1=arming; 2=running; 3=stopping; 4=completed; 5=aborted; 6=faulted", meta)
        params = json.loads(next(l for l in meta if l.startswith("# params: "))[len("# params: "):])
        self.assertEqual(params["v_slip_ref"], 1.0)
        rows = list(csv.DictReader(lines[len(meta):]))
        for col in ["t", "torque_ref", "torque_cmd", "torque_est", "v_wheel", "v_roller",
                    "v_slip_ref", "v_slip", "mu_hat", "mu_true", "wetness", "state"]:
            self.assertIn(col, rows[0])
        # 22 s at 1 ms, plus the stopping period(s)
        self.assertGreaterEqual(len(rows), 22000)
        self.assertLess(len(rows), 22100)
        dt = float(rows[1]["t"]) - float(rows[0]["t"])
        self.assertAlmostEqual(dt, 0.001, places=9)

    def test_set_and_seed_change_the_run(self):
        a = json.loads(mb("run", "--json", "--set", "v_slip_ref=0.5", check=0).stdout)
        self.assertAlmostEqual(a["phases"][0]["slip_mean"], 0.5, delta=0.05)
        # The seed drives the sensor noise: same seed, same numbers; another seed, others.
        s1 = json.loads(mb("run", "--json", "--sequence", "paper-sim", "--seed", "1", check=0).stdout)
        s1b = json.loads(mb("run", "--json", "--sequence", "paper-sim", "--seed", "1", check=0).stdout)
        s2 = json.loads(mb("run", "--json", "--sequence", "paper-sim", "--seed", "2", check=0).stdout)
        self.assertEqual(s1["phases"], s1b["phases"])
        self.assertNotEqual(s1["phases"][0]["ripple_pp"], s2["phases"][0]["ripple_pp"])

    def test_sequence_file_is_validated_naming_the_field(self):
        seq = json.loads(json.dumps({
            "name": "x", "duration_s": 10, "normal_force_N": 450, "roller_speed_rpm": 60,
            "adhesion": {"dry": {"model": "double_exponential", "a": 0.264, "b": 16.9, "c": 0.65},
                         "wet": {"model": "double_exponential", "a": 1.08, "b": 5.95, "c": 0.45}},
            "steps": [{"at_s": 1, "action": "torque_ramp", "target_Nm": 5, "rate_Nm_per_s": 0}]}))
        with tempfile.TemporaryDirectory() as d:
            f = os.path.join(d, "seq.json")
            with open(f, "w") as fh:
                json.dump(seq, fh)
            p = mb("run", "--sequence", f)
            self.assertEqual(p.returncode, 2)
            self.assertIn("steps[0].rate_Nm_per_s", p.stderr)
            self.assertIn("below the minimum 0.01", p.stderr)

    def test_bad_options_and_values_fail_with_a_message(self):
        cases = [
            (["run", "--bogus"], "unrecognised option"),
            (["run", "--set", "v_slip_ref=9"], "params.v_slip_ref = 9 is above the maximum 3"),
            (["run", "--set", "v_slip_ref"], "expected name=value"),
            (["run", "--set", "v_slip_ref=abc"], "is not a number"),
            (["run", "--set", "nonsense=1"], "params.nonsense"),
            (["run", "--strategy", "warp"], "unknown strategy 'warp'"),
            (["run", "--seed", "-1"], "--seed"),
            (["run", "--sequence", "/no/such/file"], "neither a built-in"),
            (["compare", "--strategies", "constant,zz"], "unknown strategy 'zz'"),
            (["compare", "--seeds", "0"], "--seeds"),
            (["frobnicate"], "unknown command"),
            (["run", "po"], "positional"),
            (["compare", "--strategies", "sg,sg"], "listed twice"),
            (["compare", "--strategies", ""], "empty list"),
            (["compare", "--threads", "-1"], "threads"),
            (["run", "--flc-rules", "/dev/null"], "--flc-rules"),
        ]
        for args, msg in cases:
            p = mb(*args)
            self.assertNotEqual(p.returncode, 0, args)
            self.assertIn(msg, p.stderr, args)

    def test_sequences_lists_built_ins_and_prints_one_that_runs_as_a_file(self):
        listing = mb("sequences", check=0).stdout
        self.assertIn("paper-dry-wet", listing)
        self.assertIn("paper-sim", listing)
        seq = json.loads(mb("sequences", "paper-sim", check=0).stdout)
        self.assertEqual(seq["name"], "paper-sim")
        with tempfile.TemporaryDirectory() as d:
            f = os.path.join(d, "mine.json")
            seq["name"] = "mine"
            with open(f, "w") as fh:
                json.dump(seq, fh)
            a = json.loads(mb("run", "--sequence", f, "--json", check=0).stdout)
            b = json.loads(mb("run", "--sequence", "paper-sim", "--json", check=0).stdout)
            self.assertEqual(a["sequence"], "mine")
            self.assertEqual(a["phases"], b["phases"])
        p = mb("sequences", "nope")
        self.assertEqual(p.returncode, 2)

    def test_every_command_has_help(self):
        for cmd in (["--help"], ["run", "--help"], ["compare", "--help"], ["serve", "--help"],
                    ["sequences", "--help"]):
            p = mb(*cmd, check=0)
            self.assertIn("usage", (p.stdout + p.stderr).lower(), cmd)

    def test_run_help_names_every_strategy(self):
        # The list comes from the registry: es was missing while the help was a literal.
        helptext = " ".join(mb("run", "--help", check=0).stdout.split())
        self.assertIn("slip-velocity mode: constant | po | sg | flc | pso | es", helptext)

    def test_flc_rules_file_is_used_and_validated_naming_the_rule(self):
        here = os.path.dirname(os.path.abspath(__file__))
        with open(os.path.join(here, "..", "..", "control", "strategies", "flc_default.json")) as fh:
            rules = json.load(fh)
        base = json.loads(mb("run", "--strategy", "flc", "--sequence", "paper-sim", "--json", check=0).stdout)
        with tempfile.TemporaryDirectory() as d:
            same, slower, bad = (os.path.join(d, n) for n in ("same.json", "slower.json", "bad.json"))
            with open(same, "w") as fh:
                json.dump(rules, fh)
            # Half the output universe: smaller slip steps, a different (slower) search.
            slow = json.loads(json.dumps(rules))
            slow["output"]["breakpoints"] = [x / 2.5 for x in rules["output"]["breakpoints"]]
            with open(slower, "w") as fh:
                json.dump(slow, fh)
            broken = json.loads(json.dumps(rules))
            del broken["rules"]["NB"]["PS"]
            with open(bad, "w") as fh:
                json.dump(broken, fh)
            a = json.loads(mb("run", "--strategy", "flc", "--sequence", "paper-sim", "--json",
                              "--flc-rules", same, check=0).stdout)
            b = json.loads(mb("run", "--strategy", "flc", "--sequence", "paper-sim", "--json",
                              "--flc-rules", slower, check=0).stdout)
            self.assertEqual(a["phases"], base["phases"])  # the default file is the built-in base
            self.assertNotEqual(b["phases"][0]["search_time_s"], base["phases"][0]["search_time_s"])
            p = mb("run", "--strategy", "flc", "--flc-rules", bad)
            self.assertEqual(p.returncode, 2)
            self.assertIn("flc_rules.rules.NB.PS", p.stderr)

    def test_preset_paper_runs_the_pure_flc_and_set_applies_on_top(self):
        paper = json.loads(mb("run", "--strategy", "flc", "--preset", "paper", "--sequence", "paper-sim",
                              "--json", check=0).stdout)
        ours = json.loads(mb("run", "--strategy", "flc", "--sequence", "paper-sim", "--json", check=0).stdout)
        self.assertEqual((paper["preset"], ours["preset"]), ("paper", "default"))
        self.assertLess(paper["phases"][2]["utilisation"], 0.95)      # P3: the pure FLC stalls
        self.assertGreaterEqual(ours["phases"][2]["utilisation"], 0.995)
        # --set on top: the paper preset with our gains is no longer the paper's run.
        tuned = json.loads(mb("run", "--strategy", "flc", "--preset", "paper", "--sequence", "paper-sim",
                              "--set", "k_torque=200", "--set", "k_slip=120", "--set", "out_gain=0.05",
                              "--json", check=0).stdout)
        self.assertNotEqual(tuned["phases"][2]["mu_true"], paper["phases"][2]["mu_true"])
        for args in (["--strategy", "flc", "--preset", "fastest"], ["--strategy", "es", "--preset", "paper"]):
            p = mb("run", *args)
            self.assertEqual(p.returncode, 2, args)
            self.assertIn("preset", p.stderr, args)

    def test_slip_reference_table_file_is_used_and_validated_naming_the_knot(self):
        with tempfile.TemporaryDirectory() as d:
            good, bad = os.path.join(d, "good.json"), os.path.join(d, "bad.json")
            with open(good, "w") as fh:
                json.dump({"train_speed_mps": [0, 10], "v_slip_ref_mps": [0.5, 0.5]}, fh)
            with open(bad, "w") as fh:
                json.dump({"train_speed_mps": [0, -1], "v_slip_ref_mps": [0.5, 0.5]}, fh)
            out = json.loads(mb("run", "--v-slip-ref-table", good, "--json", check=0).stdout)
            self.assertAlmostEqual(out["phases"][0]["slip_mean"], 0.5, delta=0.05)  # not the 1.0 set point
            p = mb("run", "--v-slip-ref-table", bad)
            self.assertEqual(p.returncode, 2)
            self.assertIn("v_slip_ref_table.train_speed_mps[1]", p.stderr)
            p = mb("run", "--strategy", "po", "--v-slip-ref-table", good)
            self.assertEqual(p.returncode, 2)
            self.assertIn("v_slip_ref_table", p.stderr)

    def test_rig_overrides_from_a_file_are_validated(self):
        with tempfile.TemporaryDirectory() as d:
            f = os.path.join(d, "rig.json")
            with open(f, "w") as fh:
                json.dump({"J_W": -1}, fh)
            p = mb("run", "--rig", f)
            self.assertEqual(p.returncode, 2)
            self.assertIn("rig.J_W", p.stderr)


class Compare(unittest.TestCase):
    def test_json_lists_each_strategy_with_phases(self):
        out = json.loads(mb("compare", "--strategies", "constant,flc", "--sequence", "paper-sim",
                            "--json", check=0).stdout)
        self.assertEqual(out["sequence"], "paper-sim")
        self.assertEqual([r["strategy"] for r in out["results"]], ["constant", "flc"])
        for r in out["results"]:
            self.assertEqual([p["name"] for p in r["phases"]], ["P1", "P2", "P3", "coast"])
            for f in RUN_FIELDS:
                self.assertIn(f, r["phases"][0])

    def test_preset_paper_compares_the_papers_five_and_refuses_a_listed_es(self):
        # Exit 3: the paper's P&O, without the bounds matbench adds, runs the wheel away on our rig
        # (docs/strategies.md, P&O): the drive's speed band holds it at 2 m/s of slip until the
        # slip watchdog ends the run. That is the documented finding, and the others complete.
        out = json.loads(mb("compare", "--preset", "paper", "--sequence", "paper-sim", "--json", check=3).stdout)
        self.assertEqual(out["preset"], "paper")
        self.assertEqual([r["strategy"] for r in out["results"]], ["constant", "po", "sg", "flc", "pso"])
        status = {r["strategy"]: (r["status"], r["alarms"][0]) for r in out["results"]}
        self.assertEqual(status.pop("po"), ("faulted", "slip_watchdog"))
        self.assertTrue(all(s == ("completed", "none") for s in status.values()), status)
        flc = next(r for r in out["results"] if r["strategy"] == "flc")
        run = json.loads(mb("run", "--strategy", "flc", "--preset", "paper", "--sequence", "paper-sim",
                            "--json", check=0).stdout)
        self.assertEqual(flc["phases"][2]["mu_hat"], run["phases"][2]["mu_hat"])  # the same run
        p = mb("compare", "--preset", "paper", "--strategies", "flc,es")
        self.assertEqual(p.returncode, 2)
        self.assertIn("preset: strategy 'es' has no preset 'paper'", p.stderr)
        p = mb("compare", "--preset", "fastest")
        self.assertEqual(p.returncode, 2)
        self.assertIn("preset", p.stderr)

    def test_seeds_report_mean_and_spread(self):
        out = json.loads(mb("compare", "--strategies", "pso", "--sequence", "paper-sim",
                            "--seeds", "3", "--json", check=0).stdout)
        p = out["results"][0]["phases"][0]
        self.assertEqual(out["seeds"], 3)
        self.assertIn("mu_true_std", p)

    def test_compare_equals_run_for_the_same_seed(self):
        c = json.loads(mb("compare", "--strategies", "sg", "--sequence", "paper-sim", "--seed", "4",
                          "--json", check=0).stdout)
        r = json.loads(mb("run", "--strategy", "sg", "--sequence", "paper-sim", "--seed", "4",
                          "--json", check=0).stdout)
        for pc, pr in zip(c["results"][0]["phases"], r["phases"]):
            self.assertEqual(pc["mu_hat"], pr["mu_hat"])

    def test_a_faulted_strategy_is_named_in_the_table_and_the_exit_code(self):
        # 3 m/s of constant slip: the drive's band holds 2 m/s, and the slip watchdog trips.
        p = mb("compare", "--strategies", "constant,sg", "--sequence", "paper-sim", "--set", "constant.v_slip_ref=3")
        self.assertEqual(p.returncode, 3)
        self.assertIn("faulted", p.stdout)
        self.assertIn("slip_watchdog", p.stdout)

    def test_csv_dash_writes_the_samples_to_stdout_and_the_table_to_stderr(self):
        with tempfile.TemporaryDirectory() as d:
            p = subprocess.run([MATBENCH, "run", "--sequence", "paper-sim", "--csv", "-"], cwd=d,
                               capture_output=True, text=True)
            self.assertEqual(p.returncode, 0, p.stderr)
            self.assertEqual(os.listdir(d), [])  # no file named '-'
        lines = p.stdout.splitlines()
        self.assertTrue(lines[0].startswith("# format: matbench samples CSV"), lines[0])
        data = [l for l in lines if not l.startswith("#")]
        self.assertTrue(data[0].startswith("t,state,phase,"), data[0])
        self.assertGreaterEqual(len(data) - 1, 22000)
        self.assertIn("P3", p.stderr)  # the metrics table

    def test_seeds_print_a_spread_row_under_each_phase(self):
        p = mb("compare", "--strategies", "sg", "--sequence", "paper-sim", "--seeds", "2", check=0)
        self.assertIn("+-", p.stdout)

    def test_csv_dir_with_one_strategys_parameter_writes_every_file(self):
        with tempfile.TemporaryDirectory() as d:
            mb("compare", "--strategies", "constant,sg", "--sequence", "paper-sim", "--set", "alpha=0.05",
               "--csv-dir", d, check=0)
            for n in ("constant", "sg"):
                with open(os.path.join(d, n + ".csv")) as fh:
                    self.assertGreater(sum(1 for _ in fh), 22000, n)

    def test_csv_dir_writes_one_file_per_strategy(self):
        with tempfile.TemporaryDirectory() as d:
            mb("compare", "--strategies", "constant,po", "--sequence", "paper-sim", "--csv-dir", d, check=0)
            self.assertTrue(os.path.getsize(os.path.join(d, "constant.csv")) > 1000)
            self.assertTrue(os.path.getsize(os.path.join(d, "po.csv")) > 1000)


class CompareTables(unittest.TestCase):
    def test_one_side_by_side_table_per_phase_with_units_and_a_summary_csv(self):
        with tempfile.TemporaryDirectory() as d:
            f = os.path.join(d, "sum.csv")
            p = mb("compare", "--strategies", "constant,sg", "--sequence", "paper-sim", "--csv", f, check=0)
            js = json.loads(mb("compare", "--strategies", "constant,sg", "--sequence", "paper-sim", "--json",
                               check=0).stdout)
            with open(f) as fh:
                rows = list(csv.DictReader(l for l in fh if not l.startswith("#")))
        out = p.stdout
        for ph in ("P1", "P2", "P3", "coast"):
            self.assertIn("\nphase %s\n" % ph, out)
        block = out.split("\nphase P1\n")[1].splitlines()
        self.assertTrue(block[0].startswith("label ") and "utilisation" in block[0], block[0])
        self.assertTrue(block[1].startswith("[unit]") and "%" in block[1] and "m/s" in block[1], block[1])
        self.assertEqual([l.split()[0] for l in block[2:4]], ["constant", "sg"])
        # The summary CSV has the JSON's numbers (fractions), one row per phase and label.
        self.assertEqual(len(rows), 8)
        sg_p1 = next(r for r in rows if r["label"] == "sg" and r["phase"] == "P1")
        want = js["results"][1]["phases"][0]["utilisation"]
        self.assertAlmostEqual(float(sg_p1["utilisation"]), want, places=6)
        # ... and the table shows it in percent, 1 decimal.
        util_col = block[0].split().index("utilisation")
        self.assertEqual(block[3].split()[util_col], "%.1f" % (100 * want))

    def test_the_same_strategy_twice_under_labels_with_its_own_parameters(self):
        out = json.loads(mb("compare", "--strategies", "sg,fast=sg", "--set", "fast.alpha=0.05", "--set", "sg.alpha=0.02",
                            "--sequence", "paper-sim", "--json", check=0).stdout)
        self.assertEqual([(r["label"], r["strategy"]) for r in out["results"]], [("sg", "sg"), ("fast", "sg")])
        self.assertEqual([r["params"]["alpha"] for r in out["results"]], [0.02, 0.05])
        self.assertNotEqual(out["results"][0]["phases"][0]["mu_hat"], out["results"][1]["phases"][0]["mu_hat"])
        # Each equals a run with those parameters.
        run = json.loads(mb("run", "--strategy", "sg", "--set", "alpha=0.05", "--sequence", "paper-sim", "--json",
                            check=0).stdout)
        self.assertEqual(out["results"][1]["phases"][0]["mu_hat"], run["phases"][0]["mu_hat"])
        p = mb("compare", "--strategies", "sg,sg", "--sequence", "paper-sim")
        self.assertEqual(p.returncode, 2)
        self.assertIn("listed twice", p.stderr)
        p = mb("compare", "--strategies", "sg", "--set", "nope.alpha=1", "--sequence", "paper-sim")
        self.assertEqual(p.returncode, 2)
        self.assertIn("'nope' is neither a compared label nor strategy id", p.stderr)
        p = mb("compare", "--strategies", "sg", "--set", "sg.alpha=70", "--sequence", "paper-sim")
        self.assertEqual(p.returncode, 2)
        self.assertIn("params.sg", p.stderr)

    def test_seed_caps_agree_with_rest(self):
        p = mb("compare", "--seeds", "1001")
        self.assertEqual(p.returncode, 2)
        self.assertIn("[1, 1000]", p.stderr)

    def test_progress_is_one_line_on_a_terminal_stderr_and_never_on_stdout(self):
        import pty
        master, slave = pty.openpty()
        p = subprocess.Popen([MATBENCH, "compare", "--strategies", "pso,es", "--seeds", "20", "--sequence",
                              "paper-sim", "--threads", "2", "--json"], stdout=subprocess.PIPE, stderr=slave)
        os.close(slave)
        err = b""
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:
                break
            if not chunk:
                break
            err += chunk
        out = p.communicate(timeout=300)[0]
        os.close(master)
        self.assertEqual(p.returncode, 0, err)
        json.loads(out)  # stdout carries only the JSON
        text = err.decode()
        self.assertIn("compare: 40/40 runs (100 %)", text)
        self.assertIn("ETA", text)
        self.assertIn("\r", text)
        self.assertEqual(text.count("\n"), 1, text)  # one line, rewritten in place
        # Not a terminal: nothing for a short job, periodic lines when asked for often.
        q = mb("compare", "--strategies", "sg", "--sequence", "paper-sim", "--json", check=0)
        self.assertEqual(q.stderr, "")
        env = dict(os.environ, MATBENCH_PROGRESS_S="0")
        q = subprocess.run([MATBENCH, "compare", "--strategies", "sg", "--seeds", "3", "--sequence", "paper-sim",
                            "--threads", "1", "--json"], capture_output=True, text=True, env=env, timeout=120)
        self.assertEqual([l.split(" (")[0] for l in q.stderr.splitlines()][:3],
                         ["compare: 1/3 runs", "compare: 2/3 runs", "compare: 3/3 runs"])
        json.loads(q.stdout)
        q = subprocess.run([MATBENCH, "compare", "--strategies", "sg", "--seeds", "3", "--sequence", "paper-sim",
                            "--quiet"], capture_output=True, text=True, env=env, timeout=120)
        self.assertEqual(q.stderr, "")


class Completion(unittest.TestCase):
    def complete(self, script, *words):
        line = "matbench " + " ".join(words)
        prog = (script + "\nCOMP_WORDS=(matbench %s); COMP_CWORD=%d; _matbench; printf '%%s\\n' \"${COMPREPLY[@]}\"\n"
                % (" ".join("'%s'" % w for w in words), len(words)))
        p = subprocess.run(["bash", "-c", prog], capture_output=True, text=True)
        self.assertEqual(p.returncode, 0, line + p.stderr)
        return p.stdout.split()

    def test_the_generated_script_completes_every_subcommand_and_its_options(self):
        script = mb("completion", "bash", check=0).stdout
        usage = mb("--help", check=0).stdout
        listed = [l.split()[0] for l in usage.splitlines() if l.startswith("  ")]
        self.assertGreaterEqual(len(listed), 14)
        got = self.complete(script, "")
        for c in listed:
            self.assertIn(c, got)
        self.assertEqual(self.complete(script, "com"), ["compare", "completion"])
        opts = self.complete(script, "compare", "--s")
        for o in ("--strategies", "--seeds", "--set", "--sequence", "--seed"):
            self.assertIn(o, opts)
        self.assertEqual(self.complete(script, "run", "--strategy", "p"), ["po", "pso"])
        self.assertEqual(self.complete(script, "sweep", "r"), ["run-one", "run"])
        self.assertIn("--executor", self.complete(script, "sweep", "run", "--e"))
        # Every option each command's --help lists is offered for it.
        for c in ("run", "identify", "serve", "sequences"):
            helptext = mb(c, "--help", check=0).stdout
            for o in set(re.findall(r"^  (--[a-z][a-z0-9-]*)", helptext, re.M)):
                self.assertIn(o, self.complete(script, c, "--"), (c, o))


class Db(unittest.TestCase):
    def test_run_and_compare_write_into_one_history(self):
        with tempfile.TemporaryDirectory() as d:
            f = os.path.join(d, "h.db")
            r = json.loads(mb("run", "--sequence", "paper-sim", "--db", f, "--json", check=0).stdout)
            mb("compare", "--strategies", "constant,sg", "--sequence", "paper-sim", "--db", f, check=0)
            con = sqlite3.connect(f)
            rows = con.execute("select id, strategy, status from runs order by id").fetchall()
            self.assertEqual(rows[0], (r["run_id"], "constant", "completed"))
            self.assertEqual([x[1] for x in rows[1:]], ["constant", "sg"])
            self.assertEqual(con.execute("pragma integrity_check").fetchone()[0], "ok")

    def test_compare_db_runs_have_their_samples_and_stored_runs_compare_by_id(self):
        with tempfile.TemporaryDirectory() as d:
            f = os.path.join(d, "h.db")
            c = json.loads(mb("compare", "--strategies", "constant,sg", "--sequence", "paper-sim", "--db", f,
                              "--json", check=0).stdout)
            ids = [i for r in c["results"] for i in r["run_ids"]]
            self.assertEqual(len(ids), 2)
            con = sqlite3.connect(f)
            for i in ids:
                n = con.execute("select sample_count, source from runs where id = ?", (i,)).fetchone()
                self.assertGreater(n[0], 22000, i)
                self.assertEqual(n[1], "comparison")
                stored = con.execute("select coalesce(sum(n), 0) from samples where run_id = ?", (i,)).fetchone()[0]
                self.assertEqual(stored, n[0])
            req = json.loads(con.execute("select request from comparisons where id = ?", (c["id"],)).fetchone()[0])
            self.assertEqual([e["label"] for e in req["strategies"]], ["constant", "sg"])
            r = json.loads(mb("run", "--strategy", "po", "--sequence", "paper-sim", "--db", f, "--json",
                              check=0).stdout)
            s = json.loads(mb("compare", "--runs", "%d,%d,%d" % (ids[0], ids[1], r["run_id"]), "--db", f, "--json",
                              check=0).stdout)
            self.assertEqual(s["kind"], "runs")
            self.assertEqual([x["run_id"] for x in s["results"]], [ids[0], ids[1], r["run_id"]])
            self.assertEqual(s["results"][2]["phases"][1]["mu_hat"], r["phases"][1]["mu_hat"])
            p = mb("compare", "--runs", "%d,999" % ids[0], "--db", f)
            self.assertEqual(p.returncode, 2)
            self.assertIn("no run 999", p.stderr)


if __name__ == "__main__":
    args = sys.argv[1:]
    if "--matbench" in args:
        i = args.index("--matbench")
        MATBENCH = args[i + 1]
        del args[i:i + 2]
    if not MATBENCH:
        sys.exit("usage: test_cli.py --matbench PATH [tests]")
    unittest.main(argv=[sys.argv[0], *args], verbosity=2)
