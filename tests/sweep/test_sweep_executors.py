#!/usr/bin/env python3
"""matbench sweep run through its executors, by the real CLI.

local always; parallel when GNU parallel is installed; slurm against a real single-node Slurm
this test starts (munged, slurmctld -D, slurmd -D with a generated slurm.conf on localhost),
skipped with the reason printed when it cannot start. Every executor must give one completed
line per job in results.jsonl, and the same metrics as the local run (the runs are
deterministic per job). Also: the CLI's plan / run-one / collect and bad-spec messages.
"""
import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

SPEC = {"strategies": ["constant", "po"], "params": {"constant.v_slip_ref": [0.6, 1.0]},
        "sequences": ["paper-sim"], "seeds": [1, 2]}
JOBS = 2 * 2 + 1 * 2


def results(d):
    with open(os.path.join(d, "results.jsonl")) as f:
        lines = [json.loads(l) for l in f if l.strip()]
    return {l["job"]: l for l in lines}


def check_run(name, d, reference):
    got = results(d)
    assert len(got) == JOBS, "%s: %d result lines for %d jobs" % (name, len(got), JOBS)
    for job, line in got.items():
        assert line["status"] == "completed", (name, line)
        for key in ("strategy", "params", "sequence", "seed", "status", "phases"):
            assert key in line, (name, key)
        if reference is not None:
            ref = reference[job]
            assert line["params"] == ref["params"] and line["seed"] == ref["seed"], (name, job)
            for p, q in zip(line["phases"], ref["phases"]):
                for k in ("mu_hat", "slip_mean", "ripple_pp"):
                    assert p[k] == q[k], (name, job, k, p[k], q[k])
    assert os.path.exists(os.path.join(d, "results.csv")), name
    print("%s: %d jobs, all completed, metrics equal to the local run" % (name, len(got)))


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


