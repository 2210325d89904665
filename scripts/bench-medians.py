#!/usr/bin/env python3
"""Prints the median of every criterion benchmark under target/criterion (run `cargo bench` first)."""
import json, pathlib, sys

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "target/criterion")
def fmt(ns):
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("µs", 1e3)):
        if ns >= scale:
            return f"{ns / scale:.3g} {unit}"
    return f"{ns:.3g} ns"
rows = []
for est in sorted(root.glob("**/new/estimates.json")):
    bench = est.parent.parent.relative_to(root).as_posix()
    med = json.loads(est.read_text())["median"]
    rows.append((bench, med["point_estimate"], med["confidence_interval"]))
width = max((len(r[0]) for r in rows), default=10)
print(f"{'benchmark':<{width}}  median      95% CI")
for bench, p, ci in rows:
    print(f"{bench:<{width}}  {fmt(p):<10}  [{fmt(ci['lower_bound'])}, {fmt(ci['upper_bound'])}]")
