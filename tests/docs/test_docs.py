#!/usr/bin/env python3
"""Docs tests: the generated reference equals what the code's schemas give, every entry has a
unit and a description, every action and model the parser knows is in docs/sequences.md, and
every ```sh block of docs/getting-started.md runs and succeeds (in a temporary directory, with
`matbench` on PATH and $MATBENCH_URL pointing to a `matbench serve` this test starts).

    test_docs.py --matbench BIN --source DIR Reference|Vocabulary|OpenApi|Examples|GettingStarted
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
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


def fractions(s):
    """Metrics the schema calls a fraction (the only ones a table may show in percent)."""
    return {m["name"] for m in s["metrics"] if "a fraction" in m["description"]}


def table_metrics(s):
    """Metrics a per-phase table shows: all but the phase bounds."""
    return [m["name"] for m in s["metrics"] if m["name"] not in ("t_start", "t_end")]


class VocabularyNames:
    """One vocabulary: every output names a quantity as the schema does, with the schema's unit;
    percent only for a fraction and only where a person reads."""

    def check_table(self, s, lines, first):
        units = {m["name"]: m["unit"] for m in s["metrics"]}
        head = lines[0].split()
        self.assertEqual(head[0], first, lines[0])
        self.assertEqual(head[1:], table_metrics(s), "table columns are not the schema's metric names")
        row = lines[1].split()
        self.assertEqual(row[0], "[unit]", lines[1])
        for name, unit in zip(head[1:], row[1:]):
            if unit == "%":
                self.assertIn(name, fractions(s), "%s is shown in percent but is no fraction" % name)
            else:
                self.assertEqual(unit, units[name], name)

    def test_run_table_columns_are_the_json_names_with_their_units(self):
        s = schema()
        out = subprocess.run([A.matbench, "run", "--strategy", "sg", "--sequence", "paper-sim"], check=True,
                             capture_output=True, text=True).stdout.splitlines()
        i = next(k for k, l in enumerate(out) if l.startswith("phase "))
        self.check_table(s, out[i:], "phase")
        r = json.loads(subprocess.run([A.matbench, "run", "--strategy", "sg", "--sequence", "paper-sim", "--json"],
                                      check=True, capture_output=True, text=True).stdout)
        # JSON (machine output): every metric, as a fraction (utilisation <= 1), and nothing else.
        p = r["phases"][0]
        self.assertEqual(set(p) - {"name", "verdict", "criteria"}, {m["name"] for m in s["metrics"]})
        self.assertLessEqual(p["utilisation"], 1.0)

    def test_compare_tables_and_summary_csv_use_the_same_names(self):
        s = schema()
        with tempfile.TemporaryDirectory() as d:
            f = os.path.join(d, "sum.csv")
            out = subprocess.run([A.matbench, "compare", "--strategies", "constant,sg", "--sequence", "paper-sim",
                                  "--csv", f], check=True, capture_output=True, text=True).stdout.splitlines()
            with open(f) as fh:
                csv_lines = fh.read().splitlines()
        i = next(k for k, l in enumerate(out) if l.startswith("label "))
        self.check_table(s, out[i:], "label")
        head = next(l for l in csv_lines if not l.startswith("#")).split(",")
        self.assertEqual(head, ["phase", "label", "strategy"] + table_metrics(s))
        units = next(l for l in csv_lines if l.startswith("# units:"))
        for m in table_metrics(s):  # machine output: fractions stay fractions
            unit = {x["name"]: x["unit"] for x in s["metrics"]}[m]
            self.assertIn(" %s=%s;" % (m, unit), units)
        row = next(l for l in csv_lines if l.startswith("P1,sg,")).split(",")
        self.assertLessEqual(float(row[head.index("utilisation")]), 1.0)

    def test_openapi_metrics_and_channels_are_the_schemas(self):
        s = schema()
        doc = json.loads(read("server/http/openapi.json"))
        pm = doc["components"]["schemas"]["PhaseMetrics"]["properties"]
        for m in s["metrics"]:
            self.assertIn(m["name"], pm)
            self.assertEqual(pm[m["name"]].get("x-unit"), m["unit"], m["name"])
            self.assertEqual(pm[m["name"]].get("description"), m["description"], m["name"])
        self.assertEqual(set(pm) - {"name", "verdict", "criteria"}, {m["name"] for m in s["metrics"]})

    def test_ui_labels_are_the_json_names_with_the_schemas_units(self):
        s = schema()
        units = {m["name"]: m["unit"] for m in s["metrics"]}
        found = 0
        for rel in ("web/js/compare.js", "web/js/stored.js"):
            for name, label, rest in re.findall(r"\['(\w+)', '([^']*)'((?:, [^\]]*)?)\]", read(rel)):
                if name not in units:
                    continue
                found += 1
                m = re.fullmatch(r"(\w+)(?: \[(.+)\])?", label)
                self.assertTrue(m and m.group(1) == name, "%s: label %r of %s" % (rel, label, name))
                unit = m.group(2) or (rest.split(", ")[1].strip("'") if rest.startswith(", '") else None)
                if unit in (None, "", "-", "\u2013"):
                    self.assertEqual(units[name], "-", "%s: %s has unit %s" % (rel, name, units[name]))
                elif unit == "%":
                    self.assertIn(name, fractions(s), "%s: %s shown in percent" % (rel, name))
                else:
                    self.assertEqual(unit, units[name], "%s: %s" % (rel, name))
        self.assertGreater(found, 20)

    def test_docs_use_no_retired_table_names(self):
        # The CLI table's old headers: a doc that still uses one teaches a name no output has.
        retired = ["util", "search_s", "ripplepp", "ripplesd", "slipmax", "v_peak"]
        for rel in ["README.md", "docs/getting-started.md", "docs/data.md", "docs/sequences.md"]:
            text = read(rel)
            for n in retired:
                if n == "v_peak":  # a CSV channel: only wrong as a metrics table column
                    self.assertNotRegex(text, r"slipmax +v_peak", rel)
                    continue
                self.assertNotRegex(text, r"(`%s`|\b%s\b +[a-z_]+ +[a-z_]+)" % (n, n), "%s uses '%s'" % (rel, n))


class Vocabulary(VocabularyNames, unittest.TestCase):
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


def openapi():
    return json.loads(read("server/http/openapi.json"))


def to_json_schema(s, doc, strict, seen=()):
    """An OpenAPI 3.0 schema as JSON Schema: $ref inlined, `nullable` as a null alternative, and
    (strict) objects with listed properties closed, so a response field the document does not
    define fails."""
    if isinstance(s, list):
        return [to_json_schema(x, doc, strict, seen) for x in s]
    if not isinstance(s, dict):
        return s
    if "$ref" in s:
        name = s["$ref"].split("/")[-1]
        if name in seen:
            return {}
        target = doc["components"]["schemas"][name]
        return to_json_schema(target, doc, strict, seen + (name,))
    out = {}
    for k, v in s.items():
        if k in ("properties",):
            out[k] = {n: to_json_schema(x, doc, strict, seen) for n, x in v.items()}
        elif k in ("items", "additionalProperties", "oneOf", "anyOf", "allOf", "not"):
            out[k] = to_json_schema(v, doc, strict, seen)
        elif k in ("nullable", "example", "x-unit", "format", "discriminator"):
            continue
        else:
            out[k] = v
    if strict and "allOf" in out and all("properties" in part for part in out["allOf"]):
        # An object composed of parts (Run = RunSummary + details): one closed object of them all.
        parts, out = out.pop("allOf"), dict(out)
        props, required = dict(out.get("properties", {})), list(out.get("required", []))
        for part in parts:
            props.update(part["properties"])
            required += part.get("required", [])
        out.update({"type": "object", "properties": props, "required": required})
    if strict and "properties" in out and "additionalProperties" not in out and not any(
            k in out for k in ("allOf", "oneOf", "anyOf")):
        out["additionalProperties"] = False
    if s.get("nullable"):
        out = {"anyOf": [out, {"type": "null"}]}
    return out


class OpenApi(unittest.TestCase):
    def test_every_operation_has_an_operation_id_and_every_quantity_a_unit_and_description(self):
        doc = openapi()
        ids = []
        for path, item in doc["paths"].items():
            for m, op in item.items():
                if m in ("get", "post", "put", "patch", "delete"):
                    self.assertRegex(op.get("operationId", ""), r"^[a-z][A-Za-z]+$", (m, path))
                    ids.append(op["operationId"])
        self.assertEqual(len(ids), len(set(ids)), "operationIds must be unique")
        self.assertGreaterEqual(len(ids), 22)
        bad = []

        def walk(x, where):
            if isinstance(x, dict):
                if x.get("type") in ("number", "integer") and "/parameters/" not in where:
                    if not str(x.get("x-unit", "")).strip() or not str(x.get("description", "")).strip():
                        bad.append(where)
                for k, v in x.items():
                    walk(v, where + "/" + k)
            elif isinstance(x, list):
                for i, v in enumerate(x):
                    walk(v, "%s/%d" % (where, i))
        walk(doc, "")
        self.assertEqual(bad, [], "numbers without x-unit or description")

    def test_responses_of_the_running_server_match_the_document(self):
        try:
            import jsonschema
        except ImportError:
            self.skipTest("python3-jsonschema is not installed (scripts/setup installs it)")
        import urllib.request
        import urllib.error
        doc = openapi()
        checked, mismatches = [], []

        def template(path):
            for t in doc["paths"]:
                if re.fullmatch(re.sub(r"\\\{\w+\\\}", r"[^/]+", re.escape(t)), path):
                    return t
            self.fail("no path in the document for " + path)

        def call(method, path, body=None, want=None):
            data = json.dumps(body).encode() if body is not None else None
            req = urllib.request.Request(url + "/api/v1" + path, data=data, method=method,
                                         headers={"Content-Type": "application/json"} if data else {})
            try:
                with urllib.request.urlopen(req, timeout=120) as r:
                    status, raw, ctype = r.status, r.read(), r.headers.get("Content-Type", "")
            except urllib.error.HTTPError as e:
                status, raw, ctype = e.code, e.read(), e.headers.get("Content-Type", "")
            if want is not None:
                self.assertEqual(status, want, "%s %s: %s" % (method, path, raw[:300]))
            t = template(path.split("?")[0])
            op = doc["paths"][t].get(method.lower())
            self.assertIsNotNone(op, "%s %s is not in the document" % (method, t))
            resp = op["responses"].get(str(status)) or op["responses"].get("default")
            self.assertIsNotNone(resp, "%s %s answered %d, which the document does not list" % (method, t, status))
            if "$ref" in resp:
                resp = doc["components"]["responses"][resp["$ref"].split("/")[-1]]
            body_out = json.loads(raw) if raw and ctype.startswith("application/json") else None
            if body_out is not None:
                schema = resp.get("content", {}).get("application/json", {}).get("schema")
                self.assertIsNotNone(schema, "%s %s %d: JSON the document does not describe" % (method, t, status))
                v = jsonschema.Draft202012Validator(to_json_schema(schema, doc, True))
                for e in v.iter_errors(body_out):
                    if e.context:  # oneOf/anyOf: the alternative that came closest
                        e = jsonschema.exceptions.best_match(e.context)
                    mismatches.append("%s %s -> %d at %s: %s" % (method, path, status,
                                                                "/".join(map(str, e.absolute_path)), e.message[:300]))
                checked.append((method, t, status))
            return status, body_out

        with tempfile.TemporaryDirectory() as d:
            srv = subprocess.Popen([A.matbench, "serve", "--port", "0", "--db", os.path.join(d, "s.db")],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                line = srv.stdout.readline()
                self.assertTrue(line.startswith("listening on http://"), line)
                url = line.strip()[len("listening on "):]
                for p in ("/health", "/status", "/strategies", "/sequences"):
                    call("GET", p, want=200)
                seq = json.loads(subprocess.run([A.matbench, "sequences", "paper-sim"], check=True,
                                                capture_output=True, text=True).stdout)
                call("POST", "/sequences/validate", seq, want=200)
                call("POST", "/sequences/validate", dict(seq, duration_s=-1), want=400)
                _, run = call("POST", "/runs", {"strategy": "sg", "sequence": "paper-sim", "pace": "fast", "seed": 1},
                              want=201)
                rid = run["id"]
                for _ in range(600):
                    _, r = call("GET", "/runs/%d" % rid, want=200)
                    if r["status"] not in ("queued", "running"):
                        break
                    time.sleep(0.1)
                self.assertEqual(r["status"], "completed")
                call("GET", "/runs?limit=5", want=200)
                call("GET", "/runs?limit=0", want=400)
                call("GET", "/runs/%d/samples?format=json&every=500" % rid, want=200)
                call("GET", "/runs/%d/samples?points=50" % rid, want=200)
                call("PATCH", "/runs/%d" % rid, {"notes": "checked against the OpenAPI document"}, want=200)
                call("POST", "/runs/%d/abort" % rid, want=409)
                call("GET", "/runs/999999", want=404)
                call("POST", "/runs/%d/identify" % rid, {}, want=200)
                _, c = call("POST", "/comparisons", {"strategies": [
                    {"strategy": "sg", "label": "sg-a02", "params": {"alpha": 0.02}},
                    {"strategy": "sg", "label": "sg-a05", "params": {"alpha": 0.05}}],
                    "sequence": "paper-sim"}, want=201)
                call("GET", "/comparisons/%d" % c["id"], want=200)
                _, s2 = call("POST", "/comparisons", {"runs": [rid] + c["result"]["results"][0]["run_ids"]},
                             want=201)
                call("POST", "/comparisons", {"runs": [rid]}, want=400)
                call("GET", "/comparisons", want=200)
                call("DELETE", "/comparisons/%d" % s2["id"], want=200)
                call("GET", "/comparisons/%d" % s2["id"], want=404)
                call("POST", "/estop", want=200)
                call("POST", "/reset", {}, want=200)
                call("DELETE", "/runs/%d" % rid, want=200)
            finally:
                srv.terminate()
                srv.communicate(timeout=10)
        self.assertEqual(mismatches, [], "responses that do not match the document:\n" + "\n".join(mismatches))
        self.assertGreaterEqual(len({(m, t) for m, t, _ in checked}), 18)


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