class Slurm:
    """A single-node Slurm in a temporary directory; raises RuntimeError with the reason."""

    def __init__(self, tmp):
        self.procs = []
        self.tmp = tmp
        os.makedirs(tmp, exist_ok=True)
        for exe in ("munged", "slurmctld", "slurmd", "sbatch", "sinfo"):
            if not shutil.which(exe):
                raise RuntimeError("%s is not installed (apt-get install slurm-wlm munge)" % exe)
        if os.geteuid() != 0:
            raise RuntimeError("needs root to run slurmd and munged")
        key = os.path.join(tmp, "munge.key")
        with open(key, "wb") as f:
            f.write(os.urandom(1024))
        os.chmod(key, 0o600)
        sock = os.path.join(tmp, "munge.sock")
        mdir = os.path.join(tmp, "munge")
        os.makedirs(mdir, mode=0o700)
        self.spawn(["munged", "--foreground", "--force", "--socket=" + sock, "--key-file=" + key,
                    "--pid-file=" + os.path.join(mdir, "pid"), "--log-file=" + os.path.join(mdir, "log"),
                    "--seed-file=" + os.path.join(mdir, "seed")])
        self.wait_for(lambda: os.path.exists(sock), 10, "munged did not create its socket")
        host = socket.gethostname().split(".")[0]
        cpus = os.cpu_count() or 1
        conf = os.path.join(tmp, "slurm.conf")
        for sub in ("state", "spool"):
            os.makedirs(os.path.join(tmp, sub))
        with open(conf, "w") as f:
            f.write("""ClusterName=matbenchtest
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={cport}
SlurmdPort={dport}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={sock}
StateSaveLocation={tmp}/state
SlurmdSpoolDir={tmp}/spool
SlurmctldPidFile={tmp}/slurmctld.pid
SlurmdPidFile={tmp}/slurmd.pid
SlurmctldLogFile={tmp}/slurmctld.log
SlurmdLogFile={tmp}/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SwitchType=switch/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SlurmdTimeout=30
NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN
PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP
""".format(host=host, cport=free_port(), dport=free_port(), sock=sock, tmp=tmp, cpus=cpus))
        self.env = dict(os.environ, SLURM_CONF=conf)
        self.spawn(["slurmctld", "-D", "-i"])
        self.spawn(["slurmd", "-D", "-N", host])
        self.wait_for(self.idle, 45, "the node did not become idle (see %s/slurmd.log, slurmctld.log)" % tmp)

    def spawn(self, argv):
        log = open(os.path.join(self.tmp, os.path.basename(argv[0]) + ".stdout"), "w")
        p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=getattr(self, "env", None),
                             start_new_session=True)
        self.procs.append(p)
        time.sleep(0.3)
        if p.poll() is not None:
            raise RuntimeError("%s exited at once (%s)" % (argv[0], self.tail(log.name)))

    @staticmethod
    def tail(path):
        try:
            with open(path) as f:
                return " | ".join(f.read().strip().splitlines()[-3:])
        except OSError:
            return ""

    def idle(self):
        for p in self.procs:
            if p.poll() is not None:
                raise RuntimeError("%s died (%s)" % (p.args[0], self.tail(os.path.join(self.tmp, p.args[0] + ".log"))))
        r = subprocess.run(["sinfo", "-h", "-o", "%T"], env=self.env, capture_output=True, text=True)
        return r.returncode == 0 and r.stdout.strip().startswith("idle")

    @staticmethod
    def wait_for(cond, seconds, why):
        t = time.time() + seconds
        while time.time() < t:
            if cond():
                return
            time.sleep(0.5)
        raise RuntimeError(why)

    def stop(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--matbench", required=True)
    ap.add_argument("--no-slurm", action="store_true")
    a = ap.parse_args()
    mb = os.path.abspath(a.matbench)
    tmp = tempfile.mkdtemp(prefix="matbench_sweep_")
    try:
        spec = os.path.join(tmp, "spec.json")
        with open(spec, "w") as f:
            json.dump(SPEC, f)
        # Bad spec: a non-zero exit and a message naming the field.
        bad = os.path.join(tmp, "bad.json")
        with open(bad, "w") as f:
            json.dump(dict(SPEC, seeds=[1, "x"]), f)
        r = subprocess.run([mb, "sweep", "plan", bad, "--out", os.path.join(tmp, "bad")], capture_output=True, text=True)
        assert r.returncode == 2 and "seeds[1]" in r.stderr, (r.returncode, r.stderr)
        # Usage errors: exit 2 and the offending word named.
        for argv, word in ((["sweep"], "plan"), (["sweep", "frobnicate"], "frobnicate"),
                           (["sweep", "run", spec, "--out", os.path.join(tmp, "x"), "--executor", "pbs"], "pbs"),
                           (["sweep", "run", spec, "--out", os.path.join(tmp, "x"), "--chunk-size", "0"], "--chunk-size"),
                           (["sweep", "collect", os.path.join(tmp, "nowhere")], "plan.json"),
                           (["sweep", "run-one", os.path.join(tmp, "nojob.json")], "nojob.json")):
            r = subprocess.run([mb] + argv, capture_output=True, text=True)
            assert r.returncode == 2 and word in (r.stdout + r.stderr), (argv, r.returncode, r.stdout, r.stderr)
        # plan / run-one / collect by hand.
        d0 = os.path.join(tmp, "byhand")
        subprocess.run([mb, "sweep", "plan", spec, "--out", d0], check=True, capture_output=True)
        with open(os.path.join(d0, "jobs.txt")) as f:
            jobs = f.read().split()
        assert len(jobs) == JOBS, jobs
        subprocess.run([mb, "sweep", "run-one", "--quiet"] + jobs, check=True)
        r = subprocess.run([mb, "sweep", "collect", d0, "--db", os.path.join(tmp, "h.db")], capture_output=True, text=True)
        assert r.returncode == 0 and "%d/%d" % (JOBS, JOBS) in r.stdout, (r.returncode, r.stdout, r.stderr)
        check_run("plan/run-one/collect", d0, None)
        reference = results(d0)
        # local
        d1 = os.path.join(tmp, "local")
        subprocess.run([mb, "sweep", "run", spec, "--out", d1, "--quiet"], check=True, capture_output=True)
        check_run("local", d1, reference)
        # An interrupt stops handing out jobs, collects what is done and exits 130.
        big = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "bench", "sweep_1000.json")
        d4 = os.path.join(tmp, "interrupted")
        p = subprocess.Popen([mb, "sweep", "run", big, "--out", d4, "--quiet"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 60
        while time.time() < deadline and not (os.path.exists(os.path.join(d4, "results.jsonl"))
                                              and os.path.getsize(os.path.join(d4, "results.jsonl")) > 0):
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=120)
        n = len(results(d4))
        assert p.returncode == 130 and "interrupted" in err, (p.returncode, out, err)
        assert 0 < n < 1000 and "%d/1000 jobs have results" % n in out, (n, out)
        print("interrupt: exit 130 after %d of 1000 jobs, collected" % n)
        # parallel
        if shutil.which("parallel"):
            d2 = os.path.join(tmp, "parallel")
            subprocess.run([mb, "sweep", "run", spec, "--out", d2, "--executor", "parallel", "--quiet"],
                           check=True, capture_output=True)
            check_run("parallel", d2, reference)
        else:
            print("parallel: SKIPPED: GNU parallel is not installed (scripts/setup installs it)")
        # slurm
        if a.no_slurm:
            print("slurm: SKIPPED: --no-slurm")
        else:
            slurm = None
            try:
                slurm = Slurm(os.path.join(tmp, "slurm"))
            except (RuntimeError, OSError) as e:
                print("slurm: SKIPPED: cannot start a single-node Slurm here: %s" % e)
                if slurm:
                    slurm.stop()
                slurm = None
            if slurm:
                try:
                    d3 = os.path.join(tmp, "slurmrun")
                    r = subprocess.run([mb, "sweep", "run", spec, "--out", d3, "--executor", "slurm", "--chunk-size", "2",
                                        "--partition", "test", "--time-limit", "00:05:00", "--quiet"],
                                       env=slurm.env, capture_output=True, text=True, timeout=180)
                    assert r.returncode == 0, (r.returncode, r.stdout, r.stderr)
                    check_run("slurm", d3, reference)
                    with open(os.path.join(d3, "slurm", "sweep.sbatch")) as f:
                        script = f.read()
                    assert "#SBATCH --array=0-%d" % ((JOBS + 1) // 2 - 1) in script, script
                finally:
                    slurm.stop()
        print("OK")
    finally:
        if not os.environ.get("MATBENCH_KEEP_TMP"):
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            print("kept", tmp)


if __name__ == "__main__":
    main()
