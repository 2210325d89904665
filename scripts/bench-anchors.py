#!/usr/bin/env python3
"""Times sa2co's power flow against lightsim2grid's Newton (KLU) and pandapower's runpp on the same
networks, one after the other on this machine, and prints per-solve medians and ratios.

Needs a plain python3 with pandapower and lightsim2grid (`pip install pandapower==3.5.6
lightsim2grid==1.2.0`, numba for pandapower's speed) and cargo. Run from the repository root:
    python3 scripts/bench-anchors.py [--quick]

Networks: every MATPOWER distribution case in data/networks/ plus pandapower's mv_oberrhein() and
lv_schutterwald() as exported by scripts/export-pandapower.py. sa2co is timed inside one process by
the sa2co-sim bench binary `anchors` (no process start-up), which also writes each case as it
evaluated it (units converted) for pandapower's from_ppc, so every tool solves the same network.
Columns (all µs per solve, medians):
  sa2co auto   AutoSolver (sweep for single-source radial feeders without transformers, else Newton)
  sa2co dc     Newton from the DC start (DC solve included)
  ls dc        lightsim2grid KLU Newton from its DC solution (DC solve included)
  sa2co warm / ls warm   Newton from the converged solution (what a series step costs at best)
  pp           pandapower runpp (numba), init="dc"
  sa2co series / ls series   per hour of a 96-hour series (the case's loads, P and Q, times a daily
               shape from 0.6 to 1.0, SERIES_FACTOR below, the same as sim/benches/anchors.rs), each
               hour from the previous hour's solution, the first from DC: sa2co's
               NewtonRaphson::solve_series, lightsim2grid's TimeSeriesCPP.compute_Vs (KLU). The
               export folds static generators into the buses' loads, so lightsim2grid scales its
               loads and static generators alike.
"""
import glob
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np
import pandapower as pp
import pandapower.networks as pn
from pandapower.converter.pypower.from_ppc import from_ppc
from lightsim2grid.algorithm import AlgorithmType
from lightsim2grid.network import init_from_pandapower
from lightsim2grid.lightsim2grid_cpp import TimeSeriesCPP

warnings.filterwarnings("ignore")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def median_us(f, budget=0.3, min_rounds=5):
    f()
    t0 = time.perf_counter()
    f()
    once = max(time.perf_counter() - t0, 1e-7)
    inner = max(1, int(2e-4 / once))
    rounds = max(min_rounds, min(2000, int(budget / (once * inner))))
    ts = []
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(inner):
            f()
        ts.append((time.perf_counter() - t) / inner * 1e6)
    return statistics.median(ts)


SERIES_HOURS = 96
SERIES_FACTOR = 0.6 + 0.4 * (0.5 - 0.5 * np.cos(2 * np.pi * np.arange(SERIES_HOURS) / 24))


def lightsim_series(net):
    """µs per hour of lightsim2grid's time series over SERIES_FACTOR, or None with the reason."""
    model = init_from_pandapower(net)
    model.change_algorithm(AlgorithmType.NR_KLU)
    flat = np.ones(len(model.get_bus_vn_kv()), dtype=complex)
    v_dc = model.dc_pf(flat, 10, 1e-8)
    note = ""
    if len(v_dc) == 0:
        # (lightsim2grid's DC on some from_ppc networks fails: its series then starts flat.)
        v_dc, note = flat, "ls series from flat"
    loads, gens, sgens = model.get_loads(), model.get_generators(), model.get_static_generators()
    rows = lambda x: np.ascontiguousarray(np.outer(SERIES_FACTOR, x).reshape(SERIES_HOURS, len(x)))
    load_p, load_q = rows([l.target_p_mw for l in loads]), rows([l.target_q_mvar for l in loads])
    gen_p = np.ascontiguousarray(np.tile([g.target_p_mw for g in gens], (SERIES_HOURS, 1)))
    sgen_p = rows([g.target_p_mw for g in sgens])
    ts = TimeSeriesCPP(model)

    def run():
        return ts.compute_Vs(gen_p, sgen_p, load_p, load_q, v_dc.reshape(-1, 1), 20, 1e-8)

    if run() != 1 or ts.nb_converged() != SERIES_HOURS:
        return None, "ls series not solved"
    return median_us(run, budget=0.5, min_rounds=3) / SERIES_HOURS, note


def lightsim(net):
    """(DC-start Newton µs, warm Newton µs) with lightsim2grid's KLU solver."""
    model = init_from_pandapower(net)
    n = len(model.get_bus_vn_kv())
    v0 = np.ones(n, dtype=complex)
    model.change_algorithm(AlgorithmType.NR_KLU)

    def dc_then_ac():
        return model.ac_pf(model.dc_pf(v0, 10, 1e-8), 20, 1e-9)

    v = dc_then_ac()
    if len(v) == 0:
        return None, None, "diverged"
    t_dc = median_us(dc_then_ac)
    t_warm = median_us(lambda: model.ac_pf(v, 20, 1e-9))
    return t_dc, t_warm, ""


