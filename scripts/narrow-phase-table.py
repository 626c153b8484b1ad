#!/usr/bin/env python3
"""Prints bench/narrow-phase.csv as the Markdown table of bench/RESULTS.md:
one row per shape, packing and N, with each narrow phase's steps/s and the
dynamic and split phases' speed over the flat one.

    usage: scripts/narrow-phase-table.py [CSV]
"""
import csv
import sys

src = sys.argv[1] if len(sys.argv) > 1 else "bench/narrow-phase.csv"
cells = {}
for r in csv.DictReader(open(src)):
    key = (r["shape"], r["packing"], int(r["n"]))
    cells.setdefault(key, {})[r["narrow_phase"]] = r
phases = ["flat", "dynamic", "split"]
print("| shape | packing | N | " + " | ".join(f"{p} steps/s" for p in phases)
      + " | dynamic / flat | split / flat | split / dynamic | z |")
print("| --- " * (4 + len(phases) + 2) + "| --- |")


def rate(c, p):
    return float(c[p]["steps_per_s"]) if p in c else None


def ratio(a, b):
    return f"{a / b:.2f}" if a and b else "-"


for key in sorted(cells, key=lambda k: (k[0], k[1] != "dense bed", k[2])):
    c = cells[key]
    rates = [rate(c, p) for p in phases]
    z = next((c[p]["coordination"] for p in phases if p in c), "-")
    print(f"| {key[0]} | {key[1]} | {key[2]:,} | "
          + " | ".join(f"{v:,.1f}" if v else "-" for v in rates)
          + f" | {ratio(rates[1], rates[0])} | {ratio(rates[2], rates[0])} | {ratio(rates[2], rates[1])} | {z} |")
