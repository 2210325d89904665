#!/usr/bin/env python3
"""Exports pandapower's bundled feeders to MATPOWER case files, with pandapower's own power-flow
results beside them as references for sa2co's tests.

Needs a plain python3 with pandapower (3.5.6 was used: `pip install pandapower==3.5.6`). Run from
anywhere:  python3 scripts/export-pandapower.py  -> data/networks/pandapower/{NAME.m, NAME.csv}

Each network is solved by pandapower's runpp (Newton, DC start, tolerance 1e-10 MVA, constant-power
loads as MATPOWER has them). The case file is pandapower's internal PYPOWER case (to_ppc) written
as MATPOWER text with a flat start (Vm = 1 p.u., Va = 0 except at the reference buses), so a reader
must find its own way through the transformers' phase shifts. pandapower's branch conductance
(transformer iron losses, a column MATPOWER lacks) is moved to equal bus shunts at the branch's
ends, and the script checks that the file's admittance matrix is pandapower's to 1e-9 p.u.
Buses keep pandapower's numbers plus one (so the numbering has gaps); buses pandapower adds (the
star points of three-winding transformers) are numbered after them.
The reference CSV has, per pandapower bus in service: MATPOWER bus number, |V| p.u., angle deg.
"""
import os
import sys
import warnings

import numpy as np
import pandapower as pp
import pandapower.networks as pn
from pandapower.converter.pypower.to_ppc import to_ppc
from pandapower.pypower.idx_brch import BR_B_ASYM, BR_G
from pandapower.pypower.makeYbus import makeYbus

warnings.filterwarnings("ignore")
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "networks", "pandapower")


def trafo3w_feeder():
    """A 110/20/10 kV three-winding substation (150 degree shifts on both lower windings, whose
    star equivalent has a leg with negative resistance), a PV generator and feeders on each side."""
    net = pp.create_empty_network(name="trafo3w", sn_mva=1.0)
    hv = pp.create_bus(net, 110.0, name="HV")
    mv = pp.create_bus(net, 20.0, name="MV")
    lv = pp.create_bus(net, 10.0, name="LV")
    pp.create_ext_grid(net, hv, vm_pu=1.02, va_degree=0.0)
    pp.create_transformer3w_from_parameters(
        net, hv, mv, lv, vn_hv_kv=110.0, vn_mv_kv=20.0, vn_lv_kv=10.0, sn_hv_mva=40.0, sn_mv_mva=40.0, sn_lv_mva=20.0,
        vk_hv_percent=10.1, vk_mv_percent=5.4, vk_lv_percent=7.5, vkr_hv_percent=0.266, vkr_mv_percent=0.0, vkr_lv_percent=0.219,
        pfe_kw=35.0, i0_percent=0.089, shift_mv_degree=150.0, shift_lv_degree=150.0, tap_side="hv", tap_pos=2, tap_neutral=0,
        tap_step_percent=1.5, tap_min=-10, tap_max=10)
    prev = mv
    for k in range(6):
        b = pp.create_bus(net, 20.0, name=f"MV{k}")
        pp.create_line(net, prev, b, 1.5, "NA2XS2Y 1x185 RM/25 12/20 kV")
        pp.create_load(net, b, p_mw=1.2, q_mvar=0.4)
        prev = b
    pp.create_gen(net, prev, p_mw=2.0, vm_pu=1.0)
    prev = lv
    for k in range(4):
        b = pp.create_bus(net, 10.0, name=f"LV{k}")
        pp.create_line(net, prev, b, 0.8, "NA2XS2Y 1x95 RM/25 6/10 kV")
        pp.create_load(net, b, p_mw=0.9, q_mvar=0.3)
        pp.create_sgen(net, b, p_mw=0.3, q_mvar=0.0)
        prev = b
    return net


NETWORKS = {
    "cigre_mv_der": lambda: pn.create_cigre_network_mv(with_der="all"),
    "cigre_lv": pn.create_cigre_network_lv,
    "mv_oberrhein": pn.mv_oberrhein,
    "lv_schutterwald": pn.lv_schutterwald,
    "trafo3w": trafo3w_feeder,
}


def fmt(row):
    return "\t".join("NaN" if np.isnan(x) else f"{x:.17g}" for x in row)


