#!/usr/bin/env python3
"""Benchmarks of the Python package, all in one invocation:

1. The Gymnasium environment's step from Python (gym.make("sa2co/ieee33-v0", guard_mode="unguarded"), the
   wrappers gym.make adds included; also the bare class and the exact guard), beside a
   pandapower-backed step of the same feeder (case33bw: loads and renewables of the hour, the
   ESS powers as loads, pandapower's Newton power flow, the hour's cost), measured in this run.
2. End to end through the four processes, lockstep: the Rust rule (`--agent rule`) and the same
   rule in Python (`--agent python:examples/python/rule.py`), alternating, p50 of each run's
   end-to-end latency (state published -> command executed) from `sa2co run --json`.

    python3 scripts/bench-python.py [--steps 20000] [--pp-steps 200] [--rounds 3] [--days 20]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import gymnasium as gym
import numpy as np

import sa2co

ROOT = sa2co.source_root()


def env_step_us(env, actions):
    env.reset(seed=0)
    n = len(actions)
    t0 = time.perf_counter()
    for i in range(n):
        _, _, terminated, _, _ = env.step(actions[i])
        if terminated:
            env.reset()
    return (time.perf_counter() - t0) / n * 1e6


class PandapowerFeeder:
    """The same feeder's hourly step on pandapower: what a pandapower-backed environment does."""

    def __init__(self, env):
        import pandapower as pp
        import pandapower.networks as pn

        self.pp = pp
        self.net = pn.case33bw()
        self.base_p = self.net.load.p_mw.values.copy()
        self.base_q = self.net.load.q_mvar.values.copy()
        sc = env.unwrapped
        self.lay = sc.obs_layout
        # ESS as loads at buses 2..5 of the feeder's first branch (where they are matters little to the timing).
        self.ess = [pp.create_load(self.net, bus=b, p_mw=0.0) for b in range(1, 1 + self.lay.n_ess)]

    def step(self, obs, p_ess):
        lf = obs[self.lay.load].sum() / max(self.base_p.sum(), 1e-9)
        self.net.load.loc[: len(self.base_p) - 1, "p_mw"] = self.base_p * lf
        self.net.load.loc[: len(self.base_p) - 1, "q_mvar"] = self.base_q * lf
        for k, i in enumerate(self.ess):
            self.net.load.at[i, "p_mw"] = p_ess[k]
        self.pp.runpp(self.net, algorithm="nr", numba=False)
        p_r = self.net.res_ext_grid.p_mw.values[0]
        vm = self.net.res_bus.vm_pu.values
        price = obs[self.lay.prices][0]
        return (60.0 * p_r + price * sum(p_ess)), int(((vm < 0.95) | (vm > 1.05)).sum())


def pandapower_step_us(env, steps):
    feeder = PandapowerFeeder(env)
    obs, _ = env.reset(seed=0)
    lay = env.unwrapped.obs_layout
    feeder.step(obs, np.zeros(lay.n_ess))  # first call builds pandapower's internal structures
    t0 = time.perf_counter()
    for _ in range(steps):
        feeder.step(obs, 0.5 * obs[lay.p_max])
    return (time.perf_counter() - t0) / steps * 1e6


def e2e_p50(agent, days):
    exe = os.path.join(os.environ.get("SA2CO_BIN") or os.path.join(ROOT, "target", "release"), "sa2co")
    with tempfile.TemporaryDirectory() as d:
        js = os.path.join(d, "s.json")
        subprocess.run([exe, "run", "--scenario", os.path.join(ROOT, "scenarios", "ieee33.toml"), "--days", str(days), "--agent", agent, "--json", js], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with open(js) as f:
            s = json.load(f)
    return s["latency_us"]["end_to_end"]["p50"], s["latency_us"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--pp-steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--days", type=int, default=20)
    a = ap.parse_args()

    rng = np.random.default_rng(0)
    env = gym.make("sa2co/ieee33-v0", guard_mode="unguarded")
    actions = rng.uniform(-1, 1, size=(a.steps, env.action_space.shape[0])).astype(np.float32)
    rows = []
    for name, e in [
        ("gym.make('sa2co/ieee33-v0'), guard off", env),
        ("Sa2coEnv unwrapped, guard off", env.unwrapped),
        ("gym.make(...), the default guard (verified, exact)", gym.make("sa2co/ieee33-v0")),
    ]:
        us = env_step_us(e, actions if "exact" not in name else actions[: a.steps // 4])
        rows.append((name, us))
    pp_us = pandapower_step_us(gym.make("sa2co/ieee33-v0", action="power", guard_mode="unguarded"), a.pp_steps)
    rows.append(("pandapower case33bw step (runpp, NR)", pp_us))
    print("environment step, µs (steps/s):")
    for name, us in rows:
        print(f"  {name:45s} {us:10.1f}  ({1e6 / us:,.0f}/s)")
    print(f"  pandapower / sa2co (guard off): {pp_us / rows[0][1]:.0f}x")

    rule_py = os.path.join(ROOT, "examples", "python", "rule.py")
    rust, py = [], []
    for r in range(a.rounds):
        rust.append(e2e_p50("rule", a.days)[0])
        py.append(e2e_p50(f"python:{rule_py}", a.days)[0])
        print(f"  round {r + 1}: end to end p50 Rust rule {rust[-1]:.1f} µs, Python rule {py[-1]:.1f} µs")
    mr, mp = statistics.median(rust), statistics.median(py)
    print(f"end to end p50 through the four processes ({a.days * 24} lockstep steps a run, median of {a.rounds} runs each, alternating):")
    print(f"  Rust rule {mr:.1f} µs, Python rule {mp:.1f} µs: Python adds {mp - mr:.1f} µs")


if __name__ == "__main__":
    sys.exit(main())
