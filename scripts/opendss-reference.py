#!/usr/bin/env python3
"""Reference solutions of the IEEE 13, 34 and 123 node feeders from OpenDSS.

The Rust crate `sa2co-dss` is checked against these files; this is the only
place that runs OpenDSS (the DSS C-API engine through opendssdirect-py).

Setup (a virtual environment keeps the system interpreter untouched):

    python3 -m venv VENV
    VENV/bin/pip install opendssdirect-py==0.9.4 dss-python==0.15.7

Run from the repository root:

    VENV/bin/python scripts/opendss-reference.py            # write references
    VENV/bin/python scripts/opendss-reference.py --time     # time Solve() only

For every feeder it compiles the committed master file, solves it with the
feeder's own regulator controls (OpenDSS's static control loop, default
tolerance) and records the resulting taps.  It then switches the controls off,
tightens the convergence tolerance to 1e-12 and solves again at those taps, so
that the recorded voltages are the exact fixed point of OpenDSS's model rather
than a result stopped at its default 1e-4 tolerance.

Output, under data/feeders/opendss/reference/:
  <feeder>.json   engine version, taps, losses, voltage bases
  <feeder>.csv    node, |V| volts, angle deg, |V| p.u., bus kV base (L-N)

`--time` reports the median wall time of `Solution.Solve()` on IEEE 123 with
the controls off (taps fixed at OpenDSS's solution), warm-started as repeated
solves are, at the default tolerance.
"""

import csv
import json
import math
import os
import statistics
import sys
import time

import opendssdirect as dss

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BASE = os.path.join(ROOT, "data", "feeders", "opendss")
OUT = os.path.join(BASE, "reference")

FEEDERS = {
    "ieee13": "13Bus/IEEE13Nodeckt.dss",
    "ieee34": "34Bus/ieee34Mod1.dss",
    "ieee123": "123Bus/IEEE123Master.dss",
}


def run(cmd):
    dss.Text.Command(cmd)


def compile_feeder(rel):
    cwd = os.getcwd()
    try:
        run("Clear")
        run(f"Compile [{os.path.join(BASE, rel)}]")
    finally:
        os.chdir(cwd)


def regulator_taps():
    taps = {}
    for name in dss.RegControls.AllNames():
        dss.RegControls.Name(name)
        xf = dss.RegControls.Transformer()
        wdg = dss.RegControls.TapWinding()
        dss.Transformers.Name(xf)
        dss.Transformers.Wdg(wdg)
        taps[xf] = {
            "regcontrol": name,
            "winding": wdg,
            "tap_pu": dss.Transformers.Tap(),
            "tap_position": dss.RegControls.TapNumber(),
        }
    return taps


def solve_reference(key, rel):
    compile_feeder(rel)
    run("Solve")
    if not dss.Solution.Converged():
        raise RuntimeError(f"{key}: OpenDSS did not converge")
    taps = regulator_taps()
    control_iterations = dss.Solution.ControlIterations()

    run("Set ControlMode=OFF")
    run("Set Tolerance=1e-12")
    run("Set MaxIterations=500")
    run("Solve")
    if not dss.Solution.Converged():
        raise RuntimeError(f"{key}: tight OpenDSS solve did not converge")
    iterations = dss.Solution.Iterations()

    names = dss.Circuit.AllNodeNames()
    volts = dss.Circuit.AllBusVolts()
    magpu = dss.Circuit.AllBusMagPu()
    bases = {}
    for bus in dss.Circuit.AllBusNames():
        dss.Circuit.SetActiveBus(bus)
        bases[bus] = dss.Bus.kVBase()
    rows = []
    for i, name in enumerate(names):
        re, im = volts[2 * i], volts[2 * i + 1]
        mag = (re * re + im * im) ** 0.5
        ang = math.degrees(math.atan2(im, re))
        bus = name.split(".")[0]
        rows.append((name, mag, ang, magpu[i], bases[bus]))

    losses = dss.Circuit.Losses()
    line_losses = dss.Circuit.LineLosses()
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, f"{key}.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["node", "vmag_volts", "vangle_deg", "vmag_pu", "kv_base_ln"])
        for r in rows:
            w.writerow([r[0], repr(r[1]), repr(r[2]), repr(r[3]), repr(r[4])])
    meta = {
        "engine": dss.Basic.Version(),
        "master": rel,
        "control_iterations_with_regulators": control_iterations,
        "tight_solve_iterations": iterations,
        "tolerance": 1e-12,
        "losses_kw": losses[0] / 1000.0,
        "losses_kvar": losses[1] / 1000.0,
        "line_losses_kw": line_losses[0],
        "line_losses_kvar": line_losses[1],
        "taps": taps,
    }
    with open(os.path.join(OUT, f"{key}.json"), "w") as f:
        json.dump(meta, f, indent=1, sort_keys=True)
        f.write("\n")
    print(f"{key}: {len(rows)} nodes, losses {meta['losses_kw']:.4f} kW, taps "
          + ", ".join(f"{k}={v['tap_position']}" for k, v in sorted(taps.items())))


def time_solve(n=3000):
    compile_feeder(FEEDERS["ieee123"])
    run("Solve")
    run("Set ControlMode=OFF")
    run("Solve")
    samples = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        dss.Solution.Solve()
        samples.append(time.perf_counter_ns() - t0)
    iters = dss.Solution.Iterations()
    med = statistics.median(samples) / 1000.0
    print(f"OpenDSS Solution.Solve() on IEEE 123, controls off, warm start: "
          f"median {med:.1f} us over {n} solves ({iters} iterations each), {dss.Basic.Version()}")


def main():
    if "--time" in sys.argv[1:]:
        time_solve()
        return
    for key, rel in FEEDERS.items():
        solve_reference(key, rel)


if __name__ == "__main__":
    main()
