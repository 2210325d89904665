"""Helpers for the Python package's tests: the checkout, its scenarios, and co-simulated runs of
`sa2co run` (the release binaries `scripts/test.sh` builds; SA2CO_BIN names their folder)."""

import csv
import json
import os
import re
import subprocess
import sys
import time

import pytest

import sa2co

ROOT = sa2co.source_root()
SCENARIO = os.path.join(ROOT, "scenarios", "ieee33.toml")
EXAMPLES = os.path.join(ROOT, "examples", "python")
BIN = os.environ.get("SA2CO_BIN") or os.path.join(ROOT, "target", "release")


def sa2co_bin():
    exe = os.path.join(BIN, "sa2co")
    if not os.access(exe, os.X_OK):
        pytest.fail(f"{exe} is not built: cargo build --release --workspace --bins (scripts/test.sh does it)")
    return exe


def read_trace(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class Run:
    """`sa2co run` in progress, its stderr read line by line."""

    def __init__(self, args, tmp, env=None):
        self.tmp = tmp
        self.summary_path = os.path.join(tmp, "summary.json")
        self.trace_path = os.path.join(tmp, "trace.csv")
        cmd = [sa2co_bin(), "run", "--scenario", SCENARIO, *args, "--json", self.summary_path, "--trace", self.trace_path]
        e = dict(os.environ)
        e.update(env or {})
        e.setdefault("SA2CO_PYTHON", sys.executable)
        self.p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=e)
        self.log = []
        line = self.line_where(lambda l: l.startswith("sa2co run ") and " sim=" in l)
        head, pids = line.split(": ", 1)
        self.run_id = head.removeprefix("sa2co run ").strip()
        self.pids = {k: int(v) for k, v in (kv.split("=") for kv in pids.split())}

    def line_where(self, want, timeout=180):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            l = self.p.stderr.readline()
            if not l:
                break
            self.log.append(l.rstrip("\n"))
            if want(l.rstrip("\n")):
                return l.rstrip("\n")
        pytest.fail("sa2co run never said what was expected; stderr:\n" + "\n".join(self.log))

    def wait_started(self):
        self.line_where(lambda l: l.startswith(f"sa2co run {self.run_id}: ") and l.endswith("started"))

    def finish(self, timeout=600):
        _, rest = self.p.communicate(timeout=timeout)
        self.log.extend(rest.splitlines())
        stderr = "\n".join(self.log)
        assert self.p.returncode == 0, f"sa2co run failed ({self.p.returncode}):\n{stderr}"
        with open(self.summary_path) as f:
            summary = json.load(f)
        return summary, read_trace(self.trace_path), stderr

    def kill(self):
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()


@pytest.fixture
def cosim(tmp_path):
    """cosim(args) -> Run; every run still going at the end of the test is killed."""
    runs = []

    def start(args, env=None, name=None):
        d = tmp_path / (name or f"run{len(runs)}")
        d.mkdir()
        r = Run(args, str(d), env)
        runs.append(r)
        return r

    yield start
    for r in runs:
        r.kill()


def swap(run_id, agent):
    out = subprocess.run([sa2co_bin(), "swap", "--run", run_id, "--agent", agent], capture_output=True, text=True, timeout=180)
    text = out.stdout + out.stderr
    assert out.returncode == 0, f"sa2co swap failed: {text}"
    return text


def load_example(name):
    """A module of examples/python by file name."""
    import importlib.util

    mod_name = "example_" + re.sub(r"\W", "_", name)
    spec = importlib.util.spec_from_file_location(mod_name, os.path.join(EXAMPLES, name))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