def main():
    quick = "--quick" in sys.argv
    cases = sorted(glob.glob(os.path.join(ROOT, "data/networks/case*.m")))
    feeders = {name: os.path.join(ROOT, f"data/networks/pandapower/{name}.m") for name in ("mv_oberrhein", "lv_schutterwald")}
    if quick:
        cases = cases[:3]
    files = [os.path.abspath(c) for c in cases] + [os.path.abspath(f) for f in feeders.values()]
    cpu = next((l.split(":", 1)[1].strip() for l in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines() if l.startswith("Model name")), "?")
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(["cargo", "bench", "-q", "-p", "sa2co-sim", "--bench", "anchors", "--", "--export", tmp] + files, cwd=ROOT, capture_output=True, text=True)
        if out.returncode:
            sys.exit(out.stderr)
        sa2co = {r["case"]: r for r in (json.loads(l) for l in out.stdout.splitlines() if l.startswith("{"))}
        rows = []
        for f in files:
            name = os.path.splitext(os.path.basename(f))[0]
            if name in feeders:
                net = {"mv_oberrhein": pn.mv_oberrhein, "lv_schutterwald": pn.lv_schutterwald}[name]()
            else:
                ppc = json.load(open(os.path.join(tmp, f"{name}.json")))
                ppc = {k: np.array(v) for k, v in ppc.items()}
                ppc["baseMVA"] = float(ppc["baseMVA"])
                ppc["version"] = "2"
                net = from_ppc(ppc, f_hz=50, validate_conversion=False)
            try:
                ls_dc, ls_warm, why = lightsim(net)
            except Exception as e:  # lightsim2grid refuses some networks: say so, do not guess.
                ls_dc, ls_warm, why = None, None, str(e)[:40]
            run = lambda: pp.runpp(net, init="dc", calculate_voltage_angles=True, voltage_depend_loads=False, max_iteration=30)
            try:
                run()
                t_pp = median_us(run, budget=0.5, min_rounds=3)
            except pp.LoadflowNotConverged:
                t_pp, why = float("nan"), (why + " pandapower did not converge").strip()
            try:
                ls_series, why_series = lightsim_series(net)
            except Exception as e:
                ls_series, why_series = None, str(e)[:40]
            rows.append((name, sa2co[name], ls_dc, ls_warm, t_pp, (why + " " + why_series).strip(), ls_series))
    print(f"CPU: {cpu}")
    print(f"{'case':16} {'buses':>5} {'auto':>6} {'sa2co auto':>10} {'sa2co dc':>9} {'ls dc':>9} {'dc ratio':>8} {'sa2co warm':>10} {'ls warm':>8} {'pp':>9} {'pp/sa2co':>8} {'sa2co series':>12} {'ls series':>9} {'ratio':>6}")
    ratios_dc, ratios_warm, ratios_pp, ratios_series = [], [], [], []
    for name, s, ls_dc, ls_warm, t_pp, why, ls_series in rows:
        r_dc = s["newton_dc_us"] / ls_dc if ls_dc else float("nan")
        r_warm = s["newton_warm_us"] / ls_warm if ls_warm else float("nan")
        r_pp = t_pp / s["auto_us"]
        if ls_dc:
            ratios_dc.append(r_dc)
            ratios_warm.append(r_warm)
        if r_pp == r_pp:
            ratios_pp.append(r_pp)
        r_series = s["series_us_per_hour"] / ls_series if ls_series else float("nan")
        if ls_series:
            ratios_series.append(r_series)
        fmt = lambda x: f"{x:9.1f}" if x else f"{'-':>9}"
        print(f"{name:16} {s['buses']:5d} {s['auto_method']:>6} {s['auto_us']:10.1f} {s['newton_dc_us']:9.1f} {fmt(ls_dc)} {r_dc:8.2f} {s['newton_warm_us']:10.1f} {fmt(ls_warm)[1:]} {t_pp:9.0f} {r_pp:8.0f} {s['series_us_per_hour']:12.1f} {fmt(ls_series)} {r_series:6.2f} {why}")
    if not ratios_dc:
        ratios_dc = ratios_warm = [float("nan")]
    ratios_series = ratios_series or [float("nan")]
    print(f"median sa2co/lightsim2grid Newton from DC: {statistics.median(ratios_dc):.2f}; from the solution: {statistics.median(ratios_warm):.2f}; "
          f"series per hour: {statistics.median(ratios_series):.2f} (worst {max(ratios_series):.2f}); "
          f"pandapower/sa2co auto: {statistics.median(ratios_pp):.0f} (ratios > 1 mean sa2co is slower, but for the last)")


if __name__ == "__main__":
    main()
