#!/usr/bin/env python3
"""Docs tests: the generated reference equals what the code's schemas give, every entry has a
unit and a description, every action and model the parser knows is in docs/sequences.md, and
every ```sh block of docs/getting-started.md runs and succeeds (in a temporary directory, with
`matbench` on PATH and $MATBENCH_URL pointing to a `matbench serve` this test starts).

    test_docs.py --matbench BIN --source DIR Reference|Vocabulary|GettingStarted
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import unittest

A = None


def schema():
    return json.loads(subprocess.run([A.matbench, "schema", "--json"], check=True, capture_output=True,
                                     text=True).stdout)


def read(rel):
    with open(os.path.join(A.source, rel), encoding="utf-8") as f:
        return f.read()


class Reference(unittest.TestCase):
    def test_committed_reference_equals_the_generated_one(self):
        r = subprocess.run([sys.executable, os.path.join(A.source, "scripts", "gen-docs"), "--matbench", A.matbench,
                            "--out", os.path.join(A.source, "docs", "reference"), "--check"],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)

    def test_check_fails_when_a_generated_file_drifts(self):
        with tempfile.TemporaryDirectory() as d:
            gen = os.path.join(A.source, "scripts", "gen-docs")
            subprocess.run([sys.executable, gen, "--matbench", A.matbench, "--out", d], check=True)
            with open(os.path.join(d, "metrics.md"), "a", encoding="utf-8") as f:
                f.write("| `made_up` | - | drift |\n")
            r = subprocess.run([sys.executable, gen, "--matbench", A.matbench, "--out", d, "--check"],
                               capture_output=True, text=True)
            self.assertEqual(r.returncode, 1)
            self.assertIn("metrics.md differs", r.stderr)

    def test_an_entry_without_unit_or_description_is_reported(self):
        import importlib.machinery
        import importlib.util
        path = os.path.join(A.source, "scripts", "gen-docs")
        spec = importlib.util.spec_from_loader("gen_docs", importlib.machinery.SourceFileLoader("gen_docs", path))
        gen = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(gen)
        s = schema()
        self.assertEqual(gen.incomplete(s), [])
        s["metrics"].append({"name": "made_up", "unit": "", "description": "x"})
        s["rig"][0]["description"] = " "
        self.assertEqual(gen.incomplete(s), ["rig: %s has no description" % s["rig"][0]["name"],
                                             "metrics: made_up has no unit"])

    def test_every_parameter_channel_field_and_metric_has_unit_and_description_in_the_reference(self):
        s = schema()
        docs = {n: read("docs/reference/" + n) for n in ("parameters.md", "channels.md", "sequence-fields.md",
                                                         "metrics.md")}
        groups = [("parameters.md", p) for st in s["strategies"] for p in st["params"]]
        groups += [("parameters.md", p) for k in ("slip_block", "safety", "rig") for p in s[k]]
        groups += [("channels.md", c) for c in s["channels"]] + [("metrics.md", m) for m in s["metrics"]]
        groups += [("sequence-fields.md", f) for f in s["sequence_fields"]]
        self.assertGreater(len(groups), 60)
        for doc, e in groups:
            self.assertTrue(e["unit"].strip(), e)
            self.assertTrue(e["description"].strip(), e)
            row = [l for l in docs[doc].splitlines() if "`%s`" % e["name"] in l]
            self.assertTrue(row, "%s not in %s" % (e["name"], doc))
            self.assertTrue(any(e["description"].replace("|", "\\|") in l for l in row), e)
        self.assertEqual([st["name"] for st in s["states"]],
                         ["idle", "arming", "running", "stopping", "completed", "aborted", "faulted"])


class Vocabulary(unittest.TestCase):
    def known(self, mutate):
        seq = json.loads(subprocess.run([A.matbench, "sequences", "paper-dry-wet"], check=True, capture_output=True,
                                        text=True).stdout)
        mutate(seq)
        with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
            json.dump(seq, f)
        try:
            r = subprocess.run([A.matbench, "run", "--sequence", f.name], capture_output=True, text=True)
        finally:
            os.unlink(f.name)
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("(see docs/sequences.md)", r.stderr)
        self.assertNotIn("--help", r.stderr)
        m = re.search(r"known: ([a-z_, ]+)\)", r.stderr)
        self.assertTrue(m, r.stderr)
        return [x.strip() for x in m.group(1).split(",")]

    def test_every_action_and_model_the_parser_knows_is_in_the_sequence_reference(self):
        doc = read("docs/sequences.md")
        actions = self.known(lambda s: s["steps"][0].__setitem__("action", "flood"))
        models = self.known(lambda s: s["adhesion"]["dry"].__setitem__("model", "magic"))
        self.assertEqual(len(actions), 5)  # torque_ramp, spray, set_adhesion, roller_speed, fault
        self.assertEqual(len(models), 3)
        for n in actions + models:
            self.assertIn("### `%s`" % n, doc, n)
        fields = read("docs/reference/sequence-fields.md")
        for n in models:
            if n != "table":
                self.assertIn("`%s`" % n, fields)

    def test_unknown_parameter_names_list_the_valid_ones(self):
        r = subprocess.run([A.matbench, "run", "--strategy", "sg", "--set", "nope=1"], capture_output=True, text=True)
        self.assertEqual(r.returncode, 2)
        self.assertIn("unknown parameter 'nope' for strategy 'sg' (known: alpha, update_s", r.stderr)
        self.assertIn("slip block: kp, ki, detect_mps", r.stderr)
        with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
            f.write('{"inertia": 0.002}')
        try:
            r = subprocess.run([A.matbench, "run", "--rig", f.name], capture_output=True, text=True)
        finally:
            os.unlink(f.name)
        self.assertEqual(r.returncode, 2)
        self.assertIn("unknown parameter 'rig.inertia' (known: r_W, Rg_W, J_W,", r.stderr)
        r = subprocess.run([A.matbench, "strategies", "nope"], capture_output=True, text=True)
        self.assertEqual(r.returncode, 2)
        self.assertIn("unknown strategy 'nope' (known: constant, po, sg, flc, pso, es)", r.stderr)

    def test_glossary_and_data_reference_define_every_metric_and_channel(self):
        s = schema()
        gl, data = read("docs/glossary.md"), read("docs/data.md")
        for m in s["metrics"]:
            self.assertIn("`%s`" % m["name"], gl, m["name"])
        for c in s["channels"]:
            self.assertIn("`%s`" % c["name"], gl + data, c["name"])
        for st in s["states"]:
            self.assertIn(st["name"], data)


class Examples(unittest.TestCase):
    def test_the_data_reference_stdlib_reader_gets_metadata_and_units(self):
        code = next(b for b in re.findall(r"```python\n(.*?)```", read("docs/data.md"), re.S) if "DictReader" in b)
        with tempfile.TemporaryDirectory() as d:
            subprocess.run([A.matbench, "run", "--strategy", "sg", "--sequence", "paper-sim", "--csv", "run.csv"],
                           cwd=d, check=True, capture_output=True)
            ns = {}
            cwd = os.getcwd()
            os.chdir(d)
            try:
                exec(code, ns)
            finally:
                os.chdir(cwd)
        self.assertEqual(ns["meta"]["strategy"], "sg")
        self.assertEqual(ns["meta"]["seed"], "1")
        self.assertEqual(ns["meta"]["phases"], "-1=none; 0=P1; 1=P2; 2=P3; 3=coast")
        self.assertEqual(ns["units"]["v_slip"], "m/s")
        self.assertEqual(ns["units"]["torque_est"], "N*m")
        self.assertGreater(len(ns["rows"]), 22000)

    def test_sequence_reference_complete_example_runs(self):
        ex = re.search(r"## A complete example\n\n```json\n(.*?)```", read("docs/sequences.md"), re.S).group(1)
        with tempfile.TemporaryDirectory() as d:
            with open(os.path.join(d, "ex.json"), "w") as f:
                f.write(ex)
            r = subprocess.run([A.matbench, "run", "--sequence", "ex.json", "--json"], cwd=d, capture_output=True,
                               text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual([p["name"] for p in json.loads(r.stdout)["phases"]], ["dry", "wet", "coast"])

    def test_python_client_starts_polls_exports_and_streams_live(self):
        with tempfile.TemporaryDirectory() as d:
            srv = subprocess.Popen([A.matbench, "serve", "--port", "0", "--db", os.path.join(d, "s.db")],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                line = srv.stdout.readline()
                self.assertTrue(line.startswith("listening on http://"), line)
                r = subprocess.run([sys.executable, os.path.join(A.source, "examples", "matbench_client.py"),
                                    "--url", line.strip()[len("listening on "):], "--live", "--csv",
                                    os.path.join(d, "c.csv")], capture_output=True, text=True, timeout=120)
            finally:
                srv.terminate()
                srv.communicate(timeout=10)
            self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
            self.assertRegex(r.stdout, r"run 1: completed, 2\d{4} samples")
            self.assertIn("P3", r.stdout)
            m = re.search(r"live: (\d+) samples, events (\S+)", r.stdout)
            self.assertTrue(m, r.stdout)
            self.assertGreater(int(m.group(1)), 0)
            self.assertIn("run_end", m.group(2))
            with open(os.path.join(d, "c.csv")) as f:
                text = f.read()
            self.assertIn("# run_id: 1\n", text)
            self.assertEqual(len([l for l in text.splitlines() if not l.startswith("#")]) - 1,
                             int(re.search(r"completed, (\d+) samples", r.stdout).group(1)))

    def test_octave_script_reads_an_export(self):
        octave = shutil.which("octave-cli") or shutil.which("octave")
        if not octave:
            self.skipTest("GNU Octave is not installed (Debian package 'octave'); examples/read_export.m not run")
        with tempfile.TemporaryDirectory() as d:
            subprocess.run([A.matbench, "run", "--strategy", "sg", "--sequence", "paper-sim", "--csv",
                            os.path.join(d, "run.csv")], check=True, capture_output=True)
            r = subprocess.run([octave, "--no-gui", "--quiet", "--eval", "read_export('%s')" % os.path.join(d, "run.csv")],
                               cwd=os.path.join(A.source, "examples"), capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("sg on paper-sim, seed 1:", r.stdout)
        self.assertIn("v_slip=m/s", r.stdout)

    def test_every_subcommand_has_version(self):
        want = subprocess.run([A.matbench, "--version"], capture_output=True, text=True, check=True).stdout
        self.assertRegex(want, r"^matbench \d+\.\d+\.\d+\n$")
        for cmd in ("run", "compare", "strategies", "sequences", "serve", "user", "token"):
            r = subprocess.run([A.matbench, cmd, "--version"], capture_output=True, text=True)
            self.assertEqual((r.returncode, r.stdout), (0, want), cmd)
        self.assertIn(want.split()[1], read("CHANGELOG.md"))


class GettingStarted(unittest.TestCase):
    def test_every_command_of_getting_started_runs_and_succeeds(self):
        blocks = re.findall(r"```sh\n(.*?)```", read("docs/getting-started.md"), re.S)
        self.assertGreaterEqual(len(blocks), 5)
        with tempfile.TemporaryDirectory() as d:
            os.symlink(os.path.abspath(A.matbench), os.path.join(d, "matbench"))
            srv = subprocess.Popen([A.matbench, "serve", "--port", "0", "--db", os.path.join(d, "serve.db")],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                line = srv.stdout.readline()
                self.assertTrue(line.startswith("listening on http://"), line)
                env = dict(os.environ, PATH=d + os.pathsep + os.environ["PATH"],
                           MATBENCH_URL=line.strip()[len("listening on "):], MATBENCH_SOURCE=A.source)
                for i, b in enumerate(blocks):
                    r = subprocess.run(["bash", "-euo", "pipefail", "-c", b], cwd=d, env=env, capture_output=True,
                                       text=True, timeout=240)
                    self.assertEqual(r.returncode, 0, "block %d:\n%s\nstdout:\n%s\nstderr:\n%s" %
                                     (i, b, r.stdout[-2000:], r.stderr[-2000:]))
            finally:
                srv.terminate()
                srv.communicate(timeout=10)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("suite")
    A, rest = ap.parse_known_args()
    A.matbench, A.source = os.path.abspath(A.matbench), os.path.abspath(A.source)
    sys.exit(0 if unittest.main(argv=[sys.argv[0], A.suite] + rest, exit=False).result.wasSuccessful() else 1)