def export(name, net):
    pp.runpp(net, calculate_voltage_angles=True, init="dc", tolerance_mva=1e-10, max_iteration=50, voltage_depend_loads=False)
    ppc = to_ppc(net, init="flat", calculate_voltage_angles=True)
    for extra in ("branch_r_asym", "branch_x_asym", "branch_g_asym", "branch_b_asym"):
        if extra in ppc:
            sys.exit(f"{name}: asymmetric branch impedances ({extra}) have no MATPOWER form")
    bus = ppc["bus"][:, :13].copy()
    branch = ppc["branch"][:, :13].copy()
    gen = ppc["gen"][:, :21].copy()
    base = ppc["baseMVA"]
    # Branch conductance g splits g/2 at each end, the from end seen through the tap (makeYbus).
    if "branch_g" in ppc:
        g = ppc["branch_g"] * (branch[:, 10] > 0)
        tap = np.where(branch[:, 8] == 0, 1.0, branch[:, 8])
        np.add.at(bus[:, 4], branch[:, 0].astype(int), g / 2 / tap**2 * base)
        np.add.at(bus[:, 4], branch[:, 1].astype(int), g / 2 * base)
    # pandapower's Y (with its conductance column) against the file's (shunts instead).
    pad_bus = np.hstack([ppc["bus"][:, :13], np.zeros((len(bus), 5))])
    full = np.zeros((len(branch), BR_B_ASYM + 1))
    full[:, :13] = branch
    if "branch_g" in ppc:
        full[:, BR_G] = ppc["branch_g"]
    ybus_pp, _, _ = makeYbus(base, pad_bus, full)
    full[:, BR_G] = 0.0
    ybus_file, _, _ = makeYbus(base, np.hstack([bus, np.zeros((len(bus), 5))]), full)
    err = abs(ybus_file - ybus_pp).max()
    if err > 1e-9:
        sys.exit(f"{name}: exported admittance matrix differs from pandapower's by {err}")
    # Numbers: pandapower bus index + 1 (the smallest where switches fuse buses), then extra buses.
    lookup = net._pd2ppc_lookups["bus"]
    number = np.full(len(bus), -1)
    for b in sorted(net.bus.index, reverse=True):
        if b < len(lookup) and lookup[b] >= 0 and lookup[b] < len(bus):
            number[lookup[b]] = b + 1
    nxt = int(net.bus.index.max()) + 2
    for k in range(len(bus)):
        if number[k] < 0:
            number[k] = nxt
            nxt += 1
    bus[:, 0] = number
    branch[:, 0] = number[branch[:, 0].astype(int)]
    branch[:, 1] = number[branch[:, 1].astype(int)]
    gen[:, 0] = number[gen[:, 0].astype(int)]
    with open(os.path.join(OUT, f"{name}.m"), "w") as f:
        f.write(f"function mpc = {name}\n% pandapower {pp.__version__} network '{name}', exported by scripts/export-pandapower.py\n")
        f.write("mpc.version = '2';\n")
        f.write(f"mpc.baseMVA = {base:.17g};\n")
        for key, rows in (("bus", bus), ("gen", gen), ("branch", branch)):
            f.write(f"mpc.{key} = [\n")
            f.writelines(fmt(r) + ";\n" for r in rows)
            f.write("];\n")
    seen = {}
    for b in net.bus.index[net.bus.in_service]:
        vm, va = net.res_bus.vm_pu[b], net.res_bus.va_degree[b]
        if np.isnan(vm):
            continue
        seen.setdefault(int(number[lookup[b]]), (vm, va))
    with open(os.path.join(OUT, f"{name}.csv"), "w") as f:
        f.write("bus,vm_pu,va_deg\n")
        for k in sorted(seen):
            f.write(f"{k},{seen[k][0]:.12f},{seen[k][1]:.10f}\n")
    shifts = sorted(set(np.round(branch[:, 9], 6)))
    print(f"{name}: {len(bus)} buses, {len(branch)} branches, {len(gen)} generators, shifts {[float(s) for s in shifts]}, min r {branch[:, 2].min():.3g}, |dY| {err:.1e}")


def main():
    os.makedirs(OUT, exist_ok=True)
    only = sys.argv[1:]
    for name, make in NETWORKS.items():
        if not only or name in only:
            export(name, make())


if __name__ == "__main__":
    main()
